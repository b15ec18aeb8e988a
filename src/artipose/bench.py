"""Frames per second of the stage-2 estimators on one CPU core: ``python -m artipose.bench``.

Workloads (the thesis' 2-D three-link object, root fixed, 1-D observation of every joint
and the tip; the thesis' table 5.1):

* ``ellipsoid-one-region``: guided ellipsoids (table 5.1, ±3 px bounded noise, sampling
  compensation of sec. 5.2 on) on a motion whose links never come near the pose parallel to
  the image (``θ*_i`` in ``[0.8, 2.2]`` rad), so that the region does not split;
* ``ellipsoid-multi-region``: the same estimator on a varied motion through the joint
  limits with links passing parallel to the image (depth flips: several regions);
* ``ekf-beam1``: the single EKF with truncation (table 4.1, Gaussian noise of 5 px²);
* ``ekf-beam4-mirror``: the EKF with mirrored hypotheses, beam 4 (sec. 4.6).

Each workload is run once to warm up (not timed), then ``--repeat`` times; the best time
(``time.perf_counter``) gives frames per second. Targets (printed, not enforced):
ellipsoid >= 300 frames/s, EKF >= 5,000 frames/s.

Stage 1 (``--only track``, not run by default): the rough hand tracker
(:class:`artipose.rough.RoughTracker`) on the four simulated scenarios of
:mod:`artipose.handsim` (seed 0, 320 x 240, the first ``--track-frames`` frames, simulated in
memory and not timed), at beam 5 and beam 1 (``--track-beams``); per scenario and beam it
prints the tracker's own seconds per frame (mean and max of ``FrameResult.seconds``), the
wall time per frame, the candidates scored per frame and the frame statuses. One untimed
tracker step on the first frame warms up first. ``--only track ekf-beam1`` runs both
stages.

The combined system (``--only run``, not run by default): ``artipose run``'s two stages
(:class:`artipose.rough.RoughTracker`, then :func:`artipose.handrefine.refine_hand` with
the packaged hand constraints) on the same scenarios and frames at beam 5; it prints
seconds per frame of stage 1, of stage 2 and of both (file writing and figures are not
timed).

Run as a script (``python -m artipose.bench``), the BLAS/OpenMP thread pools are limited to
one thread (``OMP_NUM_THREADS=OPENBLAS_NUM_THREADS=MKL_NUM_THREADS=1``) before NumPy is
imported, and the process is pinned to one CPU where the OS allows it; the output says
what was done. ``--json PATH`` also writes the numbers as JSON.
"""

from __future__ import annotations

import os
import sys

_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
_NUMPY_PRELOADED = "numpy" in sys.modules
if __name__ == "__main__" and not _NUMPY_PRELOADED:
    for _var in _THREAD_VARS:
        os.environ[_var] = "1"

import argparse  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable, Sequence  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

from . import ekf, kernels  # noqa: E402
from .chain import ChainModel  # noqa: E402
from .constraints import parse_rules  # noqa: E402
from .experiments import TABLE_41_RULES, TABLE_51_RULES  # noqa: E402
from .output import write_json  # noqa: E402
from .refine import run_ekf, run_setmember  # noqa: E402
from .setmember import ChainProblem, SetMemberConfig  # noqa: E402
from .sim import keyframe_motion, make_sequence  # noqa: E402

__all__ = ["BenchResult", "TrackBenchResult", "run_benchmarks", "run_track_benchmarks", "main"]

ELLIPSOID_TARGET = 300.0  # frames/s
EKF_TARGET = 5000.0  # frames/s
SEED = 20240601

LENGTHS = (70.0, 60.0, 50.0)  # px
BOUND = 3.0  # px, table 5.1
EKF_STD = math.sqrt(5.0)  # px, table 4.1


@dataclass(frozen=True)
class BenchResult:
    """Timing of one workload.

    Attributes
    ----------
    name : str
    frames : int
        Frames per timed run.
    seconds : list of float
        Wall time of every timed run (warm-up excluded), s.
    target : float
        Target frames per second (0: none).
    counts : dict
        ``max`` and ``mean`` regions (ellipsoid) or hypotheses (EKF) per frame.
    """

    name: str
    frames: int
    seconds: list[float]
    target: float
    counts: dict[str, float] = field(default_factory=dict)

    @property
    def best(self) -> float:
        return min(self.seconds)

    @property
    def frames_per_second(self) -> float:
        return self.frames / self.best

    def to_json(self) -> dict:
        return {
            "name": self.name,
            "frames": self.frames,
            "frames_per_second": self.frames_per_second,
            "best_seconds": self.best,
            "seconds": list(self.seconds),
            "target_frames_per_second": self.target,
            "meets_target": self.frames_per_second >= self.target,
            "counts": dict(self.counts),
        }


def _angle_rows(rules: Sequence[str]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The angle-only rules as rows over (θ1, θ2, θ3), for generating motions."""
    angle = [r for r in rules if "r" not in r.replace("theta", "")]
    c = parse_rules(angle, ("theta1", "theta2", "theta3"))
    return c.phi, c.b


def _one_region_motion(frames: int, rng: np.random.Generator) -> NDArray[np.float64]:
    """Table-5.1 motion with every cumulative angle θ*_i in [0.8, 2.2] rad: no link comes near
    the pose parallel to the image (θ* = 0 or π), so that the mirrored branch (θ* -> -θ*, the
    same image) stays far outside the region and it does not split."""
    phi, b = _angle_rows(TABLE_51_RULES)
    ranges = [[0.8, 1.2], [0.0, 0.5], [0.0, 0.5]]
    return keyframe_motion(
        frames, ranges, phi, b, max_step=0.099, limit_prob=0.8, hold=(5, 20),
        start=[1.0, 0.25, 0.25], rng=rng,
    )  # fmt: skip


def _varied_motion(
    frames: int, rng: np.random.Generator, rules: Sequence[str] = TABLE_51_RULES,
    theta1: tuple[float, float] = (-1.6, 2.6),
) -> NDArray[np.float64]:  # fmt: skip
    """Varied motion through the joint limits; links pass parallel to the image (θ* = 0 or π)."""
    phi, b = _angle_rows(rules)
    ranges = [list(theta1), [0.0, math.pi / 2], [0.0, math.pi / 2]]
    return keyframe_motion(
        frames, ranges, phi, b, max_step=0.099, limit_prob=0.95, hold=(3, 15),
        start=[0.05, 0.03, 0.03], rng=rng,
    )  # fmt: skip


def _ellipsoid_workload(
    frames: int, motion: Callable, rng: np.random.Generator, chain_cut: bool = False,
    kernel: str = "auto",
):  # fmt: skip
    model = ChainModel(3, "2d", "fixed")
    lay = model.layout(False)
    cons = parse_rules(TABLE_51_RULES, lay.names)
    problem = ChainProblem(model, cons.phi, cons.b, BOUND, 0.1)
    theta = motion(frames, rng)
    seq = make_sequence(model, theta, LENGTHS, bound=BOUND * 0.999, rng=rng)
    x0 = seq.state(0)
    hw = np.zeros(lay.size)
    hw[lay.theta], hw[lay.r] = 0.1, 20.0
    shift = rng.uniform(-0.5, 0.5, lay.size) * hw
    config = SetMemberConfig(compensate=True, chain_cut=chain_cut, kernel=kernel)

    def run(n: int):
        track = run_setmember(problem, x0 - hw + shift, x0 + hw + shift, seq.points[:n],
                              config=config)  # fmt: skip
        return track.counts()

    return run


def _ekf_workload(frames: int, config: ekf.EKFConfig, rng: np.random.Generator):
    model = ChainModel(3, "2d", "fixed")
    lay = model.layout(True)
    cons = parse_rules(TABLE_41_RULES, lay.names)
    problem = ekf.EKFProblem(model, cons.phi, cons.b, EKF_STD, 0.03)
    theta = _varied_motion(frames, rng, TABLE_41_RULES, theta1=(0.0, 3 * math.pi / 4))
    seq = make_sequence(model, theta, LENGTHS, noise="gauss", std=EKF_STD, rng=rng)
    mean = seq.state(0, True)
    mean[lay.theta] += rng.uniform(-0.2, 0.2, 3)
    mean[lay.r] += rng.uniform(-10.0, 10.0, 3)
    std = np.zeros(lay.size)
    std[lay.theta], std[lay.dtheta], std[lay.r] = math.sqrt(0.2), 0.05, 20.0

    def run(n: int):
        return run_ekf(problem, mean, std, seq.points[:n], config=config).counts()

    return run


def _time(name: str, run: Callable, frames: int, repeat: int, target: float) -> BenchResult:
    run(min(frames, 100))  # warm-up (caches, first-call costs): not timed
    seconds = []
    counts = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        counts = run(frames)
        seconds.append(time.perf_counter() - t0)
    c = {"max": int(np.max(counts)), "mean": float(np.mean(counts))}
    return BenchResult(name, frames, seconds, target, c)


def _workloads(frames: int, rng: np.random.Generator, kernel: str) -> dict:
    """The stage-2 workloads: name -> (a function that runs it once and returns its
    per-frame counts, the target frames per second or 0 for none)."""
    return {
        "ellipsoid-one-region": (
            lambda: _ellipsoid_workload(frames, _one_region_motion, rng, kernel=kernel),
            ELLIPSOID_TARGET,
        ),
        "ellipsoid-multi-region": (
            lambda: _ellipsoid_workload(frames, _varied_motion, rng, kernel=kernel),
            ELLIPSOID_TARGET,
        ),
        # the experiments' setting: the whole-chain cut on (no target: it buys accuracy)
        "ellipsoid-cut-one-region": (
            lambda: _ellipsoid_workload(
                frames, _one_region_motion, rng, chain_cut=True, kernel=kernel
            ),
            0.0,
        ),
        "ellipsoid-cut-multi-region": (
            lambda: _ellipsoid_workload(frames, _varied_motion, rng, chain_cut=True, kernel=kernel),
            0.0,
        ),
        "ekf-beam1": (
            lambda: _ekf_workload(frames, ekf.EKFConfig(beam=1, mirror=False), rng),
            EKF_TARGET,
        ),
        "ekf-beam4-mirror": (
            lambda: _ekf_workload(frames, ekf.EKFConfig(beam=4, mirror=True), rng),
            EKF_TARGET,
        ),
    }


def run_benchmarks(
    frames: int = 500,
    repeat: int = 3,
    *,
    only: Sequence[str] | None = None,
    kernel: str = "auto",
) -> list[BenchResult]:
    """Time every workload (or those named in ``only``) over ``frames`` frames, best of
    ``repeat`` runs after one warm-up run. ``kernel`` is the ellipsoid estimator's
    ``SetMemberConfig.kernel`` ("numpy": the reference path)."""
    if frames < 2 or repeat < 1:
        raise ValueError(f"expected frames >= 2 and repeat >= 1, got {frames} and {repeat}")
    kernels.resolve(kernel)
    rng = np.random.default_rng(SEED)
    workloads = _workloads(frames, rng, kernel)
    names = list(workloads) if only is None else list(only)
    unknown = [n for n in names if n not in workloads]
    if unknown:
        raise ValueError(f"unknown workload(s) {unknown}; known: {', '.join(workloads)}")
    results = []
    for name in names:
        _note(name)
        build, target = workloads[name]
        results.append(_time(name, build(), frames, repeat, target))
    return results


def _note(what: str) -> None:
    """Progress on stderr, one line per workload, outside the timed code."""
    print(f"bench: {what} ...", file=sys.stderr, flush=True)


# ----------------------------------------------------------------------------- stage 1

TRACK_SECTION = "track"  # the --only name of the stage-1 section
TRACK_FRAMES = 20  # default frames per scenario (keeps the section near 2-3 minutes)
TRACK_BEAMS = (5, 1)
TRACK_SEED = 0


@dataclass(frozen=True)
class TrackBenchResult:
    """Timing of the rough tracker on one scenario at one beam.

    ``seconds``: ``FrameResult.seconds`` of every frame (the tracker's own timing);
    ``wall``: wall time of the whole run (s); ``candidates``: candidates scored per frame;
    ``statuses``: frame count per status.
    """

    scenario: str
    beam: int
    seconds: list[float]
    wall: float
    candidates: list[int]
    statuses: dict[str, int]

    @property
    def frames(self) -> int:
        return len(self.seconds)

    def to_json(self) -> dict:
        return {
            "scenario": self.scenario,
            "beam": self.beam,
            "frames": self.frames,
            "seconds_per_frame_mean": float(np.mean(self.seconds)),
            "seconds_per_frame_max": float(np.max(self.seconds)),
            "wall_seconds": self.wall,
            "wall_seconds_per_frame": self.wall / self.frames,
            "candidates_per_frame_mean": float(np.mean(self.candidates)),
            "statuses": dict(self.statuses),
            "seconds": list(self.seconds),
        }


def run_track_benchmarks(
    frames: int | None = TRACK_FRAMES,
    beams: Sequence[int] = TRACK_BEAMS,
    scenarios: Sequence[str] | None = None,
) -> list[TrackBenchResult]:
    """Time the rough tracker on each scenario (seed 0, 320 x 240, the first ``frames``
    frames; None: the scenario's own length) at each beam."""
    from .handsim import DEFAULT_FRAMES, SCENARIOS, make_hand_sequence
    from .rough import RoughTracker, TrackConfig

    if frames is not None and frames < 1:
        raise ValueError(f"expected track frames >= 1, got {frames}")
    if not beams or any(b < 1 for b in beams):
        raise ValueError(f"expected beams >= 1, got {list(beams)}")
    names = list(SCENARIOS) if scenarios is None else list(scenarios)
    unknown = [n for n in names if n not in SCENARIOS]
    if unknown:
        raise ValueError(f"unknown scenario(s) {unknown}; known: {', '.join(SCENARIOS)}")
    seqs = {
        n: make_hand_sequence(n, TRACK_SEED, frames=DEFAULT_FRAMES[n] if frames is None else frames)
        for n in names
    }
    RoughTracker(TrackConfig(beam=1)).step(seqs[names[0]].masks[0])  # warm-up: not timed
    results = []
    for name in names:
        for beam in beams:
            _note(f"track {name}, beam {beam}")
            tracker = RoughTracker(TrackConfig(beam=beam))
            t0 = time.perf_counter()
            for mask in seqs[name].masks:
                tracker.step(mask)
            track = tracker.result()
            wall = time.perf_counter() - t0
            statuses: dict[str, int] = {}
            for fr in track.frames:
                statuses[fr.status] = statuses.get(fr.status, 0) + 1
            results.append(
                TrackBenchResult(
                    name,
                    beam,
                    [fr.seconds for fr in track.frames],
                    wall,
                    [fr.candidates for fr in track.frames],
                    statuses,
                )
            )
    return results


def _track_table(results: list[TrackBenchResult]) -> str:
    head = (
        f"{'scenario':<18} {'beam':>4} {'frames':>6} {'s/frame':>8} {'max s':>7} "
        f"{'wall/frame':>10} {'cand/frame':>10}  statuses"
    )
    lines = [head, "-" * len(head)]
    for r in results:
        st = ", ".join(f"{n} {k}" for k, n in r.statuses.items())
        lines.append(
            f"{r.scenario:<18} {r.beam:>4} {r.frames:>6} {np.mean(r.seconds):>8.3f} "
            f"{np.max(r.seconds):>7.2f} {r.wall / r.frames:>10.3f} "
            f"{np.mean(r.candidates):>10.0f}  {st}"
        )
    return "\n".join(lines)


# ----------------------------------------------------------------------------- both stages

RUN_SECTION = "run"  # the --only name of the combined system's section


@dataclass(frozen=True)
class RunBenchResult:
    """Timing of ``artipose run``'s two stages on one scenario (wall times, s)."""

    scenario: str
    frames: int
    stage1: float
    stage2: float

    def to_json(self) -> dict:
        return {
            "scenario": self.scenario,
            "frames": self.frames,
            "stage1_seconds_per_frame": self.stage1 / self.frames,
            "stage2_seconds_per_frame": self.stage2 / self.frames,
            "seconds_per_frame": (self.stage1 + self.stage2) / self.frames,
        }


def run_pipeline_benchmarks(
    frames: int | None = TRACK_FRAMES, scenarios: Sequence[str] | None = None, beam: int = 5
) -> list[RunBenchResult]:
    """Time stage 1 and stage 2 of ``artipose run`` on each scenario (seed 0, 320 x 240,
    the first ``frames`` frames; None: the scenario's own length), simulated in memory."""
    from .handrefine import refine_hand
    from .handsim import DEFAULT_FRAMES, SCENARIOS, make_hand_sequence
    from .rough import RoughTracker, TrackConfig
    from .skeletons import finger_rules

    names = list(SCENARIOS) if scenarios is None else list(scenarios)
    rules = finger_rules()
    seqs = {
        n: make_hand_sequence(n, TRACK_SEED, frames=DEFAULT_FRAMES[n] if frames is None else frames)
        for n in names
    }
    warm = RoughTracker(TrackConfig(beam=1))  # warm-up: not timed
    warm.step(seqs[names[0]].masks[0])
    refine_hand(warm.result(), rules)
    results = []
    for name in names:
        _note(f"run {name}")
        tracker = RoughTracker(TrackConfig(beam=beam))
        t0 = time.perf_counter()
        for mask in seqs[name].masks:
            tracker.step(mask)
        track = tracker.result()
        t1 = time.perf_counter()
        refine_hand(track, rules)
        t2 = time.perf_counter()
        results.append(RunBenchResult(name, len(seqs[name].masks), t1 - t0, t2 - t1))
    return results


def _run_table(results: list[RunBenchResult]) -> str:
    head = f"{'scenario':<18} {'frames':>6} {'stage 1 s/frame':>15} {'stage 2':>8} {'both':>8}"
    lines = [head, "-" * len(head)]
    for r in results:
        lines.append(
            f"{r.scenario:<18} {r.frames:>6} {r.stage1 / r.frames:>15.3f} "
            f"{r.stage2 / r.frames:>8.3f} {(r.stage1 + r.stage2) / r.frames:>8.3f}"
        )
    return "\n".join(lines)


def _pin_to_one_cpu() -> str:
    """Pin this process to one CPU where the OS allows it; say what was done."""
    if not hasattr(os, "sched_setaffinity"):
        return "not pinned (no sched_setaffinity on this OS)"
    try:
        cpu = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpu})
    except OSError as err:
        return f"not pinned ({err})"
    return f"pinned to CPU {cpu}"


def _kernel_note(kernel: str) -> str:
    """Which fusion kernels the ellipsoid workloads run, e.g. ``numba 0.68.1``."""
    if not kernels.resolve(kernel):
        return "numpy (reference path)" if kernels.AVAILABLE else "numpy (Numba not installed)"
    return f"numba {kernels.numba.__version__} (artipose.kernels)"


def _threads_note() -> str:
    values = ", ".join(f"{v}={os.environ.get(v, 'unset')}" for v in _THREAD_VARS)
    if __name__ == "__main__" and not _NUMPY_PRELOADED:
        return f"{values} (set before importing numpy)"
    return f"{values} (not set by the benchmark: numpy was imported first)"


def _table(results: list[BenchResult]) -> str:
    head = (
        f"{'workload':<26} {'frames/s':>10} {'target':>9}  {'status':<7} "
        f"{'best s':>8}  counts per frame (max / mean)"
    )
    lines = [head, "-" * len(head)]
    for r in results:
        what = "regions" if r.name.startswith("ellipsoid") else "hypotheses"
        ok = "ok" if r.frames_per_second >= r.target else "below"
        goal = ">= " + format(r.target, ",.0f")
        if r.target <= 0:
            ok, goal = "-", "none"
        lines.append(
            f"{r.name:<26} {r.frames_per_second:>10.1f} {goal:>9}  "
            f"{ok:<7} {r.best:>8.3f}  {what} {r.counts['max']} / {r.counts['mean']:.2f}"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m artipose.bench [--frames N] [--repeat R] [--json PATH] [--only NAME ...]``."""
    parser = argparse.ArgumentParser(
        prog="python -m artipose.bench",
        description="Frames per second of the stage-2 estimators on one CPU core.",
    )
    parser.add_argument("--frames", type=int, default=500, help="frames per run (default 500)")
    parser.add_argument(
        "--repeat", type=int, default=3, help="timed runs per workload; the best counts (3)"
    )
    parser.add_argument("--json", type=Path, metavar="PATH", help="also write the numbers here")
    parser.add_argument(
        "--only",
        nargs="+",
        metavar="NAME",
        help=f"run only these workloads; {TRACK_SECTION!r}: the stage-1 tracker section; "
        f"{RUN_SECTION!r}: both stages of artipose run",
    )
    parser.add_argument(
        "--track-frames",
        type=int,
        default=TRACK_FRAMES,
        metavar="N",
        help=f"stage 1: the first N frames of each scenario (default {TRACK_FRAMES}; "
        "0: each scenario's own length)",
    )
    parser.add_argument(
        "--track-beams",
        type=int,
        nargs="+",
        default=list(TRACK_BEAMS),
        metavar="B",
        help="stage 1: the beams timed (default 5 1)",
    )
    parser.add_argument("--no-pin", action="store_true", help="do not pin the process to one CPU")
    parser.add_argument(
        "--kernel",
        choices=kernels.KERNELS,
        default="auto",
        help="the ellipsoid estimator's fusion kernels: compiled (numba; auto picks it when "
        "Numba is installed) or the NumPy reference path",
    )
    args = parser.parse_args(argv)
    if args.frames < 2:
        parser.error(f"--frames must be at least 2, got {args.frames}")
    if args.repeat < 1:
        parser.error(f"--repeat must be at least 1, got {args.repeat}")
    if args.track_frames < 0:
        parser.error(f"--track-frames must be at least 0, got {args.track_frames}")
    if any(b < 1 for b in args.track_beams):
        parser.error(f"--track-beams must be at least 1, got {args.track_beams}")
    only = args.only
    known = [*_workloads(2, np.random.default_rng(SEED), "numpy"), TRACK_SECTION, RUN_SECTION]
    unknown = [n for n in only or () if n not in known]
    if unknown:
        parser.error(f"unknown workload(s) {', '.join(unknown)}; known: {', '.join(known)}")
    with_track = only is not None and TRACK_SECTION in only
    with_run = only is not None and RUN_SECTION in only
    stage2 = None if only is None else [n for n in only if n not in (TRACK_SECTION, RUN_SECTION)]
    pin = "not pinned (--no-pin)" if args.no_pin else _pin_to_one_cpu()
    threads = _threads_note()
    try:
        results = (
            run_benchmarks(args.frames, args.repeat, only=stage2, kernel=args.kernel)
            if stage2 != []
            else []
        )
    except ValueError as err:
        parser.error(str(err))
    track_results: list[TrackBenchResult] = []
    if with_track:
        track_results = run_track_benchmarks(args.track_frames or None, args.track_beams)
    run_results: list[RunBenchResult] = []
    if with_run:
        run_results = run_pipeline_benchmarks(args.track_frames or None)
    if results:
        print("artipose stage-2 benchmark, one core")
        print(f"  threads: {threads}")
        print(f"  cpu: {pin}")
        print(
            f"  python {platform.python_version()}, numpy {np.__version__}; "
            f"{args.frames} frames per run, best of {args.repeat} (warm-up run excluded)"
        )
        print(f"  ellipsoid kernels: {_kernel_note(args.kernel)}")
        print(f"  targets: ellipsoid >= {ELLIPSOID_TARGET:.0f} frames/s, EKF >= {EKF_TARGET:,.0f}")
        print()
        print(_table(results))
    if track_results:
        if results:
            print()
        frames_note = (
            f"the first {args.track_frames} frames"
            if args.track_frames
            else "each scenario's own length"
        )
        print("artipose stage-1 benchmark (rough hand tracker), one core")
        print(f"  threads: {threads}")
        print(f"  cpu: {pin}")
        print(
            f"  python {platform.python_version()}, numpy {np.__version__}; simulated "
            f"scenarios, seed {TRACK_SEED}, 320x240, {frames_note}; one run each "
            "(warm-up step excluded)"
        )
        print()
        print(_track_table(track_results))
    if run_results:
        if results or track_results:
            print()
        frames_note = (
            f"the first {args.track_frames} frames"
            if args.track_frames
            else "each scenario's own length"
        )
        print("artipose run benchmark (stage 1 + stage 2, beam 5), one core")
        print(f"  threads: {threads}")
        print(f"  cpu: {pin}")
        print(
            f"  simulated scenarios, seed {TRACK_SEED}, 320x240, {frames_note}; one run each "
            "(warm-up excluded); target <= 0.3 s per frame for both stages"
        )
        print()
        print(_run_table(run_results))
    if args.json is not None:
        payload = {
            "frames": args.frames,
            "repeat": args.repeat,
            "threads": {v: os.environ.get(v) for v in _THREAD_VARS},
            "threads_limited_before_numpy": __name__ == "__main__" and not _NUMPY_PRELOADED,
            "cpu": pin,
            "python": platform.python_version(),
            "numpy": np.__version__,
            "kernel": _kernel_note(args.kernel),
            "results": [r.to_json() for r in results],
        }
        if with_track:
            payload["track_frames"] = args.track_frames or None
            payload["track"] = [r.to_json() for r in track_results]
        if with_run:
            payload["run"] = [r.to_json() for r in run_results]
        write_json(args.json, payload)
        print(f"\nwrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
