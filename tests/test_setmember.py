"""Guided-ellipsoid set-membership estimation (artipose.setmember, thesis ch. 5).

Ground truth is the simulated state: a sound estimator keeps the true state inside some
region in every frame, whatever the (bounded) noise, the (admissible) motion and the
(consistent) constraints. The building blocks are checked one by one against brute force:
points sampled in the initial box, every state reachable in one frame (box corners of the
change included), states sampled in a predicted region whose observation lies within the
bound (the nonlinear band of sec. 5.2), and linear programming for interval propagation.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from artipose import sim
from artipose.chain import ChainModel
from artipose.constraints import parse_rules
from artipose.ellipsoid import fuse_slab, predict_outer
from artipose.experiments import TABLE_51_RULES
from artipose.geometry import (
    quaternion_from_rotation_vector,
    quaternion_multiply,
    rotation_vector_from_quaternion,
)
from artipose.intervals import propagate
from artipose.refine import SetMemberTrack, run_ekf, run_setmember
from artipose.setmember import (
    ChainProblem,
    Region,
    SetMemberConfig,
    initial_region,
    predict_region,
    region_contains_point,
    step,
    update_regions,
)

SEEDS = st.integers(0, 2**32 - 1)


# ---------------------------------------------------------------- random problems


def _num(v: float) -> str:
    return f"{float(v):.17g}"


def random_case(
    seed: int,
    links: int,
    root: str,
    frames: int = 40,
    *,
    missing: float = 0.0,
    gaps: float = 0.0,
):
    """A random 2d chain, constraints that hold for its motion, observations and an initial box.

    The constraints are drawn around the initial pose and the true lengths (joint ranges,
    ``|θi - θj| <= c``, length ranges, ``|ri - rj| <= c``), so they are feasible; the motion
    (sim.smooth_motion or sim.keyframe_motion) satisfies them in every frame and changes
    each angle by at most ``angle_change``; a free root drifts by at most ``root_change``.
    Noise is uniform within the observation bound; ``missing`` is the fraction of NaN
    coordinates, ``gaps`` the fraction of frames left out (``keep`` marks the others).

    Returns ``problem, lower, upper, points, truth, keep``.
    """
    rng = np.random.default_rng(seed)
    model = ChainModel(links, "2d", root)
    lay = model.layout(False)
    theta0 = rng.uniform(-1.0, 2.0, links)
    r = rng.uniform(30.0, 80.0, links)
    angle_rules: list[str] = []
    ranges = np.column_stack([theta0 - 3.0, theta0 + 3.0])
    for i in range(links):
        if rng.random() < 0.6:
            lo, hi = theta0[i] - rng.uniform(0.2, 1.0), theta0[i] + rng.uniform(0.2, 1.0)
            ranges[i] = lo, hi
            angle_rules.append(f"{_num(lo)} <= theta{i + 1} <= {_num(hi)}")
    for _ in range(int(rng.integers(0, 3))):
        i, j = rng.choice(links, 2, replace=False)
        c = abs(theta0[i] - theta0[j]) + rng.uniform(0.1, 0.6)
        angle_rules.append(f"|theta{i + 1} - theta{j + 1}| <= {_num(c)}")
    length_rules: list[str] = []
    for i in range(links):
        if rng.random() < 0.6:
            lo, hi = r[i] - rng.uniform(2.0, 15.0), r[i] + rng.uniform(2.0, 15.0)
            length_rules.append(f"{_num(lo)} <= r{i + 1} <= {_num(hi)}")
    for _ in range(int(rng.integers(0, 3))):
        i, j = rng.choice(links, 2, replace=False)
        c = abs(r[i] - r[j]) + rng.uniform(0.5, 10.0)
        length_rules.append(f"|r{i + 1} - r{j + 1}| <= {_num(c)}")
    cons = parse_rules(angle_rules + length_rules, lay.names)
    angle_change = rng.uniform(0.05, 0.12)
    max_step = angle_change * rng.uniform(0.6, 1.0)
    if angle_rules:
        ca = parse_rules(angle_rules, lay.names[lay.theta])
        phi_t, b_t = ca.phi, ca.b
    else:
        phi_t, b_t = np.zeros((0, links)), np.zeros(0)
    if rng.random() < 0.5:
        theta = sim.smooth_motion(theta0, frames, phi_t, b_t, max_step=max_step, rng=rng)
    else:
        theta = sim.keyframe_motion(
            frames, ranges, phi_t, b_t, max_step=max_step, start=theta0, hold=(1, 5), rng=rng
        )
    x = np.zeros((frames, lay.size))
    x[:, lay.theta] = theta
    x[:, lay.r] = r
    root_change = 0.0
    if root == "free":
        root_change = rng.uniform(0.5, 2.0)
        drift = np.r_[0.0, rng.uniform(-root_change, root_change, frames - 1)]
        x[:, lay.t] = (rng.uniform(-50.0, 50.0) + np.cumsum(drift))[:, None]
    bound = rng.uniform(1.0, 4.0)
    problem = ChainProblem(model, cons.phi, cons.b, bound, angle_change, root_change=root_change)
    clean = model.observe_points(x, lay)
    points = clean + rng.uniform(-0.999 * bound, 0.999 * bound, clean.shape)
    if missing:
        points[rng.random(points.shape) < missing] = np.nan
    hw = np.zeros(lay.size)
    hw[lay.theta] = rng.uniform(0.05, 0.2, links)
    hw[lay.r] = rng.uniform(5.0, 20.0, links)
    hw[lay.t] = rng.uniform(1.0, 5.0)
    shift = rng.uniform(-0.9, 0.9, lay.size) * hw
    keep = np.ones(frames, dtype=bool)
    if gaps:
        keep[1:] = rng.random(frames - 1) >= gaps
    return problem, x[0] - hw + shift, x[0] + hw + shift, points, x, keep


def table51_problem() -> ChainProblem:
    model = ChainModel(3, "2d", "fixed")
    cons = parse_rules(TABLE_51_RULES, model.layout(False).names)
    return ChainProblem(model, cons.phi, cons.b, 3.0, 0.1)


def satisfies(problem: ChainProblem, X: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Rows of ``X`` (N, n) that satisfy every constraint ``phi x <= b``."""
    if problem.phi.shape[0] == 0:
        return np.ones(len(X), dtype=bool)
    return np.all(X @ problem.phi.T <= problem.b + tol, axis=1)


def contains_many(problem: ChainProblem, region: Region, X: np.ndarray) -> np.ndarray:
    """Vectorised ``region_contains_point`` (same tolerances) for the rows of ``X`` (N, n)."""
    Z = X @ problem.guide_matrix.T
    scale = np.maximum(1.0, np.abs(Z))
    tol = 1e-7
    ok = np.all((Z >= region.lower - tol * scale) & (Z <= region.upper + tol * scale), axis=1)
    L = np.linalg.cholesky(region.shape)
    y = np.linalg.solve(L, (X - region.center).T)
    return ok & (np.sum(y * y, axis=0) <= 1.0 + 1e-6)


def sample_region(
    problem: ChainProblem, region: Region, rng: np.random.Generator, n: int, rounds: int = 40
) -> np.ndarray:
    """About ``n`` points of the region (ellipsoid ∩ guides), by rejection: drawn from the
    ellipsoid (interior, a quarter near its boundary) and from the guide box, keeping those
    strictly inside both; up to ``rounds`` batches until ``n`` are found."""
    dim = region.center.size
    L = np.linalg.cholesky(region.shape)
    G = problem.guide_matrix
    batch = max(n, 5000)
    found: list[np.ndarray] = []
    count = 0
    for _ in range(rounds):
        u = rng.normal(size=(batch, dim))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        radius = rng.uniform(size=(batch, 1)) ** (1.0 / dim)
        radius[: batch // 4] = rng.uniform(0.98, 0.9999, size=(batch // 4, 1))
        from_ellipsoid = region.center + (u * radius) @ L.T
        from_box = rng.uniform(region.lower[:dim], region.upper[:dim], size=(batch, dim))
        X = np.vstack([from_ellipsoid, from_box])
        Z = X @ G.T
        in_guides = np.all((Z >= region.lower) & (Z <= region.upper), axis=1)
        y = np.linalg.solve(L, (X - region.center).T)
        X = X[in_guides & (np.sum(y * y, axis=0) < 1.0)]
        found.append(X)
        count += len(X)
        if count >= n:
            break
    return np.vstack(found)


def assert_spd(shape: np.ndarray) -> None:
    assert np.all(np.isfinite(shape))
    assert np.array_equal(shape, shape.T)
    np.linalg.cholesky(shape)  # raises LinAlgError unless positive definite


# ---------------------------------------------------------------- soundness of the estimator


@settings(max_examples=20, deadline=None)
@given(
    seed=SEEDS,
    links=st.integers(2, 4),
    root=st.sampled_from(["fixed", "free"]),
    missing=st.sampled_from([0.0, 0.15]),
    gaps=st.sampled_from([0.0, 0.2]),
    cut=st.booleans(),
)
def test_truth_stays_in_some_region(seed, links, root, missing, gaps, cut):
    problem, lower, upper, points, truth, keep = random_case(
        seed, links, root, 40, missing=missing, gaps=gaps
    )
    frames = np.flatnonzero(keep)
    config = SetMemberConfig(chain_cut=cut)
    track = run_setmember(problem, lower, upper, points[frames], frames=frames, config=config)
    inside = track.contains(truth[frames])
    assert inside.all(), f"truth lost in frames {frames[~inside].tolist()}"
    for regs in track.regions:
        assert regs
        for r in regs:
            assert_spd(r.shape)


@pytest.mark.parametrize("seed", [3, 8])
def test_truth_stays_in_some_region_3d(seed):
    """A 2-link chain in space (root free), as examples/make_arm3d.py builds it, seen with a
    fixed true orientation ``q0``. ω of a region is relative to that region's orientation
    quaternion, so the truth is expressed in each region's frame before the check."""
    rng = np.random.default_rng(seed)
    model = ChainModel(2, "3d", "free")
    lay = model.layout(False)
    angle_rules = ["0 <= theta1 <= 3*pi/4", "0 <= theta2 <= 3*pi/4", "|theta1 - theta2| <= pi/2"]
    cons = parse_rules([*angle_rules, "40 <= r1 <= 80", "30 <= r2 <= 60"], lay.names)
    ca = parse_rules(angle_rules, ("theta1", "theta2"))
    frames = 5
    theta = sim.smooth_motion([0.6, 0.9], frames, ca.phi, ca.b, max_step=0.075, rng=rng)
    q0 = quaternion_from_rotation_vector(rng.uniform(-0.6, 0.6, 3))
    x = np.zeros((frames, lay.size))
    x[:, lay.t] = np.array([120.0, 80.0]) + np.cumsum(rng.uniform(-0.9, 0.9, (frames, 2)), axis=0)
    x[:, lay.theta] = theta
    x[:, lay.r] = [60.0, 45.0]
    clean = model.observe_points(x, lay, q0)
    points = clean + rng.uniform(-1.999, 1.999, clean.shape)
    problem = ChainProblem(
        model, cons.phi, cons.b, 2.0, 0.08, root_change=1.0, rotation_change=0.01
    )
    hw = np.zeros(lay.size)
    hw[lay.t], hw[lay.omega], hw[lay.theta], hw[lay.r] = 3.0, 0.1, 0.1, [15.0, 10.0]
    shift = rng.uniform(-0.8, 0.8, lay.size) * hw
    track = run_setmember(problem, x[0] - hw + shift, x[0] + hw + shift, points, orientation=q0)
    for f, regs in enumerate(track.regions):
        held = False
        for reg in regs:
            xr = x[f].copy()
            q_rel = quaternion_multiply(reg.orientation * [1, -1, -1, -1], q0)  # q_reg⁻¹ ⊗ q0
            xr[lay.omega] = rotation_vector_from_quaternion(q_rel)
            held |= region_contains_point(problem, reg, xr)
            assert_spd(reg.shape)
        assert held, f"frame {f}"


def test_track_contains_3d_accounts_for_region_orientation():
    model = ChainModel(2, "3d", "free")
    lay = model.layout(False)
    problem = ChainProblem(model, np.zeros((0, lay.size)), np.zeros(0), 2.0, 0.08, 1.0, 0.01)
    truth = np.zeros(lay.size)  # ω of the truth: absolute (relative to the identity)
    truth[lay.t], truth[lay.omega] = [120.0, 80.0], [0.3, -0.2, 0.1]
    truth[lay.theta], truth[lay.r] = [0.6, 0.9], [60.0, 45.0]
    # a tight region around the same pose, whose orientation carries the rotation (ω = 0)
    q1 = quaternion_from_rotation_vector(truth[lay.omega])
    local = truth.copy()
    local[lay.omega] = 0.0
    hw = np.full(lay.size, 0.01)
    region = initial_region(problem, local - hw, local + hw, orientation=q1)
    same = model.observe_points(local, lay, q1) - model.observe_points(truth, lay)
    assert np.max(np.abs(same)) < 1e-9  # the region's centre is the true pose
    assert region_contains_point(problem, region, local)
    track = SetMemberTrack(problem, np.array([0]), [[region]])
    assert track.contains(truth[None])[0]
    np.testing.assert_allclose(  # an unnormalised orientation is normalised
        initial_region(problem, local - hw, local + hw, orientation=3 * q1).orientation, q1
    )
    for bad in (np.zeros(4), np.full(4, np.nan), np.ones(3)):
        with pytest.raises(ValueError, match="quaternion"):
            initial_region(problem, local - hw, local + hw, orientation=bad)


# ---------------------------------------------------------------- interval propagation


def _lp_bounds(lo, hi, a, b):
    """Exact min and max of each coordinate over box ∩ {a z <= b}, or None if infeasible."""
    k = lo.size
    bounds = list(zip(lo, hi, strict=True))
    out_lo, out_hi = np.empty(k), np.empty(k)
    for j in range(k):
        e = np.zeros(k)
        e[j] = 1.0
        for sign, out in ((1.0, out_lo), (-1.0, out_hi)):
            res = linprog(sign * e, A_ub=a, b_ub=b, bounds=bounds, method="highs")
            if res.status == 2:
                return None
            assert res.status == 0
            out[j] = res.x[j]
    return out_lo, out_hi


@settings(max_examples=60, deadline=None)
@given(seed=SEEDS, k=st.integers(1, 6), rows=st.integers(1, 6), feasible=st.booleans())
def test_propagate_is_sound(seed, k, rows, feasible):
    rng = np.random.default_rng(seed)
    lo = rng.uniform(-5.0, 5.0, k)
    hi = lo + rng.uniform(0.1, 5.0, k)
    a = rng.normal(size=(rows, k)) * (rng.random((rows, k)) < 0.7)
    z0 = rng.uniform(lo, hi)
    b = a @ z0 + (rng.uniform(0.0, 2.0, rows) if feasible else rng.uniform(-6.0, 2.0, rows))
    box = propagate(lo, hi, a, b)
    lp = _lp_bounds(lo, hi, a, b)
    if lp is None:
        return  # infeasible: propagation may or may not see it (see the next test)
    assert not box.empty
    # the propagated box contains the exact bounding box of the feasible polytope
    tol = 1e-7 * (1.0 + np.abs(lp[0]) + np.abs(lp[1]))
    assert np.all(box.lower <= lp[0] + tol), (box.lower, lp[0])
    assert np.all(box.upper >= lp[1] - tol), (box.upper, lp[1])
    assert np.all(box.lower >= lo) and np.all(box.upper <= hi)
    # and every sampled feasible point of the box
    Z = rng.uniform(lo, hi, size=(4000, k))
    ok = np.all(Z @ a.T <= b, axis=1)
    assert np.all((Z[ok] >= box.lower) & (Z[ok] <= box.upper))
    if rows == 1:
        # a single row: interval propagation is exact
        np.testing.assert_allclose(box.lower, lp[0], atol=1e-7, rtol=1e-9)
        np.testing.assert_allclose(box.upper, lp[1], atol=1e-7, rtol=1e-9)


@settings(max_examples=60, deadline=None)
@given(seed=SEEDS, k=st.integers(1, 6), rows=st.integers(1, 6))
def test_propagate_empty(seed, k, rows):
    """Empty only when linprog agrees; and always empty when one row alone excludes the box."""
    rng = np.random.default_rng(seed)
    lo = rng.uniform(-5.0, 5.0, k)
    hi = lo + rng.uniform(0.1, 5.0, k)
    a = rng.normal(size=(rows, k))
    b = a @ rng.uniform(lo, hi) + rng.uniform(-6.0, 1.0, rows)
    box = propagate(lo, hi, a, b)
    if box.empty:
        assert _lp_bounds(lo, hi, a, b) is None
    # a row whose minimum over the box exceeds its bound
    row = rng.normal(size=k)
    row_min = float(np.sum(np.minimum(row * lo, row * hi)))
    a2 = np.vstack([a, row])
    b2 = np.append(b, row_min - rng.uniform(0.01, 3.0))
    assert _lp_bounds(lo, hi, a2, b2) is None
    assert propagate(lo, hi, a2, b2).empty


def test_propagate_opposing_rows_empty():
    # z1 - z2 >= 1 and z2 - z1 >= 1 cannot both hold; a fixed point of propagation sees it
    lo, hi = np.zeros(2), np.full(2, 10.0)
    a = np.array([[-1.0, 1.0], [1.0, -1.0]])
    b = np.array([-1.0, -1.0])
    assert _lp_bounds(lo, hi, a, b) is None
    assert propagate(lo, hi, a, b).empty


# ---------------------------------------------------------------- initial region and prediction


@settings(max_examples=20, deadline=None)
@given(seed=SEEDS, links=st.integers(2, 4), root=st.sampled_from(["fixed", "free"]))
def test_initial_region_contains_feasible_box_points(seed, links, root):
    problem, lower, upper, _, truth, _ = random_case(seed, links, root, 2)
    rng = np.random.default_rng(seed + 1)
    region = initial_region(problem, lower, upper)
    assert_spd(region.shape)
    X = rng.uniform(lower, upper, size=(20000, lower.size))
    corners = np.array(list(itertools.product(*zip(lower, upper, strict=True))))
    X = np.vstack([X, corners, truth[:1]])
    X = X[satisfies(problem, X)]
    assert len(X) > 0
    assert contains_many(problem, region, X).all()
    assert region_contains_point(problem, region, truth[0])


def _reachable(problem: ChainProblem, X: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """States one frame after ``X`` (N, n): every corner of the change box and random changes."""
    lay = problem.layout
    h = np.zeros(X.shape[1])
    h[lay.theta] = problem.angle_change
    h[lay.t] = problem.root_change
    moving = np.flatnonzero(h)
    corners = np.array(list(itertools.product((-1.0, 1.0), repeat=moving.size)))
    D = np.zeros((len(corners), X.shape[1]))
    D[:, moving] = corners * h[moving]
    out = [(X[:, None, :] + D[None]).reshape(-1, X.shape[1])]
    out.append(X + rng.uniform(-h, h, size=X.shape))
    faces = rng.uniform(-h, h, size=X.shape)
    faces[np.arange(len(X)), rng.choice(moving, len(X))] = rng.choice([-1, 1], len(X)) * h.max()
    out.append(X + np.clip(faces, -h, h))
    return np.vstack(out)


@settings(max_examples=15, deadline=None)
@given(seed=SEEDS, links=st.integers(2, 4), root=st.sampled_from(["fixed", "free"]))
def test_predict_region_contains_reachable_states(seed, links, root):
    problem, lower, upper, points, truth, _ = random_case(seed, links, root, 12)
    rng = np.random.default_rng(seed + 2)
    # an initial region (axis-aligned) and one after a few frames (tilted, cut by guides)
    track = run_setmember(problem, lower, upper, points)
    regions = [initial_region(problem, lower, upper), *track.regions[-1]]
    tested = 0
    for region in regions:
        X = sample_region(problem, region, rng, 300)[:300]
        if len(X) < 20:
            # a thin region in 8-12 dimensions that rejection sampling cannot reach; the
            # initial region (axis-aligned, thick) is always sampled
            continue
        tested += 1
        pred = predict_region(problem, region)
        assert pred is not None
        assert_spd(pred.shape)
        Y = _reachable(problem, X, rng)
        Y = Y[satisfies(problem, Y)]
        inside = contains_many(problem, pred, Y)
        assert inside.all(), Y[~inside][:3]
        # the vectorised check agrees with the library's
        for y in Y[rng.choice(len(Y), 20)]:
            assert region_contains_point(problem, pred, y)
    assert tested >= 1


# ---------------------------------------------------------------- observation update (sec. 5.2)


def _observed_within(problem, X, points):
    """States ``X`` (N, n) whose projected points are within the bound of every observed one."""
    model = problem.model
    h = model.observe_points(X, problem.layout)  # (N, links+1, d)
    obs = np.asarray(points, float)
    mask = np.isfinite(obs)
    if model.root == "fixed":
        mask[0] = False
    err = np.abs(h - obs[None])
    return np.all(np.where(mask[None], err <= problem.observation_bound, True), axis=(1, 2))


def _check_update(problem, pred, points, rng, n=30000, config=None):
    regions = update_regions(problem, pred, points, config)
    X = sample_region(problem, pred, rng, n, rounds=8)
    X = X[_observed_within(problem, X, points) & satisfies(problem, X)]
    covered = np.zeros(len(X), dtype=bool)
    for r in regions:
        assert_spd(r.shape)
        covered |= contains_many(problem, r, X)
    return X, covered, regions


@settings(max_examples=8, deadline=None)
@given(seed=SEEDS, links=st.integers(2, 4), root=st.sampled_from(["fixed", "free"]))
def test_update_keeps_every_consistent_state(seed, links, root):
    problem, lower, upper, points, truth, _ = random_case(seed, links, root, 6, missing=0.1)
    rng = np.random.default_rng(seed + 3)
    track = run_setmember(problem, lower, upper, points[:5])
    found = 0
    for region in track.regions[-1]:
        pred = predict_region(problem, region)
        X, covered, _ = _check_update(problem, pred, points[5], rng)
        found += len(X)
        assert covered.all(), f"{np.count_nonzero(~covered)} of {len(X)} consistent states lost"
    # a region may hold no state consistent with the next frame (a branch about to die), and
    # rejection sampling can miss a thin consistent set: such an example checks nothing
    assume(found > 0)


def _predicted_around(theta, rng):
    """Table 5.1 problem, the pose ``theta`` with r = (70, 60, 50), its initial region
    (angles ± 0.1 rad, lengths ± 10 px, the truth off-centre) and that region predicted."""
    problem = table51_problem()
    lay = problem.layout
    x0 = np.zeros(lay.size)
    x0[lay.theta] = theta
    x0[lay.r] = [70.0, 60.0, 50.0]
    hw = np.zeros(lay.size)
    hw[lay.theta], hw[lay.r] = 0.1, 10.0
    shift = rng.uniform(-0.5, 0.5, lay.size) * hw
    region = initial_region(problem, x0 - hw + shift, x0 + hw + shift)
    return problem, x0, predict_region(problem, region)


@pytest.mark.parametrize("cut", [False, True])
@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("theta", [(1.45, 0.9, 0.8), (1.45, 1.1, 0.6), (0.05, 0.03, 0.03)])
def test_update_near_parallel_link(seed, theta, cut):
    """Link 3 (or every link) nearly parallel to the image: the observation band is curved and
    two-sided in θ* (the depth flip). Brute force over the predicted region: every state whose
    observation is within ±3 px of the observed one stays in some returned region."""
    rng = np.random.default_rng(seed)
    problem, x0, pred = _predicted_around(theta, rng)
    lay = problem.layout
    x1 = x0.copy()
    x1[lay.theta] += rng.uniform(-0.1, 0.1, 3)
    clean = problem.model.observe_points(x1, lay)
    points = clean + rng.uniform(-2.999, 2.999, clean.shape)
    config = SetMemberConfig(chain_cut=cut)
    X, covered, regions = _check_update(problem, pred, points, rng, 200_000, config)
    assert len(X) >= 30
    assert covered.all(), f"{np.count_nonzero(~covered)} of {len(X)} consistent states lost"
    if satisfies(problem, x1[None])[0] and contains_many(problem, pred, x1[None])[0]:
        assert any(region_contains_point(problem, r, x1) for r in regions)


@settings(max_examples=15, deadline=None)
@given(
    seed=SEEDS,
    theta=st.sampled_from(
        [(1.45, 0.9, 0.8), (1.45, 1.1, 0.6), (0.05, 0.03, 0.03), (0.5, 0.6, 0.7)]
    ),
    cut=st.booleans(),
)
def test_update_keeps_state_at_the_edge_of_the_bound(seed, theta, cut):
    """The worst case of the band: a state of the predicted region (many near its boundary)
    observed with every error at ±0.9999 of the bound must stay in some returned region."""
    rng = np.random.default_rng(seed)
    problem, x0, pred = _predicted_around(theta, rng)
    lay = problem.layout
    X = sample_region(problem, pred, rng, 2000)
    X = X[satisfies(problem, X)]
    assert len(X) >= 15
    for x in X[rng.permutation(len(X))[:20]]:
        h = problem.model.observe_points(x, lay)
        e = rng.choice([-1.0, 1.0], h.shape) * 0.9999 * problem.observation_bound
        regions = update_regions(problem, pred, h + e, SetMemberConfig(chain_cut=cut))
        assert any(region_contains_point(problem, r, x) for r in regions), (x, e.ravel())


# ---------------------------------------------------------------- long runs


def test_ellipsoid_steps_stay_spd_100k():
    """100,000 alternating guaranteed predictions and slab fusions (both criteria, random
    noise shapes, some singular, thin and wide slabs) on a point that moves by the noise
    and satisfies every slab: the shape stays symmetric, finite and positive definite, and
    the point stays inside."""
    rng = np.random.default_rng(12345)
    n = 6
    pool = []
    for i in range(40):
        B = rng.normal(size=(n, n)) * 10.0 ** rng.uniform(-3, 0, n)
        W = B @ B.T * 1e-2
        if i % 3 == 0:
            W[3:, :] = W[:, 3:] = 0.0  # no noise on the lengths (singular, as in the estimator)
        pool.append((W, np.linalg.cholesky(W + 1e-300 * np.eye(n)) if i % 3 else None))
    normals = rng.normal(size=(4096, n))
    center, shape = np.zeros(n), np.eye(n) * 100.0
    point = rng.uniform(-1.0, 1.0, n)
    worst = 0.0
    for k in range(100_000):
        W, LW = pool[k % len(pool)]
        center, shape = predict_outer(center, shape, None, W)
        u = rng.normal(size=n)
        u *= rng.uniform() ** (1 / n) / np.linalg.norm(u)
        if LW is not None:
            point = point + LW @ u
        else:
            B = np.linalg.cholesky(W[:3, :3])
            point[:3] = point[:3] + B @ u[:3] / max(1.0, np.linalg.norm(u[:3]))
        m = normals[k % len(normals)]
        G = float(m @ shape @ m)
        c = math.sqrt(G) * 10.0 ** rng.uniform(-4, 0.3)
        rho = float(m @ point) + rng.uniform(-c, c)
        res = fuse_slab(center, shape, m, rho, c, criterion="trace" if k % 2 else "det")
        assert not res.empty
        center, shape = res.center, res.shape
        if k % 1000 == 0 or k == 99_999:
            assert_spd(shape)
            d = point - center
            maha = float(d @ np.linalg.solve(shape, d))
            worst = max(worst, maha)
            assert maha <= 1.0 + 1e-6, (k, maha)
    assert_spd(shape)
    assert worst <= 1.0 + 1e-6


def _table51_motion_setup(seed: int):
    """Table 5.1 with the angle constraints as rows over (θ1, θ2, θ3), their ranges, and the
    rest pose with every link nearly parallel to the image."""
    rng = np.random.default_rng(seed)
    ca = parse_rules(TABLE_51_RULES[:3], ("theta1", "theta2", "theta3"))
    ranges = [[-1.6, 2.6], [0.0, math.pi / 2], [0.0, math.pi / 2]]
    rest = np.array([0.05, 0.03, 0.03])
    return table51_problem(), ca, ranges, rest, rng


def _observations(problem, theta, r, rng):
    lay = problem.layout
    x = np.zeros((len(theta), lay.size))
    x[:, lay.theta] = theta
    x[:, lay.r] = r
    clean = problem.model.observe_points(x, lay)
    return x, clean + rng.uniform(-2.999, 2.999, clean.shape)


def test_full_estimator_3000_frames_spd():
    """3,000 frames of a static-plus-moving chain (100 frames at rest, then key poses held
    20-120 frames): every region's shape stays SPD and finite, the guides finite and ordered,
    and the truth is held."""
    problem, ca, ranges, rest, rng = _table51_motion_setup(7)
    moving = sim.keyframe_motion(
        2900,
        ranges,
        ca.phi,
        ca.b,
        max_step=0.099,
        limit_prob=0.8,
        hold=(20, 120),
        start=rest,
        rng=rng,
    )
    theta = np.vstack([np.tile(rest, (100, 1)), moving])
    truth, points = _observations(problem, theta, [70.0, 60.0, 50.0], rng)
    lay = problem.layout
    hw = np.zeros(lay.size)
    hw[lay.theta], hw[lay.r] = 0.1, 20.0
    shift = rng.uniform(-0.5, 0.5, lay.size) * hw
    track = run_setmember(problem, truth[0] - hw + shift, truth[0] + hw + shift, points)
    for f, regs in enumerate(track.regions):
        assert regs, f
        for r in regs:
            assert np.all(np.isfinite(r.lower)) and np.all(np.isfinite(r.upper)), f
            assert np.all(r.lower <= r.upper), f
            assert_spd(r.shape)
    for f in [*range(0, 3000, 50), 2999]:
        assert any(region_contains_point(problem, r, truth[f]) for r in track.regions[f]), f


@pytest.mark.slow
def test_full_estimator_100k_frames():
    """100,000 frames of a long random motion (generated in pieces), stepped directly so that
    only the current regions are kept; SPD/finite shapes and containment every 1000 frames."""
    problem, ca, ranges, rest, rng = _table51_motion_setup(2024)
    lay = problem.layout
    r = np.array([70.0, 60.0, 50.0])
    hw = np.zeros(lay.size)
    hw[lay.theta], hw[lay.r] = 0.1, 20.0
    x0 = np.concatenate([rest, r])
    shift = rng.uniform(-0.5, 0.5, lay.size) * hw
    regions = None
    pose = rest
    frame = 0
    piece = 5000
    while frame < 100_000:
        theta = sim.keyframe_motion(
            piece + 1,
            ranges,
            ca.phi,
            ca.b,
            max_step=0.099,
            limit_prob=0.8,
            hold=(5, 200),
            start=pose,
            rng=rng,
        )[1:]
        pose = theta[-1]
        truth, points = _observations(problem, theta, r, rng)
        for t in range(piece):
            if regions is None:
                region = initial_region(problem, x0 - hw + shift, x0 + hw + shift)
                regions = step(problem, [region], points[t])
            else:
                regions = step(problem, regions, points[t])
            if (frame + t) % 1000 == 0 or frame + t == 99_999:
                assert regions
                for reg in regions:
                    assert_spd(reg.shape)
                    assert np.all(np.isfinite(reg.lower)) and np.all(np.isfinite(reg.upper))
                held = any(region_contains_point(problem, reg, truth[t]) for reg in regions)
                assert held, f"truth lost at frame {frame + t}"
        frame += piece


def _envelope_reference(v: np.ndarray, gi: np.ndarray) -> tuple[float, float]:
    """The envelope rule written out sample by sample: each sample's value widened by half
    its largest change to a grid neighbour (the whole change on the border, where a
    neighbour along some axis is missing; the largest slope seen where it has none)."""
    where = {tuple(g): k for k, g in enumerate(gi)}
    n, a = gi.shape
    slack = np.zeros(n)
    border = np.zeros(n, dtype=bool)
    for k, g in enumerate(gi):
        for ax in range(a):
            for shift in (-1, 1):
                nb = list(g)
                nb[ax] += shift
                j = where.get(tuple(nb))
                if j is None:
                    border[k] = True
                else:
                    slack[k] = max(slack[k], abs(v[j] - v[k]))
    if n == 1:
        border[:] = True
    if np.any(slack == 0.0) and np.any(slack > 0.0):
        slack = np.where(slack == 0.0, slack.max(), slack)
    slack = np.where(border, slack, 0.5 * slack)
    return float(np.min(v - slack)), float(np.max(v + slack))


@settings(max_examples=60, deadline=None)
@given(
    seed=SEEDS,
    a=st.integers(2, 4),
    npts=st.integers(2, 5),
    keep=st.floats(0.05, 1.0),
)
def test_envelopes_follow_the_neighbour_rule(seed, a, npts, keep):
    """The n-D envelope of several rows at once and of one row equal the rule written out
    sample by sample, on random subsets of a grid (holes, borders, isolated samples,
    constant rows)."""
    from artipose import setmember as sm

    rng = np.random.default_rng(seed)
    grid = np.stack(np.unravel_index(np.arange(npts**a), (npts,) * a), axis=-1)
    mask = rng.random(len(grid)) < keep
    assume(mask.any())
    gi = grid[mask]
    v = rng.normal(size=(6, len(gi)))
    v[0] = v[0, 0]
    n = len(gi)
    samples = sm._ModeSamples(
        np.zeros((n, a)), np.zeros(n), np.zeros(n), np.ones(n, int), 1, np.ones(a), gi, np.ones(n)
    )
    sel = np.ones(n, dtype=bool)
    lo, hi = sm._envelopes(v, samples, sel)
    for row, l1, h1 in zip(v, lo, hi, strict=True):
        ref = _envelope_reference(row, gi)
        assert (l1, h1) == pytest.approx(ref, rel=1e-12, abs=1e-12)
        assert sm._envelope(row, samples, sel) == pytest.approx(ref, rel=1e-12, abs=1e-12)


def test_bad_problem_and_inputs_are_named():
    """A negative bound, constraints of the wrong width, points of the wrong shape and a
    truth of the wrong width are ValueErrors saying what is wanted."""
    model = ChainModel(3, "2d", "fixed")
    n = model.layout(False).size
    phi, b = np.zeros((1, n)), np.zeros(1)
    with pytest.raises(ValueError, match="observation_bound must be > 0"):
        ChainProblem(model, phi, b, -1.0, 0.1)
    with pytest.raises(ValueError, match="angle_change must be >= 0"):
        ChainProblem(model, phi, b, 1.0, -0.1)
    with pytest.raises(ValueError, match=rf"phi must be \(K, {n}\)"):
        ChainProblem(model, np.zeros((1, n + 1)), b, 1.0, 0.1)
    problem = ChainProblem(model, phi, b, 3.0, 0.1)
    lo = np.r_[0.3, 0.4, 0.5, 60.0, 50.0, 40.0]
    hi = lo + np.r_[0.2, 0.2, 0.2, 20.0, 20.0, 20.0]
    with pytest.raises(ValueError, match=r"points must be \(T, 4, 1\) for a 3-link 2d chain"):
        run_setmember(problem, lo, hi, np.zeros((5, 2, 1)))
    with pytest.raises(ValueError, match="points of row 1 hold inf"):
        run_setmember(problem, lo, hi, np.r_[np.full((1, 4, 1), 1.0), np.full((2, 4, 1), np.inf)])
    with pytest.raises(ValueError, match="frames must be >= 0, got -1"):
        run_setmember(problem, lo, hi, np.full((3, 4, 1), np.nan), frames=[-1, 0, 1])
    with pytest.raises(TypeError, match="run_ekf needs an ekf.EKFProblem"):
        run_ekf(problem, lo, hi, np.full((3, 4, 1), np.nan))
    pts = np.full((3, 4, 1), np.nan)
    track = run_setmember(problem, lo, hi, pts)
    with pytest.raises(ValueError, match=r"truth must be \(T, n\) = \(3, 6\)"):
        track.contains(np.zeros((3, 4)))
    assert track.contains(np.tile(0.5 * (lo + hi), (3, 1))).all()
    assert track.rejected_frames.size == 0
