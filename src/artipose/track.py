"""Stage 1 end to end: ``artipose track INPUT --out DIR`` (thesis ch. 2).

:func:`run_track` reads INPUT (a folder of silhouette images, one image or a video) with
:func:`artipose.frames.read_frames`, feeds every frame's mask to
:class:`artipose.rough.RoughTracker` (an unreadable frame as ``None`` with its reason, so the
sequence goes on), and writes into DIR, every file atomically:

``poses.json``
    :func:`poses_json`: the hand shape found on the first frame, and per frame its status,
    note, tracker seconds, candidates scored and the kept hypotheses (posterior, parent,
    pose, palm, finger angles in degrees, the 21 image keypoints, part scores, feature
    assignment), the index of the smoothed best path's hypothesis, and the smoothed path
    itself (``smoothed_path``: per frame its hypothesis and its pose, averaged over
    neighbouring frames, :attr:`artipose.rough.TrackConfig.path_smoothing`).
``overlay.mp4``, ``overlay.png``
    The input with the outline of the model at the smoothed path's pose and its 21
    keypoints (the true keypoints too when ``truth.json`` is beside INPUT); the PNG is a
    strip of a subsample. A frame without an estimate shows the input only.
``beam_tree.png``
    The kept hypotheses and their parents over time (thesis fig. 2.30). Frames without
    hypotheses are left out of the figure (their columns are empty), because
    :func:`artipose.trackviz.plot_beam_tree` refuses a frame with no hypotheses; the
    x axis keeps the true frame numbers. Not written when no frame has a hypothesis.
``metrics.json``, ``metrics.csv``, ``errors.png``
    Only when ``truth.json`` is beside INPUT (:func:`artipose.frames.truth_path`):
    :func:`evaluate_track` for the smoothed path and for the per-frame best hypothesis,
    one CSV row per frame, and the per-frame keypoint error of both paths.
``report.html``
    :func:`artipose.report.report_from_track`: one self-contained page (no network) with
    the overlays frame by frame (a slider), the beam tree, the spread of the beam's palm
    and finger angles over time and each frame's hypotheses; written last, from the
    files above (at most :data:`artipose.report.MAX_REPORT_FRAMES` frames of a long
    input).

Files of these names left in DIR by an earlier run and not written by this one (the
metrics of a run with truth, the tree of a run that had hypotheses) are removed, so DIR
always describes one run.

Parent pointers: :class:`artipose.rough.RoughTracker` predicts from the last frame that
has hypotheses, so after frames without any (no hand, unreadable) a hypothesis' parent
indexes that earlier frame's hypotheses, not the empty previous frame's.
``poses.json`` records it as ``parent_frame`` beside ``parent``.
"""

from __future__ import annotations

import csv
import math
import os
import sys
from collections import Counter
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .evaluation import add_run_arguments, map_jobs, split_override, total_interval
from .hand import ANGLE_NAMES, KEYPOINT_NAMES, HandShape, palm_rotation
from .rough import (
    FrameResult,
    Hypothesis,
    PackedMasks,
    RoughTracker,
    Track,
    TrackConfig,
    reverse_index,
)
from .silhouette import FILLS_FRAME

if TYPE_CHECKING:
    from .handsim import HandSequence

__all__ = [
    "LOST_THRESHOLD",
    "TrackReport",
    "FrameInfo",
    "run_track",
    "evaluate_track",
    "rotation_directions",
    "DIRECTION_MARGIN_DEG",
    "poses_json",
    "evaluate_scenarios",
    "untracked_reason",
    "FIT_WARNING",
    "path_disagreement",
]

LOST_THRESHOLD = 0.25
"""A frame is lost when its mean keypoint error exceeds this many (true) palm lengths."""

FIT_WARNING = 0.2
"""A smoothed-path pose whose pixel disagreement with its frame's silhouette exceeds this
share of the silhouette's area (:func:`path_disagreement`) deserves a look: on the
simulated scenarios (1,168 frames, 105 of them lost) it flags 66 % of the lost frames and
3.4 % of the others."""

_STRIP_TILES = 32  # at most this many frames in overlay.png (4 rows of 8)
# every file run_track may write into DIR (one left by an earlier run and not written is
# removed)
OUTPUTS = (
    "poses.json",
    "metrics.json",
    "metrics.csv",
    "errors.png",
    "fit.png",
    "beam_tree.png",
    "overlay.mp4",
    "overlay.png",
    "report.html",
)


@dataclass(frozen=True)
class FrameInfo:
    """What :func:`run_track` keeps of an input frame: its index, its name (file name or
    ``'frame k'``), the image size ``(width, height)`` (None if unreadable) and the read
    error (None if it was read)."""

    index: int
    name: str
    size: tuple[int, int] | None = None
    error: str | None = None


@dataclass(frozen=True)
class TrackReport:
    """The result of :func:`run_track`: the output folder, the number of frames, the
    files written (names in DIR, in the order written), the metrics (None without
    ``truth.json``) and a short summary (``frames``, ``statuses`` counts,
    ``seconds_per_frame`` (both passes' with ``two_way``), ``candidates_per_frame``,
    ``hypotheses_per_frame``, ``input``, ``beam``, ``side``, ``truth``, ``two_way``,
    ``truth_note``: :func:`truth_size_mismatch` or :func:`truth_mismatch`, None when the
    truth has the input's image size and frames; ``untracked``: :func:`untracked_reason`,
    None once a frame is tracked; ``unreadable``: the first unreadable frames, ``NAME
    (why)``), and the track itself with the frames' read information (for stage 2,
    :mod:`artipose.pipeline`)."""

    out_dir: Path
    frames: int
    written: tuple[str, ...]
    metrics: dict[str, Any] | None
    summary: dict[str, Any] = field(default_factory=dict)
    track: Track | None = field(default=None, repr=False)
    info: tuple[FrameInfo, ...] = field(default=(), repr=False)


# ----------------------------------------------------------------------------- helpers


def _keypoints(shape: HandShape, pose: NDArray[np.float64]) -> NDArray[np.float64]:
    """(21, 2) image keypoints (u, v) of one pose."""
    from .render import projected_keypoints

    return projected_keypoints(shape, pose)[0]


def _angles_deg(pose: NDArray[np.float64]) -> dict[str, float]:
    return {n: math.degrees(float(a)) for n, a in zip(ANGLE_NAMES, pose[5:], strict=True)}


def _palm(pose: NDArray[np.float64]) -> dict[str, float]:
    """Wrist (px) and palm orientation (degrees) of a pose."""
    return {
        "wrist_u": float(pose[0]),
        "wrist_v": float(pose[1]),
        "phi": math.degrees(float(pose[2])),
        "psi": math.degrees(float(pose[3])),
        "chi": math.degrees(float(pose[4])),
    }


def _parent_frames(track: Track) -> list[int | None]:
    """For each frame, the frame its hypotheses' parents index: the last earlier frame
    with hypotheses (None for the first such frame)."""
    out: list[int | None] = []
    last: int | None = None
    for k, fr in enumerate(track.frames):
        out.append(last)
        if fr.hypotheses:
            last = k
    return out


def _best_hypothesis(track: Track, k: int, which: str) -> Hypothesis | None:
    """Frame ``k``'s hypothesis on the forward pass' ``'smoothed'`` path (``Track.best``;
    a two-way track's path may take the frame from the backward pass instead,
    :meth:`Track.path_hypothesis`) or its ``'per_frame'`` best."""
    fr = track.frames[k]
    j = track.best[k] if which == "smoothed" else 0
    return fr.hypotheses[j] if 0 <= j < len(fr.hypotheses) else None


def best_pose(track: Track, k: int, which: str) -> NDArray[np.float64] | None:
    """The pose of frame ``k`` on the ``'smoothed'`` path (:meth:`Track.path_pose`) or the
    ``'per_frame'`` best."""
    if which == "smoothed":
        return track.path_pose(k)
    h = _best_hypothesis(track, k, which)
    return None if h is None else h.pose


def _frame_seconds(track: Track) -> list[float]:
    """Each frame's tracker seconds, the backward pass' for the same frame added when the
    track ran both ways (:mod:`artipose.twoway`)."""
    secs = [fr.seconds for fr in track.frames]
    if track.reverse is not None:
        for j, fr in enumerate(track.reverse.frames):
            k = reverse_index(track.reverse_start, j, len(secs))  # the same map both ways
            if k is not None:
                secs[k] += fr.seconds
    return secs


def _rotation_angle_deg(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    """Angle (degrees) of the rotation ``a^T b`` between two rotation matrices."""
    c = (np.trace(a.T @ b) - 1.0) / 2.0
    return math.degrees(math.acos(float(np.clip(c, -1.0, 1.0))))


# ----------------------------------------------------------------------------- metrics


def frame_errors(track: Track, truth: dict[str, Any], which: str) -> list[dict[str, Any]]:
    """:func:`pose_errors` of the track's ``'smoothed'`` path or ``'per_frame'`` best, on
    the frames it shares with the truth."""
    n = min(len(track.frames), len(truth["frames"]))
    poses = [best_pose(track, k, which) if track.shape is not None else None for k in range(n)]
    return pose_errors(track.shape, poses, truth)


def pose_errors(
    shape: HandShape | None, poses: Sequence[NDArray[np.float64] | None], truth: dict[str, Any]
) -> list[dict[str, Any]]:
    """Per frame of a list of poses on ``shape`` (None: no estimate) against the truth of
    :func:`artipose.handsim.load_truth`: ``index``, the mean keypoint error ``px`` and
    ``rel`` (over the palm length), the mean finger-angle error ``angle`` (degrees) and
    the palm's rotation error ``palm`` (degrees); None where there is no estimate; and
    ``in_view``: whether some true keypoint lies inside the image (``truth["image_size"]``,
    width and height px; True where the truth gives none)."""
    palm_length = float(truth["palm_length"])
    frames = truth["frames"]
    size = truth.get("image_size")
    rows = []
    for k in range(min(len(poses), len(frames))):
        pose = poses[k]
        kp_true = np.asarray(frames[k]["keypoints_2d"], float)
        row: dict[str, Any] = {"index": k, "px": None, "rel": None, "angle": None, "palm": None}
        row["in_view"] = size is None or bool(
            np.any((kp_true >= 0).all(axis=1) & (kp_true < np.asarray(size, float)).all(axis=1))
        )
        if pose is not None:
            true_pose = np.asarray(frames[k]["pose"], float)
            kp = _keypoints(shape, pose)
            px = float(np.linalg.norm(kp - kp_true, axis=1).mean())
            row["px"] = px
            row["rel"] = px / palm_length
            row["angle"] = math.degrees(float(np.abs(pose[5:] - true_pose[5:]).mean()))
            row["palm"] = _rotation_angle_deg(
                palm_rotation(pose[2:5]), palm_rotation(true_pose[2:5])
            )
        rows.append(row)
    return rows


def summarise_errors(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The error keys of ``metrics.json`` over the rows of :func:`pose_errors`: means over
    the frames with an estimate, and the lost frames (no estimate while some of the hand
    is in view, or a keypoint error above :data:`LOST_THRESHOLD` palm lengths); a frame
    whose whole hand is outside the image and that has no estimate is not lost
    (``out_of_view_frames`` counts such frames, with or without an estimate)."""
    est = [r for r in rows if r["px"] is not None]
    lost = [
        r["index"]
        for r in rows
        if (r["px"] is None and r.get("in_view", True))
        or (r["px"] is not None and r["rel"] > LOST_THRESHOLD)
    ]

    def mean(key: str) -> float | None:
        return float(np.mean([r[key] for r in est])) if est else None

    return {
        "mean_keypoint_error_px": mean("px"),
        "mean_keypoint_error_rel": mean("rel"),
        "mean_joint_angle_error_deg": mean("angle"),
        "palm_orientation_error_deg": mean("palm"),
        "lost_frames": len(lost),
        "lost_frame_indices": lost,
        "out_of_view_frames": sum(not r.get("in_view", True) for r in rows),
        "frames": len(rows),
        "estimated_frames": len(est),
    }


def evaluate_track(
    track: Track, truth: dict[str, Any], *, beam: int | None = None
) -> dict[str, Any]:
    """The ``metrics.json`` of a track against the ground truth of
    :func:`artipose.handsim.load_truth`.

    For the smoothed best path (``'smoothed'``: ``track.best``) and for the per-frame best
    (``'per_frame'``: hypothesis 0 of each frame, the tracker's best: the highest
    posterior, polished where the search polishes, :meth:`RoughTracker._with_polished`):

    * ``mean_keypoint_error_px``: mean over the frames with an estimate and the 21
      keypoints of the image distance to the true ``keypoints_2d``;
    * ``mean_keypoint_error_rel``: the same in true palm lengths;
    * ``mean_joint_angle_error_deg``: mean absolute difference of the 20 finger angles;
    * ``palm_orientation_error_deg``: mean angle of the rotation ``R_est^T R_true``
      (:func:`artipose.hand.palm_rotation` of ``pose[2:5]``);
    * ``lost_frames`` / ``lost_frame_indices``: frames whose mean keypoint error exceeds
      :data:`LOST_THRESHOLD` palm lengths, and frames with no estimate while some of the
      hand is in the image (``out_of_view_frames``: those where none of it is);
    * ``frames`` (frames compared: those both in the track and in the truth, by index)
      and ``estimated_frames``.

    Means are None when no frame has an estimate. Top level: ``seconds_per_frame`` and
    ``candidates_per_frame`` (means of the tracker's own per-frame numbers; the seconds of
    both passes of a two-way track), the truth's
    ``scenario`` and ``seed``, ``beam`` (as given: a Track does not record it),
    ``palm_length`` (true, px), ``lost_threshold_rel``, and ``frames`` of the track; and
    ``rotation_directions`` (:func:`rotation_directions`) where the truth gives a rotation
    sign.
    """
    palm_length = float(truth["palm_length"])
    directions = rotation_directions(track, truth)
    secs = _frame_seconds(track)
    cands = [fr.candidates for fr in track.frames]
    return {
        "scenario": truth.get("scenario"),
        "seed": truth.get("seed"),
        "beam": beam,
        "frames": len(track.frames),
        "truth_frames": len(truth["frames"]),
        "palm_length": palm_length,
        "lost_threshold_rel": LOST_THRESHOLD,
        "seconds_per_frame": float(np.mean(secs)) if secs else None,
        "candidates_per_frame": float(np.mean(cands)) if cands else None,
        "smoothed": summarise_errors(frame_errors(track, truth, "smoothed")),
        "per_frame": summarise_errors(frame_errors(track, truth, "per_frame")),
        **({"rotation_directions": directions} if directions is not None else {}),
    }


DIRECTION_MARGIN_DEG = 2.0
"""A hypothesis rotates one way about the arm axis once its ``psi`` is this far (degrees)
from the first frame's estimate."""


def rotation_directions(track: Track, truth: dict[str, Any]) -> dict[str, Any] | None:
    """Which way the beam's hypotheses turn about the arm axis, for a truth whose events
    give the true ``rotation_sign`` (``wrist-rotation``); None for other truths.

    A kept hypothesis of frame ``k`` turns the *right* way when its ``psi`` differs from the
    first estimated frame's best ``psi`` by more than :data:`DIRECTION_MARGIN_DEG` with the
    true sign, the *wrong* way when by more than that against it (in between: neither).
    The beam's counts compare the poses the search found (``Hypothesis.searched_pose``,
    before any polish); the smoothed path and the per-frame best compare their reported
    poses with their own first frame's.
    Returns per frame the counts ``right`` and ``wrong`` (lists, None where a frame has no
    hypotheses), ``first_both_frame`` (the first frame where both ways are kept; None if
    never), ``both_frames`` (how many frames keep both), ``last_wrong_frame`` (the last
    frame that keeps a wrong-way hypothesis; None if none ever), ``wrong_dropped`` (a
    wrong way was kept and is gone before the last frame), and the frames where the
    smoothed path (``smoothed_wrong_frames``) and the per-frame best
    (``per_frame_wrong_frames``) turn the wrong way.
    """
    sign = (truth.get("events") or {}).get("rotation_sign")
    if sign not in (-1, 1):
        return None
    first = next((k for k, fr in enumerate(track.frames) if fr.hypotheses), None)
    if first is None:
        return None
    h0 = _best_hypothesis(track, first, "smoothed") or _best_hypothesis(track, first, "per_frame")
    psi_reported = float(h0.pose[3])
    psi_searched = float(h0.searched_pose[3])
    margin = math.radians(DIRECTION_MARGIN_DEG)

    def way(pose: NDArray[np.float64], psi0: float = psi_reported) -> int:
        d = (float(pose[3]) - psi0) * sign
        return 1 if d > margin else (-1 if d < -margin else 0)

    right: list[int | None] = []
    wrong: list[int | None] = []
    for fr in track.frames:
        if not fr.hypotheses:
            right.append(None)
            wrong.append(None)
            continue
        ways = [way(h.searched_pose, psi_searched) for h in fr.hypotheses]
        right.append(ways.count(1))
        wrong.append(ways.count(-1))
    both = [k for k, (r, w) in enumerate(zip(right, wrong, strict=True)) if r and w]
    wrong_at = [k for k, w in enumerate(wrong) if w]
    last_wrong = wrong_at[-1] if wrong_at else None

    def wrong_frames(which: str) -> list[int]:
        start = best_pose(track, first, which)
        psi0 = psi_reported if start is None else float(start[3])
        out = []
        for k in range(len(track.frames)):
            pose = best_pose(track, k, which)
            if pose is not None and way(pose, psi0) == -1:
                out.append(k)
        return out

    return {
        "true_sign": int(sign),
        "margin_deg": DIRECTION_MARGIN_DEG,
        "right": right,
        "wrong": wrong,
        "first_both_frame": both[0] if both else None,
        "both_frames": len(both),
        "last_wrong_frame": last_wrong,
        "wrong_dropped": last_wrong is not None and last_wrong < len(track.frames) - 1,
        "smoothed_wrong_frames": wrong_frames("smoothed"),
        "per_frame_wrong_frames": wrong_frames("per_frame"),
    }


# ----------------------------------------------------------------------------- poses.json


def _shape_json(shape: HandShape | None) -> dict[str, Any] | None:
    if shape is None:
        return None
    return {
        "side": shape.side,
        "palm_length": float(shape.palm_length),
        "palm_half_thickness": float(shape.palm_half_thickness),
        "lengths": shape.lengths,
        "radii": shape.radii,
        "bases": shape.bases,
    }


def _features_json(fr: FrameResult) -> dict[str, Any] | None:
    f = fr.features
    if f is None:
        return None
    return {
        "protrusions": len(f.protrusions),
        "wrist": None if f.wrist is None else [float(v) for v in f.wrist],
        "wrist_from_fallback": bool(f.wrist_from_fallback),
    }


def path_disagreement(track: Track) -> NDArray[np.float64]:
    """(T,) per frame the smoothed path's pose's pixel disagreement with the frame's
    cleaned silhouette (``Features.mask``; :func:`artipose.polish.disagreement_share`:
    the model's pixels outside it plus its pixels on the hand's side left uncovered, over
    its area there); NaN where the path has no pose. Needs no ground truth: a frame above
    :data:`FIT_WARNING` is one to look at."""
    from .polish import disagreement_share

    out = np.full(len(track.frames), np.nan)
    if track.shape is None:
        return out
    for k, fr in enumerate(track.frames):
        pose = track.path_pose(k)
        # the silhouette of the pass the path takes the frame from (a two-way path may
        # hold a pose where the forward pass waited and found no hand)
        feats = track.path_frame(k).features or fr.features
        if pose is not None and feats is not None:
            out[k] = disagreement_share(track.shape, pose, feats.mask)
    return out


def poses_json(
    track: Track,
    frames_info: Sequence[FrameInfo] | None,
    config: TrackConfig,
    *,
    input_path: str | os.PathLike[str] | None = None,
    first_frame: int = 0,
    disagreement: Sequence[float] | None = None,
    segmentation: str = "otsu",
) -> dict[str, Any]:
    """The ``poses.json`` content of a track.

    ``first_frame``: the input's index of the track's frame 0 (``--frame-range``).
    ``segmentation``: how the frames became silhouettes (``"otsu"``, ``"otsu, dark
    hand"`` or ``"mask"``; :func:`artipose.frames.segment`).

    ``frames_info[k]`` names frame k (None or shorter: ``'frame k'``). Units: ``pose`` is
    the raw (25,) vector (px, radians; layout of :mod:`artipose.hand`); ``palm`` gives the
    wrist in px and ``phi, psi, chi`` in degrees; ``angles_deg`` the 20 finger angles in
    degrees; ``keypoints`` (21, 2) image (u, v) px in ``keypoint_names`` order.
    ``parent`` indexes the hypotheses of frame ``parent_frame`` (see the module notes).
    ``polished``: each frame's best hypothesis and the smoothed path's carry the pose of
    :mod:`artipose.polish` (their ``scores`` hold ``d_rough`` and ``d_polished``, px², and
    ``found_pose`` the pose the search found). ``smoothed_path[k]``: the index of the
    path's hypothesis at frame k and the path's pose there (``pose``, ``palm``,
    ``angles_deg``, ``keypoints``; :meth:`artipose.rough.Track.path_pose`: the on-path
    hypothesis' pose averaged with its neighbours', ``path_smoothing`` the neighbours'
    weight), all None where the path has no pose; ``pass``: ``'forward'``, or
    ``'backward'`` where a two-way track (``two_way``) takes the frame from the backward
    pass, whose beams are not written (``hypothesis`` is then None); ``disagreement``:
    the path pose's pixel disagreement with the silhouette as a share of its area
    (:func:`path_disagreement`, given as ``disagreement``; None where not given or no pose).
    """
    shape = track.shape
    info = list(frames_info or [])
    parent_frames = _parent_frames(track)
    frames = []
    smoothed = []
    for k, fr in enumerate(track.frames):
        fi = info[k] if k < len(info) else FrameInfo(k, f"frame {k}")
        hyps = []
        for h in fr.hypotheses:
            hyps.append(
                {
                    "posterior": float(h.posterior),
                    "parent": h.parent,
                    "parent_frame": None if h.parent is None else parent_frames[k],
                    "pose": h.pose,
                    "palm": _palm(h.pose),
                    "angles_deg": _angles_deg(h.pose),
                    "keypoints": None if shape is None else _keypoints(shape, h.pose),
                    "scores": dict(h.scores),
                    "assignment": list(h.assignment),
                }
            )
            if h.found is not None:  # polished: the pose the search found
                hyps[-1]["found_pose"] = h.found
        best = int(track.best[k]) if k < len(track.best) else -1
        if not 0 <= best < len(fr.hypotheses):
            best = -1
        frames.append(
            {
                "index": k,
                "name": fi.name,
                "status": fr.status,
                "note": fr.note,
                "remarks": list(fr.remarks),
                "seconds": float(fr.seconds),
                "candidates": int(fr.candidates),
                "features": _features_json(fr),
                "hypotheses": hyps,
                "best": best,
            }
        )
        backward = track.path_source is not None and int(track.path_source[k]) == 1
        pose = track.path_pose(k) if best >= 0 or backward else None
        if pose is not None:
            smoothed.append(
                {
                    "index": k,
                    # the backward pass' beams are not written: no index for its frames
                    "hypothesis": None if backward else best,
                    "pass": "backward" if backward else "forward",
                    "pose": pose,
                    "palm": _palm(pose),
                    "angles_deg": _angles_deg(pose),
                    "keypoints": None if shape is None else _keypoints(shape, pose),
                    "disagreement": None if disagreement is None else float(disagreement[k]),
                }
            )
        else:
            smoothed.append(
                {
                    "index": k,
                    "hypothesis": None,
                    "pass": None,
                    "pose": None,
                    "palm": None,
                    "angles_deg": None,
                    "keypoints": None,
                    "disagreement": None,
                }
            )
    return {
        "input": None if input_path is None else os.fspath(input_path),
        # frame k of this track is the input's frame first_frame + k (--frame-range)
        "first_frame": int(first_frame),
        "beam": config.beam,
        "side": config.side,
        # the poses of each frame's best hypothesis and of the smoothed path's were polished
        # (artipose.polish): their scores hold d_rough and d_polished
        "polished": config.polish is not None,
        # each frame's best hypothesis was polished inside the search too, its polished
        # pose kept in the beam beside the found one (TrackConfig.search_polish)
        "polished_in_beam": config.search_polish is not None,
        # the smoothed path's poses: each averaged with its neighbouring frames' poses at
        # this weight (TrackConfig.path_smoothing; 0: the on-path hypotheses' own poses)
        "path_smoothing": config.path_smoothing,
        # the path taken per frame from the forward or the backward pass (artipose.twoway);
        # "frames" and their "best" are the forward pass'
        "two_way": track.reverse is not None,
        "segmentation": segmentation,
        "units": {
            "pose": "wrist px, angles radians",
            "palm": "wrist px, phi psi chi degrees",
            "angles_deg": "degrees",
            "keypoints": "image px (u, v)",
        },
        "shape": _shape_json(shape),
        "angle_names": list(ANGLE_NAMES),
        "keypoint_names": list(KEYPOINT_NAMES),
        "frames": frames,
        "smoothed_path": smoothed,
    }


# ----------------------------------------------------------------------------- figures


def _fit_image(image: NDArray | None, size: tuple[int, int]) -> NDArray[np.uint8]:
    """(H, W) or (H, W, 3) uint8 input cropped / padded with black to ``size`` (w, h);
    black for an unreadable frame."""
    w, h = size
    if image is None:
        return np.zeros((h, w), np.uint8)
    img = np.asarray(image)
    if img.shape[:2] == (h, w):
        return img
    out = np.zeros((h, w, *img.shape[2:]), img.dtype)
    hh, ww = min(h, img.shape[0]), min(w, img.shape[1])
    out[:hh, :ww] = img[:hh, :ww]
    return out


def _overlays(
    input_path: str | os.PathLike[str],
    as_mask: bool,
    track: Track,
    size: tuple[int, int],
    truth: dict[str, Any] | None,
    progress: bool,
    select: range | None = None,
    dark_hand: bool = False,
) -> Iterator[tuple[int, NDArray[np.uint8]]]:
    """(index, overlay) of every tracked frame, the input read a second time (so that no
    frame is held in memory while tracking)."""
    from .frames import read_frames
    from .render import image_window, render_masks
    from .trackviz import overlay_image

    w, h = size
    window = image_window(w, h)
    n = len(track.frames)
    seen = 0
    bar = _bar(n, "overlay", progress)
    try:
        for frame in read_frames(input_path, as_mask=as_mask, select=select, dark_hand=dark_hand):
            k = frame.index
            if k >= n:
                break
            image = _fit_image(frame.image, size)
            pose = best_pose(track, k, "smoothed") if track.shape is not None else None
            model = kp = None
            if pose is not None:
                model = render_masks(track.shape, pose, window)[0]
                kp = _keypoints(track.shape, pose)
            tkp = None
            if truth is not None and k < len(truth["frames"]):
                tkp = np.asarray(truth["frames"][k]["keypoints_2d"], float)
            seen += 1
            bar.update(1)
            yield k, overlay_image(image, model, kp, truth_keypoints=tkp)
        for k in range(seen, n):  # the input came out shorter on the second reading
            yield k, overlay_image(np.zeros((h, w), np.uint8), None, None)
    finally:
        bar.close()


def _bar(total: int | None, desc: str, progress: bool):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="frame", file=sys.stderr, disable=not progress)


def _plot_errors(
    path: Path, rows: dict[str, list[dict[str, Any]]], statuses: Sequence[str], title: str
) -> None:
    """Per-frame mean keypoint error (palm lengths) of both paths, the lost line, and
    the frames without an estimate marked at the bottom."""
    from matplotlib.ticker import MaxNLocator

    from .output import atomic_path, figure

    n = len(statuses)
    fig, ax = figure(figsize=(float(np.clip(3.0 + 0.08 * n, 6.0, 16.0)), 3.2))
    styles = {"smoothed": ("tab:red", "-", "smoothed best path"),
              "per_frame": ("tab:blue", "--", "per-frame best")}  # fmt: skip
    for key, (colour, ls, label) in styles.items():
        xs = [r["index"] for r in rows[key]]
        ys = [np.nan if r["rel"] is None else r["rel"] for r in rows[key]]
        ax.plot(xs, ys, ls, color=colour, marker="o", ms=2.5, lw=1.2, label=label)
    ax.axhline(LOST_THRESHOLD, color="0.3", lw=0.8, ls=":", label=f"lost ({LOST_THRESHOLD})")
    missing = [r["index"] for r in rows["smoothed"] if r["rel"] is None]
    if missing:
        ax.plot(missing, np.zeros(len(missing)), "kx", ms=4, label="no estimate")
    ax.set_xlabel("frame")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylabel("mean keypoint error / palm length")
    top = max([r["rel"] for key in rows for r in rows[key] if r["rel"] is not None], default=0.0)
    ax.set_ylim(0.0, max(1.2 * LOST_THRESHOLD, 1.05 * top))
    ax.set_xlim(-0.5, max(n - 0.5, 0.5))
    ax.grid(alpha=0.25, lw=0.5)
    ax.legend(fontsize=7, loc="upper left", frameon=False)
    if title:
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")


def _plot_fit(path: Path, fit: NDArray[np.float64], title: str) -> None:
    """Per-frame disagreement share of the smoothed path (:func:`path_disagreement`),
    the :data:`FIT_WARNING` line, frames above it marked."""
    from matplotlib.ticker import MaxNLocator

    from .output import atomic_path, figure

    n = len(fit)
    fig, ax = figure(figsize=(float(np.clip(3.0 + 0.08 * n, 6.0, 16.0)), 3.0))
    x = np.arange(n)
    ax.plot(x, fit, "-", color="tab:purple", marker="o", ms=2.5, lw=1.2, label="smoothed path")
    high = np.isfinite(fit) & (fit > FIT_WARNING)
    if high.any():
        ax.plot(x[high], fit[high], "o", color="tab:red", ms=4.5, mfc="none",
                label="frames above it")  # fmt: skip
    ax.axhline(FIT_WARNING, color="0.3", lw=0.8, ls=":",
               label=f"{FIT_WARNING}: above it, look at the frame")  # fmt: skip
    none = [k for k in range(n) if not np.isfinite(fit[k])]
    if none:
        ax.plot(none, np.zeros(len(none)), "kx", ms=4, label="no fit (no pose or silhouette)")
    ax.set_xlabel("frame")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylabel("disagreement / silhouette area")
    top = float(np.nanmax(fit)) if np.isfinite(fit).any() else 0.0
    ax.set_ylim(0.0, max(1.5 * FIT_WARNING, 1.05 * top))
    ax.set_xlim(-0.5, max(n - 0.5, 0.5))
    ax.grid(alpha=0.25, lw=0.5)
    ax.legend(fontsize=7, loc="upper left", frameon=False)
    ax.set_title(
        (f"{title}\n" if title else "") + "how far the model's outline and the silhouette "
        "disagree (no truth needed)",
        fontsize=9,
    )
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")


def _write_csv(path: Path, track: Track, rows: dict[str, list[dict[str, Any]]]) -> None:
    from .output import atomic_path

    def cell(v: float | None) -> str:
        return "" if v is None else f"{v:.6g}"

    with atomic_path(path) as tmp, open(tmp, "w", newline="") as fh:
        out = csv.writer(fh)
        out.writerow(
            [
                "index",
                "status",
                "smoothed_error_px",
                "smoothed_error_rel",
                "per_frame_error_px",
                "per_frame_error_rel",
                "hypotheses",
            ]
        )
        for k, fr in enumerate(track.frames):
            s = rows["smoothed"][k] if k < len(rows["smoothed"]) else {"px": None, "rel": None}
            p = rows["per_frame"][k] if k < len(rows["per_frame"]) else {"px": None, "rel": None}
            out.writerow(
                [
                    k,
                    fr.status,
                    cell(s["px"]),
                    cell(s["rel"]),
                    cell(p["px"]),
                    cell(p["rel"]),
                    len(fr.hypotheses),
                ]
            )


def _beam_tree(path: Path, track: Track, title: str) -> bool:
    """Write beam_tree.png from the frames that have hypotheses; False if none has."""
    from .trackviz import plot_beam_tree

    keep = [k for k, fr in enumerate(track.frames) if fr.hypotheses]
    if not keep:
        return False
    tree = [[(float(h.posterior), h.parent) for h in track.frames[k].hypotheses] for k in keep]
    best = [track.best[k] if 0 <= track.best[k] < len(tree[i]) else 0 for i, k in enumerate(keep)]
    plot_beam_tree(path, tree, best, frame_numbers=keep, title=title)
    return True


# ----------------------------------------------------------------------------- run_track


def run_track(
    input_path: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    *,
    beam: int = 5,
    side: str = "right",
    as_mask: bool = False,
    progress: bool = True,
    config: TrackConfig | None = None,
    two_way: bool = False,
    select: range | None = None,
    dark_hand: bool = False,
) -> TrackReport:
    """Track the hand of INPUT and write the results into ``out_dir`` (module notes).

    ``beam``, ``side``: hypotheses kept per frame and the hand; ``config`` gives every other
    tracker setting (its ``beam`` and ``side`` are replaced by these arguments).
    ``two_way``: also track the frames backwards from the last beam and take each frame's
    path pose from the pass that fits the silhouettes around it better
    (:func:`artipose.twoway.two_way_track`; two to three times the time, the silhouettes kept
    packed in memory).
    ``as_mask``: the images are masks already (nonzero = hand), otherwise Otsu
    segmentation (:func:`artipose.frames.segment`), the brighter class the hand unless
    ``dark_hand``. ``progress``: tqdm bars on stderr.
    ``select``: track only the input's frames of this range of 0-based indices (step 1;
    the truth's frames too), numbered from 0 in the outputs, which name the input's
    index (``first_frame`` in ``poses.json``).

    A missing or unreadable INPUT, an input with no frames, or a broken ``truth.json``
    raises :class:`artipose.modelfile.InputError` (one line) before anything is written;
    a frame that cannot be read is tracked as ``'unreadable'`` and the sequence goes on.
    """
    from .frames import count_frames, frame_rate, list_inputs, read_frames, truth_path
    from .handsim import load_truth
    from .modelfile import InputError
    from .output import staged_dir, write_json

    cfg = replace(config or TrackConfig(), beam=beam, side=side)
    if as_mask and dark_hand:
        raise ValueError("as_mask and dark_hand exclude each other: a mask's nonzero pixel is hand")
    # checks INPUT
    frames_iter = read_frames(input_path, as_mask=as_mask, select=select, dark_hand=dark_hand)
    tpath = truth_path(input_path)
    truth = select_truth(load_truth(tpath), select) if tpath is not None else None
    total = count_frames(input_path, select=select) if progress or select else None
    if select is not None and total == 0 and list_inputs(input_path)[0] == "folder":
        raise InputError(f"{os.fspath(input_path)}: no frames from frame {select.start}")

    tracker = RoughTracker(cfg)
    info: list[FrameInfo] = []
    # the backward pass reads the silhouettes again: the tracker's own store, or ours
    kept = tracker.silhouettes if tracker.silhouettes is not None else PackedMasks()
    size: tuple[int, int] | None = None
    bar = _bar(total, "track", progress)
    try:
        for frame in frames_iter:
            fsize = None
            if frame.image is not None:
                fsize = (int(frame.image.shape[1]), int(frame.image.shape[0]))
                size = size or fsize
            info.append(FrameInfo(frame.index, frame.name, fsize, frame.error))
            if two_way and kept is not tracker.silhouettes:
                kept.append(frame.mask)
            if frame.mask is None:
                res = tracker.step(None, frame.error or "unreadable")
            else:
                res = tracker.step(frame.mask, note=frame.note)
            bar.set_postfix_str(f"{res.status}, {len(res.hypotheses)} hyp", refresh=False)
            bar.update(1)
    finally:
        bar.close()
    if not info:
        where = "" if select is None else f" from frame {select.start}"
        raise InputError(f"{os.fspath(input_path)}: no frames{where}")
    truth_note = None
    if truth is not None:
        truth_note = truth_size_mismatch(truth, size, tpath)
        if truth_note is not None:
            truth = None  # another image size: its points are not this input's
        else:
            truth_note = truth_mismatch(truth, len(info), tpath)
    track = tracker.result()
    if two_way:
        from .twoway import two_way_track

        if progress:
            print("tracking backwards from the last frame ...", file=sys.stderr)
        track = two_way_track(track, kept, cfg)

    final = Path(out_dir)
    # into a folder of its own first: an interrupted run leaves DIR as it was
    with staged_dir(final, OUTPUTS) as out:
        written: list[str] = []
        title = Path(os.fspath(input_path)).name

        first = 0 if select is None else select.start
        fit = path_disagreement(track)
        pj = poses_json(
            track,
            info,
            cfg,
            input_path=input_path,
            first_frame=first,
            disagreement=fit,
            segmentation="mask" if as_mask else "otsu, dark hand" if dark_hand else "otsu",
        )
        write_json(out / "poses.json", pj)
        written.append("poses.json")
        if np.isfinite(fit).any():
            _plot_fit(out / "fit.png", fit, title)
            written.append("fit.png")

        metrics = None
        if truth is not None:
            metrics = evaluate_track(track, truth, beam=cfg.beam)
            metrics["input"] = os.fspath(input_path)
            metrics["side"] = cfg.side
            write_json(out / "metrics.json", metrics)
            written.append("metrics.json")
            rows = {w: frame_errors(track, truth, w) for w in ("smoothed", "per_frame")}
            _write_csv(out / "metrics.csv", track, rows)
            written.append("metrics.csv")
            _plot_errors(out / "errors.png", rows, [fr.status for fr in track.frames], title)
            written.append("errors.png")

        if _beam_tree(out / "beam_tree.png", track, title):
            written.append("beam_tree.png")

        if size is None:  # not one frame could be read: nothing to draw on
            size = (320, 240)
        from .trackviz import (
            KEYPOINT_COLOUR,
            MODEL_COLOUR,
            TRUTH_COLOUR,
            write_overlay_strip,
            write_overlay_video,
        )

        every = max(1, math.ceil(len(track.frames) / _STRIP_TILES))
        strip: list[NDArray[np.uint8]] = []
        labels: list[str] = []
        from .report import png_bytes, report_from_track, report_stride, write_report

        report_every = report_stride(len(track.frames))
        report_frames: dict[int, bytes] = {}  # small PNGs, not the frames themselves

        def video_frames() -> Iterator[NDArray[np.uint8]]:
            overlays = _overlays(
                input_path, as_mask, track, size, truth, progress, select, dark_hand
            )
            for k, img in overlays:
                if k % every == 0:
                    strip.append(img)
                    labels.append(f"{k}: {track.frames[k].status}")
                if k % report_every == 0:
                    report_frames[k] = png_bytes(img)
                yield img

        # the input's own rate (the truth's for a simulated sequence), else 10 frames/s
        fps = float(truth.get("fps", 10)) if truth is not None else frame_rate(input_path) or 10.0
        write_overlay_video(out / "overlay.mp4", video_frames(), fps=fps)
        written.append("overlay.mp4")
        legend = [("model outline", MODEL_COLOUR), ("estimated keypoints", KEYPOINT_COLOUR)]
        if truth is not None:
            legend.append(("true keypoints", TRUTH_COLOUR))
        write_overlay_strip(out / "overlay.png", strip, every=1, labels=labels, legend=legend)
        written.append("overlay.png")

        page = report_from_track(
            out, overlays=report_frames, metrics=metrics, truth=truth, stride=report_every
        )
        write_report(out / "report.html", page)
        written.append("report.html")

    statuses: dict[str, int] = {}
    for fr in track.frames:
        statuses[fr.status] = statuses.get(fr.status, 0) + 1
    summary = {
        "input": os.fspath(input_path),
        "beam": cfg.beam,
        "side": cfg.side,
        "frames": len(track.frames),
        "statuses": statuses,
        "seconds_per_frame": float(np.mean(_frame_seconds(track))),
        "candidates_per_frame": float(np.mean([fr.candidates for fr in track.frames])),
        "two_way": track.reverse is not None,
        "hypotheses_per_frame": float(np.mean([len(fr.hypotheses) for fr in track.frames])),
        "truth": None if tpath is None else os.fspath(tpath),
        "first_frame": first,
        "truth_note": truth_note,
        "untracked": untracked_reason(track, as_mask, dark_hand),
        "unreadable": [f"{i.name} ({i.error})" for i in info if i.error][:3],
        "restarts": [  # the open palm fitted again, after the first time, by input name
            f"{info[fr.index].name if fr.index < len(info) else fr.index} ({fr.note})"
            for fr in [fr for fr in track.frames if fr.status == "initialised"][1:4]
        ],
        "disagreement_median": float(np.nanmedian(fit)) if np.isfinite(fit).any() else None,
        "poor_fit_frames": [int(k) for k in np.flatnonzero(np.isfinite(fit) & (fit > FIT_WARNING))],
    }
    return TrackReport(
        final, len(track.frames), tuple(written), metrics, summary, track, tuple(info)
    )


def select_truth(truth: dict[str, Any], select: range | None) -> dict[str, Any]:
    """``truth`` (:func:`artipose.handsim.load_truth`) with only the frames of the range
    ``select`` of 0-based indices (all of them for None)."""
    if select is None:
        return truth
    return {**truth, "frames": truth["frames"][select.start : select.stop]}


def truth_mismatch(truth: dict[str, Any], frames: int, path: os.PathLike[str] | str) -> str | None:
    """What the metrics compare when the ground truth at ``path`` and an input of
    ``frames`` frames differ in length (the frames both have, by index: a clip of the
    sequence compares right, another sequence does not), or None when they agree."""
    n = len(truth["frames"])
    if n == frames:
        return None
    return (
        f"{os.fspath(path)} has {n} frames and the input {frames}: only the first "
        f"{min(n, frames)} are compared (is it this sequence's truth?)"
    )


def truth_size_mismatch(
    truth: dict[str, Any], size: tuple[int, int] | None, path: os.PathLike[str] | str
) -> str | None:
    """Why the ground truth at ``path`` cannot be compared with an input of frames of
    ``size`` ``(width, height)`` px: its ``image_size`` differs (a rescaled video, say),
    so its image points are not the input's. None when they agree or are not known."""
    want = truth.get("image_size")
    if size is None or want is None or tuple(int(v) for v in want) == tuple(size):
        return None
    return (
        f"{os.fspath(path)} is for {int(want[0])}x{int(want[1])} images and the input's are "
        f"{size[0]}x{size[1]}: not compared, no metrics"
    )


def untracked_reason(track: Track, as_mask: bool = False, dark_hand: bool = False) -> str | None:
    """Why no frame of ``track`` has a hypothesis, in a few words: the commonest status and
    note of its frames (``'12 of 12 frames: no hand, the silhouette fills the frame ...'``),
    with a word on ``--mask`` where the masks fill the frame (a nonzero pixel is hand,
    so an image that is not a mask becomes one white frame). None when a frame has one."""
    if not track.frames or any(fr.hypotheses for fr in track.frames):
        return None
    (status, note), n = Counter((fr.status, fr.note) for fr in track.frames).most_common(1)[0]
    text = f"{n} of {len(track.frames)} frames: {status}" + (f", {note}" if note else "")
    first = next(fr for fr in track.frames if (fr.status, fr.note) == (status, note))
    if first.remarks:  # what the silhouette's making noticed, as on the first such frame
        text += f" (frame {first.index}: {'; '.join(first.remarks)})"
    if as_mask and note.startswith(FILLS_FRAME):
        text += "; --mask takes a nonzero pixel as hand: are these images masks?"
    elif note.startswith(FILLS_FRAME) and dark_hand:
        text += "; --dark-hand takes the darker part as hand (a bright hand on a dark background?)"
    elif note.startswith(FILLS_FRAME):
        text += (
            "; the hand must be brighter than the background (a dark hand on a light one? "
            "--dark-hand)"
        )
    for side, other in (("right", "left"), ("left", "right")):
        if f"the thumb is on the wrong side for a {side} hand" in note:
            text += f"; a {other} hand? (--hand {other})"
    return text


# ----------------------------------------------------------------------------- evaluation


def simulate_and_track(
    name: str, seed: int, beam: int = 5, overrides: dict[str, Any] | None = None
) -> tuple[HandSequence, Track]:
    """Simulate scenario ``name`` with ``seed`` (in memory) and track it at ``beam`` with
    the default tracker, or with the :class:`TrackConfig` fields ``overrides`` changed:
    ``(HandSequence, Track)``."""
    from .handsim import make_hand_sequence

    seq = make_hand_sequence(name, seed)
    tracker = RoughTracker(TrackConfig(beam=beam, **(overrides or {})))
    for mask in seq.masks:
        tracker.step(mask)
    return seq, tracker.result()


def _evaluate_one(job: tuple[str, int, int, dict[str, Any]]) -> dict[str, Any]:
    from .handsim import truth_json

    name, seed, beam, overrides = job
    seq, track = simulate_and_track(name, seed, beam, overrides)
    return evaluate_track(track, truth_json(seq), beam=beam)


def evaluate_scenarios(
    scenarios: Sequence[str],
    seeds: Sequence[int],
    beams: Sequence[int] = (5,),
    jobs: int = 1,
    progress: bool = True,
    overrides: dict[str, Any] | None = None,
) -> list[dict[str, Any]]:
    """``metrics.json`` of the tracker (the defaults, or the :class:`TrackConfig` fields
    ``overrides`` changed) on every simulated (scenario, seed, beam), simulated in memory;
    ``jobs`` worker processes."""
    TrackConfig(**(overrides or {}))  # a bad override fails here, before any work
    work = [(n, s, b, dict(overrides or {})) for b in beams for n in scenarios for s in seeds]
    return map_jobs(_evaluate_one, work, jobs, progress)


def parse_overrides(items: Sequence[str]) -> dict[str, Any]:
    """``NAME=VALUE`` strings to :class:`TrackConfig` fields: VALUE a Python literal
    (``0.1``, ``True``, ``(0.07, 0.14, 0.09)``) or ``none``; for ``polish`` and
    ``search_polish`` only ``none`` (off). Raises ValueError naming what is wrong (and
    whatever :class:`TrackConfig` raises for values it does not take)."""
    import ast
    from dataclasses import fields

    known = sorted({f.name for f in fields(TrackConfig)} - {"beam", "features"})
    out: dict[str, Any] = {}
    for item in items:
        name, text = split_override(item, known)
        if text.strip().lower() == "none":
            value = None
        elif name in ("polish", "search_polish"):
            raise ValueError(f"--set {item!r}: {name} takes only 'none' (off)")
        else:
            try:
                value = ast.literal_eval(text.strip())
            except (ValueError, SyntaxError):
                raise ValueError(f"--set {item!r}: {text!r} is not a Python literal") from None
        out[name] = value
    TrackConfig(**out)  # a value the tracker does not take fails here
    return out


def add_track_overrides(parser: Any) -> None:
    """``--set NAME=VALUE`` (repeatable) on the argparse ``parser``: a
    :class:`~artipose.rough.TrackConfig` field changed from its default (read with
    :func:`parse_overrides`)."""
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="change a TrackConfig field from its default (repeatable), e.g. "
        "--set rest_abduction=0.1 --set search_polish=none",
    )


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m artipose.track``: the stage-1 criteria over scenarios and seeds."""
    import argparse

    from .cli import positive_int

    parser = argparse.ArgumentParser(
        prog="python -m artipose.track",
        description="Track the simulated scenarios and print the stage-1 metrics per seed.",
    )
    add_run_arguments(parser, range(6))
    parser.add_argument(
        "--beams",
        nargs="+",
        type=positive_int,
        default=[5],
        help="beam widths to compare (default 5)",
    )
    parser.add_argument("--json", help="also write the metrics to this file")
    add_track_overrides(parser)
    args = parser.parse_args(argv)
    try:
        overrides = parse_overrides(args.set)
    except (ValueError, TypeError) as err:
        parser.error(str(err))
    rows = evaluate_scenarios(
        args.scenarios, args.seeds, args.beams, args.jobs, overrides=overrides
    )
    print(
        f"{'scenario':17s} {'seed':>4s} {'beam':>4s} {'rel (smoothed)':>14s} "
        f"{'lost':>4s} {'rel (per frame)':>15s} {'lost':>4s} {'s/frame':>7s}"
    )
    for m in rows:
        sm, pf = m["smoothed"], m["per_frame"]
        print(
            f"{m['scenario']:17s} {m['seed']:4d} {m['beam']:4d} "
            f"{sm['mean_keypoint_error_rel']:14.3f} {sm['lost_frames']:4d} "
            f"{pf['mean_keypoint_error_rel']:15.3f} {pf['lost_frames']:4d} "
            f"{m['seconds_per_frame']:7.3f}"
        )
    for beam in args.beams:  # one line per scenario: what a comparison of settings needs
        for name in args.scenarios:
            sel = [m for m in rows if m["scenario"] == name and m["beam"] == beam]
            lost = [m["smoothed"]["lost_frames"] for m in sel]
            rel = [m["smoothed"]["mean_keypoint_error_rel"] for m in sel]
            ang = [m["smoothed"]["mean_joint_angle_error_deg"] for m in sel]
            lo, hi = total_interval(lost)
            print(
                f"total {name:17s} beam {beam}: lost {sum(lost)} over {len(sel)} seeds "
                f"(95 % interval of the total {lo:.0f}-{hi:.0f}, bootstrap over seeds), "
                f"mean rel {np.mean(rel):.3f}, mean angle {np.mean(ang):.1f} deg"
            )
    if args.json:
        from .output import write_json

        write_json(args.json, rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
