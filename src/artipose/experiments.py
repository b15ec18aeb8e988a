"""The thesis' stage-2 experiments, reproduced (ch. 4-5, tables 4.1 and 5.1-5.3).

Every experiment is a function ``run(seed, out) -> dict`` registered in
:data:`EXPERIMENTS`: it simulates a 2-D three-link object with its root fixed
at the origin, observed by a 1-D camera (each joint and the tip), runs the
estimators, writes figures into ``out`` (when given) and returns the metrics
that ``artipose experiment NAME`` stores in ``metrics.json``.

The true motions are not tabulated in the thesis; each experiment generates
motions that satisfy the constraints and show the events the thesis
describes, from the seed. Nothing is tuned to one seed: the slow test suite
runs every experiment on ten further seeds.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from . import ekf
from .chain import ChainModel
from .constraints import parse_rules
from .refine import EKFTrack, SetMemberTrack, run_ekf, run_setmember
from .setmember import ChainProblem, SetMemberConfig
from .sim import ChainSequence, keyframe_motion, make_sequence, rotation_motion

__all__ = ["EXPERIMENTS", "Experiment", "run_experiment", "lost_frame"]

PI = math.pi

# Table 4.1 (EKF experiments)
TABLE_41_RULES = (
    "|theta1 - theta2| <= pi/4",
    "|theta2 - theta3| <= pi/6",
    "0 <= theta1 <= 3*pi/4",
    "0 <= theta2 <= pi/2",
    "0 <= theta3 <= pi/2",
    "|r1 - r2| <= 40",
    "|r2 - r3| <= 10",
    "30 <= r1 <= 90",
    "25 <= r2 <= 70",
    "25 <= r3 <= 70",
)
# Table 5.1 (ellipsoid experiments)
TABLE_51_RULES = (
    "|theta2 - theta3| <= pi/6",
    "0 <= theta2 <= pi/2",
    "0 <= theta3 <= pi/2",
    "|r1 - r2| <= 15",
    "|r2 - r3| <= 15",
    "60 <= r1 <= 80",
    "50 <= r2 <= 70",
    "40 <= r3 <= 60",
)
ESTIMATOR = SetMemberConfig(chain_cut=True)  # the guided ellipsoids of every experiment
OBSERVATION_BOUND = 3.0  # px, table 5.1
ANGLE_CHANGE = 0.1  # rad per frame, the bound the ellipsoid method assumes
ELLIPSOID_FRAMES = 800  # frames of varied motion (table 5.1 and the two sizes)
EKF_OBSERVATION_VAR = 5.0  # px², table 4.1


@dataclass(frozen=True)
class Experiment:
    """A registered experiment: its runner and a one-line description."""

    name: str
    summary: str
    run: Callable[[int, Path | None], dict]
    default_seed: int


def _model() -> ChainModel:
    return ChainModel(3, "2d", "fixed")


def ellipsoid_problem(
    rules: Sequence[str] = TABLE_51_RULES, angle_change: float = ANGLE_CHANGE
) -> ChainProblem:
    """Table 5.1: constraints, ±3 px observation error, bounded angle change per frame."""
    model = _model()
    cons = parse_rules(rules, model.layout(False).names)
    return ChainProblem(model, cons.phi, cons.b, OBSERVATION_BOUND, angle_change)


def ekf_problem(
    rules: Sequence[str] = TABLE_41_RULES, acceleration_std: float = 0.03
) -> ekf.EKFProblem:
    """Table 4.1: constraints and observation noise variance 5 px²."""
    model = _model()
    cons = parse_rules(rules, model.layout(True).names)
    return ekf.EKFProblem(model, cons.phi, cons.b, math.sqrt(EKF_OBSERVATION_VAR), acceleration_std)


def _angle_rows(rules) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The angle-only constraints as rows over (θ1, θ2, θ3), for generating motions."""
    names = ("theta1", "theta2", "theta3")
    rows, bs = [], []
    for rule in rules:
        if "r" in rule.replace("theta", ""):
            continue
        c = parse_rules([rule], names)
        rows.append(c.phi)
        bs.append(c.b)
    return np.vstack(rows), np.concatenate(bs)


def _truth_states(seq: ChainSequence, velocities: bool = False) -> NDArray[np.float64]:
    return np.array([seq.state(t, velocities) for t in range(seq.theta.shape[0])])


def _initial_box(seq: ChainSequence, angle_hw: float, length_hw: float, rng) -> tuple:
    """Initial intervals: truth ± half-width, the truth at a random place inside (not centred)."""
    x = seq.state(0)
    lay = seq.model.layout(False)
    hw = np.zeros(lay.size)
    hw[lay.theta] = angle_hw
    hw[lay.r] = length_hw
    shift = rng.uniform(-0.5, 0.5, size=lay.size) * hw
    return x - hw + shift, x + hw + shift


def lost_frame(held: NDArray[np.bool_], frames: NDArray, min_run: int = 5) -> int | None:
    """First frame after which the truth stays outside (``held`` False to the end).

    None when the last ``min_run`` frames are not all lost (a single miss of a
    2σ range at the end is chance, not a lost track).
    """
    held = np.asarray(held, dtype=bool)
    if held.size == 0 or held[-1]:
        return None
    last_held = np.flatnonzero(held)
    start = int(last_held[-1]) + 1 if last_held.size else 0
    if held.size - start < min_run:
        return None
    return int(frames[start])


def _ellipsoid_summary(track: SetMemberTrack, truth: NDArray, lay) -> dict:
    lo, hi = track.bounds()
    r = np.arange(lay.r.start, lay.r.stop)
    contained = track.contains(truth)
    final = {f"r{i + 1}": float(0.5 * (hi[-1, j] - lo[-1, j])) for i, j in enumerate(r)}
    bounds = {f"r{i + 1}": [float(lo[-1, j]), float(hi[-1, j])] for i, j in enumerate(r)}
    return {
        "containment": float(np.mean(contained)),
        "uncontained_frames": [int(f) for f in track.frames[~contained]],
        "final_halfwidth": final,
        "final_bounds": bounds,
        "max_regions": int(track.counts().max()),
        "final_regions": int(track.counts()[-1]),
    }


def _plot_ellipsoid(track: SetMemberTrack, truth: NDArray, out: Path, stem: str, title: str):
    from . import viz

    lo, hi = track.bounds()
    names = track.names
    n = track.problem.model.links
    G = track.problem.guide_matrix
    z_true = truth @ G.T
    pick = (
        ["theta1"]
        + [f"theta_star{i}" for i in range(2, n + 1)]
        + [f"r{i}" for i in range(1, n + 1)]
    )
    idx = [names.index(p) for p in pick]
    labels = ["theta_star1"] + pick[1:]
    per_region = [[(r.lower[idx], r.upper[idx]) for r in regs] for regs in track.regions]
    viz.plot_ranges(
        out / f"{stem}.png",
        track.frames,
        labels,
        lo[:, idx],
        hi[:, idx],
        z_true[:, idx],
        per_region=per_region,
        title=title,
    )
    if track.counts().max() > 1:
        viz.plot_counts(out / f"{stem}_regions.png", track.frames, track.counts(), title=title)


def _plot_ekf(track: EKFTrack, truth: NDArray, out: Path, stem: str, title: str):
    from . import viz

    mean, std = track.best()
    names = ["theta1", "theta3", "r1", "r3"]
    idx = [track.names.index(n) for n in names]
    viz.plot_gaussian_track(
        out / f"{stem}.png",
        track.frames,
        names,
        mean[:, idx],
        std[:, idx],
        truth[:, idx],
        title=title,
    )
    if track.counts().max() > 1:
        viz.plot_counts(
            out / f"{stem}_hypotheses.png",
            track.frames,
            track.counts(),
            label="hypotheses",
            title=title,
        )


# --------------------------------------------------------------------------- EKF (ch. 4)
def _ekf_sequence(seed: int) -> tuple[ChainSequence, NDArray, NDArray, ekf.EKFProblem]:
    """Table 4.1 (experiments 1 and 2, fig. 4.4-4.5 and 4.10-4.14) on one sequence.

    Motion (56 frames, smooth cosine-eased segments between key poses, every frame inside
    the table's constraints, at most 0.09 rad per frame and joint):

    * frames 0-3: at rest, link 3 1.1 rad short of the pose parallel to the image;
    * frames 4-15: links 2 and 3 bend together (θ2, θ3 +0.5 rad) until link 3 is *almost*
      parallel to the image (θ*_3 = π - 0.1, frames 16-17), with θ3 on the lower edge of
      its band, θ2 - θ3 = 0.45 (|θ2 - θ3| <= π/6 = 0.52);
    * frames 18-27: link 3 swings back (θ1 +0.55, θ2 and θ3 -0.55): the link does not
      cross the parallel pose, it turns back 0.1 rad before it;
    * frames 31-42: link 1 lowers by 0.2 rad; rest to the end.

    Why the single EKF follows the wrong depth branch here, systematically (thesis sec. 4.5,
    4.8): while link 3 approaches the parallel pose, ∂h/∂θ*_3 -> 0 and the observation stops
    telling where the link points; the estimate is carried by the constant-velocity
    prediction and by the truncation: with the true θ3 near the lower face of
    |θ2 - θ3| <= π/6, every truncation moves the mean of θ3 into the interior (upwards), so
    the estimate of θ*_3 runs ahead of the truth (by 0.1-0.35 rad at the turning point on
    seeds 1-11), passes the parallel pose before the truth turns back, and then reads the
    link's return as the mirrored link moving on: the other depth branch, which the
    observations never distinguish again. That branch stays consistent with the
    observations and the constraints (with θ3 near π/2 and link 2 about 9 px too short,
    link 2 sliding along its own unobservable direction), so the single EKF has no reason
    to come back: it is lost from frame ~16-21 on (the thesis: from frame 20). The
    multi-hypothesis EKF generates the mirrored estimate while the prediction is near
    parallel (eq. 4.31) and keeps the true branch to the end; the wrong branch is mostly
    kept too, as a lower-ranked hypothesis (the last motion of link 1 makes it less likely).
    Unlike fig. 4.13 the constraints do not drop it: measured, whenever the motion makes
    the wrong branch violate the constraints (e.g. link 1 lowered by 0.5 rad instead of
    0.2), the truncation pulls the single EKF back across the parallel pose as well, and it
    recovers.

    Lengths r = (60, 45, 50) px. Initial estimate (table 4.1): angles truth ± 0.2 rad
    (random signs), variance 0.2 rad²; lengths truth ± 10 px, r3 too long (fig. 4.3),
    variance 400 px²; velocities 0 ± 0.05 rad/frame (the object starts at rest).
    Observation noise variance 5 px².

    Motion model (the EKF's modelling choice): constant velocity with white acceleration
    noise of 0.01 rad/frame² per joint, the scale of the accelerations of these eased
    motions (peak 0.009 rad/frame² on the approach, 0.03 on the swing back): an EKF tuned
    for smooth motion, as eq. 4.2-4.3 assume.

    Returns the sequence, the initial mean and standard deviation of the EKF (state with
    velocities), and the EKF problem (table 4.1 constraints, that motion model).
    """
    rng = np.random.default_rng(seed)
    model = _model()

    def eased(a, b, n):  # n frames from a towards b, cosine ease (b itself not included)
        s = 0.5 - 0.5 * np.cos(np.pi * np.arange(n) / n)
        return a + s[:, None] * (b - a)

    # key poses: approach end T (θ*_3 = π - 0.1, θ1 - θ2 = -0.5, θ3 - θ2 = -0.45), start S,
    # swing-back end F, link 1 lowered G
    th2 = (PI - 0.1 + 0.5 + 0.45) / 3.0
    T = np.array([th2 - 0.5, th2, th2 - 0.45]) + rng.uniform(-0.02, 0.02, 3)
    S = T - np.array([0.0, 0.5, 0.5])
    F = T + np.array([0.55, -0.55, -0.55])
    G = F + np.array([-0.2, 0.0, 0.0])
    theta = np.vstack(
        [
            np.tile(S, (4, 1)),
            eased(S, T, 12),
            np.tile(T, (2, 1)),
            eased(T, F, 10),
            np.tile(F, (3, 1)),
            eased(F, G, 12),
            np.tile(G, (13, 1)),
        ]
    )
    r = np.array([60.0, 45.0, 50.0])
    seq = make_sequence(model, theta, r, noise="gauss", std=math.sqrt(EKF_OBSERVATION_VAR), rng=rng)
    lay = model.layout(True)
    mean = seq.state(0, True)
    mean[lay.theta] += 0.2 * rng.choice([-1.0, 1.0], 3)
    mean[lay.r] += 10.0 * np.array([rng.choice([-1.0, 1.0]), rng.choice([-1.0, 1.0]), 1.0])
    std = np.zeros(lay.size)
    std[lay.theta] = math.sqrt(0.2)
    std[lay.dtheta] = 0.05
    std[lay.r] = 20.0
    return seq, mean, std, ekf_problem(TABLE_41_RULES, acceleration_std=0.01)


def _ekf_metrics(track: EKFTrack, truth: NDArray) -> dict:
    names = track.names
    held = track.held(truth, track.problem.layout.theta_star_rows()[1])
    mean, std = track.best()
    lay = track.problem.layout
    errors = {
        n: float(abs(mean[-1, names.index(n)] - truth[-1, names.index(n)]))
        for n in [*names[lay.theta], *names[lay.r]]
    }
    return {
        "lost_frame": lost_frame(held, track.frames),
        "held_fraction": float(np.mean(held)),
        "max_hypotheses": int(track.counts().max()),
        "final_abs_error": errors,
    }


def _run_ekf_experiment(
    seed: int, out: Path | None, config: ekf.EKFConfig, stem: str, title: str
) -> dict:
    seq, mean, std, problem = _ekf_sequence(seed)
    t0 = time.perf_counter()
    track = run_ekf(problem, mean, std, seq.points, config=config, progress=out is not None)
    elapsed = time.perf_counter() - t0
    truth = _truth_states(seq, True)
    metrics = _ekf_metrics(track, truth) | {
        "frames": len(track.frames),
        "seconds_per_frame": elapsed / len(track.frames),
    }
    if out is not None:
        _plot_ekf(track, truth, out, stem, title)
    return metrics


def run_ekf_truncation(seed: int, out: Path | None) -> dict:
    """Single EKF with constraint truncation loses link 3 (fig. 4.4-4.5)."""
    return _run_ekf_experiment(
        seed,
        out,
        ekf.EKFConfig(beam=1, mirror=False),
        "ekf_truncation",
        "single EKF with truncation",
    )


def run_ekf_multi(seed: int, out: Path | None) -> dict:
    """Several EKF hypotheses from mirrored linearisations keep the track (fig. 4.10-4.14)."""
    return _run_ekf_experiment(
        seed, out, ekf.EKFConfig(beam=4, mirror=True), "ekf_multi", "EKF with mirrored hypotheses"
    )


# ------------------------------------------------------------------ static (fig. 4.15 / 5.7)
def run_static(seed: int, out: Path | None) -> dict:
    """An object at rest for 100 frames: the EKF gains false confidence, the ellipsoid does not."""
    rng = np.random.default_rng(seed)
    model = _model()
    pose = np.array([0.7, 0.7, 0.7]) + rng.uniform(-0.05, 0.05, 3)
    theta = np.tile(pose, (100, 1))
    r = np.array([70.0, 60.0, 50.0])
    # EKF: Gaussian noise of variance 5 px², length r3 initially over-estimated by 10 px
    seq_g = make_sequence(
        model, theta, r, noise="gauss", std=math.sqrt(EKF_OBSERVATION_VAR), rng=rng
    )
    lay = model.layout(True)
    mean = seq_g.state(0, True)
    mean[lay.theta] += 0.1 * rng.choice([-1.0, 1.0], 3)
    mean[lay.r] += np.array([5.0, -5.0, 10.0])
    std = np.zeros(lay.size)
    std[lay.theta] = math.sqrt(0.2)
    std[lay.dtheta] = 0.02
    std[lay.r] = 20.0
    # table 4.1 setting, with the usual constant-velocity model (the EKF does not know the
    # object is at rest)
    track = run_ekf(
        ekf_problem(TABLE_41_RULES, acceleration_std=0.03),
        mean,
        std,
        seq_g.points,
        config=ekf.EKFConfig(beam=1, mirror=False),
        progress=out is not None,
    )
    m, s = track.best()
    i = lay.r.start + 2
    truth_g = _truth_states(seq_g, True)
    # ellipsoid: bounded noise of ±3 px, table 5.1 initial ranges
    seq_u = make_sequence(model, theta, r, bound=OBSERVATION_BOUND, rng=rng)
    lo, hi = _initial_box(seq_u, 0.1, 20.0, rng)
    problem = ellipsoid_problem()
    strack = run_setmember(
        problem, lo, hi, seq_u.points, config=ESTIMATOR, progress=out is not None
    )
    slo, shi = strack.bounds()
    j = problem.layout.r.start + 2
    truth_u = _truth_states(seq_u)
    metrics = {
        "frames": 100,
        "ekf_std_ratio": float(s[99, i] / s[4, i]),
        "ekf_bias_sigmas": float(abs(m[99, i] - r[2]) / s[99, i]),
        "ekf_r3_frame5": [float(m[4, i]), float(s[4, i])],
        "ekf_r3_frame100": [float(m[99, i]), float(s[99, i])],
        "ellipsoid_width_ratio": float((shi[99, j] - slo[99, j]) / (shi[4, j] - slo[4, j])),
        "ellipsoid_r3_frame5": [float(slo[4, j]), float(shi[4, j])],
        "ellipsoid_r3_frame100": [float(slo[99, j]), float(shi[99, j])],
        "ellipsoid_containment": float(np.mean(strack.contains(truth_u))),
        "keys": "frame5 and frame100 are the 5th and the 100th frame (0-based 4 and 99), as "
        "in the thesis' figures; ekf_r3_*: [mean, std] of r3, ellipsoid_r3_*: [lower, upper] "
        "of r3, px",
    }
    if out is not None:
        _plot_ekf(track, truth_g, out, "static_ekf", "EKF, object at rest (fig. 4.15)")
        _plot_ellipsoid(
            strack, truth_u, out, "static_ellipsoid", "ellipsoid, object at rest (fig. 5.7)"
        )
    return metrics


# --------------------------------------------------------------------------- ellipsoid (ch. 5)
def _varied_motion(rng, frames: int, rules=TABLE_51_RULES, theta1=(-1.6, 2.6)) -> NDArray:
    """Varied motion within the table-5.1 constraints (θ1 is unconstrained there).

    First 40 frames at rest with every link nearly parallel to the image (the
    lengths show in the image); then key poses, nearly all at vertices of the
    constraint set (joints at their limits and at the limit of |θ2 - θ3|), each
    held 20-40 frames, joined at up to 0.099 rad per frame; links pass parallel
    to the image on the way.
    """
    phi, b = _angle_rows(rules)
    ranges = [list(theta1), [0.0, PI / 2], [0.0, PI / 2]]
    rest = np.array([0.05, 0.03, 0.03])
    moving = keyframe_motion(
        frames - 40,
        ranges,
        phi,
        b,
        max_step=0.099,
        limit_prob=0.95,
        hold=(20, 40),
        start=rest,
        rng=rng,
    )
    return np.vstack([np.tile(rest, (40, 1)), moving])


def run_ellipsoid(
    seed: int,
    out: Path | None,
    frames: int = ELLIPSOID_FRAMES,
    config: SetMemberConfig | None = None,
) -> dict:
    """Table 5.1, fig. 5.11-5.17: ranges contain the truth and shrink.

    ``frames`` (default 800) and ``config`` (the estimator's settings, default
    :data:`ESTIMATOR`) are for studies of the method; the experiment runs with the defaults.
    """
    rng = np.random.default_rng(seed)
    model = _model()
    r = np.array([70.0, 60.0, 50.0])
    theta = _varied_motion(rng, frames)
    seq = make_sequence(model, theta, r, bound=OBSERVATION_BOUND, rng=rng)
    lo, hi = _initial_box(seq, 0.1, 20.0, rng)
    problem = ellipsoid_problem()
    t0 = time.perf_counter()
    config = ESTIMATOR if config is None else config
    track = run_setmember(problem, lo, hi, seq.points, config=config, progress=out is not None)
    elapsed = time.perf_counter() - t0
    truth = _truth_states(seq)
    metrics = {"frames": len(theta), "truth": {"r1": 70.0, "r2": 60.0, "r3": 50.0}}
    metrics |= _ellipsoid_summary(track, truth, problem.layout)
    metrics["seconds_per_frame"] = elapsed / len(theta)
    if out is not None:
        _plot_ellipsoid(track, truth, out, "ellipsoid_ranges", "guided ellipsoids (table 5.1)")
    return metrics


def run_multi_candidate(seed: int, out: Path | None) -> dict:
    """Fig. 5.18: depth-flip ambiguity splits the region; |θ2 - θ3| <= π/6 prunes the wrong ones."""
    rng = np.random.default_rng(seed)
    model = _model()
    r = np.array([70.0, 60.0, 50.0])
    # 40 frames at rest with the links nearly parallel to the image (the lengths show), then
    # link 3 swings through the parallel pose θ*_3 = π: its mirror stays consistent with
    # every constraint while θ2 ≈ θ3; then link 2 bends further (θ*_2 -> 2.55) and the
    # mirror would need θ3 < 0 and |θ2 - θ3| > π/6: it is ruled out
    jitter = rng.uniform(-0.03, 0.03, 3)
    rest = np.array([0.05, 0.03, 0.03])
    a = np.array([1.1, 1.0, 0.7]) + jitter
    b = np.array([1.1, 1.0, 1.5]) + jitter * np.array([1.0, 1.0, 0.0])
    c = np.array([1.0, 1.55, 1.5]) + jitter * np.array([1.0, 0.0, 0.0])
    theta = np.vstack(
        [
            np.tile(rest, (40, 1)),
            rotation_motion(rest, a, 16)[1:],
            rotation_motion(a, b, 15),
            np.tile(b, (8, 1)),
            rotation_motion(b, c, 10),
            np.tile(c, (12, 1)),
        ]
    )
    seq = make_sequence(model, theta, r, bound=OBSERVATION_BOUND, rng=rng)
    lo, hi = _initial_box(seq, 0.1, 20.0, rng)
    problem = ellipsoid_problem()
    track = run_setmember(problem, lo, hi, seq.points, config=ESTIMATOR, progress=out is not None)
    truth = _truth_states(seq)
    metrics = {"frames": len(theta)} | _ellipsoid_summary(track, truth, problem.layout)
    metrics["regions_per_frame"] = [int(c) for c in track.counts()]
    if out is not None:
        _plot_ellipsoid(track, truth, out, "multi_candidate", "several ellipsoids (fig. 5.18)")
    return metrics


def run_sizes(seed: int, out: Path | None) -> dict:
    """Tables 5.2-5.3, fig. 5.19-5.22: two objects of different size, same constraints and
    initial ranges, converge to their own lengths."""
    rng = np.random.default_rng(seed)
    model = _model()
    theta = _varied_motion(rng, ELLIPSOID_FRAMES)
    problem = ellipsoid_problem()
    lay = problem.layout
    lo = np.zeros(lay.size)
    hi = np.zeros(lay.size)
    lo[lay.theta], hi[lay.theta] = theta[0] - 0.1, theta[0] + 0.1  # table 5.3 is θ ± 0.1
    lo[lay.r], hi[lay.r] = [60.0, 50.0, 40.0], [80.0, 70.0, 60.0]
    objects = {}
    for name, r in (("object1", [65.0, 55.0, 45.0]), ("object2", [75.0, 65.0, 55.0])):
        seq = make_sequence(model, theta, r, bound=OBSERVATION_BOUND, rng=rng)
        track = run_setmember(
            problem, lo, hi, seq.points, config=ESTIMATOR, progress=out is not None
        )
        truth = _truth_states(seq)
        summary = _ellipsoid_summary(track, truth, lay)
        summary["truth"] = dict(zip(("r1", "r2", "r3"), r, strict=True))
        summary["final_bounds_contain_truth"] = all(
            summary["final_bounds"][k][0] <= v <= summary["final_bounds"][k][1]
            for k, v in summary["truth"].items()
        )
        objects[name] = summary
        if out is not None:
            _plot_ellipsoid(track, truth, out, f"sizes_{name}", f"{name}: r = {list(r)} px")
    b1, b2 = objects["object1"]["final_bounds"]["r1"], objects["object2"]["final_bounds"]["r1"]
    return {
        "frames": len(theta),
        "objects": objects,
        "r1_intervals_overlap": bool(b1[1] >= b2[0] and b2[1] >= b1[0]),
    }


def run_ekf_vs_ellipsoid(seed: int, out: Path | None) -> dict:
    """Fig. 5.23-5.26 (sec. 5.7.4): 90 frames of small vibration, then the link rotates
    through the pose parallel to the image; the EKF, over-confident in a too-long r3, never
    generates the mirrored hypothesis and follows the wrong depth branch.

    Table 5.1 constraints for both estimators; r = (65, 55, 41) px, r3 near the lower end
    of its range 40 <= r3 <= 60. Motion (every frame inside table 5.1, at most 0.1 rad per
    frame and joint):

    * frames 0-89: link 3 about perpendicular to the image (θ*_3 ≈ 1.6), every joint
      vibrating by ±0.02 rad: r3 is not observable there (∂u/∂r3 = cos θ*_3 ≈ 0), and the
      EKF's variance of r3 shrinks all the same (sec. 4.8.1, fig. 4.15) around a value
      that the truncation by 40 <= r3 <= 60 keeps near the middle of that range, 10-12 px
      too long;
    * frames 90-98: link 1 rises by 0.89 rad (θ*_3 -> π - 0.65);
    * frames 99-110: link 1 falls back 0.95 rad while links 2 and 3 bend by 0.95 rad each
      (link 2 keeps its direction): link 3 alone turns through the parallel pose at about
      frame 107 to θ*_3 = π + 0.3, and rests there.

    The EKF (same constraints, initial angles truth ± 0.1 rad with variance 0.2 rad², r3
    15 px too long with variance 400 px², 5 px² observation noise, the beam and mirrors of
    sec. 4.6, white acceleration noise 0.01 rad/frame²: an EKF tuned for the smooth,
    small motion it sees for 90 frames) ends the vibration with r3 10-12 px too long
    and σ(r3) ≈ 2 px. When link 3 nears the parallel pose the observation |u3 - u2| <= r3
    is explained with the too-long r3 by a link still deep in depth (fig. 4.17): the
    prediction never gets near parallel (measured on seeds 1-11: |sin θ*_3| >= 0.42 at
    every prediction, the threshold of eq. 4.31 is 0.3), no mirrored estimate is
    generated, and the estimate bends back on the wrong depth branch, which stays
    consistent with the constraints to the end. The ellipsoids keep the range of r3 and
    the truth inside.
    """
    rng = np.random.default_rng(seed)
    model = _model()
    r = np.array([65.0, 55.0, 41.0])
    base = np.array([0.85, 0.25, 0.5]) + rng.uniform(-0.03, 0.03, 3)
    t = np.arange(90)
    vib = base + 0.02 * np.sin(2 * PI * t[:, None] / rng.uniform(7, 11, 3) + rng.uniform(0, 6, 3))
    rise = vib[-1] + np.array([0.89, 0.0, 0.0])
    turn_to = rise + np.array([-0.95, 0.95, 0.95])
    theta = np.vstack(
        [
            vib,
            rotation_motion(vib[-1], rise, 10)[1:],
            rotation_motion(rise, turn_to, 13)[1:],
            np.tile(turn_to, (20, 1)),
        ]
    )
    seq_g = make_sequence(
        model, theta, r, noise="gauss", std=math.sqrt(EKF_OBSERVATION_VAR), rng=rng
    )
    lay = model.layout(True)
    mean = seq_g.state(0, True)
    mean[lay.theta] += 0.1 * rng.choice([-1.0, 1.0], 3)
    mean[lay.r] += np.array([0.0, 0.0, 15.0])  # the initial r3 is too long (table 5.1: ± 20)
    std = np.zeros(lay.size)
    std[lay.theta] = math.sqrt(0.2)
    std[lay.dtheta] = 0.02
    std[lay.r] = 20.0
    # motion model: white acceleration noise 0.01 rad/frame² per joint (the modelling choice
    # of the EKF experiments, the scale of the accelerations of the 90-frame vibration)
    eproblem = ekf_problem(TABLE_51_RULES, acceleration_std=0.01)
    etrack = run_ekf(
        eproblem,
        mean,
        std,
        seq_g.points,
        config=ekf.EKFConfig(beam=4, mirror=True),
        progress=out is not None,
    )
    etruth = _truth_states(seq_g, True)
    eheld = etrack.held(etruth, lay.theta_star_rows()[1])
    r3 = lay.r.start + 2
    end_of_vibration = etrack.hypotheses[89][0].gaussian
    seq_u = make_sequence(model, theta, r, bound=OBSERVATION_BOUND, rng=rng)
    lo, hi = _initial_box(seq_u, 0.1, 20.0, rng)
    problem = ellipsoid_problem()
    strack = run_setmember(
        problem, lo, hi, seq_u.points, config=ESTIMATOR, progress=out is not None
    )
    struth = _truth_states(seq_u)
    summary = _ellipsoid_summary(strack, struth, problem.layout)
    metrics = {
        "frames": len(theta),
        "ekf_lost_frame": lost_frame(eheld, etrack.frames),
        "ekf_max_hypotheses": int(etrack.counts().max()),
        "ekf_r3_frame90": [
            float(end_of_vibration.mean[r3]),
            float(math.sqrt(end_of_vibration.cov[r3, r3])),
        ],
        "parallel_frame": int(np.argmax(theta.sum(axis=1) > PI)),
        "ellipsoid_containment": summary["containment"],
        "ellipsoid_max_regions": summary["max_regions"],
        "ellipsoid_final_bounds": summary["final_bounds"],
    }
    if out is not None:
        _plot_ekf(etrack, etruth, out, "ekf_vs_ellipsoid_ekf", "EKF (fig. 5.25a, 5.26a)")
        _plot_ellipsoid(
            strack, struth, out, "ekf_vs_ellipsoid_ellipsoid", "ellipsoid (fig. 5.25b, 5.26b)"
        )
    return metrics


EXPERIMENTS: dict[str, Experiment] = {
    e.name: e
    for e in (
        Experiment(
            "ekf-truncation",
            "table 4.1, fig. 4.4-4.5: the single EKF loses link 3",
            run_ekf_truncation,
            1,
        ),
        Experiment(
            "ekf-multi", "fig. 4.10-4.14: mirrored EKF hypotheses keep the track", run_ekf_multi, 1
        ),
        Experiment(
            "static", "fig. 4.15 vs 5.7: object at rest, EKF false confidence", run_static, 1
        ),
        Experiment(
            "ellipsoid",
            "table 5.1, fig. 5.11-5.17: guided ellipsoids on varied motion",
            run_ellipsoid,
            1,
        ),
        Experiment(
            "multi-candidate",
            "fig. 5.18: depth-flip hypotheses split and are pruned",
            run_multi_candidate,
            1,
        ),
        Experiment(
            "sizes", "tables 5.2-5.3, fig. 5.19-5.22: two objects of different size", run_sizes, 1
        ),
        Experiment(
            "ekf-vs-ellipsoid",
            "fig. 5.23-5.26: EKF lost after vibration, ellipsoid not",
            run_ekf_vs_ellipsoid,
            1,
        ),
    )
}


def run_experiment(name: str, seed: int | None = None, out: Path | None = None) -> dict:
    """Run a registered experiment; ValueError naming the known ones for an unknown name."""
    if name not in EXPERIMENTS:
        raise ValueError(f"unknown experiment {name!r}; known: {', '.join(EXPERIMENTS)}")
    exp = EXPERIMENTS[name]
    seed = exp.default_seed if seed is None else seed
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    metrics = exp.run(seed, out)
    return {"experiment": name, "seed": seed} | metrics
