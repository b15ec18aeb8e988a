"""Gaussian truncation (artipose.truncation) against SciPy, mpmath and Monte Carlo.

Monte Carlo tolerances are 6 standard errors estimated from the samples themselves
(mean: sqrt(var/N); covariance entry (i, j): sqrt((E[d_i² d_j²] - cov_ij²)/N)); with a
few hundred compared numbers per run a 6-sigma miss has probability ~1e-6.
"""

from __future__ import annotations

import math

import mpmath
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import truncnorm

from artipose.truncation import (
    Gaussian,
    interval_truncated_moments,
    standard_truncated_moments,
    truncate,
    truncate_all,
    truncate_interval,
)

SEEDS = st.integers(0, 2**32 - 1)
N_MC = 400_000
N_SE = 6.0

# ---------------------------------------------------------------- references


def mp_interval_moments(lo: float, hi: float) -> tuple[float, float]:
    """Mean and variance of N(0, 1) on [lo, hi] in 60-digit arithmetic (inf allowed)."""
    with mpmath.workdps(60):
        return _mp_interval_moments(lo, hi)


def _mp_interval_moments(lo: float, hi: float) -> tuple[float, float]:
    a = mpmath.mpf(lo) if math.isfinite(lo) else mpmath.mpf("-inf")
    b = mpmath.mpf(hi) if math.isfinite(hi) else mpmath.mpf("inf")
    # the mass from the side nearer zero, so that far tails do not cancel
    Z = mpmath.ncdf(-a) - mpmath.ncdf(-b) if a >= 0 else mpmath.ncdf(b) - mpmath.ncdf(a)
    pa = mpmath.npdf(a) if mpmath.isfinite(a) else mpmath.mpf(0)
    pb = mpmath.npdf(b) if mpmath.isfinite(b) else mpmath.mpf(0)
    apa = a * pa if mpmath.isfinite(a) else mpmath.mpf(0)
    bpb = b * pb if mpmath.isfinite(b) else mpmath.mpf(0)
    mean = (pa - pb) / Z
    second = 1 + (apa - bpb) / Z
    return float(mean), float(second - mean * mean)


def random_gaussian(rng: np.random.Generator, n: int) -> Gaussian:
    B = rng.normal(size=(n, n))
    cov = B @ B.T + 0.1 * np.eye(n)
    cov = 0.5 * (cov + cov.T) * rng.uniform(0.5, 20.0)
    return Gaussian(rng.normal(size=n) * 3.0, cov)


def mc_moments(samples: np.ndarray):
    """Sample mean, covariance and their standard errors."""
    N = samples.shape[0]
    mean = samples.mean(axis=0)
    d = samples - mean
    cov = d.T @ d / N
    se_mean = np.sqrt(np.diag(cov) / N)
    fourth = np.einsum("ki,kj->ij", d * d, d * d) / N
    se_cov = np.sqrt(np.maximum(fourth - cov * cov, 0.0) / N)
    return mean, cov, se_mean, se_cov


def assert_matches_mc(g: Gaussian, samples: np.ndarray):
    mean, cov, se_mean, se_cov = mc_moments(samples)
    assert samples.shape[0] > 5000, "too few accepted samples for a meaningful comparison"
    np.testing.assert_array_less(np.abs(g.mean - mean), N_SE * se_mean + 1e-12)
    np.testing.assert_array_less(np.abs(g.cov - cov), N_SE * se_cov + 1e-12)


def assert_sym_psd(cov: np.ndarray):
    np.testing.assert_array_equal(cov, cov.T)
    w = np.linalg.eigvalsh(cov)
    assert w.min() >= -1e-12 * abs(w).max()


# ---------------------------------------------------------------- standard moments

WIDE_C = [-1000.0, -50.0, -31.0, -30.0001, -30.0, -29.9999, -29.0, -10.0, -8.0, -3.0, 0.0, 5.0]


@pytest.mark.parametrize("c", WIDE_C[1:])  # SciPy itself fails at -1000 (RuntimeWarning)
def test_standard_moments_against_scipy_truncnorm(c):
    mu, var = standard_truncated_moments(c)
    ref_mu, ref_var = (float(v) for v in truncnorm.stats(-np.inf, c, moments="mv"))
    assert mu == pytest.approx(ref_mu, rel=1e-6)
    assert var == pytest.approx(ref_var, rel=1e-6)


@pytest.mark.parametrize("c", [*WIDE_C, 8.0, 10.0, 30.0])
def test_standard_moments_against_high_precision(c):
    mu, var = standard_truncated_moments(c)
    ref_mu, ref_var = mp_interval_moments(-math.inf, c)
    # mean: erfcx(-c/√2) ~ 2 exp(c²/2) carries the rounding of c²/2 (~ c² 1e-16 relative,
    # 1e-13 at c = 30); variance: the closed form loses ~log10(c²) digits to cancellation
    # just above -30, the series is accurate below
    assert mu == pytest.approx(ref_mu, rel=1e-12, abs=1e-300)
    assert var == pytest.approx(ref_var, rel=1e-8)
    assert 0.0 < var <= 1.0
    assert mu <= 0.0 and mu <= c


@settings(max_examples=60, deadline=None)
@given(c=st.floats(-200.0, 12.0))
def test_standard_moments_are_continuous_and_valid(c):
    mu, var = standard_truncated_moments(c)
    assert mu < min(c, 0.0) or (mu == 0.0 and c > 30)  # E[z | z <= c] < c
    assert 0.0 < var <= 1.0
    ref_mu, ref_var = mp_interval_moments(-math.inf, c)
    assert var == pytest.approx(ref_var, rel=1e-8)
    assert mu == pytest.approx(ref_mu, rel=1e-12, abs=1e-300)


@pytest.mark.parametrize("c", [-2.0, -0.5, 0.0, 1.0, 3.0])
def test_standard_moments_against_monte_carlo(c):
    rng = np.random.default_rng(int(1000 * (c + 10)))
    z = rng.standard_normal(2_000_000)
    z = z[z <= c]
    mu, var = standard_truncated_moments(c)
    m, v = z.mean(), z.var()
    se_m = math.sqrt(v / z.size)
    se_v = math.sqrt((np.mean((z - m) ** 4) - v * v) / z.size)
    assert abs(mu - m) <= N_SE * se_m
    assert abs(var - v) <= N_SE * se_v


# ---------------------------------------------------------------- interval moments


@pytest.mark.parametrize(
    ("lo", "hi"),
    [
        (-1.0, 1.0),
        (-0.5, 2.0),
        (0.3, 1.2),
        (2.0, 3.0),
        (4.5, 6.0),  # tail: the erf difference cancels, SciPy branch
        (-12.0, -9.0),
        (30.0, 31.0),
        (-9.0, 9.0),
        (7.9, 8.1),
        (-20.0, 0.5),  # one-sided-like
        (-0.5, 30.0),
        (6.0, 40.0),
        (-math.inf, -35.0),
        (35.0, math.inf),
        (-math.inf, 0.7),
        (-0.7, math.inf),
    ],
)
def test_interval_moments_against_high_precision(lo, hi):
    mu, var = interval_truncated_moments(lo, hi)
    ref_mu, ref_var = mp_interval_moments(lo, hi)
    assert mu == pytest.approx(ref_mu, rel=1e-10, abs=1e-14)
    assert var == pytest.approx(ref_var, rel=1e-6)
    assert lo <= mu <= hi
    assert 0.0 < var <= 1.0


@pytest.mark.parametrize(("lo", "hi"), [(0.5, 0.5 + 1e-7), (10.0, 10.0 + 1e-6), (-1e-8, 1e-8)])
def test_interval_moments_narrow_interval(lo, hi):
    mu, var = interval_truncated_moments(lo, hi)
    ref_mu, ref_var = mp_interval_moments(lo, hi)
    assert lo <= mu <= hi
    assert mu == pytest.approx(ref_mu, abs=1e-3 * (hi - lo))
    assert var == pytest.approx(ref_var, rel=1e-2)  # ~ width² / 12


def test_interval_moments_reject_empty_interval():
    with pytest.raises(ValueError, match="empty interval"):
        interval_truncated_moments(1.0, 1.0)
    with pytest.raises(ValueError, match="empty interval"):
        interval_truncated_moments(2.0, -1.0)


# ---------------------------------------------------------------- truncate vs Monte Carlo


@pytest.mark.parametrize("seed", range(8))
def test_truncate_against_monte_carlo(seed):
    rng = np.random.default_rng(seed)
    n = 2 + seed % 4
    g = random_gaussian(rng, n)
    phi = rng.normal(size=n)
    s = math.sqrt(phi @ g.cov @ phi)
    c = [-1.5, -0.5, 0.0, 0.7, 1.5, 2.5, -1.0, 0.3][seed]
    b = phi @ g.mean + c * s
    x = rng.multivariate_normal(g.mean, g.cov, size=N_MC, method="cholesky")
    kept = x[x @ phi <= b]
    out = truncate(g, phi, b)
    assert_matches_mc(out, kept)
    assert_sym_psd(out.cov)


@pytest.mark.parametrize(
    ("seed", "cl", "du"),
    [
        (0, -1.0, 1.0),
        (1, -0.5, 2.0),
        (2, 0.2, 1.3),
        (3, -2.5, -0.8),
        (4, -20.0, 0.4),  # one-sided-like: the lower face is 20 sigma away
        (5, -0.6, 25.0),
        (6, -math.inf, 0.1),
        (7, 1.0, math.inf),
    ],
)
def test_truncate_interval_against_monte_carlo(seed, cl, du):
    rng = np.random.default_rng(100 + seed)
    n = 2 + seed % 4
    g = random_gaussian(rng, n)
    phi = rng.normal(size=n)
    s = math.sqrt(phi @ g.cov @ phi)
    m = phi @ g.mean
    lo, hi = m + cl * s, m + du * s
    x = rng.multivariate_normal(g.mean, g.cov, size=N_MC, method="cholesky")
    y = x @ phi
    kept = x[(y >= lo) & (y <= hi)]
    out = truncate_interval(g, phi, lo, hi)
    assert_matches_mc(out, kept)
    assert_sym_psd(out.cov)


def test_one_sided_interval_equals_half_space():
    rng = np.random.default_rng(9)
    g = random_gaussian(rng, 4)
    phi = rng.normal(size=4)
    s = math.sqrt(phi @ g.cov @ phi)
    b = phi @ g.mean + 0.4 * s
    half = truncate(g, phi, b)
    for lo in (-math.inf, phi @ g.mean - 40 * s):
        inter = truncate_interval(g, phi, lo, b)
        np.testing.assert_allclose(inter.mean, half.mean, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(inter.cov, half.cov, rtol=1e-8, atol=1e-9)
    # phi^T x >= b is (-phi)^T x <= -b
    upper = truncate_interval(g, phi, b, math.inf)
    flipped = truncate(g, -phi, -b)
    np.testing.assert_allclose(upper.mean, flipped.mean, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(upper.cov, flipped.cov, rtol=1e-11, atol=1e-11)


# ---------------------------------------------------------------- exact structure, any c


@settings(max_examples=80, deadline=None)
@given(seed=SEEDS, n=st.integers(2, 5), c=st.floats(-80.0, 7.9))
def test_truncate_matches_exact_conditional_structure(seed, n, c):
    """The exact conditional of N(q, Q) on phi^T x <= b, for any c (no sampling needed).

    y = phi^T x has the 1-D truncated moments (mpmath reference); the residual
    x - Q phi y / s² is independent of y, so its mean and covariance do not change
    and it stays uncorrelated with y.
    """
    rng = np.random.default_rng(seed)
    g = random_gaussian(rng, n)
    phi = rng.normal(size=n)
    s = math.sqrt(phi @ g.cov @ phi)
    b = phi @ g.mean + c * s
    out = truncate(g, phi, b)
    ref_mu, ref_var = mp_interval_moments(-math.inf, c)
    y_mean = phi @ out.mean
    y_var = phi @ out.cov @ phi
    assert y_mean == pytest.approx(phi @ g.mean + s * ref_mu, rel=1e-10, abs=1e-10 * s)
    assert y_var == pytest.approx(s * s * ref_var, rel=1e-7, abs=1e-12 * s * s)
    assert y_mean <= b + 1e-9 * s  # the mean of a set lies in its (convex) hull
    K = np.eye(n) - np.outer(g.cov @ phi, phi) / (s * s)  # residual map x -> x - Q phi y / s²
    scale = np.abs(g.cov).max()
    np.testing.assert_allclose(K @ out.mean, K @ g.mean, atol=1e-9 * (1 + np.abs(g.mean).max()))
    np.testing.assert_allclose(K @ out.cov @ K.T, K @ g.cov @ K.T, atol=1e-10 * scale)
    np.testing.assert_allclose(K @ out.cov @ phi, 0.0, atol=1e-10 * scale * np.abs(phi).max())
    assert_sym_psd(out.cov)


def test_truncate_far_constraint_is_identity():
    rng = np.random.default_rng(10)
    g = random_gaussian(rng, 3)
    phi = rng.normal(size=3)
    s = math.sqrt(phi @ g.cov @ phi)
    for c in (8.0001, 9.0, 50.0):
        out = truncate(g, phi, phi @ g.mean + c * s)
        np.testing.assert_array_equal(out.mean, g.mean)
        np.testing.assert_array_equal(out.cov, g.cov)


# ---------------------------------------------------------------- truncate_all


def random_constraints(rng, g, K, c_range):
    n = g.mean.size
    phi = rng.normal(size=(K, n))
    s = np.sqrt(np.einsum("ki,ij,kj->k", phi, g.cov, phi))
    c = rng.uniform(*c_range, size=K)
    return phi, phi @ g.mean + c * s


@settings(max_examples=60, deadline=None)
@given(seed=SEEDS, n=st.integers(2, 5), K=st.integers(1, 6))
def test_truncate_all_properties(seed, n, K):
    rng = np.random.default_rng(seed)
    g = random_gaussian(rng, n)
    phi, b = random_constraints(rng, g, K, (-4.0, 10.0))
    out, c = truncate_all(g, phi, b)
    # c at the input, from an explicit loop
    expected = [(b[k] - phi[k] @ g.mean) / math.sqrt(phi[k] @ g.cov @ phi[k]) for k in range(K)]
    np.testing.assert_allclose(c, expected, rtol=1e-12, atol=1e-12)
    assert c.shape == (K,)
    assert_sym_psd(out.cov)
    # truncation only removes variance: Q - Q_new is PSD
    w = np.linalg.eigvalsh(g.cov - out.cov)
    assert w.min() >= -1e-10 * np.abs(g.cov).max()
    # the same as applying truncate in descending order of c (an explicit loop)
    ref = g
    for k in sorted(range(K), key=lambda k: -expected[k]):
        ref = truncate(ref, phi[k], b[k]) if expected[k] <= 8.0 else ref
    np.testing.assert_allclose(out.mean, ref.mean, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(out.cov, ref.cov, rtol=1e-12, atol=1e-12)


def test_truncate_all_far_constraints_leave_g_unchanged():
    rng = np.random.default_rng(11)
    g = random_gaussian(rng, 4)
    phi, b = random_constraints(rng, g, 5, (8.5, 40.0))
    out, c = truncate_all(g, phi, b)
    assert np.all(c > 8.0)
    np.testing.assert_array_equal(out.mean, g.mean)
    np.testing.assert_array_equal(out.cov, g.cov)
    # a far constraint next to a near one changes nothing either
    phi_near, b_near = random_constraints(rng, g, 1, (-1.0, 1.0))
    alone, _ = truncate_all(g, phi_near, b_near)
    mixed, _ = truncate_all(g, np.vstack([phi_near, phi]), np.concatenate([b_near, b]))
    np.testing.assert_array_equal(mixed.mean, alone.mean)
    np.testing.assert_array_equal(mixed.cov, alone.cov)


def test_truncate_all_single_constraint_is_truncate_and_empty_is_identity():
    rng = np.random.default_rng(12)
    g = random_gaussian(rng, 3)
    phi, b = random_constraints(rng, g, 1, (-2.0, 2.0))
    out, c = truncate_all(g, phi, b)
    ref = truncate(g, phi[0], b[0])
    np.testing.assert_array_equal(out.mean, ref.mean)
    np.testing.assert_array_equal(out.cov, ref.cov)
    out, c = truncate_all(g, np.zeros((0, 3)), np.zeros(0))
    assert out is g and c.shape == (0,)


def test_truncate_all_violated_mean_has_negative_c_and_moves_inside():
    rng = np.random.default_rng(13)
    g = random_gaussian(rng, 3)
    phi, b = random_constraints(rng, g, 1, (-25.0, -25.0))
    out, c = truncate_all(g, phi, b)
    assert c[0] == pytest.approx(-25.0, rel=1e-12)
    assert phi[0] @ out.mean <= b[0]
    s_new = math.sqrt(phi[0] @ out.cov @ phi[0])
    s_old = math.sqrt(phi[0] @ g.cov @ phi[0])
    # the truncated spread along phi is sqrt(var(c=-25)) ~ 1/25 of the original
    assert s_new / s_old == pytest.approx(math.sqrt(mp_interval_moments(-math.inf, -25)[1]))


def test_inputs_are_not_modified():
    rng = np.random.default_rng(14)
    g = random_gaussian(rng, 3)
    mean, cov = g.mean.copy(), g.cov.copy()
    phi, b = random_constraints(rng, g, 3, (-1.0, 1.0))
    phi0, b0 = phi.copy(), b.copy()
    truncate_all(g, phi, b)
    truncate(g, phi[0], b[0])
    truncate_interval(g, phi[0], b[0] - 1.0, b[0])
    for a, ref in ((g.mean, mean), (g.cov, cov), (phi, phi0), (b, b0)):
        np.testing.assert_array_equal(a, ref)
