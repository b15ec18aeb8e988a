"""Stage 2 for the hand: guaranteed bounds on each finger's phalanx lengths and flexion
angles from what stage 1 really sees (thesis sec. 5.8 and ch. 6).

Each finger is the planar 3-link chain of :mod:`artipose.chain` (``space="3d"``, free
root): its plane is turned by the palm orientation and the finger's abduction (the
``R(ω)`` of eq. 4.6, :func:`artipose.hand.finger_planes`), the state is ``(t, ω, θ1..θ3,
r1..r3)`` with ``t`` the image point of the finger's base joint (MCP; thumb CMC), ``ω``
the local rotation of the plane around the plane stage 1 found at the start (appendix A),
``θ`` the flexion angles (``mcp_flex, pip, dip``; thumb ``cmc_flex, mcp, ip``) and ``r``
the phalanx lengths (px). One set-membership estimator (:mod:`artipose.setmember`) runs
per finger.

Observations of a frame, from stage 1's chosen hypothesis and its silhouette features:

* the base joint from the palm: the hypothesis' base keypoint, within ``root_bound``
  palm lengths on each image axis (two axis-aligned line observations through joint 0);
* where a protrusion is matched to the finger, its tip-side end pulled back by the
  finger's radius is the joint that stage 1's pose puts nearest to it (the fingertip, or
  the DIP or PIP of a folded finger), within ``tip_bound``;
* the protrusion's central axis near that end is a line (eq. 4.9-4.11) on which the link
  ending at that joint lies: both its ends within the axis' own straightness plus
  ``line_bound`` of it;
* a finger with no matched protrusion (occluded, folded into the palm) gives only its
  base joint; a frame where stage 1 has no matched hypothesis gives nothing (predicted
  through).

Constraints (joint ranges, the DIP-PIP coupling, phalanx length ratios, each with its
tolerance) are text rules per finger (:func:`artipose.skeletons.finger_rules`, a file a
user can edit). The initial lengths are stage 1's hand ``± length_spread``.

The refined pose (:meth:`HandRefinement.refined_pose`): the same observations give each
finger a point estimate of its flexions and abduction (:mod:`artipose.handfit`: a robust
least-squares fit per frame from stage 1's angles, the DIP-PIP coupling as a soft prior,
then a temporal smoother over the track; a finger without an observation keeps stage 1's
angles); each flexion is then clipped to its guaranteed bound, which never moves it away
from a truth inside the bound.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from .chain import ChainModel
from .constraints import parse_rules
from .geometry import matrix_from_quaternion
from .hand import FINGERS, HandShape, finger_planes, hand_points, palm_rotation, pose_limits
from .handfit import FitConfig, FitProblem, fit_fingers, smooth_angles
from .rough import FrameResult, Track
from .setmember import (
    ChainProblem,
    LineObservation,
    Region,
    SetMemberConfig,
    initial_region,
    region_contains_point,
    step,
    step_outlier,
)
from .silhouette import Protrusion

__all__ = [
    "HandRefineConfig",
    "FingerObservation",
    "FingerTrack",
    "HandRefinement",
    "finger_observations",
    "finger_truth",
    "fit_problem",
    "fit_track",
    "refine_hand",
    "refine_known_joints",
]

ANGLE_INDEX = (0, 2, 3)  # of a finger's four pose angles: the three flexions
FIT_INDEX = (0, 2, 3, 1)  # the fit's four angles (handfit): the flexions, the abduction
PARAMETERS = ("theta1", "theta2", "theta3", "r1", "r2", "r3")


@dataclass(frozen=True)
class HandRefineConfig:
    """Settings of the hand's stage 2 (bounds in palm lengths ``P`` unless said).

    Attributes
    ----------
    root_bound : float
        Max error of the base joints' image points given by stage 1's palm, P.
    tip_bound : float
        Max error of a protrusion's end as the image point of its joint, P.
    line_bound : float
        Max distance of a link's ends from its protrusion's axis line, beyond the axis'
        own deviation from a straight line, P.
    length_spread : float
        Initial length interval: stage 1's phalanx length times ``1 ± length_spread``.
    orientation_bound : float
        Initial interval of each component of ``ω`` around stage 1's finger plane, rad.
    angle_change : float
        Max change of a flexion angle per frame, rad (a finger that folds in two frames
        moves by up to 0.94 rad a frame in the simulated sudden occlusion).
    rotation_change : float
        Max change of each component of ``ω`` per frame, rad (the palm turns by up to
        0.1 rad a frame in the simulated scenarios).
    root_change : float
        Max motion of a base joint per frame, P (wrist motion plus the palm's turn).
    setmember : SetMemberConfig
    fit : FitConfig or None
        The point estimate of the refined pose (:mod:`artipose.handfit`); None: stage 1's
        angles, clipped to the bounds.
    """

    root_bound: float = 0.12
    tip_bound: float = 0.08
    line_bound: float = 0.04
    length_spread: float = 0.25
    orientation_bound: float = 0.35
    angle_change: float = 1.0
    rotation_change: float = 0.12
    root_change: float = 0.2
    setmember: SetMemberConfig = field(default_factory=SetMemberConfig)
    fit: FitConfig | None = field(default_factory=FitConfig)


@dataclass(frozen=True)
class FingerObservation:
    """One finger's observations in one frame.

    ``points`` (4, 2) image points of the base, the two joints and the tip (px), NaN where
    not observed (observed with the estimator's ``observation_bound``: the tip bound);
    ``lines`` the line observations (the base joint's two axis lines among them);
    ``joint`` the joint matched to the protrusion's end (1..3) or 0 when none was.
    """

    points: NDArray[np.float64]
    lines: tuple[LineObservation, ...]
    joint: int = 0


@dataclass(frozen=True)
class FingerTrack:
    """Per frame the regions of one finger (empty before the first observed frame)."""

    finger: str
    problem: ChainProblem
    frames: NDArray[np.int64]
    regions: list[list[Region]]
    observations: list[FingerObservation | None]
    rejected: NDArray[np.bool_] | None = None  # (T,) observations left out (rule 3)

    def bounds(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``lower, upper`` (T, 6) of ``θ1..θ3, r1..r3`` over the regions (NaN without any);
        computed once (read-only arrays)."""
        return self._bounds

    @cached_property
    def _bounds(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        lay = self.problem.layout
        idx = np.r_[np.arange(lay.theta.start, lay.theta.stop), np.arange(lay.r.start, lay.r.stop)]
        lo = np.full((len(self.regions), 6), np.nan)
        hi = np.full((len(self.regions), 6), np.nan)
        for k, regs in enumerate(self.regions):
            if regs:
                lo[k] = np.min([r.lower[idx] for r in regs], axis=0)
                hi[k] = np.max([r.upper[idx] for r in regs], axis=0)
        lo.flags.writeable = False
        hi.flags.writeable = False
        return lo, hi

    def counts(self) -> NDArray[np.int64]:
        return np.array([len(r) for r in self.regions])


@dataclass(frozen=True)
class HandRefinement:
    """Stage 2 of a whole track: one :class:`FingerTrack` per finger, the initial length
    intervals ``initial_lengths`` (5, 3, 2) px, stage 1's ``shape`` and ``angles`` (T, 20)
    the point estimate of the 20 finger angles (rad, :mod:`artipose.handfit`; NaN rows
    where stage 1 has no pose; None without the fit)."""

    fingers: tuple[FingerTrack, ...]
    initial_lengths: NDArray[np.float64]
    shape: HandShape
    angles: NDArray[np.float64] | None = None

    def final_lengths(self) -> NDArray[np.float64]:
        """(5, 3, 2) lower and upper bound of every phalanx length at the last frame."""
        out = self.initial_lengths.copy()
        for f, ft in enumerate(self.fingers):
            lo, hi = ft.bounds()
            ok = np.flatnonzero(np.isfinite(lo[:, 3]))
            if len(ok):
                out[f, :, 0], out[f, :, 1] = lo[ok[-1], 3:], hi[ok[-1], 3:]
        return out

    def refined_pose(self, k: int, pose: NDArray[np.float64]) -> NDArray[np.float64]:
        """The refined pose (25,) at frame ``k``: ``pose`` (stage 1's, (25,)) with the finger
        angles of the point estimate :attr:`angles` where it has them, then each flexion
        clipped to its bound (:meth:`clip_pose`)."""
        out = np.array(pose, dtype=float)
        if self.angles is not None and 0 <= k < len(self.angles):
            est = self.angles[k]
            out[5:] = np.where(np.isfinite(est), est, out[5:])
        return self.clip_pose(k, out)

    def clip_pose(self, k: int, pose: NDArray[np.float64]) -> NDArray[np.float64]:
        """``pose`` (25,) at frame ``k`` with each flexion angle clipped to its bound.

        The bounds hold every angle consistent with the observations and constraints, so
        the clipped angle is never farther from a contained truth than the given one.
        """
        out = np.array(pose, dtype=float)
        for f, ft in enumerate(self.fingers):
            regs = ft.regions[k]
            if not regs:
                continue
            lo, hi = ft.bounds()
            for j, a in enumerate(ANGLE_INDEX):
                i = 5 + 4 * f + a
                out[i] = np.clip(out[i], lo[k, j], hi[k, j])
        return out

    def refined_shape(self) -> HandShape:
        """Stage 1's hand with each phalanx length at the middle of its final bound."""
        fl = self.final_lengths()
        return replace(self.shape, lengths=0.5 * (fl[..., 0] + fl[..., 1]))


# ----------------------------------------------------------------------------- constraints
def _default_rules(finger: int) -> list[str]:
    """Joint ranges of :func:`artipose.hand.pose_limits` (used without a rules file)."""
    lim = pose_limits()[5 + 4 * finger : 9 + 4 * finger]
    return [
        f"{lim[a, 0]:.6f} <= theta{j + 1} <= {lim[a, 1]:.6f}" for j, a in enumerate(ANGLE_INDEX)
    ]


def _problem(rules: Sequence[str], palm: float, config: HandRefineConfig) -> ChainProblem:
    model = ChainModel(3, "3d", "free")
    names = model.layout(False).names
    cons = parse_rules(list(rules), names)
    return ChainProblem(
        model,
        cons.phi,
        cons.b,
        config.tip_bound * palm,
        config.angle_change,
        root_change=config.root_change * palm,
        rotation_change=config.rotation_change,
    )


# ----------------------------------------------------------------------------- observations
def _quaternion(matrix: NDArray[np.float64]) -> NDArray[np.float64]:
    x, y, z, w = Rotation.from_matrix(matrix).as_quat()
    return np.array([w, x, y, z])


def _tip_joint(p: Protrusion, radius: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The protrusion's end pulled back along its axis by ``radius``, and the unit axis
    direction toward the end."""
    ax = p.axis
    ref = ax[min(3, len(ax) - 1)]
    d = p.tip - ref
    n = float(np.hypot(*d))
    u = d / n if n > 1e-9 else np.array([0.0, -1.0])
    return p.tip - radius * u, u


def _axis_line(
    p: Protrusion, length: float, palm: float, config: HandRefineConfig
) -> tuple[NDArray[np.float64], float, float] | None:
    """Line ``n·q + c = 0`` fitted to the axis within ``length`` px of the end, and the
    bound: the farthest axis point from it plus ``line_bound``. None for < 3 points."""
    ax = p.axis
    seg = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(ax, axis=0).T))])
    pts = ax[seg <= max(length, 3.0)]
    if len(pts) < 3:
        return None
    c = pts.mean(axis=0)
    _, _, vt = np.linalg.svd(pts - c)
    n = np.array([-vt[0, 1], vt[0, 0]])
    off = -float(n @ c)
    spread = float(np.max(np.abs(pts @ n + off)))
    return n, off, spread + config.line_bound * palm


def finger_observations(
    shape: HandShape,
    pose: NDArray[np.float64],
    frame: FrameResult,
    assignment: Sequence[int],
    config: HandRefineConfig,
) -> list[FingerObservation]:
    """The five fingers' observations at one frame (module notes) from stage 1's chosen
    ``pose`` (25,), its ``assignment`` (finger -> protrusion index or -1) and the frame's
    features."""
    palm = shape.palm_length
    joints = hand_points(shape, pose)[:, :, :2]  # (5, 4, 2) stage 1's image joints
    rb = config.root_bound * palm
    protrusions = frame.features.protrusions if frame.features is not None else ()
    out = []
    for f in range(5):
        base = joints[f, 0]
        lines = [
            LineObservation((0,), (1.0, 0.0), -float(base[0]), rb),
            LineObservation((0,), (0.0, 1.0), -float(base[1]), rb),
        ]
        points = np.full((4, 2), np.nan)
        matched = 0
        idx = assignment[f] if f < len(assignment) else -1
        if 0 <= idx < len(protrusions):
            p = protrusions[idx]
            end, toward = _tip_joint(p, float(shape.radii[f, 2]))
            dist = np.hypot(*(joints[f, 1:] - end).T)
            matched = int(np.argmin(dist)) + 1
            points[matched] = end
            length = float(np.hypot(*(joints[f, matched] - joints[f, matched - 1])))
            fit = _axis_line(p, max(length, 3.0 * float(shape.radii[f, 2])), palm, config)
            if fit is not None:
                n, off, bound = fit
                lines.append(
                    LineObservation(
                        (matched - 1, matched), (n[0], n[1]), off, bound, (toward[0], toward[1])
                    )
                )
        out.append(FingerObservation(points, tuple(lines), matched))
    return out


# ----------------------------------------------------------------------------- the run
def _on_path(track: Track, k: int):
    """Stage 1's hypothesis at frame ``k`` on its smoothed path, with the path's pose
    (:meth:`artipose.rough.Track.path_pose`); None without one."""
    h = track.path_hypothesis(k)
    return None if h is None else replace(h, pose=track.path_pose(k))


def _chosen(track: Track, k: int):
    """:func:`_on_path` where the frame was tracked (not coasted or lost) by the pass the
    path takes it from (:meth:`artipose.rough.Track.path_frame`)."""
    ok = track.path_frame(k).status in ("ok", "initialised")
    return _on_path(track, k) if ok else None


def refine_hand(
    track: Track,
    rules: Mapping[str, Sequence[str]] | None = None,
    config: HandRefineConfig | None = None,
    *,
    progress: bool = False,
) -> HandRefinement:
    """Run stage 2 on every finger of a stage-1 ``track``.

    ``rules`` maps finger names (``thumb``, ``index``, ``middle``, ``ring``, ``little``)
    to constraint rules over ``theta1..3, r1..3`` (default: the joint ranges only).
    Raises ValueError when the track has no shape (it never initialised) or a finger's
    initial box contradicts its rules.
    """
    from tqdm import tqdm

    config = config or HandRefineConfig()
    if track.shape is None:
        raise ValueError("stage 1 never initialised: there is no hand to refine")
    shape = track.shape
    palm = shape.palm_length
    problems = [
        _problem((rules or {}).get(name, _default_rules(f)), palm, config)
        for f, name in enumerate(FINGERS)
    ]
    lim = pose_limits()
    T = len(track.frames)
    regions: list[list[list[Region]]] = [[[] for _ in range(T)] for _ in range(5)]
    observations: list[list[FingerObservation | None]] = [[None] * T for _ in range(5)]
    current: list[list[Region]] = [[] for _ in range(5)]
    rejected = np.zeros((5, T), dtype=bool)
    init = np.empty((5, 3, 2))
    init[..., 0] = shape.lengths * (1.0 - config.length_spread)
    init[..., 1] = shape.lengths * (1.0 + config.length_spread)
    for k in tqdm(range(T), desc="refine", unit="frame", disable=not progress):
        hyp = _chosen(track, k)
        obs = None
        if hyp is not None:
            obs = finger_observations(shape, hyp.pose, track.path_frame(k), hyp.assignment, config)
        for f in range(5):
            problem = problems[f]
            o = None if obs is None else obs[f]
            observations[f][k] = o
            if not current[f]:
                if o is None:
                    continue
                current[f] = _start(problem, shape, hyp.pose, f, init[f], lim, config)
            current[f], rejected[f, k] = step_outlier(
                problem,
                current[f],
                None if o is None else o.points,
                config.setmember,
                () if o is None else o.lines,
            )
            regions[f][k] = current[f]
    frames = np.arange(T)
    fingers = tuple(
        FingerTrack(name, problems[f], frames, regions[f], observations[f], rejected[f])
        for f, name in enumerate(FINGERS)
    )
    angles = None if config.fit is None else fit_track(track, observations, config.fit)
    return HandRefinement(fingers, init, shape, angles)


def fit_problem(
    shape: HandShape,
    pose: NDArray[np.float64],
    observations: Sequence[FingerObservation | None],
) -> tuple[FitProblem, NDArray[np.int64]]:
    """The :class:`artipose.handfit.FitProblem` of one frame: one row per finger whose
    observation fixes a joint, from stage 1's ``pose`` (25,) on the hand ``shape``; and
    the fingers (R,) of the rows."""
    lim = pose_limits()
    mirror = np.diag([-1.0, 1.0, 1.0]) if shape.side == "left" else np.eye(3)
    rot = palm_rotation(pose[2:5]) @ mirror
    base = hand_points(shape, pose)[:, 0, :2]
    fingers = np.array([f for f, o in enumerate(observations) if o is not None and o.joint], int)
    rows: dict[str, list] = {k: [] for k in ("end", "normal", "offset", "has_line")}
    for f in fingers:
        o = observations[f]
        line = o.lines[2] if len(o.lines) > 2 else None
        rows["end"].append(o.points[o.joint])
        rows["normal"].append((0.0, 0.0) if line is None else line.normal)
        rows["offset"].append(0.0 if line is None else line.offset)
        rows["has_line"].append(line is not None)
    idx = 5 + 4 * fingers[:, None] + np.array(FIT_INDEX)
    n = len(fingers)
    problem = FitProblem(
        base=base[fingers],
        frame=(rot @ shape.finger_frames[fingers])[:, :2],
        lengths=shape.lengths[fingers],
        joint=np.array([observations[f].joint for f in fingers], int),
        end=np.array(rows["end"], float).reshape(n, 2),
        normal=np.array(rows["normal"], float).reshape(n, 2),
        offset=np.array(rows["offset"], float),
        has_line=np.array(rows["has_line"], bool),
        prior=np.asarray(pose, float)[idx],
        coupled=fingers > 0,
        lower=lim[idx, 0],
        upper=lim[idx, 1],
        palm=np.full(n, shape.palm_length),
    )
    return problem, fingers


def fit_track(
    track: Track,
    observations: Sequence[Sequence[FingerObservation | None]],
    config: FitConfig,
) -> NDArray[np.float64]:
    """(T, 20) the point estimate of every finger angle (rad) along stage 1's smoothed
    path: per frame, the fingers with an observation (``observations[f][k]``) fitted by
    :func:`artipose.handfit.fit_fingers` from stage 1's pose, the others at stage 1's
    angles, then :func:`artipose.handfit.smooth_angles`; NaN rows where the path has no
    pose."""
    T = len(track.frames)
    out = np.full((T, 20), np.nan)
    parts, where = [], []
    for k in range(T):
        hyp = _on_path(track, k)
        if hyp is None:
            continue
        pose = hyp.pose
        out[k] = pose[5:]
        if _chosen(track, k) is None:
            continue
        problem, fingers = fit_problem(track.shape, pose, [obs[k] for obs in observations])
        if len(fingers):
            parts.append(problem)
            where.extend((k, f) for f in fingers)
    if parts:
        stacked = FitProblem(
            **{
                name: np.concatenate([getattr(p, name) for p in parts])
                for name in FitProblem.__dataclass_fields__
            }
        )
        x = fit_fingers(stacked, config)
        ks, fs = np.array(where).T
        out[ks[:, None], 4 * fs[:, None] + np.array(FIT_INDEX)] = x[:, :4]
    return smooth_angles(out, config.smoothing)


def _start(
    problem: ChainProblem,
    shape: HandShape,
    pose: NDArray[np.float64],
    finger: int,
    lengths: NDArray[np.float64],
    lim: NDArray[np.float64],
    config: HandRefineConfig,
) -> list[Region]:
    """The initial region at the first observed frame, *before* that frame's update (the
    first :func:`step` predicts it one frame on, which only widens it)."""
    lay = problem.layout
    palm = shape.palm_length
    base = hand_points(shape, pose)[finger, 0, :2]
    lo = np.empty(lay.size)
    hi = np.empty(lay.size)
    rb = config.root_bound * palm
    lo[lay.t], hi[lay.t] = base - rb, base + rb
    lo[lay.omega], hi[lay.omega] = -config.orientation_bound, config.orientation_bound
    fl = lim[5 + 4 * finger : 9 + 4 * finger][list(ANGLE_INDEX)]
    lo[lay.theta], hi[lay.theta] = fl[:, 0], fl[:, 1]
    lo[lay.r], hi[lay.r] = lengths[:, 0], lengths[:, 1]
    q = _quaternion(finger_planes(shape, pose)[finger])
    return [initial_region(problem, lo, hi, orientation=q, config=config.setmember)]


# ----------------------------------------------------------------------------- known joints
def refine_known_joints(
    true_shape: HandShape,
    poses: NDArray[np.float64],
    lengths: NDArray[np.float64],
    noise: float,
    rng: np.random.Generator,
    joints: Sequence[int] = (0, 1, 2, 3),
    rules: Mapping[str, Sequence[str]] | None = None,
    config: HandRefineConfig | None = None,
    plane_bound: float = 0.05,
) -> NDArray[np.float64]:
    """Stage 2 given far more than stage 1 can see: the bound of each phalanx length
    when the finger's true image joints are observed in every frame.

    A measurement of what the estimator can learn, not a tracker. Per finger, the
    joints ``joints`` (0 base .. 3 tip) of the true hand ``true_shape`` in the true
    ``poses`` (T, 25) are observed with uniform noise in ``±noise`` px on each image
    axis (``noise`` > 0 is also the observation bound); the first region starts at the
    true finger plane within ``plane_bound`` rad on each component of ``ω``, the true
    base point within ``noise``, the joint ranges and ``lengths`` (5, 3, 2) px; the
    motion bounds and estimator settings are ``config``'s. Returns (5, 3, 2) the
    lower and upper bound of every phalanx length at the last frame.
    """
    if not noise > 0:
        raise ValueError(f"noise must be positive, not {noise!r}")
    if not joints or any(j not in range(4) for j in joints):
        raise ValueError(f"joints must be among 0 (base) .. 3 (tip), not {tuple(joints)!r}")
    config = config or HandRefineConfig()
    palm = true_shape.palm_length
    config = replace(config, tip_bound=noise / palm)
    poses = np.atleast_2d(np.asarray(poses, dtype=float))
    lim = pose_limits()
    seen = np.zeros(4, bool)
    seen[list(joints)] = True
    clean = hand_points(true_shape, poses)[..., :2]  # (T, 5, 4, 2)
    points = clean + rng.uniform(-noise, noise, clean.shape)
    points[:, :, ~seen] = np.nan
    out = np.array(lengths, dtype=float)
    for f, name in enumerate(FINGERS):
        problem = _problem((rules or {}).get(name, _default_rules(f)), palm, config)
        lay = problem.layout
        lo = np.empty(lay.size)
        hi = np.empty(lay.size)
        base = clean[0, f, 0]
        lo[lay.t], hi[lay.t] = base - noise, base + noise
        lo[lay.omega], hi[lay.omega] = -plane_bound, plane_bound
        fl = lim[5 + 4 * f : 9 + 4 * f][list(ANGLE_INDEX)]
        lo[lay.theta], hi[lay.theta] = fl[:, 0], fl[:, 1]
        lo[lay.r], hi[lay.r] = out[f, :, 0], out[f, :, 1]
        q = _quaternion(finger_planes(true_shape, poses[0])[f])
        regions = [initial_region(problem, lo, hi, orientation=q, config=config.setmember)]
        for k in range(len(poses)):
            regions = step(problem, regions, points[k, f], config.setmember)
        out[f, :, 0] = np.min([r.lower[lay.r] for r in regions], axis=0)
        out[f, :, 1] = np.max([r.upper[lay.r] for r in regions], axis=0)
    return out


# ----------------------------------------------------------------------------- truth
def finger_truth(
    true_shape_lengths: NDArray[np.float64], poses: NDArray[np.float64], finger: int
) -> NDArray[np.float64]:
    """(T, 6) true ``θ1..θ3, r1..r3`` of ``finger`` from true poses (T, 25) and lengths (5, 3)."""
    poses = np.atleast_2d(np.asarray(poses, dtype=float))
    a = poses[:, 5 + 4 * finger : 9 + 4 * finger][:, list(ANGLE_INDEX)]
    r = np.broadcast_to(np.asarray(true_shape_lengths, float)[finger], (len(poses), 3))
    return np.concatenate([a, r], axis=1)


def contains_truth(
    ft: FingerTrack,
    k: int,
    true_shape: HandShape,
    pose: NDArray[np.float64],
    finger: int,
) -> bool | None:
    """Whether some region of frame ``k`` holds the finger's true full state (its base's
    image point, its plane's rotation relative to the region, its angles and lengths);
    None without regions."""
    regs = ft.regions[k]
    if not regs:
        return None
    lay = ft.problem.layout
    x = np.empty(lay.size)
    x[lay.t] = hand_points(true_shape, pose)[finger, 0, :2]
    truth = finger_truth(true_shape.lengths, pose, finger)[0]  # θ1..θ3, r1..r3
    x[lay.theta], x[lay.r] = truth[:3], truth[3:]
    R_true = finger_planes(true_shape, pose)[finger]
    for r in regs:
        rel = matrix_from_quaternion(r.orientation).T @ R_true
        x[lay.omega] = Rotation.from_matrix(rel).as_rotvec()
        if region_contains_point(ft.problem, r, x, tol=1e-6):
            return True
    return False
