"""Figures (Matplotlib figures of their own, written as PNG; pyplot and its backend are
left alone). The core modules never import this one."""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator
from numpy.typing import ArrayLike, NDArray

from .output import atomic_path, figure

__all__ = ["plot_ranges", "plot_gaussian_track", "plot_counts"]


def _label(name: str) -> str:
    if name.startswith("theta_star"):
        return rf"$\theta^*_{{{name[10:]}}}$ [rad]"
    if name.startswith("theta"):
        return rf"$\theta_{{{name[5:]}}}$ [rad]"
    if name.startswith("r") and name[1:].isdigit():
        return rf"$r_{{{name[1:]}}}$ [px]"
    if name in ("u0", "v0"):
        return rf"${name[0]}_0$ [px]"
    if name.startswith("omega_"):
        return rf"$\omega_{{{name[6:]}}}$ [rad]"
    if name.startswith("dtheta"):
        return rf"$\dot\theta_{{{name[6:]}}}$ [rad/frame]"
    return name


def _save(fig, path: str | os.PathLike[str]) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")


def flag_runs(flags: ArrayLike) -> list[tuple[int, int]]:
    """The (first, last) index of each run of True in ``flags`` (T,)."""
    padded = np.concatenate([[False], np.asarray(flags, bool), [False]])
    starts = np.flatnonzero(padded[1:] & ~padded[:-1])
    ends = np.flatnonzero(~padded[1:] & padded[:-1]) - 1
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def _log_ticks(low: float, high: float, most: int = 7) -> list[float]:
    """Tick values for a logarithmic axis over ``[low, high]`` (both > 0) that a reader
    can read values from: the 1-2-5 series, or finer steps (1, 1.5, 2, 3, 4, 5, 6, 8
    per decade, then every integer multiple) where that gives fewer than three ticks;
    at most ``most``; where none of these gives three, the two ends rounded to two
    significant digits (one value where they round alike)."""
    if not (0 < low <= high and math.isfinite(high)):
        raise ValueError(f"_log_ticks: need 0 < low <= high, got {low}, {high}")
    decades = range(math.floor(math.log10(low)) - 1, math.ceil(math.log10(high)) + 1)
    for mantissas in ((1, 2, 5), (1, 1.5, 2, 3, 4, 5, 6, 8), tuple(range(1, 10))):
        ticks = [m * 10.0**e for e in decades for m in mantissas]
        ticks = [t for t in ticks if low * (1 - 1e-9) <= t <= high * (1 + 1e-9)]
        if len(ticks) >= 3:
            step = math.ceil(len(ticks) / most)
            return ticks[::step]
    return sorted({float(f"{low:.2g}"), float(f"{high:.2g}")})


def plot_ranges(
    path: str | os.PathLike[str],
    frames: NDArray,
    names: Sequence[str],
    lower: NDArray,
    upper: NDArray,
    truth: NDArray | None = None,
    *,
    per_region: Sequence[Sequence[tuple[NDArray, NDArray]]] | None = None,
    title: str = "",
    unobserved: NDArray | None = None,
    log_y: bool = False,
    lower_line: bool = False,
    columns: int | None = None,
) -> None:
    """Bounds over time of the named quantities (like thesis fig. 5.12-5.17).

    ``lower``/``upper`` (T, len(names)): the union of the regions; ``truth``
    (T, len(names)) drawn as a line; ``per_region[t]`` the (lower, upper) of each region
    when there are several, drawn as thin segments;
    ``unobserved`` (T, len(names)) bool: frames without an observation of the quantity,
    shaded grey; ``log_y``: a logarithmic value axis (bounds far apart, such as lengths
    whose upper bound is only an assumed maximum); ``lower_line``: the lower bound also
    drawn as a line (where it is what the data taught); ``columns``: that many panels a
    row, filled row by row (so that a chain's bones share a row), instead of two columns
    filled one after the other.
    """
    k = len(names)
    cols = min(k, columns) if columns else (2 if k > 1 else 1)
    rows = int(np.ceil(k / cols))
    width = 6.0 if cols <= 2 else 4.2
    fig, axes = figure(rows, cols, figsize=(width * cols, 2.6 * rows), squeeze=False)
    frames = np.asarray(frames)

    def place(j: int) -> tuple[int, int]:
        return (j // cols, j % cols) if columns else (j % rows, j // rows)

    for j, name in enumerate(names):
        ax = axes[place(j)]
        if unobserved is not None:
            for n, (a, b) in enumerate(flag_runs(unobserved[:, j])):
                ax.axvspan(
                    frames[a] - 0.5,
                    frames[b] + 0.5,
                    color="0.5",
                    alpha=0.18,
                    lw=0,
                    label="not observed" if n == 0 else None,
                )
        if lower_line:
            ax.step(frames, lower[:, j], where="mid", color="tab:blue", lw=0.9, label="lower bound")
        ax.fill_between(
            frames,
            lower[:, j],
            upper[:, j],
            step="mid",
            color="tab:blue",
            alpha=0.25,
            lw=0,
            label="range",
        )
        if per_region is not None:
            first = True
            for t, regs in zip(frames, per_region, strict=True):
                if len(regs) > 1:
                    for lo, hi in regs:
                        label = "one region (of several)" if first else None
                        ax.plot([t, t], [lo[j], hi[j]], color="tab:orange", lw=0.6, label=label)
                        first = False
        if truth is not None:
            ax.plot(frames, truth[:, j], color="k", lw=1.0, label="truth")
        ax.set_ylabel(_label(name))
        values = np.concatenate([np.asarray(lower[:, j], float), np.asarray(upper[:, j], float)])
        values = values[np.isfinite(values)]
        if log_y and values.size and values.min() > 0:
            from matplotlib.ticker import FixedLocator, FormatStrFormatter, NullFormatter

            ax.set_yscale("log")
            ax.yaxis.set_major_locator(FixedLocator(_log_ticks(values.min(), values.max())))
            ax.yaxis.set_major_formatter(FormatStrFormatter("%g"))
            ax.yaxis.set_minor_formatter(NullFormatter())
        ax.grid(alpha=0.3)
    lowest: dict[int, int] = {}  # column -> row of its lowest panel in use
    for j in range(k):
        r, c = place(j)
        lowest[c] = max(lowest.get(c, r), r)
    for c, r in lowest.items():
        axes[r, c].set_xlabel("frame")
        axes[r, c].xaxis.set_major_locator(MaxNLocator(integer=True))
    for j in range(k, rows * cols):
        axes[place(j)].set_visible(False)
    handles: dict[str, Any] = {}
    for ax in axes.flat:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(lab, h)
    fig.legend(handles.values(), handles.keys(), loc="upper right", fontsize=8)
    _tight_with_title(fig, title)
    _save(fig, path)


def _tight_with_title(fig: Figure, title: str) -> None:
    """``fig.tight_layout()`` leaving the top half inch to the figure's ``title`` (tight
    layout alone lets the suptitle overlap the first row of axes)."""
    if not title:
        fig.tight_layout()
        return
    fig.suptitle(title)
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 1.0 - 0.45 / fig.get_figheight()))


def plot_gaussian_track(
    path: str | os.PathLike[str],
    frames: NDArray,
    names: Sequence[str],
    mean: NDArray,
    std: NDArray,
    truth: NDArray | None = None,
    *,
    title: str = "",
) -> None:
    """Mean ± 2σ over time (like thesis fig. 4.5, 4.11-4.14)."""
    k = len(names)
    fig, axes = figure(k, 1, figsize=(7, 2.3 * k), squeeze=False, sharex=True)
    for j, name in enumerate(names):
        ax = axes[j, 0]
        ax.errorbar(
            frames,
            mean[:, j],
            yerr=2 * std[:, j],
            fmt=".",
            ms=3,
            lw=0.7,
            color="tab:red",
            label="mean ± 2σ",
        )
        if truth is not None:
            ax.plot(frames, truth[:, j], "k--", lw=1.0, label="truth")
        ax.set_ylabel(_label(name))
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="best", fontsize=8)
    axes[-1, 0].set_xlabel("frame")
    axes[-1, 0].xaxis.set_major_locator(MaxNLocator(integer=True))
    _tight_with_title(fig, title)
    _save(fig, path)


def plot_counts(
    path: str | os.PathLike[str],
    frames: NDArray,
    counts: NDArray,
    *,
    label: str = "regions",
    title: str = "",
) -> None:
    """Number of regions (or hypotheses) per frame."""
    fig, ax = figure(figsize=(7, 2.2))
    ax.step(frames, counts, where="mid")
    ax.set_xlabel("frame")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylabel(label)
    ax.set_ylim(0, max(2, int(np.max(counts))) + 0.5)
    ax.grid(alpha=0.3)
    if title:
        ax.set_title(title)
    fig.tight_layout()
    _save(fig, path)
