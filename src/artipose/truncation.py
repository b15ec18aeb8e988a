"""Moments of a Gaussian cut by linear inequalities (thesis sec. 4.4, appendix B).

Corrected closed forms (C3 of docs/architecture.md). For ``x ~ N(q, Q)`` and ``φ^T x <= b``, with
``s = sqrt(φ^T Q φ)`` and ``c = (b - φ^T q)/s`` the standardised distance of the
face (negative: the mean violates the constraint), the truncated part has

``q_new = q + (μ_c / s) Q φ`` and ``Q_new = Q - (1 - S11) (Qφ)(Qφ)^T / s²``

with ``μ_c = -pdf(c)/cdf(c)`` computed as ``-sqrt(2/π) / erfcx(-c/√2)`` (the
thesis' ``erf`` form is wrong by 1.9 % at c = -8 and infinite below c = -10)
and ``S11 = 1 + c μ_c - μ_c²`` (an asymptotic series for c < -30, where that
difference cancels).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import erfcx
from scipy.stats import truncnorm

__all__ = [
    "Gaussian",
    "standard_truncated_moments",
    "interval_truncated_moments",
    "truncate",
    "truncate_interval",
    "truncate_all",
    "SKIP_DISTANCE",
]

_SQRT_2_OVER_PI = math.sqrt(2.0 / math.pi)
SKIP_DISTANCE = 8.0  # faces further than 8σ from the mean cut less than 1e-15 of the mass


@dataclass(frozen=True)
class Gaussian:
    """``N(mean, cov)``: mean (n,), cov (n, n) symmetric positive (semi-)definite."""

    mean: NDArray[np.float64]
    cov: NDArray[np.float64]


def standard_truncated_moments(c: float) -> tuple[float, float]:
    """Mean and variance of ``z ~ N(0, 1)`` conditioned on ``z <= c`` (eq. B.11-B.12 corrected)."""
    if c < -30.0:
        x = -c
        inv2 = 1.0 / (x * x)
        # var = x^-2 - 6x^-4 + 50x^-6 - 518x^-8 + 6354x^-10 - 89782x^-12
        poly = (
            (((-89782.0 * inv2 + 6354.0) * inv2 - 518.0) * inv2 + 50.0) * inv2 - 6.0
        ) * inv2 + 1.0
        var = inv2 * poly
        ratio = _SQRT_2_OVER_PI / float(erfcx(-c / math.sqrt(2.0)))
        return -ratio, var
    ratio = _SQRT_2_OVER_PI / float(erfcx(-c / math.sqrt(2.0)))
    mu = -ratio
    return mu, 1.0 + c * mu - mu * mu


def interval_truncated_moments(lo: float, hi: float) -> tuple[float, float]:
    """Mean and variance of ``z ~ N(0, 1)`` conditioned on ``lo <= z <= hi``.

    Simon & Simon (2010) closed form where it is well conditioned; SciPy's
    ``truncnorm`` (log-space) in the tails where the ``erf`` difference cancels.
    """
    if hi <= lo:
        raise ValueError(f"empty interval [{lo}, {hi}]")
    if math.isinf(lo) and lo < 0:
        return standard_truncated_moments(hi)
    if math.isinf(hi) and hi > 0:
        mu, var = standard_truncated_moments(-lo)
        return -mu, var
    den = math.erf(hi / math.sqrt(2.0)) - math.erf(lo / math.sqrt(2.0))
    if den > 1e-3 and max(abs(lo), abs(hi)) < 8.0:
        alpha = _SQRT_2_OVER_PI / den
        el, eh = math.exp(-0.5 * lo * lo), math.exp(-0.5 * hi * hi)
        mu = alpha * (el - eh)
        s11 = alpha * (el * (lo - 2 * mu) - eh * (hi - 2 * mu)) + mu * mu + 1.0
        return mu, s11  # S11 is the variance about the truncated mean
    if hi - lo < 1.0:
        # narrow interval: quadrature of the density on it, shifted to avoid underflow
        nodes, weights = np.polynomial.legendre.leggauss(48)
        half, mid = 0.5 * (hi - lo), 0.5 * (hi + lo)
        u = half * nodes  # offsets from the midpoint
        w = weights * np.exp(-mid * u - 0.5 * u * u)  # density / pdf(mid), no underflow
        w /= w.sum()
        du = float(w @ u)
        var = float(w @ (u - du) ** 2)
        return mid + du, max(var, 0.0)
    mean, var = truncnorm.stats(lo, hi, moments="mv")
    return float(mean), float(var)


def _rank_one(g: Gaussian, phi: NDArray[np.float64], s: float, mu: float, var: float) -> Gaussian:
    Qphi = g.cov @ phi
    mean = g.mean + (mu / s) * Qphi
    cov = g.cov - ((1.0 - var) / (s * s)) * np.outer(Qphi, Qphi)
    return Gaussian(mean, 0.5 * (cov + cov.T))


def truncate(g: Gaussian, phi: ArrayLike, b: float) -> Gaussian:
    """Moments of ``g`` restricted to the half-space ``φ^T x <= b``."""
    phi = np.asarray(phi, dtype=float)
    s2 = float(phi @ g.cov @ phi)
    if s2 <= 0.0:
        return g
    s = math.sqrt(s2)
    c = (b - float(phi @ g.mean)) / s
    if c > SKIP_DISTANCE:
        return g
    mu, var = standard_truncated_moments(c)
    return _rank_one(g, phi, s, mu, var)


def truncate_interval(g: Gaussian, phi: ArrayLike, lo: float, hi: float) -> Gaussian:
    """Moments of ``g`` restricted to ``lo <= φ^T x <= hi`` (two-sided, Simon & Simon 2010)."""
    phi = np.asarray(phi, dtype=float)
    s2 = float(phi @ g.cov @ phi)
    if s2 <= 0.0:
        return g
    s = math.sqrt(s2)
    m = float(phi @ g.mean)
    mu, var = interval_truncated_moments((lo - m) / s, (hi - m) / s)
    return _rank_one(g, phi, s, mu, var)


def truncate_all(g: Gaussian, phi: ArrayLike, b: ArrayLike) -> tuple[Gaussian, NDArray[np.float64]]:
    """Cut ``g`` by every half-space ``φ_k^T x <= b_k`` in turn (sec. 4.4).

    The faces are taken in descending order of their standardised distance
    ``c_k`` from the original mean, as the thesis prescribes; the sequence is
    an approximation that depends on this order.

    Returns
    -------
    Gaussian
        The truncated moments.
    c : (K,) array
        The standardised distances ``c_k`` at the original mean (a mean that
        violates face ``k`` has ``c_k < 0``); callers use them to reject
        hypotheses far outside the constraints.
    """
    phi = np.asarray(phi, dtype=float)
    b = np.asarray(b, dtype=float)
    if phi.shape[0] == 0:
        return g, np.zeros(0)
    s = np.sqrt(np.maximum(np.einsum("ki,ij,kj->k", phi, g.cov, phi), 1e-300))
    c = (b - phi @ g.mean) / s
    for k in np.argsort(-c):
        if c[k] > SKIP_DISTANCE:
            continue
        g = truncate(g, phi[k], b[k])
    return g, c
