"""The beam's probabilities and its stored tree (thesis sec. 2.7, eq. 2.11-2.13, fig. 2.30).

The finger prior around one prediction (eq. 2.12, with a flat share beyond the thesis:
:func:`finger_log_prior`), the sum over the mixture of predictions in log space
(eq. 2.13, :func:`logaddexp_rows`), the posterior normalised over the candidates
(eq. 2.11, :func:`posterior`), backtracking the parent pointers from the best final
hypothesis (fig. 2.30, :func:`backtrack`) and the smoothed path's average over
neighbouring frames (beyond the thesis, :func:`smooth_path`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "LOG_TINY",
    "finger_log_prior",
    "logaddexp_rows",
    "posterior",
    "backtrack",
    "PATH_ANGLES",
    "smooth_path",
]

LOG_TINY = -1e30  # the log of a probability that is zero (outside every neighbourhood)


def finger_log_prior(
    angles: NDArray[np.float64],
    predicted: NDArray[np.float64],
    sigma: NDArray[np.float64],
    neighbourhood: float,
    surprise: float,
) -> NDArray[np.float64]:
    """Log prior of one finger's angles (G, 4): eq. 2.12 — ``N(predicted, sigma^2)`` inside
    the neighbourhood ``|z| <= neighbourhood``, zero outside — mixed with weight
    ``surprise`` of a flat component over the joint range (beyond the thesis: motion that
    breaks the linear prediction, as a finger folding within two frames, keeps a small
    prior instead of none). Unnormalised: the Gaussian's peak is 1 and the flat part is
    ``surprise`` everywhere."""
    z = (angles - predicted) / sigma
    inside = np.all(np.abs(z) <= neighbourhood + 1e-9, axis=1)
    gauss = np.where(inside, np.log1p(-surprise) - 0.5 * (z * z).sum(axis=1), LOG_TINY)
    if surprise == 0:  # the thesis' prior: logaddexp(gauss, log 0) is gauss
        return gauss
    return np.logaddexp(gauss, np.log(surprise))


def logaddexp_rows(terms: NDArray[np.float64]) -> NDArray[np.float64]:
    """``np.logaddexp.reduce(terms, axis=0)`` for terms (P, N) that are either ``LOG_TINY``
    or far above it: the same sequence of ``logaddexp`` down the rows, evaluated only where
    both operands are above ``LOG_TINY`` (elsewhere ``logaddexp`` returns the larger one
    exactly: ``exp`` of the difference is 0)."""
    live = terms > LOG_TINY / 2
    acc = terms[0].copy()
    acc_live = live[0].copy()
    for t, t_live in zip(terms[1:], live[1:], strict=True):
        both = np.flatnonzero(acc_live & t_live)
        merged = np.logaddexp(acc[both], t[both])
        np.maximum(acc, t, out=acc)
        acc[both] = merged
        acc_live |= t_live
    return acc


def posterior(log_prior: NDArray[np.float64], log_lik: NDArray[np.float64]) -> NDArray[np.float64]:
    """Eq. 2.11: ``P_b prod p(x_n|theta_j)`` normalised over the candidates (log inputs)."""
    a = np.asarray(log_prior, float) + np.asarray(log_lik, float)
    if a.size == 0:
        return a
    top = a.max()
    if not np.isfinite(top):
        return np.full_like(a, 1.0 / a.size)
    w = np.exp(a - top)
    return w / w.sum()


def backtrack(parents: Sequence[Sequence[int | None]], last: int) -> list[int]:
    """Follow parent pointers back from hypothesis ``last`` of the final frame (fig. 2.30).

    ``parents[k][j]`` is the parent of hypothesis ``j`` at frame ``k``: an index into the
    most recent earlier frame that has hypotheses (frames without any — no hand, unreadable
    — are skipped), or None where a track (re)starts. Before a restart the path goes on
    from that segment's best final hypothesis (index 0). Returns one index per frame, -1
    for frames with no hypothesis.
    """
    path = [-1] * len(parents)
    j: int | None = last
    for k in range(len(parents) - 1, -1, -1):
        if not parents[k]:
            continue
        if j is None or not 0 <= j < len(parents[k]):
            j = 0
        path[k] = j
        j = parents[k][j]
    return path


PATH_ANGLES = slice(2, 5)  # the palm's phi, psi, chi: averaged as angles (wrapped)


def smooth_path(
    poses: NDArray[np.float64], joined: NDArray[np.bool_], weight: float
) -> NDArray[np.float64]:
    """The path's poses averaged over neighbouring frames (beyond the thesis).

    ``poses`` (T, 25), NaN rows where the path has no pose; ``joined`` (T,) whether
    frame ``k``'s pose continues from frame ``k - 1``'s (False at a (re)start and after a
    frame without a pose). Each pose becomes the weighted mean of itself (weight 1) and
    of the joined neighbours either side (``weight`` each): with both, the kernel
    ``(w, 1, w) / (1 + 2w)``. The palm angles (``phi, psi, chi``) are averaged by their
    differences wrapped to ``(-pi, pi]``; a mean of poses within the joint ranges stays
    within them. ``weight`` 0 returns a copy. Backtracking (fig. 2.30) picks one
    hypothesis a frame, each one polished to its own frame; averaging three frames of a
    smooth motion takes out part of each frame's independent error.
    """
    poses = np.asarray(poses, dtype=float)
    joined = np.asarray(joined, dtype=bool)
    if poses.ndim != 2 or joined.shape != (len(poses),):
        raise ValueError(
            f"expected poses (T, D) and joined (T,), got {poses.shape} and {joined.shape}"
        )
    if not weight >= 0:
        raise ValueError(f"weight must be >= 0, not {weight!r}")
    out = poses.copy()
    if weight == 0 or len(poses) < 2:
        return out
    ok = ~np.isnan(poses).any(axis=1)
    link = joined[1:] & ok[1:] & ok[:-1]  # (T-1,) frames k and k+1 are neighbours
    diff = np.zeros((2, *poses.shape))  # neighbour - own pose: before (0), after (1)
    w = np.zeros((2, len(poses)))
    step = np.where(link[:, None], poses[:-1] - poses[1:], 0.0)
    step[:, PATH_ANGLES] = (step[:, PATH_ANGLES] + np.pi) % (2 * np.pi) - np.pi
    diff[0, 1:] = step
    diff[1, :-1] = -step
    w[0, 1:] = weight * link
    w[1, :-1] = weight * link
    shift = (w[..., None] * diff).sum(axis=0) / (1.0 + w.sum(axis=0))[:, None]
    out[ok] += shift[ok]
    return out
