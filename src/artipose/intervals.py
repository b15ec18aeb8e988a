"""Interval propagation of linear constraints over a box (C4 of docs/architecture.md).

The guides of a region (thesis eq. 5.17-5.18) are a box. Linear constraints
``a_k^T z <= b_k`` cut it further: for every row and every variable ``j`` with
``a_kj != 0``, ``a_kj z_j <= b_k - Σ_{i≠j} min(a_ki z_i)`` over the box. Repeating
this to a fixed point never removes a point that satisfies every constraint
(it is sound), and it is cheap: one vectorised pass per sweep.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["Box", "propagate"]


@dataclass(frozen=True)
class Box:
    """Axis-aligned box ``lower <= z <= upper``; ``empty`` when some ``lower > upper``."""

    lower: NDArray[np.float64]
    upper: NDArray[np.float64]

    @property
    def empty(self) -> bool:
        return bool(np.any(self.lower > self.upper))


def propagate(
    lower: NDArray[np.float64],
    upper: NDArray[np.float64],
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    *,
    max_sweeps: int = 30,
    tol: float = 1e-9,
) -> Box:
    """Contract the box ``[lower, upper]`` (k,) by the rows ``a`` (K, k) ``<= b`` (K,).

    Returns the contracted box; it is empty (``lower > upper`` somewhere) when
    the constraints and the box have no common point that propagation can see.
    """
    lo = np.array(lower, dtype=float)
    hi = np.array(upper, dtype=float)
    if a.shape[0] == 0:
        return Box(lo, hi)
    pos = a > 0
    neg = a < 0
    safe_a = np.where(pos | neg, a, 1.0)
    b_col = b[:, None]
    for _ in range(max_sweeps):  # array methods rather than np.max etc.: these are small
        mins = np.where(pos, a * lo, np.where(neg, a * hi, 0.0))  # (K, k)
        slack = b_col - (mins.sum(axis=1, keepdims=True) - mins)  # bound on a_kj z_j
        bound = slack / safe_a
        nlo = np.maximum(lo, np.where(neg, bound, -np.inf).max(axis=0))
        nhi = np.minimum(hi, np.where(pos, bound, np.inf).min(axis=0))
        change = max((nlo - lo).max(), (hi - nhi).max())
        lo, hi = nlo, nhi
        if change <= tol or (lo > hi + tol).any():
            break
    return Box(lo, hi)
