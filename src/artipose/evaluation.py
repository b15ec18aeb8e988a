"""What the evaluation commands share (``python -m artipose.track``, ``twoway``,
``pipeline``, ``ambiguity``, ``observability``): their ``--scenarios``/``--seeds``/``--jobs``
arguments and ``--set NAME=VALUE`` items, a pool of worker processes over the runs, and
the bootstrap interval of a total over seeds."""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

__all__ = ["add_run_arguments", "map_jobs", "split_override", "total_interval"]


def add_run_arguments(parser: Any, seeds: Sequence[int]) -> None:
    """The evaluation commands' ``--scenarios``, ``--seeds`` (default ``seeds``; each a
    non-negative integer or an inclusive range ``A-B``) and ``--jobs`` (a positive
    integer) on the argparse ``parser``."""
    from .cli import add_seeds_argument, positive_int
    from .handsim import SCENARIOS

    parser.add_argument(
        "--scenarios",
        nargs="+",
        default=list(SCENARIOS),
        choices=SCENARIOS,
        help="simulated scenarios to run (default: all four)",
    )
    add_seeds_argument(parser, seeds)
    parser.add_argument("--jobs", type=positive_int, default=1, help="worker processes (default 1)")


def split_override(item: str, known: Sequence[str]) -> tuple[str, str]:
    """A ``--set`` item ``NAME=VALUE`` as ``(NAME, VALUE text)``; ValueError listing the
    ``known`` names (in their order) when it has no ``=`` or NAME is not one of them."""
    name, sep, text = item.partition("=")
    name = name.strip()
    if not sep or name not in known:
        raise ValueError(f"--set {item!r}: expected NAME=VALUE with NAME one of {', '.join(known)}")
    return name, text


def map_jobs(fn: Callable[[Any], Any], work: Sequence[Any], jobs: int, progress: bool) -> list:
    """``[fn(w) for w in work]`` in ``jobs`` worker processes (1: in this one), in order,
    with a progress bar on stderr."""
    from tqdm import tqdm

    if jobs > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(jobs) as pool:
            it = pool.map(fn, work)
            return list(tqdm(it, total=len(work), desc="evaluate", disable=not progress))
    return [fn(w) for w in tqdm(work, desc="evaluate", disable=not progress)]


def total_interval(
    per_seed: Sequence[float], confidence: float = 0.95, resamples: int = 4000, seed: int = 0
) -> tuple[float, float]:
    """The bootstrap interval (``scipy.stats.bootstrap``, BCa, seeds resampled with
    replacement) of the total of ``per_seed`` (e.g. lost frames, one value per seed):
    ``(low, high)``. A comparison of two settings whose totals lie inside each other's
    interval says nothing: on ``random`` the lost frames of one seed range from 0 to 47,
    so a change of the search moves the total of 12 seeds by tens of frames from chance.
    For counts that skewed (most seeds 0, a few large) and 36 seeds the 95 % interval
    covers the expected total about 90 % of the time (``tests/test_track.py``), so it is
    if anything too narrow. Where every value is the same the interval is that total;
    where BCa is undefined (a degenerate resample), the percentile interval is used."""
    from scipy import stats

    values = np.asarray(per_seed, float)
    if values.size == 0:
        return (0.0, 0.0)
    if np.all(values == values[0]):
        total = float(values.sum())
        return (total, total)
    for method in ("BCa", "percentile"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", stats.DegenerateDataWarning)
            res = stats.bootstrap(
                (values,),
                np.sum,
                confidence_level=confidence,
                n_resamples=resamples,
                method=method,
                rng=np.random.default_rng(seed),
            )
        lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
        if np.isfinite(lo) and np.isfinite(hi):
            break
    return (lo, hi)
