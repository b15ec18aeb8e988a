"""The ``artipose`` command line.

Subcommands
-----------
``artipose refine MODEL.toml OBSERVATIONS.csv --method ellipsoid|ekf --out DIR``
    Stage 2 on your own chain: shape and pose over a sequence, as guaranteed ranges
    (guided ellipsoids) or as Gaussian hypotheses (EKF baseline). Writes ``estimate.json``,
    ``summary.json`` and figures into DIR.
``artipose experiment NAME --out DIR [--seed N]`` / ``artipose experiment --list``
    The thesis' reproducible experiments; writes ``metrics.json`` and figures into DIR.
``artipose simulate SCENARIO --out DIR [--seed N] [--frames T]`` / ``artipose simulate --list``
    A synthetic hand sequence with ground truth (thesis sec. 2.8): noisy silhouettes
    ``0000.png, 0001.png, ...`` and ``truth.json`` into DIR.
``artipose track INPUT --out DIR [--beam B] [--hand right|left] [--mask | --dark-hand] ...``
    Stage 1 on a folder of silhouettes, an image or a video: rough hand poses with the
    beam search of thesis ch. 2. Writes ``poses.json``, ``fit.png``, ``overlay.mp4``,
    ``overlay.png``, ``beam_tree.png``, ``report.html`` and, when ``truth.json`` is beside INPUT,
    ``metrics.json``, ``metrics.csv`` and ``errors.png`` into DIR. ``--no-path-smoothing``:
    the path's hypotheses' own poses, not averaged over neighbouring frames; ``--two-way``:
    also track backwards from the last frame and take each frame from the better pass.
``artipose run [INPUT] --out DIR [--beam B] [--hand H] [--mask | --dark-hand] [--constraints F]``
    The combined system: stage 1, then each finger's phalanx lengths and flexion angles
    bounded from what the track sees (stage 2). Stage 1's outputs in ``DIR/stage1``;
    ``refined.json``, ``keypoints.json``, ``keypoints.csv``, ``lengths.png``, ``angles.png``,
    ``report.html`` and (with truth) ``metrics.json`` in DIR. No INPUT: the bundled sequence.
    Stage 1's options as for ``track``, ``--no-path-smoothing`` and ``--two-way`` too.
``artipose lift KEYPOINTS --skeleton hand|body --out DIR``
    Stage 2 alone on 2-D keypoints of another detector (MediaPipe, COCO, COCO-WholeBody
    JSON, OpenPose's and MMPose's output; a file, or a folder of per-frame files): bone
    lengths, joint angles and depth-flip hypotheses with guaranteed bounds.

Every bad input ends with one line ``artipose: error: <message>`` on stderr and exit
code 2, and the files of ``--out`` are left as they were (but for ``run`` when stage 1
never starts: it writes stage 1's results and removes an earlier stage 2's, see
:class:`artipose.output.staged_dir`). Progress bars go to stderr, summaries to stdout.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import math
import os
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import __version__
from .keypoints import FORMATS as KEYPOINT_FORMATS

__all__ = ["main"]

EXIT_OK = 0
EXIT_FAILURE = 1  # an unexpected failure while writing the results
EXIT_USAGE = 2  # bad input: arguments or files


class CLIError(Exception):
    """A bad input found by the command line itself; ``str(err)`` is one line."""


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors in the same form as every other error."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_USAGE, f"artipose: error: {message} (see '{self.prog} --help')\n")


def _integer(text: str, minimum: int, what: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = minimum - 1
    if value < minimum:
        raise argparse.ArgumentTypeError(f"expected a {what} integer, got {text!r}")
    return value


def positive_int(text: str) -> int:
    """argparse type: a positive integer (else a one-line usage error)."""
    return _integer(text, 1, "positive")


def nonnegative_int(text: str) -> int:
    """argparse type: a non-negative integer, e.g. a seed (else a one-line usage error)."""
    return _integer(text, 0, "non-negative")


def seed_range(text: str) -> list[int]:
    """argparse type: a non-negative seed ``N`` or an inclusive range ``A-B`` of them
    (``0-35``), as a list (else a one-line usage error)."""
    first, sep, last = text.partition("-")
    if not sep or not first:  # a plain number, or a negative one
        return [nonnegative_int(text)]
    try:
        lo, hi = nonnegative_int(first), nonnegative_int(last)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(
            f"expected a non-negative integer or a range A-B of them, got {text!r}"
        ) from None
    if hi < lo:
        raise argparse.ArgumentTypeError(f"the range {text!r} runs backwards")
    return list(range(lo, hi + 1))


def frame_range(text: str) -> range:
    """argparse type: the input's frames ``A-B`` (0-based, inclusive) or ``A-`` (from A to
    the end), as a range (else a one-line usage error)."""
    first, sep, last = text.partition("-")
    try:
        lo = nonnegative_int(first)
        hi = nonnegative_int(last) if last else None
    except argparse.ArgumentTypeError:
        lo = hi = -1
    if not sep or lo < 0 or (hi is not None and hi < 0):
        raise argparse.ArgumentTypeError(
            f"expected frames A-B (0-based, inclusive) or A- (to the end), got {text!r}"
        )
    if hi is not None and hi < lo:
        raise argparse.ArgumentTypeError(f"the range {text!r} runs backwards")
    return range(lo, sys.maxsize if hi is None else hi + 1)


class SeedsAction(argparse.Action):
    """``--seeds`` of :func:`seed_range` items, flattened into one list of seeds."""

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        setattr(namespace, self.dest, [seed for item in values for seed in item])


def add_seeds_argument(parser: argparse.ArgumentParser, default: Sequence[int]) -> None:
    """``--seeds N|A-B [...]`` on ``parser``: seeds and inclusive ranges, default
    ``default``."""
    parser.add_argument(
        "--seeds",
        nargs="+",
        type=seed_range,
        action=SeedsAction,
        default=list(default),
        metavar="N|A-B",
        help="seeds, or inclusive ranges of them such as 0-35",
    )


def _check_out(out: str) -> Path:
    """The output folder; refused, before any work, if it exists and is not a folder or
    files cannot be written there (nothing is created)."""
    from .output import out_dir_problem

    problem = out_dir_problem(out)
    if problem:
        raise CLIError(f"{out}: {problem}")
    return Path(out)


# ----------------------------------------------------------------------------------------
# refine
# ----------------------------------------------------------------------------------------


def _plot_order(names: Sequence[str], links: int) -> list[str]:
    """Names to draw: root, joint angles, cumulative angles, lengths (ω is left out: it is
    re-centred into the orientation every frame)."""
    out = [s for s in ("u0", "v0") if s in names]
    out += [f"theta{i}" for i in range(1, links + 1)]
    out += [f"theta_star{i}" for i in range(2, links + 1) if f"theta_star{i}" in names]
    out += [f"r{i}" for i in range(1, links + 1)]
    return out


def _summary_head(frames: NDArray[np.int64], elapsed: float) -> dict[str, Any]:
    """The frame range and time per frame, shared by both methods' summary.json."""
    return {
        "frames": int(len(frames)),
        "first_frame": int(frames[0]),
        "last_frame": int(frames[-1]),
        "seconds_per_frame": elapsed / len(frames),
    }


def _named(names: Sequence[str], values: NDArray[np.float64]) -> dict[str, float]:
    return {s: float(v) for s, v in zip(names, values, strict=True)}


_REFINE_OUTPUTS = (
    "estimate.json",
    "summary.json",
    "ranges.png",
    "regions.png",
    "ekf.png",
    "hypotheses.png",
)


def _refine(args: argparse.Namespace) -> int:
    from .chain import ChainModel
    from .modelfile import load_model, load_observations, load_truth

    method = args.method
    if method == "ekf" and args.criterion is not None:
        raise CLIError("--criterion applies to --method ellipsoid only")
    if method == "ellipsoid" and args.beam is not None:
        raise CLIError("--beam applies to --method ekf only")
    if method == "ekf" and args.chain_cut:
        raise CLIError("--chain-cut applies to --method ellipsoid only")
    model_path, obs_path = os.fspath(args.model), os.fspath(args.observations)
    spec = load_model(model_path)  # the model first: its errors come before the data's
    obs = load_observations(obs_path, spec)
    truth = None if args.truth is None else load_truth(args.truth, spec, obs.frames)
    if args.chain_cut and spec.space != "2d":
        raise CLIError(f'{model_path}: --chain-cut applies to 2d chains only (space = "2d")')
    out = _check_out(args.out)
    model = ChainModel(spec.links, spec.space, spec.root, spec.root_position)
    header = {"model": model_path, "observations": obs_path, "method": method}
    if method == "ellipsoid":
        estimate, summary, figures = _refine_ellipsoid(args, spec, model, obs, truth)
    else:
        estimate, summary, figures = _refine_ekf(args, spec, model, obs, truth)
    estimate = header | {k: v for k, v in estimate.items() if k != "method"}
    summary = header | summary

    from .output import staged_dir, write_json

    # the set into a folder of its own first; an earlier run's files that this one does
    # not write (the other method's figures) are removed
    with staged_dir(out, _REFINE_OUTPUTS) as stage:
        write_json(stage / "estimate.json", estimate)
        written = ["estimate.json"]
        for name, draw in figures:
            draw(stage / name)
            written.append(name)
        write_json(stage / "summary.json", summary)
        written.append("summary.json")
    if not args.quiet:
        _print_refine_summary(summary, out, written)
    return EXIT_OK


def _truth_rows(
    truth: NDArray[np.float64] | None, state: Sequence[str], names: Sequence[str], model
) -> NDArray[np.float64] | None:
    """The truth (T, n) over the ``state`` names as the plotted ``names`` (T, k): the
    state's values, the cumulative angles. NaN for what the estimates give relative to
    their own orientation: ``omega_*`` and, in 3d, ``theta1`` and ``theta_star*`` (they
    turn with the plane's recentred orientation; :meth:`SetMemberTrack.contains`
    re-expresses the truth for each region instead)."""
    if truth is None:
        return None
    column = {n: truth[:, j] for j, n in enumerate(state)}
    out = np.full((truth.shape[0], len(names)), np.nan)
    for k, name in enumerate(names):
        turns = model.space == "3d" and (name == "theta1" or name.startswith("theta_star"))
        if turns or name.startswith("omega_"):
            continue
        if name.startswith("theta_star"):
            out[:, k] = sum(column[f"theta{i}"] for i in range(1, int(name[10:]) + 1))
        elif name in column:
            out[:, k] = column[name]
    return out


def _refine_ellipsoid(args, spec, model, obs, truth=None):
    from . import setmember
    from .refine import run_setmember
    from .setmember import ChainProblem, SetMemberConfig

    cons = spec.constraints()
    if cons.names != model.layout(False).names:  # the two modules must agree
        raise RuntimeError(f"parameter order differs: {cons.names} vs {model.layout(False).names}")
    problem = ChainProblem(
        model=model,
        phi=np.asarray(cons.phi),
        b=np.asarray(cons.b),
        observation_bound=spec.observation_bound,
        angle_change=spec.angle_change_bound,
        root_change=spec.root_change_bound,
        rotation_change=spec.rotation_change_bound,
    )
    config = SetMemberConfig(criterion=args.criterion or "trace", chain_cut=args.chain_cut)
    lower, upper = spec.initial_bounds()
    try:  # the estimator's own check of the initial region (load_model checked it by LP)
        setmember.initial_region(problem, lower, upper, None, config)
    except ValueError as err:
        raise CLIError(f"{spec.path}: {err}") from None
    t0 = time.perf_counter()
    track = run_setmember(
        problem, lower, upper, obs.points, frames=obs.frames, config=config, progress=not args.quiet
    )
    elapsed = time.perf_counter() - t0
    observed, rejected = track.observed, track.rejected
    if observed.any() and rejected[observed].all():
        raise CLIError(
            f"{obs.path}: no frame is consistent with the model: every observed frame "
            f"was rejected as an outlier (are observation_bound, the initial bounds, the motion "
            f"bounds or the constraints of {spec.path} too tight?)"
        )

    estimate = track.to_json()
    estimate["config"] = {
        "criterion": config.criterion,
        "chain_cut": config.chain_cut,
        "kernel": "numba" if config.compiled else "numpy",
    }
    if model.space == "3d":  # ω is relative to each region's orientation quaternion
        for frame, regions in zip(estimate["frames"], track.regions, strict=True):
            for item, region in zip(frame["regions"], regions, strict=True):
                item["orientation"] = [float(v) for v in region.orientation]

    names = list(track.names)
    lo, hi = track.bounds()
    counts = track.counts()
    summary = _summary_head(track.frames, elapsed) | {
        "final_regions": int(counts[-1]),
        "max_regions": int(counts.max()),
        "final_bounds": {s: [float(lo[-1, j]), float(hi[-1, j])] for j, s in enumerate(names)},
        "observed_frames": int(observed.sum()),
        "rejected_frames": [int(f) for f in track.rejected_frames],
    }
    if truth is not None:  # which frames' regions hold the true state
        known = np.isfinite(truth).all(axis=1)
        held = track.contains(np.where(known[:, None], truth, 0.0)) & known
        summary["truth"] = {
            "file": os.fspath(args.truth),
            "frames": int(known.sum()),
            "contained": int(held.sum()),
            "not_contained_frames": [int(f) for f in track.frames[known & ~held]],
        }

    pick = _plot_order(names, model.links)
    idx = [names.index(s) for s in pick]
    per_region = [[(r.lower[idx], r.upper[idx]) for r in regs] for regs in track.regions]

    def ranges(path: Path) -> None:
        from . import viz

        viz.plot_ranges(
            path,
            track.frames,
            pick,
            lo[:, idx],
            hi[:, idx],
            _truth_rows(truth, model.layout(False).names, pick, model),
            per_region=per_region,
            title=f"guided ellipsoids: {Path(obs.path).name}",
        )

    def regions(path: Path) -> None:
        from . import viz

        viz.plot_counts(path, track.frames, counts, title="regions per frame")

    figures: list[tuple[str, Callable[[Path], None]]] = [("ranges.png", ranges)]
    if counts.max() > 1:
        figures.append(("regions.png", regions))
    return estimate, summary, figures


def _refine_ekf(args, spec, model, obs, truth=None):
    from . import ekf
    from .refine import run_ekf

    layout = model.layout(True)
    names = list(layout.names)
    cons = spec.constraints().embed(layout.names)
    problem = ekf.EKFProblem(
        model=model,
        phi=np.asarray(cons.phi),
        b=np.asarray(cons.b),
        observation_std=(
            spec.ekf_observation_std
            if spec.ekf_observation_std is not None
            else spec.observation_bound / math.sqrt(3.0)  # std of a uniform error in ±bound
        ),
        acceleration_std=(
            spec.ekf_acceleration_std
            if spec.ekf_acceleration_std is not None
            else spec.angle_change_bound / 2.0
        ),
        root_std=spec.root_change_bound,
        rotation_std=spec.rotation_change_bound,
    )
    mean = np.zeros(layout.size)
    std = np.zeros(layout.size)
    for s, (lo, hi) in spec.initial.items():
        j = names.index(s)
        mean[j] = 0.5 * (lo + hi)
        std[j] = 0.5 * (hi - lo)
    std[layout.dtheta] = spec.angle_change_bound  # velocities: mean 0
    config = ekf.EKFConfig() if args.beam is None else ekf.EKFConfig(beam=args.beam)
    t0 = time.perf_counter()
    track = run_ekf(
        problem, mean, std, obs.points, frames=obs.frames, config=config, progress=not args.quiet
    )
    elapsed = time.perf_counter() - t0

    estimate = track.to_json()
    estimate["config"] = {
        "beam": config.beam,
        "observation_std": problem.observation_std,
        "acceleration_std": problem.acceleration_std,
    }
    if model.space == "3d":  # ω is relative to each hypothesis' orientation quaternion
        for frame, hyps in zip(estimate["frames"], track.hypotheses, strict=True):
            for item, hyp in zip(frame["hypotheses"], hyps, strict=True):
                item["orientation"] = [float(v) for v in hyp.orientation]

    # the best hypothesis, with the cumulative angles θ*_2..θ*_n and their std
    A = problem.layout.theta_star_rows()
    best = [h[0].gaussian for h in track.hypotheses]
    star = [f"theta_star{i}" for i in range(2, model.links + 1)]
    all_names = names + star
    mean_t = np.array([np.concatenate([g.mean, A @ g.mean]) for g in best])
    var_t = np.array(
        [np.concatenate([np.diag(g.cov), np.einsum("ki,ij,kj->k", A, g.cov, A)]) for g in best]
    )
    std_t = np.sqrt(np.maximum(var_t, 0.0))
    counts = track.counts()
    summary = _summary_head(track.frames, elapsed) | {
        "final_hypotheses": int(counts[-1]),
        "max_hypotheses": int(counts.max()),
        "final_mean": _named(all_names, mean_t[-1]),
        "final_std": _named(all_names, std_t[-1]),
    }
    if truth is not None:  # which frames' hypotheses hold the true state within 2 sigma
        known = np.isfinite(truth).all(axis=1)
        filled = np.where(known[:, None], truth, 0.0)
        held = track.holds(filled, k=2.0) & known
        err = np.abs(track.best_errors(filled))[known]
        plain = model.layout(False).names
        summary["truth"] = {
            "file": os.fspath(args.truth),
            "frames": int(known.sum()),
            "within_2sigma": int(held.sum()),
            "not_within_2sigma_frames": [int(f) for f in track.frames[known & ~held]],
            "best_mean_abs_error": _named(plain, err.mean(axis=0))
            if len(err)
            else dict.fromkeys(plain),
        }

    pick = _plot_order(all_names, model.links)
    idx = [all_names.index(s) for s in pick]

    def gaussian(path: Path) -> None:
        from . import viz

        viz.plot_gaussian_track(
            path,
            track.frames,
            pick,
            mean_t[:, idx],
            std_t[:, idx],
            _truth_rows(truth, model.layout(False).names, pick, model),
            title=f"EKF, best hypothesis: {Path(obs.path).name}",
        )

    def hypotheses(path: Path) -> None:
        from . import viz

        viz.plot_counts(
            path, track.frames, counts, label="hypotheses", title="hypotheses per frame"
        )

    figures: list[tuple[str, Callable[[Path], None]]] = [("ekf.png", gaussian)]
    if counts.max() > 1:
        figures.append(("hypotheses.png", hypotheses))
    return estimate, summary, figures


def _first_frames(frames: Sequence[int], most: int = 10) -> str:
    """``'3, 7, 9'``, or the first ``most`` of them and ``', ...'``."""
    return ", ".join(map(str, frames[:most])) + (", ..." if len(frames) > most else "")


def _print_refine_summary(summary: dict, out: Path, written: list[str]) -> None:
    method = summary["method"]
    span = f"{summary['first_frame']}..{summary['last_frame']}"
    print(
        f"{method}: {summary['frames']} frames ({span}), "
        f"{summary['seconds_per_frame']:.3g} s per frame"
    )
    if method == "ellipsoid":
        print(f"final frame: {summary['final_regions']} region(s); bounds:")
        for s, (lo, hi) in summary["final_bounds"].items():
            turn = s.startswith(("theta", "omega")) and hi - lo >= 2 * math.pi
            note = "  (a turn or wider: unbounded)" if turn else ""
            print(f"  {s:<12} [{lo + 0.0:.4g}, {hi + 0.0:.4g}]{note}")  # + 0.0: no "-0"
        rejected = summary["rejected_frames"]
        if "truth" in summary:
            t = summary["truth"]
            missed = t["not_contained_frames"]
            print(
                f"truth: the regions hold it in {t['contained']} of {t['frames']} frames"
                + (f" (not in frames {_first_frames(missed)})" if missed else "")
            )
        if summary["observed_frames"] == 0:
            print(
                "note: no frame observes a joint other than the fixed root (its rows are "
                "ignored): the bounds are the initial ones, widened by the motion bounds"
            )
        if rejected:
            print(
                f"note: {len(rejected)} of {summary['observed_frames']} observed frames were "
                "rejected as outliers, their observations left out (rule 3): frames "
                f"{_first_frames(rejected)}; "
                "the bounds hold only if the model's bounds do (observation_bound, the "
                "motion bounds, the constraints)"
            )
    else:
        print(f"final frame: best of {summary['final_hypotheses']} hypothesis(es); mean ± std:")
        for s, m in summary["final_mean"].items():
            print(f"  {s:<12} {m:.4g} ± {summary['final_std'][s]:.2g}")
        if "truth" in summary:
            t = summary["truth"]
            missed = t["not_within_2sigma_frames"]
            errors = ", ".join(
                f"{s} {v:.3g}" for s, v in t["best_mean_abs_error"].items() if v is not None
            )
            print(
                f"truth: some hypothesis holds it within 2 std in {t['within_2sigma']} of "
                f"{t['frames']} frames"
                + (f" (not in frames {_first_frames(missed)})" if missed else "")
                + (f"; the best hypothesis' mean error: {errors}" if errors else "")
            )
    print(f"wrote {', '.join(written)} to {out}")


# ----------------------------------------------------------------------------------------
# experiment
# ----------------------------------------------------------------------------------------


def _fmt(value: Any) -> str:
    if isinstance(value, bool) or value is None:
        return str(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return f"{value:.4g}"
    if (
        isinstance(value, list | tuple)
        and len(value) == 2
        and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
    ):
        return f"[{_fmt(value[0])}, {_fmt(value[1])}]"
    return ""


def _metric_lines(metrics: dict, prefix: str = "", depth: int = 0) -> list[str]:
    """Scalars (and pairs) of the metrics, one level of nesting spelled out; long lists skipped."""
    lines: list[str] = []
    for key, value in metrics.items():
        if depth == 0 and key in ("experiment", "seed"):
            continue
        name = f"{prefix}{key}"
        text = _fmt(value)
        if text:
            lines.append(f"  {name}: {text}")
        elif isinstance(value, dict):
            parts = [f"{k} {_fmt(v)}" for k, v in value.items() if _fmt(v)]
            if parts and len(parts) == len(value):
                lines.append(f"  {name}: " + ", ".join(parts))
            elif depth < 1:
                lines.extend(_metric_lines(value, f"{name}.", depth + 1))
            elif parts:
                lines.append(f"  {name}: " + ", ".join(parts))
        elif isinstance(value, list) and depth == 0:
            if len(value) <= 8 and all(_fmt(v) for v in value):
                lines.append(f"  {name}: [{', '.join(_fmt(v) for v in value)}]")
            else:
                lines.append(f"  {name}: {len(value)} values")
    return lines


def _experiment(args: argparse.Namespace) -> int:
    from .experiments import EXPERIMENTS

    if args.list:
        if args.name is not None:
            raise CLIError("give either an experiment NAME or --list, not both")
        width = max(len(name) for name in EXPERIMENTS)
        for name, exp in EXPERIMENTS.items():
            print(f"{name:<{width}}  {exp.summary}")
        return EXIT_OK
    if args.name is None:
        raise CLIError("expected an experiment NAME or --list; known: " + ", ".join(EXPERIMENTS))
    if args.name not in EXPERIMENTS:
        raise CLIError(f"unknown experiment {args.name!r}; known: {', '.join(EXPERIMENTS)}")
    if args.out is None:
        raise CLIError("the argument --out DIR is required to run an experiment")
    out = _check_out(args.out)

    from .experiments import run_experiment
    from .output import write_json

    t0 = time.perf_counter()
    metrics = run_experiment(args.name, args.seed, out)
    elapsed = time.perf_counter() - t0
    path = write_json(out / "metrics.json", metrics)
    started = time.time() - elapsed - 1.0
    figures = sorted(p.name for p in out.glob("*.png") if p.stat().st_mtime >= started)
    print(
        f"experiment {metrics.get('experiment', args.name)} (seed {metrics.get('seed')}), "
        f"{elapsed:.1f} s:"
    )
    lines = _metric_lines(metrics)
    print("\n".join(lines[:20] + (["  ..."] if len(lines) > 20 else [])))
    print(f"wrote {path}" + (f" and {', '.join(figures)}" if figures else ""))
    return EXIT_OK


# ----------------------------------------------------------------------------------------
# simulate
# ----------------------------------------------------------------------------------------


def _simulate(args: argparse.Namespace) -> int:
    from .handsim import DESCRIPTIONS, SCENARIOS

    if args.list:
        if args.scenario is not None:
            raise CLIError("give either a SCENARIO or --list, not both")
        width = max(len(name) for name in SCENARIOS)
        for name in SCENARIOS:
            print(f"{name:<{width}}  {DESCRIPTIONS[name]}")
        return EXIT_OK
    if args.scenario is None:
        raise CLIError("expected a SCENARIO or --list; known: " + ", ".join(SCENARIOS))
    if args.scenario not in SCENARIOS:
        raise CLIError(f"unknown scenario {args.scenario!r}; known: {', '.join(SCENARIOS)}")
    if args.out is None:
        raise CLIError("the argument --out DIR is required to simulate a sequence")
    out = _check_out(args.out)

    from .handsim import make_hand_sequence, write_sequence

    t0 = time.perf_counter()
    progress = not args.quiet
    seq = make_hand_sequence(args.scenario, seed=args.seed, frames=args.frames, progress=progress)
    write_sequence(seq, out, progress=progress)
    elapsed = time.perf_counter() - t0
    if args.quiet:
        return EXIT_OK
    w, h = seq.image_size
    print(
        f"simulate {seq.scenario} (seed {seq.seed}): {seq.frames} frames of {w}x{h} "
        f"in {elapsed:.1f} s; wrote 0000.png..{seq.frames - 1:04d}.png and truth.json to {out}"
    )
    return EXIT_OK


# ----------------------------------------------------------------------------------------
# track
# ----------------------------------------------------------------------------------------


def _check_segmentation(args: argparse.Namespace) -> None:
    if args.mask and args.dark_hand:
        raise CLIError("give --mask or --dark-hand, not both (a mask's nonzero pixels are hand)")


def _track(args: argparse.Namespace) -> int:
    _check_segmentation(args)
    out = _check_out(args.out)

    from .track import run_track

    t0 = time.perf_counter()
    report = run_track(
        args.input,
        out,
        beam=args.beam,
        side=args.hand,
        as_mask=args.mask,
        dark_hand=args.dark_hand,
        progress=not args.quiet,
        config=_track_config(args),
        two_way=args.two_way,
        select=args.frame_range,
    )
    elapsed = time.perf_counter() - t0
    if args.quiet:
        return EXIT_OK
    s = report.summary
    statuses = ", ".join(f"{n} {k}" for k, n in s["statuses"].items())
    print(
        f"track {args.input} (beam {s['beam']}, {s['side']} hand): {report.frames} frames "
        f"({statuses}) in {elapsed:.1f} s; per frame {s['seconds_per_frame']:.3g} s "
        f"tracking, {elapsed / max(1, report.frames):.3g} s with reading and writing; "
        f"{s['candidates_per_frame']:.0f} candidates per frame"
    )
    if s.get("untracked"):
        print(f"  no frame tracked: {s['untracked']}")
    _print_frames(s)
    if s.get("truth_note"):
        print(f"  note: {s['truth_note']}")
    _print_fit(s)
    if report.metrics is not None:
        for key, label in (("smoothed", "smoothed path"), ("per_frame", "per-frame best")):
            m = report.metrics[key]
            rel = m["mean_keypoint_error_rel"]
            err = "no estimate" if rel is None else f"mean keypoint error {rel:.3g} palm lengths"
            print(f"  {label:<15} {err}, lost {m['lost_frames']} of {m['frames']} frames")
    print(f"wrote {', '.join(report.written)} to {out}")
    return EXIT_OK


def _print_frames(summary: dict) -> None:
    """The summary's lines on frames that could not be read and on the frames where the
    track started again from an open palm (the first three of each, with their notes)."""
    counts = summary.get("statuses", {})
    for key, label, status in (
        ("unreadable", "unreadable", "unreadable"),
        ("restarts", "started again", "initialised"),
    ):
        listed = summary.get(key) or []
        if not listed:
            continue
        more = counts.get(status, 0) - (status == "initialised") - len(listed)
        print(f"  {label}: {'; '.join(listed)}" + (f"; {more} more" if more > 0 else ""))


def _print_fit(summary: dict) -> None:
    """The summary's line on how well the path's poses fit their silhouettes."""
    from .track import FIT_WARNING

    median = summary.get("disagreement_median")
    if median is None:
        return
    poor = summary.get("poor_fit_frames") or []
    shown = ", ".join(map(str, poor[:8])) + (", ..." if len(poor) > 8 else "")
    tail = (
        f"; above {FIT_WARNING}, where most frames that miss the hand lie: {len(poor)} "
        f"frame(s) ({shown}), worth a look in overlay.mp4 or report.html"
    )
    print(
        f"  fit      the model and the silhouette disagree by {median:.3g} of its area "
        f"(median over frames, fit.png){tail if poor else ''}"
    )


def _run(args: argparse.Namespace) -> int:
    _check_segmentation(args)
    if args.dark_hand and args.input is None:
        raise CLIError("--dark-hand needs INPUT: the bundled sequence's frames are masks")
    out = _check_out(args.out)

    from .pipeline import run_pipeline

    t0 = time.perf_counter()
    report = run_pipeline(
        args.input,
        out,
        beam=args.beam,
        side=args.hand,
        as_mask=args.mask,
        dark_hand=args.dark_hand,
        constraints=args.constraints,
        progress=not args.quiet,
        track_config=_track_config(args),
        two_way=args.two_way,
        select=args.frame_range,
    )
    elapsed = time.perf_counter() - t0
    if args.quiet:
        return EXIT_OK
    s = report.summary
    statuses = ", ".join(f"{n} {k}" for k, n in s["statuses"].items())
    print(
        f"run {s['input']}: {s['frames']} frames ({statuses}) in {elapsed:.1f} s; per frame "
        f"stage 1 {s['stage1_seconds_per_frame']:.3g} s (reading, tracking and its outputs), "
        f"stage 2 {s['stage2_seconds_per_frame']:.3g} s"
    )
    _print_frames(s)
    if s.get("truth_note"):
        print(f"  note: {s['truth_note']}")
    _print_fit(s)
    if s.get("angle_width_deg") is not None:
        print(
            f"  stage 2  length bounds {s['length_width_px']:.3g} px wide on average (from "
            f"{s['initial_length_width_px']:.3g} px), flexion bounds "
            f"{s['angle_width_deg']:.3g}° (the constraints allow {s['joint_range_deg']:.3g}°); "
            f"{s['rejected_finger_frames']} of {s['observed_finger_frames']} observed "
            f"finger-frames rejected as outliers (rule 3); the finger itself seen in "
            f"{s['seen_finger_frames']} of them, its base only in the others"
        )
    m = report.metrics
    if m is not None:
        for key in ("rough", "refined"):
            r = m[key]
            rel = r["mean_keypoint_error_rel"]
            err = "no estimate" if rel is None else f"keypoint error {rel:.3g} palm lengths"
            ang = r["mean_joint_angle_error_deg"]
            ang_s = "" if ang is None else f", joint angle error {ang:.3g} deg"
            print(f"  {key:<8} {err}{ang_s}, lost {r['lost_frames']} of {r['frames']} frames")
        ln = m["lengths"]
        print(
            f"  lengths  true length in the final bounds for {ln['contained_fraction']:.0%} of "
            f"15 phalanges; mean width {ln['mean_width_px']:.3g} px of "
            f"{ln['initial_mean_width_px']:.3g} px initially"
        )
        state = {f: v for f, v in m["state_containment"].items() if v is not None}
        if state:
            held = ", ".join(f"{f} {v:.0%}" for f, v in state.items())
            print(
                f"  regions  hold the finger's whole true state (base, plane, angles, lengths) "
                f"in {held} of its frames"
            )
    print(f"wrote {', '.join(report.written)} to {out}")
    return EXIT_OK


# ----------------------------------------------------------------------------------------
# lift
# ----------------------------------------------------------------------------------------


def _number(text: str, positive: bool) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value) or (positive and value <= 0):
        what = "a positive number" if positive else "a number"
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
    return value


def _positive_float(text: str) -> float:
    return _number(text, positive=True)


def _finite_float(text: str) -> float:
    return _number(text, positive=False)


def _max_length(text: str) -> tuple[str | None, float]:
    """``PX`` or ``CHAIN=PX`` of ``--max-length``."""
    name, sep, value = text.rpartition("=")
    if sep and not name.strip():
        raise argparse.ArgumentTypeError(f"expected PX or CHAIN=PX, got {text!r}")
    return (name.strip() or None), _positive_float(value)


def _lift(args: argparse.Namespace) -> int:
    from .keypoints import read_keypoints
    from .lift import LIFT_OUTPUTS, LiftConfig, lift, unknown_chain, write_lift
    from .modelfile import InputError
    from .output import staged_dir
    from .skeletons import constraints_source, get_skeleton, load_constraints

    try:
        skeleton = get_skeleton(args.skeleton)
    except ValueError as err:
        raise CLIError(str(err)) from None
    if args.track_id is not None and args.person:
        raise CLIError("give --person or --track-id, not both")
    for name, _ in args.max_length:  # before the data is read
        problem = None if name is None else unknown_chain(skeleton, name)
        if problem:
            raise CLIError(f"--max-length {name}=...: {problem}")
    rules = load_constraints(skeleton, args.constraints)  # the constraints first, then the data
    part = "body" if skeleton.name == "body" else f"{args.hand}_hand"
    keypoints = read_keypoints(
        args.keypoints,
        format=args.format,
        part=part,
        person=args.person,
        min_confidence=args.min_confidence,
        track_id=args.track_id,
    )
    try:
        skeleton.layout_for(keypoints.count)
    except ValueError as err:
        raise InputError(f"{keypoints.path}: {err}") from None
    out = _check_out(args.out)
    config = LiftConfig(
        observation_bound=args.noise,
        max_length=next((v for n, v in reversed(args.max_length) if n is None), None),
        chain_max_length=tuple((n, v) for n, v in args.max_length if n is not None),
        angle_change=args.angle_change,
        max_boxes=args.max_boxes,
    )
    t0 = time.perf_counter()
    try:
        result = lift(keypoints, skeleton, rules, config=config, progress=not args.quiet)
    except ValueError as err:  # no lengths consistent with the constraints at all
        raise CLIError(f"{keypoints.path}: {err}") from None
    elapsed = time.perf_counter() - t0
    result = dataclasses.replace(result, constraints=constraints_source(skeleton, args.constraints))
    with staged_dir(out, LIFT_OUTPUTS) as stage:
        written = write_lift(result, stage)
    if not args.quiet:
        observed = sum(int(np.any(c.observed)) for c in result.chains)
        print(
            f"lift {keypoints.path} ({keypoints.format}, {result.layout}): "
            f"{len(result.frames)} frame{'' if len(result.frames) == 1 else 's'}, {observed} "
            f"of {len(result.chains)} chains seen, "
            f"{elapsed:.1f} s"
        )
        for c in result.chains:
            seen = c.observed & ~c.outliers
            bones = ", ".join(f"[{lo:.3g}, {hi:.3g}]" for lo, hi in c.lengths)
            extra = f", {int(c.outliers.sum())} outlier frame(s)" if c.outliers.any() else ""
            if seen.any():
                alive = np.mean([len(h) for h, s in zip(c.hypotheses, seen, strict=True) if s])
                patterns = f"{alive:.1f} of {2**c.links} depth patterns per frame"
            else:
                patterns = f"not seen in any frame (all {2**c.links} depth patterns open)"
            print(f"  {c.name:<12} lengths {bones} px; {patterns}{extra}")
        if keypoints.crowded:
            print(
                f"  note: {keypoints.crowded} frame(s) hold several detections; --person "
                f"{args.person} takes the one at that place in each frame, which need not be "
                "the same object in every frame"
            )
        seen = sum(int(c.observed.sum()) for c in result.chains)
        rejected = sum(int(c.outliers.sum()) for c in result.chains)
        if rejected > 0.1 * seen:
            print(
                f"  note: {rejected} of {seen} observed chain frames were outliers, left out: "
                f"the points moved more than --noise {args.noise:g} px allows; the bounds "
                "hold only if --noise bounds the detector's error"
            )
        print(f"wrote {', '.join(written)} to {out}")
    return EXIT_OK


# ----------------------------------------------------------------------------------------
# the parser
# ----------------------------------------------------------------------------------------


def _track_config(args: argparse.Namespace):
    """Stage 1's settings from ``--no-polish`` and ``--no-path-smoothing`` (the rest are
    the defaults)."""
    from .rough import TrackConfig

    changes: dict[str, Any] = {}
    if args.no_polish:
        changes.update(polish=None, search_polish=None)
    if args.no_path_smoothing:
        changes.update(path_smoothing=0.0)
    return TrackConfig(**changes)


def _tracking_options(parser: argparse.ArgumentParser) -> None:
    """``--out``, ``--beam``, ``--hand``, ``--mask``, ``--frame-range``, ``--no-polish``,
    ``--two-way`` and ``--no-path-smoothing``: stage 1's options."""
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder")
    parser.add_argument(
        "--beam",
        type=positive_int,
        default=5,
        metavar="B",
        help="hypotheses kept per frame in stage 1 (default 5)",
    )
    parser.add_argument(
        "--hand", choices=("right", "left"), default="right", help="which hand (default right)"
    )
    parser.add_argument(
        "--mask",
        action="store_true",
        help="the images are masks: a nonzero pixel is hand, or one above half the "
        "brightest value of a mask stored lossily (default: Otsu threshold)",
    )
    parser.add_argument(
        "--dark-hand",
        action="store_true",
        help="the hand is darker than the background: the darker part of Otsu's split is "
        "hand (default: the brighter, a bright hand on a dark background as the thesis "
        "filmed it)",
    )
    parser.add_argument(
        "--frame-range",
        type=frame_range,
        metavar="A-B",
        help="only the input's frames A to B (0-based, inclusive; A-: from A to the end); "
        "the first of them must show the open palm",
    )
    parser.add_argument(
        "--no-polish",
        action="store_true",
        help="track and report stage 1's poses as its search finds them, without the "
        "pixel polish (in the beam or in the output)",
    )
    parser.add_argument(
        "--two-way",
        action="store_true",
        help="also track the frames backwards from the last one and take each frame's "
        "pose from the pass that fits the silhouettes around it better (offline; two to "
        "three times the time)",
    )
    parser.add_argument(
        "--no-path-smoothing",
        action="store_true",
        help="report the smoothed best path's hypotheses' own poses, not averaged with "
        "their neighbouring frames' (TrackConfig.path_smoothing)",
    )


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="artipose",
        description="Shape and pose of articulated chains from monocular video: a hand "
        "tracked from its silhouettes with a beam of hypotheses (stage 1), then its lengths "
        "and angles bounded by guided-ellipsoid set-membership estimation, beside an EKF "
        "baseline (stage 2).",
    )
    parser.add_argument("--version", action="version", version=f"artipose {__version__}")
    # Each subcommand has its own _add_<name>(sub) and handler; main() dispatches on
    # args.handler.
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    refine = sub.add_parser(
        "refine",
        help="estimate shape and pose of your chain over a sequence",
        description="Estimate the link lengths and joint angles of a chain from its observed "
        "joints, frame by frame. Writes estimate.json, summary.json and figures into DIR.",
    )
    refine.add_argument("model", metavar="MODEL.toml", help="the chain, its prior and noise")
    refine.add_argument(
        "observations",
        metavar="OBSERVATIONS.csv",
        help="frame,joint,u (2d) or frame,joint,u,v (3d); a missing row = unobserved",
    )
    refine.add_argument(
        "--method",
        required=True,
        choices=("ellipsoid", "ekf"),
        help="ellipsoid: guaranteed ranges (guided ellipsoids); ekf: Gaussian hypotheses",
    )
    refine.add_argument("--out", required=True, metavar="DIR", help="output folder")
    refine.add_argument(
        "--criterion",
        choices=("trace", "det"),
        default=None,
        help="ellipsoid only: fuse slabs by minimum trace (default) or determinant",
    )
    refine.add_argument(
        "--truth",
        metavar="TRUTH.csv",
        default=None,
        help="the true state per frame (header frame and every parameter name): drawn in "
        "the figures; the summary says in which frames the regions hold it (ellipsoid) or "
        "some hypothesis holds it within 2 std, and the best one's mean error (ekf)",
    )
    refine.add_argument(
        "--chain-cut",
        action="store_true",
        help="ellipsoid, 2d chains: also cut the bounds by the whole chain each frame "
        "(tighter, about ten times slower)",
    )
    refine.add_argument(
        "--beam",
        type=positive_int,
        default=None,
        metavar="B",
        help="ekf only: hypotheses kept per frame (default 4)",
    )
    refine.add_argument("--quiet", action="store_true", help="no progress bar, no summary")
    refine.set_defaults(handler=_refine)

    experiment = sub.add_parser(
        "experiment",
        help="run a reproducible thesis experiment",
        description="Run one of the thesis' experiments on simulated data; writes "
        "metrics.json and figures into DIR.",
    )
    experiment.add_argument("name", nargs="?", metavar="NAME", help="see --list")
    experiment.add_argument("--list", action="store_true", help="list the experiments")
    experiment.add_argument("--out", metavar="DIR", help="output folder")
    experiment.add_argument(
        "--seed",
        type=nonnegative_int,
        default=None,
        metavar="N",
        help="random seed (default: the experiment's own)",
    )
    experiment.set_defaults(handler=_experiment)

    simulate = sub.add_parser(
        "simulate",
        help="simulate a hand sequence with ground truth",
        description="Simulate a right hand seen by a 320x240 camera at 10 frames/s (the "
        "thesis' real experiments, sec. 2.8), with a hand that differs from the default model "
        "and a noisy silhouette boundary. Writes 0000.png, 0001.png, ... (silhouettes) and "
        "truth.json (shape, poses, keypoints) into DIR.",
    )
    simulate.add_argument("scenario", nargs="?", metavar="SCENARIO", help="see --list")
    simulate.add_argument("--list", action="store_true", help="list the scenarios")
    simulate.add_argument("--out", metavar="DIR", help="output folder")
    simulate.add_argument(
        "--seed", type=nonnegative_int, default=0, metavar="N", help="random seed (default 0)"
    )
    simulate.add_argument(
        "--frames",
        type=positive_int,
        default=None,
        metavar="T",
        help="number of frames (default: the scenario's own)",
    )
    simulate.add_argument("--quiet", action="store_true", help="no progress bar, no summary")
    simulate.set_defaults(handler=_simulate)

    track = sub.add_parser(
        "track",
        help="rough hand poses from a silhouette sequence (stage 1)",
        description="Track a hand through a folder of silhouette images (or one image, or a "
        "video) with the beam search of thesis ch. 2; the first frame must show the open "
        "palm. Writes poses.json, fit.png, overlay.mp4, overlay.png, beam_tree.png, report.html "
        "and, when truth.json is beside INPUT, metrics.json, metrics.csv and errors.png into DIR.",
    )
    track.add_argument("input", metavar="INPUT", help="folder of images, an image or a video")
    _tracking_options(track)
    track.add_argument("--quiet", action="store_true", help="no progress bar, no summary")
    track.set_defaults(handler=_track)

    run = sub.add_parser(
        "run",
        help="stage 1 then stage 2 on a hand sequence (the combined system)",
        description="Track a hand through a silhouette sequence (stage 1, into DIR/stage1), "
        "then bound each finger's phalanx lengths and flexion angles from what the track "
        "sees (stage 2). Writes refined.json, keypoints.json, keypoints.csv, lengths.png, "
        "angles.png, report.html and, when truth.json is beside INPUT, metrics.json into "
        "DIR. Without INPUT: the bundled finger-bend sequence.",
    )
    run.add_argument(
        "input",
        metavar="INPUT",
        nargs="?",
        default=None,
        help="folder of images, an image or a video (default: the bundled sequence)",
    )
    _tracking_options(run)
    run.add_argument(
        "--constraints",
        metavar="FILE",
        default=None,
        help="hand constraints file (default: the packaged hand.toml)",
    )
    run.add_argument("--quiet", action="store_true", help="no progress bar, no summary")
    run.set_defaults(handler=_run)

    lift = sub.add_parser(
        "lift",
        help="3-D bone lengths, joint angles and depth flips from 2-D keypoints",
        description="Stage 2 alone on the 2-D keypoints of another detector (MediaPipe hand or "
        "pose landmarks as JSON, COCO or COCO-WholeBody keypoint JSON, OpenPose's or MMPose's "
        "output), under an orthographic "
        "camera: guaranteed bounds on every bone length (px) and, per frame, on every joint "
        "angle, and every depth-flip pattern still consistent with the constraints. Writes "
        "lift.json, lengths.csv, angles.csv, hypotheses.csv, lengths.png and angles.png into "
        "DIR.",
    )
    lift.add_argument(
        "keypoints",
        metavar="KEYPOINTS",
        help="the keypoint JSON file, or a folder of JSON files, one per frame (OpenPose, "
        "MMPose, MediaPipe)",
    )
    lift.add_argument(
        "--skeleton",
        required=True,
        metavar="NAME",
        help="hand (21 points) or body (MediaPipe's 33, COCO's 17, Halpe's 26, OpenPose's 25, "
        "18 or 15)",
    )
    lift.add_argument("--out", required=True, metavar="DIR", help="output folder")
    lift.add_argument(
        "--format",
        choices=KEYPOINT_FORMATS,
        default="auto",
        help="the file's format (default: detected from its content)",
    )
    lift.add_argument(
        "--constraints",
        metavar="FILE",
        default=None,
        help="constraints file (default: the packaged hand.toml or body.toml)",
    )
    lift.add_argument(
        "--noise",
        type=_positive_float,
        default=3.0,
        metavar="PX",
        help="max error of each keypoint coordinate, px (default 3): the bounds hold if it does",
    )
    lift.add_argument(
        "--min-confidence",
        type=_finite_float,
        default=0.0,
        metavar="C",
        help="points with a lower confidence (visibility, score) are unobserved (default 0)",
    )
    lift.add_argument(
        "--max-length",
        type=_max_length,
        action="append",
        default=[],
        metavar="[CHAIN=]PX",
        help="upper bound of every bone, px (default: the diagonal of the keypoints' "
        "bounding box over the sequence); CHAIN=PX for the bones of one chain (e.g. "
        "left_arm=90), repeatable",
    )
    lift.add_argument(
        "--angle-change",
        type=_positive_float,
        default=None,
        metavar="RAD",
        help="max change of a joint angle per frame, rad, to bound frames without "
        "observations from their neighbours (default: no assumption on the motion)",
    )
    lift.add_argument(
        "--hand",
        choices=("right", "left"),
        default="right",
        help="COCO-WholeBody, OpenPose, MMPose wholebody: which hand's keypoints; MediaPipe "
        "with several hands: the handedness label to pick (default right)",
    )
    lift.add_argument(
        "--person",
        type=nonnegative_int,
        default=0,
        metavar="N",
        help="which detection where a frame has several, in file order, counting from 0 "
        "(MediaPipe hands with handedness labels: among those of --hand; default 0)",
    )
    lift.add_argument(
        "--track-id",
        default=None,
        metavar="ID",
        help="a tracker's output (COCO's track_id, as PoseTrack writes it; OpenPose's "
        "person_id; MMPose's track_id): the detections with this id, one person followed "
        "from frame to frame, instead of --person",
    )
    lift.add_argument(
        "--max-boxes",
        type=positive_int,
        default=2000,
        metavar="B",
        help="length boxes kept per chain (default 2000; more: slower, usually tighter)",
    )
    lift.add_argument("--quiet", action="store_true", help="no progress bar, no summary")
    lift.set_defaults(handler=_lift)
    return parser


class _Terminated(BaseException):
    """SIGTERM (``timeout``, ``docker stop``, a batch scheduler) or SIGHUP (the terminal
    closed) raised in the main thread, so that the temporary files of a run are removed on
    the way out, as on Ctrl-C; ``signum`` the signal."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


@contextlib.contextmanager
def _terminate_as_exception() -> Iterator[None]:
    """SIGTERM and SIGHUP raise :class:`_Terminated` while the block runs (in the main
    thread; the handlers before it are put back after)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def terminated(signum: int, frame: Any) -> None:
        raise _Terminated(signum)

    wanted = [signal.SIGTERM] + ([signal.SIGHUP] if hasattr(signal, "SIGHUP") else [])
    before = {sig: signal.signal(sig, terminated) for sig in wanted}
    try:
        yield
    finally:
        for sig, handler in before.items():
            signal.signal(sig, handler)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (0 ok, 2 bad input, 1 other failure,
    130 interrupted, 143 terminated by SIGTERM, 129 by SIGHUP)."""
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as stop:  # --help, --version, argument errors
        code = stop.code
        return code if isinstance(code, int) else (EXIT_OK if code is None else EXIT_USAGE)
    if getattr(args, "handler", None) is None:
        print(
            "artipose: error: expected a command: run, track, refine, lift, experiment or "
            "simulate (see 'artipose --help')",
            file=sys.stderr,
        )
        return EXIT_USAGE

    from .modelfile import InputError

    try:
        with _terminate_as_exception():
            return args.handler(args)
    except _Terminated as stop:
        print("artipose: terminated", file=sys.stderr)
        return 128 + stop.signum  # 143 for SIGTERM, 129 for SIGHUP
    except (InputError, CLIError) as err:
        print(f"artipose: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as err:  # writing the results
        where = f"{err.filename}: " if err.filename else ""
        print(f"artipose: error: {where}{err.strerror or err}", file=sys.stderr)
        return EXIT_FAILURE
    except KeyboardInterrupt:
        print("artipose: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
