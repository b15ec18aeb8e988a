"""Adaptive quantisation of the pose for stage 1's candidates (thesis sec. 2.5, eq. 2.3).

Each parameter's step is ``S_c / D``: the projected area ``S_c`` a step should sweep over
the rate ``D`` at which the part's projected area changes when the parameter moves
(:func:`area_rate`, from contour samples of the palm plate and the phalanges), held
within the limits of :class:`artipose.rough.TrackConfig` (:func:`quantisation_steps`).
Also the prior's standard deviations per parameter (:func:`prior_sigmas`), the ideal palm
overhang across a cell (``x_p*`` of eq. 2.8, :func:`xp_stars`) and the grid of values
around a prediction (:func:`value_grid`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import ConvexHull, QhullError

from .hand import (
    POSE_SIZE,
    HandShape,
    finger_segments,
    hand_points,
    palm_plate,
    palm_rotation,
)

if TYPE_CHECKING:
    from .rough import TrackConfig

__all__ = ["area_rate", "quantisation_steps", "prior_sigmas", "xp_stars", "value_grid"]


def area_rate(
    points: NDArray[np.float64],
    normals: NDArray[np.float64],
    ds: NDArray[np.float64],
    axis: NDArray[np.float64],
    centre: NDArray[np.float64],
) -> float:
    """``D`` of eq. 2.3: the rate of change of the projected area (px^2/rad) when the part
    whose projected contour is sampled at 3-D ``points`` (M, 3), with 2-D outward
    ``normals`` (M, 2) and arc elements ``ds`` (M,), turns about the unit ``axis`` through
    ``centre``: ``D = sum |[axis x (r - c)]_xy . n| ds``."""
    vel = np.cross(axis, points - centre)[:, :2]
    return float(np.abs((vel * normals).sum(axis=1)) @ ds)


def _palm_contour(shape: HandShape, pose: NDArray[np.float64]):
    """3-D points, 2-D outward normals and arc elements sampling the projected palm."""
    verts = palm_plate(shape, pose[None])[0].reshape(-1, 3)
    try:
        hull = ConvexHull(verts[:, :2])
        order = hull.vertices
    except QhullError:
        order = np.arange(len(verts))
    ring = verts[order]
    a, b = ring, np.roll(ring, -1, axis=0)
    t = (np.arange(4) + 0.5) / 4
    pts = (a[:, None] * (1 - t[:, None]) + b[:, None] * t[:, None]).reshape(-1, 3)
    edge = (b - a)[:, :2]
    length = np.linalg.norm(edge, axis=1)
    normal = np.stack([edge[:, 1], -edge[:, 0]], axis=1) / np.maximum(length, 1e-12)[:, None]
    centre = ring[:, :2].mean(axis=0)
    flip = ((a[:, :2] - centre) * normal).sum(axis=1) < 0
    normal[flip] *= -1
    return pts, np.repeat(normal, 4, axis=0), np.repeat(length / 4, 4)


def _finger_contour(
    shape: HandShape,
    pose: NDArray[np.float64],
    finger: int,
    first: int,
    segments: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]] | None = None,
):
    """Contour samples of the phalanges ``first..2`` of ``finger`` (two sides of each
    capsule); ``segments`` is :func:`~artipose.hand.finger_segments` of ``pose`` when the
    caller has it already."""
    start, end, radius = segments if segments is not None else finger_segments(shape, pose[None])
    pts, nrm, ds = [], [], []
    for s in range(first, 3):
        i = 3 * finger + s
        a, b = start[0, i], end[0, i]
        d = (b - a)[:2]
        length = float(np.linalg.norm(d))
        if length < 1e-9:
            continue
        d = d / length
        n = np.array([d[1], -d[0]])
        t = (np.arange(5) + 0.5) / 5
        axis_pts = a[None] + t[:, None] * (b - a)[None]
        for sign in (1.0, -1.0):
            off = np.zeros(3)
            off[:2] = sign * radius[i] * n
            pts.append(axis_pts + off)
            nrm.append(np.tile(sign * n, (5, 1)))
            ds.append(np.full(5, length / 5))
    if not pts:
        return np.zeros((0, 3)), np.zeros((0, 2)), np.zeros(0)
    return np.concatenate(pts), np.concatenate(nrm), np.concatenate(ds)


def _finger_axes(shape: HandShape, pose: NDArray[np.float64], finger: int):
    """Flexion axis and joint positions (camera frame) of one finger, for eq. 2.3."""
    pts = hand_points(shape, pose)[finger]  # (4, 3)
    rot = palm_rotation(pose[2:5])
    frame = rot @ shape.finger_frames[finger]
    if shape.side == "left":
        frame = rot @ (np.diag([-1.0, 1.0, 1.0]) @ shape.finger_frames[finger])
    return frame, pts


def _clamp_steps(steps: NDArray[np.float64], cfg: TrackConfig) -> NDArray[np.float64]:
    """The quantisation steps (25,) of eq. 2.3 held within ``[min_step, max_step]``
    (fingers) and ``[min_palm_step, max_palm_step]`` (the palm's orientation)."""
    upper = np.r_[np.inf, np.inf, np.full(3, cfg.max_palm_step), np.full(20, cfg.max_step)]
    lower = np.r_[0.0, 0.0, np.full(3, cfg.min_palm_step), np.full(20, cfg.min_step)]
    return np.clip(steps, lower, upper)


def quantisation_steps(
    shape: HandShape, pose: NDArray[np.float64], cfg: TrackConfig
) -> NDArray[np.float64]:
    """Adaptive quantisation steps (25,) at ``pose`` (eq. 2.3): ``S_c / D`` capped.

    The rates ``D`` are :func:`area_rate` of the palm's and the fingers' contours
    (:func:`_palm_contour`, :func:`_finger_contour`) about each parameter's axis; the
    contour points' velocities are computed for all fingers and axes at once, with the same
    arithmetic, and each rate's final dot product is taken per contour as
    :func:`area_rate` takes it.
    """
    c = shape.palm_length
    s_c = cfg.area_step * c * c
    steps = np.full(POSE_SIZE, cfg.max_step)
    steps[:2] = cfg.translation_step * c
    pts, nrm, ds = _palm_contour(shape, pose)
    joints = hand_points(shape, pose[None])[0]  # (5, 4, 3)
    fp, fn, fd, seg_of = _finger_contours(shape, joints)
    rot = palm_rotation(pose[2:5])
    wrist = np.array([pose[0], pose[1], 0.0])
    frames = [rot @ shape.finger_frames[f] for f in range(5)]
    if shape.side == "left":
        frames = [rot @ (np.diag([-1.0, 1.0, 1.0]) @ shape.finger_frames[f]) for f in range(5)]
    # every (axis, centre) a finger contour turns about: the palm's three axes about the
    # wrist, the finger's flexion axis about each of its joints, its abduction axis
    axes = np.empty((5, 7, 3))
    centres = np.empty((5, 7, 3))
    axes[:, 0], axes[:, 1], axes[:, 2] = np.array([0.0, 0.0, 1.0]), rot[:, 1], rot[:, 0]
    centres[:, :3] = wrist
    for f in range(5):
        axes[f, 3:6] = frames[f][:, 0]
        centres[f, 3:6] = joints[f, :3]
        axes[f, 6] = frames[f][:, 2]
        centres[f, 6] = joints[f, 0]
    speed = _normal_speed(fp[:, None], fn[:, None], axes[:, :, None], centres[:, :, None])
    palm_speed = _normal_speed(pts[None], nrm[None], axes[0, :3, None], centres[0, :3, None])

    def rate(values: NDArray[np.float64], lengths: NDArray[np.float64]) -> float:
        return float(values.copy() @ lengths.copy())

    for k in range(3):
        d = rate(palm_speed[k], ds)
        # the fingers turn with the palm: add their contour's rate
        for f in range(5):
            d += rate(speed[f, k][seg_of[f] >= 0], fd[f][seg_of[f] >= 0])
        steps[2 + k] = s_c / max(d, 1e-9)
    for f in range(5):
        d_flex = 0.0
        for j in range(3):
            part = seg_of[f] >= j
            d_flex += rate(speed[f, 3 + j][part], fd[f][part])
        whole = seg_of[f] >= 0
        d_abd = rate(speed[f, 6][whole], fd[f][whole])
        base = 5 + 4 * f
        steps[base] = steps[base + 2] = steps[base + 3] = s_c / max(d_flex, 1e-9)
        steps[base + 1] = s_c / max(d_abd, 1e-9)
    return _clamp_steps(steps, cfg)


def _normal_speed(
    points: NDArray[np.float64],
    normals: NDArray[np.float64],
    axis: NDArray[np.float64],
    centre: NDArray[np.float64],
) -> NDArray[np.float64]:
    """``|[axis x (r - c)]_xy . n|`` of :func:`area_rate` for broadcast points (..., 3),
    normals (..., 2), axes and centres (..., 3)."""
    r = points - centre
    vx = axis[..., 1] * r[..., 2] - axis[..., 2] * r[..., 1]
    vy = axis[..., 2] * r[..., 0] - axis[..., 0] * r[..., 2]
    return np.abs(vx * normals[..., 0] + vy * normals[..., 1])


def _finger_contours(
    shape: HandShape, joints: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]]:
    """:func:`_finger_contour` of every finger from its first phalanx, for the joints
    (5, 4, 3) of one pose: points (5, 30, 3), normals (5, 30, 2), arc elements (5, 30) and
    the phalanx of each point (5, 30), -1 where the phalanx is degenerate (no points in
    :func:`_finger_contour`). Point order: per phalanx, its 5 points on one side, then the
    other's."""
    a, b = joints[:, :3], joints[:, 1:]  # (5, 3, 3)
    d = (b - a)[..., :2]
    # np.linalg.norm per phalanx, as _finger_contour takes it (its rounding differs from
    # the elementwise formula's)
    length = np.array([np.linalg.norm(x) for x in d.reshape(15, 2)]).reshape(5, 3)
    unit = d / np.where(length < 1e-9, 1.0, length)[..., None]
    n = np.stack([unit[..., 1], -unit[..., 0]], axis=-1)
    t = (np.arange(5) + 0.5) / 5
    axis_pts = a[:, :, None] + t[:, None] * (b - a)[:, :, None]  # (5, 3, 5, 3)
    sign = np.array([1.0, -1.0])
    off = np.zeros((5, 3, 2, 3))
    off[..., :2] = (sign[:, None] * shape.radii[..., None, None]) * n[:, :, None]
    pts = axis_pts[:, :, None] + off[:, :, :, None]  # (5, 3, 2, 5, 3)
    nrm = np.broadcast_to((sign[:, None] * n[:, :, None])[:, :, :, None], (5, 3, 2, 5, 2))
    ds = np.broadcast_to((length / 5)[..., None, None], (5, 3, 2, 5))
    seg = np.broadcast_to(np.arange(3)[:, None, None], (5, 3, 2, 5))
    seg = np.where((length < 1e-9)[..., None, None], -1, seg)
    return (
        pts.reshape(5, 30, 3),
        nrm.reshape(5, 30, 2),
        ds.reshape(5, 30),
        seg.reshape(5, 30),
    )


def _steps_reference(
    shape: HandShape, pose: NDArray[np.float64], cfg: TrackConfig
) -> NDArray[np.float64]:
    """:func:`quantisation_steps` one contour and one :func:`area_rate` at a time (the reference the
    batched computation must equal)."""
    c = shape.palm_length
    s_c = cfg.area_step * c * c
    steps = np.full(POSE_SIZE, cfg.max_step)
    steps[:2] = cfg.translation_step * c
    pts, nrm, ds = _palm_contour(shape, pose)
    segs = finger_segments(shape, pose[None])
    contours = [_finger_contour(shape, pose, f, 0, segs) for f in range(5)]
    rot = palm_rotation(pose[2:5])
    wrist = np.array([pose[0], pose[1], 0.0])
    for k, axis in enumerate((np.array([0.0, 0.0, 1.0]), rot[:, 1], rot[:, 0])):
        d = area_rate(pts, nrm, ds, axis, wrist)
        # the fingers turn with the palm: add their contour's rate
        for f in range(5):
            fp, fn, fd = contours[f]
            d += area_rate(fp, fn, fd, axis, wrist)
        steps[2 + k] = s_c / max(d, 1e-9)
    for f in range(5):
        frame, joints = _finger_axes(shape, pose, f)
        d_flex = 0.0
        for j in range(3):
            fp, fn, fd = _finger_contour(shape, pose, f, j, segs)
            d_flex += area_rate(fp, fn, fd, frame[:, 0], joints[j])
        fp, fn, fd = contours[f]
        d_abd = area_rate(fp, fn, fd, frame[:, 2], joints[0])
        base = 5 + 4 * f
        steps[base] = steps[base + 2] = steps[base + 3] = s_c / max(d_flex, 1e-9)
        steps[base + 1] = s_c / max(d_abd, 1e-9)
    return _clamp_steps(steps, cfg)


def prior_sigmas(shape: HandShape, cfg: TrackConfig) -> NDArray[np.float64]:
    """Per-parameter standard deviations of Lambda_t (25,)."""
    s = np.empty(POSE_SIZE)
    s[:2] = cfg.sigma_wrist * shape.palm_length
    s[2:5] = cfg.sigma_palm
    for f in range(5):
        b = 5 + 4 * f
        if f == 0:
            s[b], s[b + 1], s[b + 2], s[b + 3] = (
                cfg.sigma_thumb[0],
                cfg.sigma_thumb[1],
                cfg.sigma_thumb[2],
                cfg.sigma_thumb[2],
            )
        else:
            s[b], s[b + 1], s[b + 2], s[b + 3] = (
                cfg.sigma_flex,
                cfg.sigma_abd,
                cfg.sigma_flex,
                cfg.sigma_flex,
            )
    return s


def xp_stars(cfg: TrackConfig) -> NDArray[np.float64]:
    """Ideal palm overhang ``x_p*`` across a quantisation cell (eq. 2.8; see the module
    docstring): linear from 0 to a quarter of ``S_c / C^2``."""
    return np.linspace(0.0, cfg.area_step / 4, 5)


def value_grid(
    centre: float, step: float, half_width: float, lo: float, hi: float, most: int = 9
) -> NDArray[np.float64]:
    """Values ``centre + k step`` within ``half_width`` and the limits; the step grows when
    more than ``most`` values would be needed."""
    step = max(step, 2 * half_width / max(most - 1, 1))
    k = int(np.floor(half_width / step + 1e-9))
    vals = centre + step * np.arange(-k, k + 1)
    vals = vals[(vals >= lo) & (vals <= hi)]
    if vals.size == 0:
        vals = np.array([np.clip(centre, lo, hi)])
    return vals
