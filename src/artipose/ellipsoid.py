"""Ellipsoid calculus for set-membership estimation (thesis sec. 5.1, 5.3, appendix C).

An ellipsoid is ``E(c, P) = {x : (x - c)^T P^{-1} (x - c) <= 1}`` with ``P``
symmetric positive definite, shape ``(n, n)``. A slab is
``S = {x : |m^T x - rho| <= half_width}``.

The corrected formulas are those of C1-C2 of docs/architecture.md: the stable centre update
``c + k eps P m``, the corrected cubic for the minimum-trace λ, the
determinant criterion of appendix C, clipping of a slab to the ellipsoid's
support interval, a floor on the half-width of vanishing slabs (with outward
rounding) and the guaranteed outer bound of a Minkowski sum for the prediction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq

__all__ = [
    "Ellipsoid",
    "SlabFusion",
    "fuse_slab",
    "min_trace_lambda",
    "min_det_lambda",
    "slab_family",
    "predict_outer",
    "ellipsoid_contains",
    "axis_extent",
]

_CRITERIA = ("trace", "det")
MIN_HALF_WIDTH = 1e-6  # floor of c / sqrt(G): thinner slabs are widened to it (C1)
_EPS = float(np.finfo(float).eps)  # machine epsilon of float64


@dataclass(frozen=True)
class Ellipsoid:
    """``{x : (x - center)^T shape^{-1} (x - center) <= 1}``; center (n,), shape (n, n) SPD."""

    center: NDArray[np.float64]
    shape: NDArray[np.float64]

    @property
    def dim(self) -> int:
        return self.center.shape[0]

    def contains(self, x: ArrayLike, tol: float = 1e-9) -> NDArray[np.bool_]:
        """Whether points ``x`` of shape (..., n) lie inside (Mahalanobis² <= 1 + tol)."""
        return ellipsoid_contains(self.center, self.shape, x, tol)


@dataclass(frozen=True)
class SlabFusion:
    """Result of :func:`fuse_slab`.

    ``empty`` is True when the ellipsoid and the slab do not intersect; then
    ``center`` and ``shape`` are the input unchanged and ``lam`` is NaN.
    """

    center: NDArray[np.float64]
    shape: NDArray[np.float64]
    lam: float
    empty: bool


def ellipsoid_contains(
    center: ArrayLike, shape: ArrayLike, x: ArrayLike, tol: float = 1e-9
) -> NDArray[np.bool_]:
    """Whether points ``x`` (..., n) lie in ``E(center, shape)``, up to ``tol`` in Mahalanobis²."""
    center = np.asarray(center, dtype=float)
    d = np.asarray(x, dtype=float) - center
    chol = np.linalg.cholesky(np.asarray(shape, dtype=float))
    flat = d.reshape(-1, center.shape[0]).T
    y = np.linalg.solve(chol, flat)
    return (np.sum(y * y, axis=0) <= 1.0 + tol).reshape(d.shape[:-1])


def axis_extent(
    center: ArrayLike, shape: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per-axis bounds of the ellipsoid: ``center ± sqrt(diag(shape))``."""
    center = np.asarray(center, dtype=float)
    half = np.sqrt(np.maximum(np.diag(shape), 0.0))
    return center - half, center + half


def min_trace_lambda(G: float, mu: float, gamma: float, eps: float, c: float) -> float:
    """λ >= 0 that minimises ``tr P_new`` for the family of eq. 5.3 (corrected eq. 5.8-5.11).

    Parameters
    ----------
    G : float
        ``m^T P m`` (> 0).
    mu : float
        ``tr P``.
    gamma : float
        ``m^T P^2 m``.
    eps : float
        ``rho - m^T center``.
    c : float
        Slab half-width (> 0).

    Notes
    -----
    ``λ`` is the one positive real root of ``λ³ + b1 λ² + b2 λ + b3`` with
    ``b1 = 3/G``, ``b2 = [Gμ(3c² - ε²) - γ(2(c² - ε²) + G)] / [G²c²D]``,
    ``b3 = [μ(c² - ε²) - γ] / [G²c²D]`` and ``D = μG - γ`` (the thesis prints
    ``2(c² - ε)`` in ``b2``). If ``μ(c² - ε²) >= γ`` the minimum is at 0.
    """
    c2, e2 = c * c, eps * eps
    if mu * (c2 - e2) >= gamma:
        return 0.0
    D = mu * G - gamma
    if D <= 0.0:  # n = 1 or m along the only axis of P: no trade-off, a tight section
        return 1.0 / (c * math.sqrt(G)) if c > 0 else math.inf
    den = G * G * c2 * D
    b1 = 3.0 / G
    b2 = (G * mu * (3.0 * c2 - e2) - gamma * (2.0 * (c2 - e2) + G)) / den
    b3 = (mu * (c2 - e2) - gamma) / den

    hi = 1.0 + max(abs(b1), abs(b2), abs(b3))  # Cauchy bound of the roots
    return _positive_root(b1, b2, b3, hi)


def _positive_root(b1: float, b2: float, b3: float, hi: float) -> float:
    """The root in ``(0, hi)`` of ``λ³ + b1 λ² + b2 λ + b3`` (negative at 0, positive at ``hi``).

    Newton's method safeguarded by bisection (the bracket always holds the
    root); falls back to Brent's method if it has not converged.
    """
    lo = 0.0
    lam = 0.5 * hi
    for _ in range(100):
        f = ((lam + b1) * lam + b2) * lam + b3
        if f > 0.0:
            hi = lam
        else:
            lo = lam
        df = (3.0 * lam + 2.0 * b1) * lam + b2
        step = f / df if df > 0.0 else math.inf
        new = lam - step
        if not (lo < new < hi):
            new = 0.5 * (lo + hi)
        if abs(new - lam) <= 1e-13 * max(new, 1e-300) or hi - lo <= 1e-13 * hi:
            return new
        lam = new

    def cubic(x: float) -> float:
        return ((x + b1) * x + b2) * x + b3

    return brentq(cubic, lo, hi, xtol=1e-14 * hi, rtol=1e-12)


def min_det_lambda(G: float, eps: float, c: float, n: int) -> float:
    """λ >= 0 that minimises ``det P_new`` (appendix C, eq. C.1-C.6, correct as printed).

    Root of ``a1 λ² + a2 λ + a3`` with ``a1 = (n-1)c²G²``,
    ``a2 = G((2n-1)c² - G + ε²)``, ``a3 = n(c² - ε²) - G``; 0 when ``a3 >= 0``.
    The root is computed as ``-2 a3 / (a2 + sqrt(a2² - 4 a1 a3))`` (no cancellation).
    """
    c2, e2 = c * c, eps * eps
    a3 = n * (c2 - e2) - G
    if a3 >= 0.0:
        return 0.0
    a1 = (n - 1) * c2 * G * G
    a2 = G * ((2 * n - 1) * c2 - G + e2)
    if a1 == 0.0:
        # n = 1: no trade-off, the tight section as in min_trace_lambda (the minimum is at
        # λ -> ∞, which would give 0 · ∞)
        return -a3 / a2 if a2 > 0 else (1.0 / (c * math.sqrt(G)) if c > 0 else math.inf)
    return -2.0 * a3 / (a2 + math.sqrt(a2 * a2 - 4.0 * a1 * a3))


def slab_family(
    center: NDArray[np.float64],
    shape: NDArray[np.float64],
    m: NDArray[np.float64],
    rho: float,
    c: float,
    lam: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The member of eq. 5.3 for a given ``λ >= 0``: ``(center_new, shape_new)``.

    ``Q = P - k (Pm)(Pm)^T`` with ``k = λ / (1 + λG)``, ``z = 1 + λc² - kε²``,
    ``center_new = center + k ε P m`` (stable form of eq. 5.12), ``shape_new = z Q``.
    Every ``λ >= 0`` gives an ellipsoid containing ``E ∩ S``.
    """
    Pm = shape @ m
    G = float(m @ Pm)
    eps = rho - float(m @ center)
    k = lam / (1.0 + lam * G)
    z = 1.0 + lam * c * c - k * eps * eps
    new_center = center + (k * eps) * Pm
    new_shape = z * (shape - k * np.outer(Pm, Pm))
    return new_center, 0.5 * (new_shape + new_shape.T)


def fuse_slab(
    center: ArrayLike,
    shape: ArrayLike,
    m: ArrayLike,
    rho: float,
    half_width: float,
    *,
    criterion: str = "trace",
    clip: bool = True,
) -> SlabFusion:
    """Smallest member (by trace or determinant) of the ellipsoids containing ``E ∩ S``.

    Parameters
    ----------
    center : (n,) array
    shape : (n, n) array, SPD
    m : (n,) array
        Slab normal (any non-zero scale).
    rho : float
        Slab offset: ``S = {x : |m^T x - rho| <= half_width}``.
    half_width : float
        ``c >= 0``, in the units of ``m^T x``.
    criterion : {"trace", "det"}
        Minimum trace (default; the thesis' choice) or minimum determinant.
    clip : bool
        Clip the slab to the ellipsoid's support interval along ``m`` first
        (C1; never worse, and the first remedy of sec. 5.7.5).

    Returns
    -------
    SlabFusion
    """
    if criterion not in _CRITERIA:
        raise ValueError(f"criterion must be one of {_CRITERIA}, got {criterion!r}")
    center = np.asarray(center, dtype=float)
    shape = np.asarray(shape, dtype=float)
    m = np.asarray(m, dtype=float)
    Pm = shape @ m
    G = float(m @ Pm)
    if not G > 0.0:
        raise ValueError("slab normal m must be non-zero and shape positive definite")
    sqrt_g = math.sqrt(G)
    # normalise so that m^T P m = 1: eps and c in units of the ellipsoid's half-width along m
    eps = (rho - float(m @ center)) / sqrt_g
    c = half_width / sqrt_g
    if abs(eps) > c + 1.0:
        return SlabFusion(center, shape, math.nan, True)
    if c >= abs(eps) + 1.0:  # the slab contains the ellipsoid
        return SlabFusion(center, shape, 0.0, False)
    if clip:
        lo, hi = max(eps - c, -1.0), min(eps + c, 1.0)
        eps, c = 0.5 * (lo + hi), 0.5 * (hi - lo)
    u = Pm / sqrt_g  # P m' for the normalised m' = m / sqrt(G)
    # a vanishing slab: floor its half-width (the exact section by the mid-plane is not an
    # outer bound of E ∩ S near a tangent cap, and λ would grow without bound)
    c = max(c, MIN_HALF_WIDTH)
    n = center.shape[0]
    if criterion == "trace":
        mu = float(shape.trace())
        gamma = float(u @ u)
        lam = min_trace_lambda(1.0, mu, gamma, eps, c)
    else:
        lam = min_det_lambda(1.0, eps, c, n)
    k = lam / (1.0 + lam)
    z = 1.0 + lam * c * c - k * eps * eps
    # round outwards: the rank-one downdate loses about n ε λ of relative accuracy
    z *= 1.0 + 4.0 * n * _EPS * (1.0 + lam)
    new_center = center + (k * eps) * u
    new_shape = z * (shape - k * (u[:, None] * u[None, :]))
    return SlabFusion(new_center, 0.5 * (new_shape + new_shape.T), lam / G, False)


def predict_outer(
    center: ArrayLike,
    shape: ArrayLike,
    A: ArrayLike | None,
    W: ArrayLike,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Outer ellipsoid of ``A E(center, shape) ⊕ E(0, W)`` with minimum trace (C2).

    ``M(p) = (1 + 1/p) A P A^T + (1 + p) W`` contains the Minkowski sum for any
    ``p > 0``; ``p* = sqrt(tr(A P A^T) / tr W)`` minimises its trace. (The thesis'
    ``P + Δu I`` is not an outer bound in general.) ``W`` may be singular
    (PSD): e.g. zero on the link lengths, which do not change.

    Returns
    -------
    center : (n,) array, ``A @ center``
    shape : (n, n) array
    """
    center = np.asarray(center, dtype=float)
    shape = np.asarray(shape, dtype=float)
    W = np.asarray(W, dtype=float)
    if A is not None:
        A = np.asarray(A, dtype=float)
        center = A @ center
        shape = A @ shape @ A.T
    tr_w = float(np.trace(W))
    tr_p = float(np.trace(shape))
    if tr_w <= 0.0:
        return center, shape
    if tr_p <= 0.0:  # a point maps to the noise ellipsoid itself
        return center, 0.5 * (W + W.T)
    p = math.sqrt(tr_p / tr_w)
    out = (1.0 + 1.0 / p) * shape + (1.0 + p) * W
    return center, 0.5 * (out + out.T)
