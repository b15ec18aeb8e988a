"""Synthetic hand sequences with ground truth: the three real experiments of thesis sec. 2.8
(fig. 2.26-2.28) and a random motion, as noisy binary silhouettes.

The scene is the thesis' set-up: a right hand in front of a black board, the whole hand in
the frame, the arm entering from the bottom border, sampled every 0.1 s (10 frames/s). The
first frame of every sequence is the known initial pose of sec. 2.4 (:func:`hand.open_pose`:
open palm parallel to the image, fingers stretched and spread).

Two things keep the data honest for a tracker that uses the default hand model:

* the hand that makes the images is **not** the default hand: every phalanx length and
  radius, and the palm's thickness, is the default times a factor drawn uniformly in
  ``[1 - spread, 1 + spread]`` (:func:`mismatched_hand`), at the same palm length;
* the silhouette boundary is **noisy**: a smooth random field of about ``amplitude`` px
  moves the boundary in and out (:func:`noisy_silhouette`).

Motion per frame is bounded like a real hand's at 10 frames/s: every finger angle changes
by at most :data:`FINGER_STEP` per frame, every palm angle by at most :data:`PALM_STEP`,
the wrist by at most :data:`WRIST_STEP` px (at a palm length of 60 px; scaled with it),
except the sudden fold of ``sudden-occlusion``. Every pose is within
:func:`hand.pose_limits`.

Randomness: ``np.random.default_rng(seed)`` is split (``Generator.spawn``) into three
streams: the hand's shape, the motion and the boundary noise. The same ``(scenario,
seed)`` always gives the same sequence, and one seed gives the same (mismatched) hand in
every scenario.
"""

from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from .hand import (
    ANGLE_NAMES,
    KEYPOINT_NAMES,
    POSE_SIZE,
    HandShape,
    default_hand,
    keypoints,
    open_pose,
    pose_limits,
)
from .render import Window, batch_window, image_window, render_masks

__all__ = [
    "SCENARIOS",
    "DESCRIPTIONS",
    "DEFAULT_FRAMES",
    "FPS",
    "PALM_LENGTH",
    "FINGER_STEP",
    "PALM_STEP",
    "WRIST_STEP",
    "POSE_NAMES",
    "HandSequence",
    "scenario_poses",
    "scenario_wrist",
    "forearm_length",
    "mismatched_hand",
    "noisy_silhouette",
    "render_sequence",
    "make_hand_sequence",
    "write_sequence",
    "truth_json",
    "load_truth",
]

SCENARIOS: tuple[str, ...] = ("wrist-rotation", "finger-bend", "sudden-occlusion", "random")
DESCRIPTIONS: dict[str, str] = {
    "wrist-rotation": "rotation about the arm axis to about ±80°, starting very slowly so that "
    "its direction is ambiguous at first (thesis fig. 2.26)",
    "finger-bend": "all fingers flex together onto the palm and vanish into its silhouette, "
    "hold, open again (fig. 2.27)",
    "sudden-occlusion": "two or three fingers fold onto the palm within two frames and vanish "
    "abruptly, stay folded, re-extend (fig. 2.28)",
    "random": "smooth random motion of the palm, wrist and fingers within the joint limits",
}
DEFAULT_FRAMES: dict[str, int] = {
    "wrist-rotation": 40,
    "finger-bend": 40,
    "sudden-occlusion": 32,
    "random": 60,
}
FPS = 10  # the thesis sampled every 0.1 s
PALM_LENGTH = 60.0  # px, wrist to middle MCP
FINGER_STEP = math.radians(12.0)  # largest change of a finger angle per frame
PALM_STEP = math.radians(6.0)  # largest change of phi, psi or chi per frame
WRIST_STEP = 4.0  # px per frame at PALM_LENGTH (scaled with the palm length)
POSE_NAMES: tuple[str, ...] = ("wrist_u", "wrist_v", "phi", "psi", "chi", *ANGLE_NAMES)

_DEG = math.pi / 180.0
_WRIST_FROM_BOTTOM = 35.0  # px at PALM_LENGTH: the wrist at (160, 205) in a 320 x 240 image
_RENDER_MARGIN = 3.0  # px around the hand's crop window
_PNG = re.compile(r"^(\d{4,})\.png$")


def _index(finger: int, joint: int) -> int:
    """Pose index of ``joint`` (0..3) of ``finger`` (0 thumb .. 4 little)."""
    return 5 + 4 * finger + joint


# ----------------------------------------------------------------------------------------
# the hand
# ----------------------------------------------------------------------------------------


def mismatched_hand(
    rng: np.random.Generator, palm_length: float = PALM_LENGTH, spread: float = 0.15
) -> tuple[HandShape, NDArray[np.float64], NDArray[np.float64]]:
    """The default right hand of ``palm_length`` px with each phalanx length and radius, and
    the palm's half thickness, multiplied by a factor drawn uniformly in
    ``[1 - spread, 1 + spread]``.

    Returns ``(shape, length_factors (5, 3), radius_factors (5, 3))``.
    """
    if not 0.0 <= spread < 1.0:
        raise ValueError(f"spread must be in [0, 1), not {spread}")
    base = default_hand(palm_length)
    lf = rng.uniform(1.0 - spread, 1.0 + spread, (5, 3))
    rf = rng.uniform(1.0 - spread, 1.0 + spread, (5, 3))
    thick = rng.uniform(1.0 - spread, 1.0 + spread)
    shape = base.with_phalanges(lf, rf)
    shape = replace(shape, palm_half_thickness=base.palm_half_thickness * thick)
    return shape, lf, rf


# ----------------------------------------------------------------------------------------
# motion
# ----------------------------------------------------------------------------------------


def _ramp(t: NDArray[np.float64], t0: float, t1: float) -> NDArray[np.float64]:
    """0 before ``t0``, 1 after ``t1``, a half cosine between (largest step per frame
    ``sin(pi / (2 (t1 - t0)))`` for integer ends)."""
    s = np.clip((t - t0) / max(t1 - t0, 1e-9), 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * s)


def _keyframes(
    rng: np.random.Generator,
    frames: int,
    spacing: int,
    lo: float,
    hi: float,
    cap: float,
    start: float = 0.0,
) -> NDArray[np.float64]:
    """(frames,) smooth random path: keyframes every ``spacing`` frames, the first at
    ``start``, the others uniform in ``[lo, hi]`` but no further from the previous one than
    a half-cosine interpolation allows with steps of at most ``cap`` per frame."""
    reach = cap / math.sin(math.pi / (2 * spacing))
    n = frames // spacing + 2
    keys = np.empty(n)
    keys[0] = start
    for i in range(1, n):
        keys[i] = np.clip(rng.uniform(lo, hi), keys[i - 1] - reach, keys[i - 1] + reach)
    t = np.arange(frames, dtype=float)
    k = (t // spacing).astype(int)
    s = 0.5 - 0.5 * np.cos(np.pi * (t - k * spacing) / spacing)
    return keys[k] + s * (keys[k + 1] - keys[k])


def _caps(palm_length: float) -> NDArray[np.float64]:
    """(25,) largest change per frame of each pose parameter."""
    caps = np.full(POSE_SIZE, FINGER_STEP)
    caps[:2] = WRIST_STEP * palm_length / PALM_LENGTH
    caps[2:5] = PALM_STEP
    return caps


def _finish(
    poses: NDArray[np.float64],
    palm_length: float,
    free: NDArray[np.bool_] | None = None,
) -> NDArray[np.float64]:
    """Clip every step to the caps (except where ``free[t, j]``: the step from ``t - 1`` to
    ``t`` of parameter ``j`` is left as designed) and every pose to the joint limits.

    The paths are designed within both; this only guarantees it (a rate limiter followed
    by a clip never makes a step larger).
    """
    caps = _caps(palm_length)
    out = poses.copy()
    for t in range(1, len(out)):
        step = np.clip(poses[t] - out[t - 1], -caps, caps)
        if free is not None:
            step = np.where(free[t], poses[t] - out[t - 1], step)
        out[t] = out[t - 1] + step
    lim = pose_limits()
    out = np.clip(out, lim[:, 0], lim[:, 1])
    out[0] = poses[0]
    return out


def _drift(
    rng: np.random.Generator,
    pose: NDArray[np.float64],
    frames: int,
    palm_length: float,
    wrist: float,
    phi: float,
    psi: float,
    chi: float,
    spacing: int = 10,
) -> NDArray[np.float64]:
    """(frames, 5) slow random motion of the wrist (±``wrist`` px at PALM_LENGTH) and the
    palm (±``phi``, ``psi``, ``chi`` degrees) starting at ``pose[:5]``, at a quarter of the
    step caps."""
    caps = _caps(palm_length)[:5] / 4.0
    scale = palm_length / PALM_LENGTH
    amp = np.array([wrist * scale, wrist * scale, phi * _DEG, psi * _DEG, chi * _DEG])
    out = np.empty((frames, 5))
    for j in range(5):
        out[:, j] = pose[j] + _keyframes(rng, frames, spacing, -amp[j], amp[j], caps[j])
    return out


def _relaxed_fingers(
    rng: np.random.Generator, pose: NDArray[np.float64], frames: int, flex: float, spacing: int
) -> NDArray[np.float64]:
    """(frames, 20) slow random finger motion: flexion in ``[0, flex]`` degrees (the thumb
    about half of it), spread changes of a few degrees, DIP near 2/3 of PIP."""
    out = np.tile(pose[5:], (frames, 1))
    cap = FINGER_STEP / 4.0
    for f in range(5):
        j0 = 4 * f
        if f == 0:
            for j, top in ((0, 0.5 * flex), (2, 0.5 * flex), (3, 0.6 * flex)):
                out[:, j0 + j] = _keyframes(rng, frames, spacing, 0.0, top * _DEG, cap)
            out[:, j0 + 1] = pose[5 + j0 + 1] + _keyframes(
                rng, frames, spacing, -4 * _DEG, 4 * _DEG, cap
            )
            continue
        out[:, j0] = _keyframes(rng, frames, spacing, 0.0, flex * _DEG, cap)
        out[:, j0 + 1] = _keyframes(rng, frames, spacing, -3 * _DEG, 3 * _DEG, cap)
        out[:, j0 + 2] = _keyframes(rng, frames, spacing, 0.0, flex * _DEG, cap)
        out[:, j0 + 3] = np.minimum(_dip(rng, out[:, j0 + 2], frames, spacing), flex * _DEG)
    return out


def _dip(
    rng: np.random.Generator, pip: NDArray[np.float64], frames: int, spacing: int
) -> NDArray[np.float64]:
    """A DIP path coupled to its PIP path: about 2/3 of it (ratio drawn in [0.55, 0.8]) plus a
    slow offset of a few degrees that is zero while the PIP is."""
    ratio = rng.uniform(0.55, 0.8)
    offset = _keyframes(rng, frames, spacing, -5 * _DEG, 5 * _DEG, FINGER_STEP / 8.0)
    weight = np.clip(pip / (20 * _DEG), 0.0, 1.0)  # no offset on a straight finger
    return np.maximum(ratio * pip + weight * offset, 0.0)


def scenario_wrist(image_size: tuple[int, int], palm_length: float = PALM_LENGTH) -> NDArray:
    """(2,) the wrist of the first frame: centred horizontally, 35 px (at a palm length of
    60 px) above the bottom border — (160, 205) in a 320 x 240 image."""
    w, h = image_size
    return np.array([w / 2.0, h - _WRIST_FROM_BOTTOM * palm_length / PALM_LENGTH])


def forearm_length(image_size: tuple[int, int]) -> float:
    """Length (px) of the rendered forearm: long enough to leave any image of this size."""
    return 2.0 * float(sum(image_size))


def scenario_poses(
    name: str,
    rng: np.random.Generator,
    frames: int | None = None,
    palm_length: float = PALM_LENGTH,
    wrist: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """(T, 25) true poses of scenario ``name``; frame 0 is ``open_pose(wrist)``.

    ``frames`` defaults to :data:`DEFAULT_FRAMES`; a shorter sequence is the beginning of the
    scenario, a longer one continues the slow drift after its last event. ``wrist``
    defaults to (160, 205) (the 320 x 240 scene).
    """
    return _scenario(name, rng, frames, palm_length, wrist)[0]


def _scenario(
    name: str,
    rng: np.random.Generator,
    frames: int | None,
    palm_length: float,
    wrist: ArrayLike | None,
) -> tuple[NDArray[np.float64], dict[str, Any]]:
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; known: {', '.join(SCENARIOS)}")
    t_count = DEFAULT_FRAMES[name] if frames is None else int(frames)
    if t_count < 1:
        raise ValueError(f"frames must be positive, not {frames}")
    if not palm_length > 0:
        raise ValueError(f"palm_length must be positive, not {palm_length}")
    w = scenario_wrist((320, 240), palm_length) if wrist is None else np.asarray(wrist, float)
    start = open_pose(w)
    build = {
        "wrist-rotation": _wrist_rotation,
        "finger-bend": _finger_bend,
        "sudden-occlusion": _sudden_occlusion,
        "random": _random,
    }[name]
    poses, free, events = build(rng, start, t_count, palm_length)
    return _finish(poses, palm_length, free), _events_within(events, t_count)


# What an event frame's parameters describe: None with it when it lies past the end
_EVENT_DETAILS = {
    "psi_peak_frame": ("psi_peak_deg", "psi_back_deg"),
    "occlusion_frame": ("occluded_fingers", "occluded_finger_names"),
}


def _events_within(events: dict[str, Any], frames: int) -> dict[str, Any]:
    """The scenario's events as a sequence of ``frames`` frames has them: its motion is
    timed in frames, so a shorter sequence cuts it (an event frame at or past the end is
    None, and so are the parameters of what would have happened there; a span ``[a, b]``
    ends at the last frame or is None)."""
    out: dict[str, Any] = {}
    for key, value in events.items():
        if key.endswith("_frame") and isinstance(value, int):
            value = value if value < frames else None
        elif key.endswith("_frames") and isinstance(value, list) and len(value) == 2:
            value = [value[0], min(value[1], frames - 1)] if value[0] < frames else None
        out[key] = value
    for key, details in _EVENT_DETAILS.items():
        if key in out and out[key] is None:
            out.update(dict.fromkeys((d for d in details if d in out), None))
    return out


def _wrist_rotation(rng, start, frames, palm_length):
    """psi from 0 to ±(70-85)° in 28 frames along a half cosine (the first four steps under
    2°, the largest about 4.7°), then back by 5-20° in 10 frames; fingers slightly relaxed,
    small in-plane drift."""
    t = np.arange(frames, dtype=float)
    sign = float(rng.choice([-1.0, 1.0]))
    amplitude = rng.uniform(70.0, 85.0) * _DEG
    back = rng.uniform(5.0, 20.0) * _DEG
    rise = 28
    poses = np.empty((frames, POSE_SIZE))
    poses[:, :5] = _drift(rng, start, frames, palm_length, wrist=4.0, phi=4.0, psi=0.0, chi=4.0)
    poses[:, 3] = start[3] + sign * (
        amplitude * _ramp(t, 0, rise) - back * _ramp(t, rise, rise + 10)
    )
    poses[:, 5:] = _relaxed_fingers(rng, start, frames, flex=15.0, spacing=12)
    events = {
        "rotation_sign": int(sign),
        "psi_peak_deg": math.degrees(sign * amplitude),
        "psi_peak_frame": rise,
        "psi_back_deg": math.degrees(back),
    }
    return poses, None, events


# Fist targets (degree ranges): fingers 2-5 (mcp flex, change of mcp abd, pip, dip) and the
# thumb (cmc flex, cmc abd, mcp, ip): it flexes across the palm and stays inside its outline.
_FIST = ((80.0, 90.0), (-2.0, 2.0), (90.0, 100.0), (60.0, 80.0))
_THUMB_FIST = ((35.0, 45.0), (5.0, 15.0), (35.0, 45.0), (45.0, 55.0))


def _finger_bend(rng, start, frames, palm_length):
    """All fingers flex together onto the palm from frame 3 (each finger 0-1 frames late)
    over 16 frames (largest step about 10°), hold 5-6 frames, open again over 14 frames
    (about 11° a step) to a slightly relaxed hand; the palm drifts a little."""
    t = np.arange(frames, dtype=float)
    poses = np.empty((frames, POSE_SIZE))
    poses[:, :5] = _drift(rng, start, frames, palm_length, wrist=3.0, phi=4.0, psi=4.0, chi=3.0)
    poses[:, 5:] = start[5:]
    close0, close_n, hold, open_n = 3, 16, 5, 14
    fists: list[int] = []
    for f in range(5):
        delay = int(rng.integers(0, 2))
        c0 = close0 + delay
        c1 = c0 + close_n
        o0 = close0 + 1 + close_n + hold  # every finger starts opening together
        close = _ramp(t, c0, c1)
        reopen = _ramp(t, o0, o0 + open_n)
        fists.append(c1)
        targets = _THUMB_FIST if f == 0 else _FIST
        fist = np.array([rng.uniform(lo, hi) for lo, hi in targets]) * _DEG
        rest = (
            np.array([rng.uniform(0.0, 6.0), 0.0, rng.uniform(0.0, 6.0), rng.uniform(0.0, 4.0)])
            * _DEG
        )
        rest[1] = start[_index(f, 1)] + rng.uniform(-2.0, 2.0) * _DEG
        base = start[_index(f, 0) : _index(f, 0) + 4]
        if f > 0:
            fist[1] = base[1] + fist[1]
        path = base + close[:, None] * (fist - base) + reopen[:, None] * (rest - fist)
        poses[:, _index(f, 0) : _index(f, 0) + 4] = path
    held = (max(fists), close0 + 1 + close_n + hold)
    events = {"closed_frames": [held[0], held[1]], "open_again_frame": held[1] + open_n}
    return poses, None, events


def _sudden_occlusion(rng, start, frames, palm_length):
    """Open hand with slow motion; at frame k in [6, 10] two or three of fingers 2-5 fold
    fully onto the palm within two frames (frame k-1 -> k -> k+1, the first step 45-55 % of
    the way), stay folded 8-12 frames (fewer if the sequence is too short) and re-extend
    along a half cosine of 10 frames, rate-limited to 12° a step."""
    poses = np.empty((frames, POSE_SIZE))
    poses[:, :5] = _drift(rng, start, frames, palm_length, wrist=8.0, phi=8.0, psi=10.0, chi=6.0)
    poses[:, 5:] = _relaxed_fingers(rng, start, frames, flex=12.0, spacing=8)
    k = int(rng.integers(6, 11))
    count = int(rng.choice([2, 3]))
    folded = sorted(int(f) + 1 for f in rng.choice(4, size=count, replace=False))
    reopen_n = 10
    settle = 11  # frames a 105° re-extension takes at <= 12° a step, from a 10-frame cosine
    hold = int(rng.integers(8, 13))
    hold = max(8, min(hold, frames - 1 - settle - (k + 1)))
    free = np.zeros((frames, POSE_SIZE), dtype=bool)
    t = np.arange(frames, dtype=float)
    r0 = k + 1 + hold  # the last folded frame; re-extension starts after it
    for f in folded:
        fist = np.array([rng.uniform(85.0, 92.0), rng.uniform(95.0, 105.0)]) * _DEG
        fist_dip = fist[1] * rng.uniform(0.6, 0.72)
        half = rng.uniform(0.45, 0.55)
        for j, target in ((0, fist[0]), (2, fist[1]), (3, fist_dip)):
            col = _index(f, j)
            slow = poses[:, col].copy()
            path = slow.copy()
            if k < frames:
                path[k] = slow[k - 1] + half * (target - slow[k - 1])
            path[k + 1 : r0 + 1] = target
            tail = slice(r0 + 1, frames)
            if r0 + 1 < frames:
                back = _ramp(t[tail], r0, r0 + reopen_n)
                path[tail] = target + back * (slow[tail] - target)
            poses[:, col] = path
            free[k : k + 2, col] = True
    events = {
        "occlusion_frame": k,
        "occluded_fingers": folded,
        "occluded_finger_names": [
            ("thumb", "index", "middle", "ring", "little")[f] for f in folded
        ],
        "folded_frames": [k + 1, r0],
        "reextend_frame": r0 + 1,
    }
    return poses, free, events


def _random(rng, start, frames, palm_length):
    """Keyframes every 8 frames, half-cosine interpolated, each within reach of the previous
    one under the step caps: wrist ±20 px, phi ±25°, psi ±35°, chi ±20°; finger flexion
    over most of its range, a common finger spread, DIP coupled to PIP."""
    spacing = 8
    caps = _caps(palm_length)
    scale = palm_length / PALM_LENGTH
    poses = np.empty((frames, POSE_SIZE))
    amp = np.array([20.0 * scale, 20.0 * scale, 25 * _DEG, 35 * _DEG, 20 * _DEG])
    for j in range(5):
        poses[:, j] = start[j] + _keyframes(rng, frames, spacing, -amp[j], amp[j], caps[j])
    thumb = ((-10.0, 50.0), (-10.0, 40.0), (-5.0, 60.0), (-10.0, 70.0))
    for j, (lo, hi) in enumerate(thumb):
        poses[:, _index(0, j)] = _keyframes(
            rng, frames, spacing, lo * _DEG, hi * _DEG, FINGER_STEP, start[_index(0, j)]
        )
    # one spread for the four fingers (positive: spread apart), each finger a little off it
    spread = _keyframes(rng, frames, spacing, -0.3, 1.0, 0.12)
    pattern = np.array([1.0, 0.3, -0.5, -1.0]) * 15 * _DEG
    for f in range(1, 5):
        poses[:, _index(f, 0)] = _keyframes(
            rng, frames, spacing, -10 * _DEG, 90 * _DEG, FINGER_STEP
        )
        own = _keyframes(rng, frames, spacing, -3 * _DEG, 3 * _DEG, FINGER_STEP / 8.0)
        poses[:, _index(f, 1)] = spread * pattern[f - 1] + own
        pip = _keyframes(rng, frames, spacing, 0.0, 100 * _DEG, FINGER_STEP * 0.75)
        poses[:, _index(f, 2)] = pip
        poses[:, _index(f, 3)] = _dip(rng, pip, frames, spacing)
    return poses, None, {}


# ----------------------------------------------------------------------------------------
# images
# ----------------------------------------------------------------------------------------


def _largest_component(mask: NDArray[np.bool_]) -> NDArray[np.bool_]:
    labels, n = ndimage.label(mask)
    if n <= 1:
        return mask.copy()
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    return labels == int(np.argmax(sizes))


def noisy_silhouette(
    mask: ArrayLike,
    rng: np.random.Generator,
    amplitude: float = 1.5,
    correlation: float = 3.0,
) -> NDArray[np.bool_]:
    """The silhouette ``mask`` (H, W) with a jittered boundary, and only its largest component.

    The signed distance to the boundary (positive inside, pixel centres ±0.5 px from it) plus
    a smooth random field (white noise blurred by a Gaussian of ``correlation`` px, scaled
    to a standard deviation of ``amplitude / 2`` px and clipped to ±``amplitude``) is
    thresholded at 0: the boundary moves in and out by up to ``amplitude`` px, so no pixel
    further than ``amplitude + 0.5`` px from the clean boundary changes.
    """
    m = np.asarray(mask, dtype=bool)
    if m.ndim != 2:
        raise ValueError(f"expected one (H, W) mask, got shape {m.shape}")
    if amplitude <= 0 or m.all() or not m.any():
        return _largest_component(m)
    signed = np.where(
        m,
        ndimage.distance_transform_edt(m) - 0.5,
        0.5 - ndimage.distance_transform_edt(~m),
    )
    noise = ndimage.gaussian_filter(rng.standard_normal(m.shape), correlation)
    std = float(noise.std())
    noise = noise * (0.5 * amplitude / std) if std > 0 else np.zeros_like(noise)
    noise = np.clip(noise, -amplitude, amplitude)
    return _largest_component(signed + noise > 0)


def render_sequence(
    shape: HandShape, poses: ArrayLike, image_size: tuple[int, int], forearm: float | None = None
) -> NDArray[np.bool_]:
    """(T, H, W) clean silhouettes (hand and forearm) of ``poses`` (T, 25) on the whole
    image; the same pixels as ``render_masks(shape, poses, image_window(w, h),
    forearm=...)``, rendered on a crop around the hand for speed."""
    p = np.atleast_2d(np.asarray(poses, float))
    w, h = image_size
    full = image_window(w, h)
    length = forearm_length(image_size) if forearm is None else float(forearm)
    out = np.zeros((len(p), h, w), dtype=bool)
    for i, pose in enumerate(p):
        out[i] = render_masks(
            shape, pose, full, palm=False, fingers=np.zeros(5, bool), forearm=length
        )[0]
        crop = batch_window(shape, pose, step=1.0, margin=_RENDER_MARGIN)
        u0, v0 = int(round(crop.u0)), int(round(crop.v0))
        a0, b0 = max(u0, 0), max(v0, 0)
        a1, b1 = min(u0 + crop.width, w), min(v0 + crop.height, h)
        if a1 <= a0 or b1 <= b0:
            continue
        inside = Window(float(a0), float(b0), a1 - a0, b1 - b0)
        out[i, b0:b1, a0:a1] |= render_masks(shape, pose, inside)[0]
    return out


# ----------------------------------------------------------------------------------------
# sequences
# ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class HandSequence:
    """A simulated hand sequence with its ground truth.

    ``shape`` is the true hand (not the default one: see :func:`mismatched_hand`);
    ``length_factors`` and ``radius_factors`` (5, 3) its phalanges relative to the default
    hand of the same palm length; ``poses`` (T, 25) the true poses; ``masks`` (T, H, W) the
    noisy silhouettes (hand and forearm); ``image_size`` ``(width, height)``; ``events``
    what happened when (scenario-specific: e.g. the occlusion frame and fingers).
    """

    scenario: str
    seed: int
    shape: HandShape
    length_factors: NDArray[np.float64]
    radius_factors: NDArray[np.float64]
    poses: NDArray[np.float64]
    masks: NDArray[np.bool_]
    image_size: tuple[int, int] = (320, 240)
    events: dict[str, Any] = field(default_factory=dict)

    @property
    def frames(self) -> int:
        return len(self.poses)


def make_hand_sequence(
    name: str,
    seed: int = 0,
    frames: int | None = None,
    image_size: tuple[int, int] = (320, 240),
    palm_length: float = PALM_LENGTH,
    spread: float = 0.15,
    *,
    progress: bool = False,
) -> HandSequence:
    """Simulate scenario ``name`` (one of :data:`SCENARIOS`) with ``seed``.

    The wrist starts at :func:`scenario_wrist` (``(160, 205)`` in the default image); the
    default palm length keeps the whole hand at least 10 px from the top, left and right
    borders in every frame of every scenario (for the default image size only).
    ``progress``: a progress bar on stderr.
    """
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, not {seed!r}")
    w, h = (int(v) for v in image_size)
    if w < 1 or h < 1:
        raise ValueError(f"image_size must be positive, not {image_size}")
    rng = np.random.default_rng(int(seed))
    shape_rng, motion_rng, noise_rng = rng.spawn(3)
    shape, lf, rf = mismatched_hand(shape_rng, palm_length, spread)
    poses, events = _scenario(
        name, motion_rng, frames, palm_length, scenario_wrist((w, h), palm_length)
    )
    from tqdm import tqdm

    masks = np.empty((len(poses), h, w), dtype=bool)
    bar = tqdm(poses, desc=f"simulate {name}", unit="frame", disable=not progress)
    for i, pose in enumerate(bar):
        clean = render_sequence(shape, pose, (w, h))[0]
        masks[i] = noisy_silhouette(clean, noise_rng)
    return HandSequence(name, int(seed), shape, lf, rf, poses, masks, (w, h), events)


def truth_json(seq: HandSequence) -> dict[str, Any]:
    """The ground truth written to ``truth.json`` (px and radians; keypoints in
    ``hand.KEYPOINT_NAMES`` order, ``keypoints_3d`` in the camera frame: x right, y down,
    z away from the camera)."""
    kp = keypoints(seq.shape, seq.poses)
    return {
        "scenario": seq.scenario,
        "seed": int(seq.seed),
        "image_size": [int(seq.image_size[0]), int(seq.image_size[1])],
        "fps": FPS,
        "side": seq.shape.side,
        "palm_length": float(seq.shape.palm_length),
        "palm_half_thickness": float(seq.shape.palm_half_thickness),
        "lengths": seq.shape.lengths,
        "radii": seq.shape.radii,
        "length_factors": seq.length_factors,
        "radius_factors": seq.radius_factors,
        "forearm_length": forearm_length(seq.image_size),
        "pose_names": list(POSE_NAMES),
        "angle_names": list(ANGLE_NAMES),
        "keypoint_names": list(KEYPOINT_NAMES),
        "events": seq.events,
        "frames": [
            {
                "index": i,
                "file": f"{i:04d}.png",
                "pose": seq.poses[i],
                "keypoints_2d": kp[i, :, :2],
                "keypoints_3d": kp[i],
            }
            for i in range(seq.frames)
        ],
    }


def write_sequence(
    seq: HandSequence, out_dir: str | os.PathLike[str], progress: bool = True
) -> list[Path]:
    """Write ``out_dir/0000.png, 0001.png, ...`` (8-bit single channel, 0 background, 255
    hand) and ``out_dir/truth.json``, each atomically; truth.json last (and an older one is
    removed first), so that a truth.json always describes the frames beside it. Frames
    ``NNNN.png`` left by a longer earlier sequence are removed. Returns the written paths."""
    import imageio.v3 as iio
    from tqdm import tqdm

    from .output import atomic_path, write_json

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "truth.json").unlink(missing_ok=True)
    written: list[Path] = []
    bar = tqdm(seq.masks, desc="write", unit="frame", disable=not progress)
    for i, mask in enumerate(bar):
        path = out / f"{i:04d}.png"
        with atomic_path(path) as tmp:
            iio.imwrite(tmp, np.where(mask, 255, 0).astype(np.uint8), extension=".png")
        written.append(path)
    for old in out.iterdir():
        match = _PNG.match(old.name)
        if match and int(match.group(1)) >= seq.frames and old.is_file():
            old.unlink()
    written.append(write_json(out / "truth.json", truth_json(seq)))
    return written


# ----------------------------------------------------------------------------------------
# reading truth.json back
# ----------------------------------------------------------------------------------------


def _array(where: str, value: Any, shape: tuple[int, ...], key: str) -> NDArray[np.float64]:
    from .modelfile import InputError

    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{where}: {key!r} is not an array of numbers") from None
    if arr.shape != shape:
        raise InputError(f"{where}: {key!r} has shape {arr.shape}, expected {shape}")
    if not np.isfinite(arr).all():
        raise InputError(f"{where}: {key!r} holds a missing or non-finite number")
    return arr


def load_truth(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a ``truth.json`` written by :func:`write_sequence`.

    Returns its dict with the numeric fields as arrays: ``lengths``, ``radii``,
    ``length_factors``, ``radius_factors`` (5, 3), and per frame ``pose`` (25,),
    ``keypoints_2d`` (21, 2), ``keypoints_3d`` (21, 3). A file that is not such a file
    raises :class:`artipose.modelfile.InputError` with a one-line message.
    """
    from .modelfile import InputError

    where = os.fspath(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as err:
        raise InputError(f"{where}: cannot read: {err.strerror or err}") from None
    except UnicodeDecodeError:
        raise InputError(f"{where}: not a text file") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as err:
        raise InputError(f"{where}:{err.lineno}: not valid JSON: {err.msg}") from None
    if not isinstance(data, dict):
        raise InputError(f"{where}: expected a JSON object, got {type(data).__name__}")
    required = (
        "scenario", "seed", "image_size", "fps", "side", "palm_length", "lengths", "radii",
        "length_factors", "radius_factors", "angle_names", "keypoint_names", "frames",
    )  # fmt: skip
    missing = [k for k in required if k not in data]
    if missing:
        raise InputError(f"{where}: missing {', '.join(repr(k) for k in missing)}")
    out = dict(data)
    if data["side"] not in ("right", "left"):
        raise InputError(f"{where}: 'side' must be 'right' or 'left', not {data['side']!r}")
    size = data["image_size"]
    if (
        not isinstance(size, list)
        or len(size) != 2
        or not all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in size)
    ):
        raise InputError(f"{where}: 'image_size' must be [width, height] in pixels")
    for key in ("palm_length", "fps"):
        v = data[key]
        if isinstance(v, bool) or not isinstance(v, int | float) or not v > 0:
            raise InputError(f"{where}: {key!r} must be a positive number, not {v!r}")
    if list(data["angle_names"]) != list(ANGLE_NAMES):
        raise InputError(f"{where}: 'angle_names' differ from this version's hand model")
    if list(data["keypoint_names"]) != list(KEYPOINT_NAMES):
        raise InputError(f"{where}: 'keypoint_names' differ from this version's hand model")
    for key in ("lengths", "radii", "length_factors", "radius_factors"):
        out[key] = _array(where, data[key], (5, 3), key)
    frames = data["frames"]
    if not isinstance(frames, list) or not frames:
        raise InputError(f"{where}: 'frames' must be a non-empty list")
    parsed = []
    for i, frame in enumerate(frames):
        at = f"frame {i}"
        if not isinstance(frame, dict):
            raise InputError(f"{where}: {at}: expected an object")
        for key in ("index", "file", "pose", "keypoints_2d", "keypoints_3d"):
            if key not in frame:
                raise InputError(f"{where}: {at}: missing {key!r}")
        if frame["index"] != i:
            raise InputError(f"{where}: {at}: 'index' is {frame['index']!r}, expected {i}")
        if not isinstance(frame["file"], str) or not frame["file"]:
            raise InputError(f"{where}: {at}: 'file' must be a file name")
        item = dict(frame)
        item["pose"] = _array(f"{where}: {at}", frame["pose"], (POSE_SIZE,), "pose")
        item["keypoints_2d"] = _array(
            f"{where}: {at}", frame["keypoints_2d"], (len(KEYPOINT_NAMES), 2), "keypoints_2d"
        )
        item["keypoints_3d"] = _array(
            f"{where}: {at}", frame["keypoints_3d"], (len(KEYPOINT_NAMES), 3), "keypoints_3d"
        )
        parsed.append(item)
    out["frames"] = parsed
    return out
