"""The whole-chain interval cut (artipose.chaincut) against brute force.

Soundness: states sampled densely in a box, kept when their observation lies within the
bound and they satisfy the angle constraints, must all lie in the cut box (angles,
cumulative angles, lengths, joint images). Use: the cut must take away what no consistent
state needs (a link seen parallel to the image bounds its length from both sides).
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from artipose import experiments
from artipose.chaincut import ChainBox, cos_range, cut_chain_box
from artipose.setmember import SetMemberConfig


@settings(max_examples=200, deadline=None)
@given(
    lo=st.floats(-8.0, 8.0, allow_nan=False),
    width=st.floats(0.0, 7.0, allow_nan=False),
)
def test_cos_range_against_dense_sampling(lo, width):
    hi = lo + width
    c = np.cos(np.linspace(lo, hi, 20001))
    clo, chi = cos_range(np.array([lo]), np.array([hi]))
    assert clo[0] <= c.min() + 1e-12 and chi[0] >= c.max() - 1e-12
    # exact: a grid this fine comes within 1e-6 of the true extremes
    assert c.min() - clo[0] <= 1e-6 and chi[0] - c.max() <= 1e-6


def _box(rng, n):
    theta_lo = rng.uniform(-1.0, 1.0, n)
    theta_hi = theta_lo + rng.uniform(0.05, 0.8, n)
    cum_lo, cum_hi = np.cumsum(theta_lo), np.cumsum(theta_hi)
    r_lo = rng.uniform(30.0, 60.0, n)
    r_hi = r_lo + rng.uniform(5.0, 30.0, n)
    root = rng.uniform(-5.0, 5.0)
    return ChainBox(theta_lo, theta_hi, cum_lo, cum_hi, r_lo, r_hi, root - 4.0, root + 4.0)


def _sample(rng, box: ChainBox, m: int):
    n = box.theta_lo.shape[0]
    theta = rng.uniform(box.theta_lo, box.theta_hi, (m, n))
    r = rng.uniform(box.r_lo, box.r_hi, (m, n))
    u0 = rng.uniform(box.root_lo, box.root_hi, m)
    star = np.cumsum(theta, axis=1)
    u = np.concatenate([u0[:, None], u0[:, None] + np.cumsum(r * np.cos(star), axis=1)], 1)
    return theta, star, r, u


def _inside(values, lo, hi, tol=1e-9):
    return np.all((values >= lo - tol) & (values <= hi + tol), axis=-1)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10**6), n=st.integers(1, 4), missing=st.floats(0.0, 0.5))
def test_cut_keeps_every_consistent_state(seed, n, missing):
    """Every state consistent with the observation and the constraint, among draws from
    the whole box and from around a true state (so that the consistent set is never
    empty), lies inside the cut box."""
    rng = np.random.default_rng(seed)
    box = _box(rng, n)
    bound = 3.0
    rows = np.zeros((1, n))
    rows[0, -1] = 1.0  # θ_n <= its box's midpoint: a constraint on the angles alone
    b = np.array([0.5 * (box.theta_lo[-1] + box.theta_hi[-1])])
    t_true, _, _, _ = _sample(rng, box, 1)
    t_true[0, -1] = rng.uniform(box.theta_lo[-1], b[0])  # the truth obeys the constraint
    r_true = rng.uniform(box.r_lo, box.r_hi)
    u0_true = rng.uniform(box.root_lo, box.root_hi)
    u_true = u0_true + np.r_[0.0, np.cumsum(r_true * np.cos(np.cumsum(t_true[0])))]
    observed = u_true + rng.uniform(-bound, bound, n + 1)
    observed[rng.random(n + 1) < missing] = np.nan
    theta, star, r, u = _sample(rng, box, 200_000)
    # and 50,000 draws within a small box around the truth (clipped to the box)
    m = 50_000
    nt = np.clip(t_true[0] + rng.uniform(-0.05, 0.05, (m, n)), box.theta_lo, box.theta_hi)
    nr = np.clip(r_true + rng.uniform(-2.0, 2.0, (m, n)), box.r_lo, box.r_hi)
    nu0 = np.clip(u0_true + rng.uniform(-1.0, 1.0, m), box.root_lo, box.root_hi)
    nt[0], nr[0], nu0[0] = t_true[0], r_true, u0_true
    nstar = np.cumsum(nt, axis=1)
    nu = np.concatenate([nu0[:, None], nu0[:, None] + np.cumsum(nr * np.cos(nstar), 1)], 1)
    theta, star = np.vstack([theta, nt]), np.vstack([star, nstar])
    r, u = np.vstack([r, nr]), np.vstack([u, nu])
    seen = np.isfinite(observed)
    keep = np.all(np.abs(u[:, seen] - observed[seen]) <= bound, axis=1)
    keep &= (theta @ rows.T <= b + 1e-12).all(axis=1)
    assert keep[200_000]  # the true state is among them
    out = cut_chain_box(box, observed, bound, rows, b, step=0.1, levels=2)
    assert out is not None  # a consistent state exists, so the cut cannot be empty
    assert _inside(theta[keep], out.theta_lo, out.theta_hi).all()
    assert _inside(star[keep], out.star_lo, out.star_hi).all()
    assert _inside(r[keep], out.r_lo, out.r_hi).all()
    assert _inside(u[keep], out.u_lo, out.u_hi).all()
    assert np.all(out.r_lo >= box.r_lo) and np.all(out.r_hi <= box.r_hi)


def test_a_link_parallel_to_the_image_bounds_its_length_from_both_sides():
    """One link with θ ∈ [-0.01, 0.01] from a fixed root, its end seen at 50 ± 1 px: its
    length lies in [49, 51 / cos 0.01], and the cut comes within the grid of that."""
    box = ChainBox(
        np.array([-0.01]),
        np.array([0.01]),
        np.array([-0.01]),
        np.array([0.01]),
        np.array([30.0]),
        np.array([80.0]),
        0.0,
        0.0,
    )
    out = cut_chain_box(box, np.array([0.0, 50.0]), 1.0)
    assert out is not None
    assert out.r_lo[0] >= 49.0 - 1e-9 and out.r_hi[0] <= 51.0 / math.cos(0.01) + 1e-9
    assert out.r_lo[0] <= 49.0 + 1e-6 and out.r_hi[0] >= 51.0 - 1e-6
    assert out.u_lo[1] >= 49.0 - 1e-9 and out.u_hi[1] <= 51.0 + 1e-9


def test_three_links_cut_a_length_no_single_link_can():
    """Joints 1 and 2 unobserved, the tip seen: the link-by-link rule learns nothing of
    r_2, the whole chain does (the other links' lengths are nearly known)."""
    theta = np.array([0.0, 0.0, 0.0])
    box = ChainBox(
        theta - 0.02,
        theta + 0.02,
        np.cumsum(theta - 0.02),
        np.cumsum(theta + 0.02),
        np.array([69.0, 40.0, 49.0]),
        np.array([71.0, 80.0, 51.0]),
        0.0,
        0.0,
    )
    observed = np.array([0.0, np.nan, np.nan, 180.0])
    out = cut_chain_box(box, observed, 2.0)
    assert out is not None
    # u_3 = r1 c1 + r2 c2 + r3 c3 ∈ [178, 182] with r1 + r3 <= 122: r2 >= 56 c-wise
    assert out.r_lo[1] >= 178.0 - 122.0 - 1e-6
    assert out.r_hi[1] <= (182.0 - 118.0 * math.cos(0.06)) / math.cos(0.06) + 1e-6
    assert out.r_hi[1] - out.r_lo[1] < 0.25 * 40.0


def test_cut_can_only_narrow_the_ellipsoid_experiment():
    """On a shortened `ellipsoid` run the truth stays in some region with the cut, and the
    final length bounds are not wider than without it."""
    metrics = {}
    for cut in (False, True):
        cfg = SetMemberConfig(chain_cut=cut)
        metrics[cut] = experiments.run_ellipsoid(3, None, frames=160, config=cfg)
    assert metrics[True]["containment"] == 1.0
    for name in ("r1", "r2", "r3"):
        assert metrics[True]["final_halfwidth"][name] <= metrics[False]["final_halfwidth"][name]
