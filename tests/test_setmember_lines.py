"""Line observations in the set-membership estimator (eq. 4.9-4.11, a central axis seen in
the image: the joints lie near a known line, their places along it unknown).

Ground truth by brute force: states sampled in a predicted region whose joints lie within
the bound of every observed line must stay in some updated region, and a simulated chain's
true state must stay in some region over a sequence observed by lines and a few points.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from artipose.chain import ChainModel
from artipose.constraints import parse_rules
from artipose.geometry import (
    quaternion_from_rotation_vector,
    quaternion_multiply,
    rotation_vector_from_quaternion,
)
from artipose.setmember import (
    ChainProblem,
    LineObservation,
    initial_region,
    predict_region,
    region_contains_point,
    step,
    update_regions,
)

RULES = [
    "0 <= theta1 <= pi/2",
    "0 <= theta2 <= 1.9",
    "0 <= theta3 <= 1.6",
    "20 <= r1 <= 70",
    "15 <= r2 <= 50",
    "10 <= r3 <= 40",
]


def _problem(rotation_change: float = 0.02) -> ChainProblem:
    model = ChainModel(3, "3d", "free")
    cons = parse_rules(RULES, model.layout(False).names)
    return ChainProblem(
        model, cons.phi, cons.b, 2.0, 0.1, root_change=1.0, rotation_change=rotation_change
    )


def _lines_along(points: np.ndarray, links: list[int], rng, bound: float):
    """A line along each projected link ``i`` through both its true ends, each end off the
    line by less than ``bound`` (the line is tilted and shifted at random)."""
    out = []
    for i in links:
        a = points[i - 1] + rng.uniform(-0.999, 0.999) * bound * _unit_normal(points, i)
        b = points[i] + rng.uniform(-0.999, 0.999) * bound * _unit_normal(points, i)
        d = b - a
        n = np.array([-d[1], d[0]]) / np.hypot(*d)
        out.append(LineObservation((i - 1, i), (n[0], n[1]), -float(n @ a), bound))
    return out


def _unit_normal(points: np.ndarray, i: int) -> np.ndarray:
    d = points[i] - points[i - 1]
    return np.array([-d[1], d[0]]) / np.hypot(*d)


def _in_lines(problem, X, q, lines) -> np.ndarray:
    pts = problem.model.observe_points(X, problem.layout, q)
    ok = np.ones(len(X), dtype=bool)
    for ln in lines:
        for j in ln.joints:
            ok &= np.abs(pts[:, j] @ np.asarray(ln.normal) + ln.offset) <= ln.bound + 1e-9
    return ok


def _truth_state(rng) -> np.ndarray:
    lay = _problem().layout
    x = np.zeros(lay.size)
    x[lay.t] = [160.0, 120.0]
    x[lay.theta] = [rng.uniform(0.1, 1.2), rng.uniform(0.2, 1.5), rng.uniform(0.1, 1.2)]
    x[lay.r] = [rng.uniform(35, 55), rng.uniform(22, 35), rng.uniform(15, 28)]
    return x


def test_line_observation_normalises_and_rejects_bad_input():
    ln = LineObservation((3, 2), (3.0, 4.0), 10.0, 1.0)
    assert ln.joints == (2, 3)
    assert ln.normal == pytest.approx((0.6, 0.8))
    assert ln.offset == pytest.approx(2.0) and ln.bound == pytest.approx(0.2)
    with pytest.raises(ValueError, match="non-zero normal"):
        LineObservation((1,), (0.0, 0.0), 0.0, 1.0)
    with pytest.raises(ValueError, match="non-negative bound"):
        LineObservation((1,), (1.0, 0.0), 0.0, -1.0)
    problem = _problem()
    region = initial_region(problem, *_box(_truth_state(np.random.default_rng(0))))
    with pytest.raises(ValueError, match="joints 0..3"):
        update_regions(
            problem, region, np.full((4, 2), np.nan), lines=[LineObservation((5,), (1, 0), 0, 1)]
        )


def _box(x: np.ndarray, shift: np.ndarray | None = None, omega: float = 0.15):
    lay = _problem().layout
    hw = np.zeros(lay.size)
    hw[lay.t], hw[lay.omega], hw[lay.theta], hw[lay.r] = 3.0, omega, 0.2, 8.0
    c = x if shift is None else x + shift * hw
    return c - hw, c + hw


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_update_keeps_every_state_consistent_with_the_lines(seed):
    """Brute force: every sampled state of the predicted region that lies within the bound
    of every line (and of the root and tip points) is in some updated region.

    The samples are drawn around the truth (in the orientation of the region, where the
    truth's ω is 0)."""
    rng = np.random.default_rng(seed)
    problem = _problem()
    lay = problem.layout
    x = _truth_state(rng)
    lo, hi = _box(x, rng.uniform(-0.6, 0.6, lay.size))
    pred = predict_region(problem, initial_region(problem, lo, hi))
    assume(pred is not None)
    q = pred.orientation
    clean = problem.model.observe_points(x, lay, q)
    points = np.full_like(clean, np.nan)
    points[0] = clean[0] + rng.uniform(-1.99, 1.99, 2)
    points[3] = clean[3] + rng.uniform(-1.99, 1.99, 2)
    lines = _lines_along(clean, [1, 2, 3], rng, 1.5)
    regions = update_regions(problem, pred, points, lines=lines)
    # states near the truth (a uniform sample of the 11-D region almost never meets
    # the thin set of the lines), each coordinate moved by up to its box half-width
    hw = 0.5 * (hi - lo)
    X = x + rng.uniform(-1.0, 1.0, (40_000, lay.size)) * hw * rng.uniform(0, 1, (40_000, 1))
    obs = problem.model.observe_points(X, lay, q)
    ok = _in_lines(problem, X, q, lines)
    ok &= np.all(np.abs(obs[:, 0] - points[0]) <= 2.0, axis=1)
    ok &= np.all(np.abs(obs[:, 3] - points[3]) <= 2.0, axis=1)
    ok &= np.all(X @ problem.phi.T <= problem.b + 1e-9, axis=1)
    Z = X @ problem.guide_matrix.T
    ok &= np.all((Z >= pred.lower) & (Z <= pred.upper), axis=1)
    X = X[ok]
    assume(len(X) >= 10)
    covered = np.zeros(len(X), dtype=bool)
    for r in regions:
        covered |= np.array([region_contains_point(problem, r, xi) for xi in X])
    assert covered.all(), f"{np.count_nonzero(~covered)} of {len(X)} consistent states lost"


@pytest.mark.parametrize("seed", range(3))
def test_truth_stays_in_some_region_over_a_sequence_seen_by_lines(seed):
    """A 3-link chain moving for 12 frames, observed by its root, by lines along its links
    and by its tip in every other frame: the truth stays in some region every frame, and,
    with the plane's orientation nearly known (a line fixes a link's image direction, which
    mixes ``θ*`` with ``ω``), the lines narrow the angle bounds compared to the same frames
    without them."""
    rng = np.random.default_rng(seed)
    problem = _problem(rotation_change=0.002)
    lay = problem.layout
    x0 = _truth_state(rng)
    q0 = quaternion_from_rotation_vector(rng.uniform(-0.3, 0.3, 3))
    lo, hi = _box(x0, rng.uniform(-0.6, 0.6, lay.size), omega=0.02)
    start = initial_region(problem, lo, hi, orientation=q0)
    with_lines, without = [start], [start]
    x = x0.copy()
    widths = {"lines": [], "plain": []}
    for f in range(12):
        if f:
            x[lay.theta] = np.clip(x[lay.theta] + rng.uniform(-0.09, 0.09, 3), 0.05, 1.5)
            x[lay.t] += rng.uniform(-0.9, 0.9, 2)
        clean = problem.model.observe_points(x, lay, q0)
        points = np.full_like(clean, np.nan)
        points[0] = clean[0] + rng.uniform(-1.99, 1.99, 2)
        if f % 2 == 0:
            points[3] = clean[3] + rng.uniform(-1.99, 1.99, 2)
        lines = _lines_along(clean, [1, 2, 3], rng, 1.5)
        with_lines = step(problem, with_lines, points, lines=lines)
        without = step(problem, without, points)
        for name, regs in (("lines", with_lines), ("plain", without)):
            held = False
            for reg in regs:
                xr = x.copy()
                q_rel = quaternion_multiply(reg.orientation * [1, -1, -1, -1], q0)
                xr[lay.omega] = rotation_vector_from_quaternion(q_rel)
                held |= region_contains_point(problem, reg, xr)
            assert held, f"{name}: frame {f}"
            w = np.max([r.upper - r.lower for r in regs], axis=0)
            widths[name].append(w[lay.theta].sum())
    assert np.mean(widths["lines"][3:]) < 0.8 * np.mean(widths["plain"][3:])
