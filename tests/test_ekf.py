"""The EKF baseline (artipose.ekf) against direct Bayesian computations and geometry.

Fast (a few seconds): the update on linear problems, PSD covariances over many random
steps, the mirror map of sec. 4.6, truncation by far constraints, the beam, and the three
EKF demonstrations of the thesis for their default seed.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from artipose import ekf
from artipose.chain import ChainModel
from artipose.experiments import run_experiment
from artipose.truncation import Gaussian


def _problem(model: ChainModel, phi=None, b=None, obs_std=2.0, acc=0.0) -> ekf.EKFProblem:
    n = model.layout(True).size
    phi = np.zeros((0, n)) if phi is None else np.atleast_2d(np.asarray(phi, float))
    b = np.zeros(0) if b is None else np.atleast_1d(np.asarray(b, float))
    return ekf.EKFProblem(model, phi, b, obs_std, acc)


def _linear_bayes(m, P, A, y, R):
    """Posterior of ``x ~ N(m, P)`` given ``y = A x + w``, ``w ~ N(0, R I)`` (information form)."""
    info = np.linalg.inv(P) + A.T @ A / R
    cov = np.linalg.inv(info)
    mean = cov @ (np.linalg.solve(P, m) + A.T @ y / R)
    return mean, cov


@pytest.mark.parametrize("root", ["fixed", "free"])
@pytest.mark.parametrize("seed", range(5))
def test_update_equals_linear_kalman_on_a_linear_problem(root, seed):
    """Angles known exactly: the observation ``u_i = u0 + Σ_{j<=i} r_j cos θ*_j`` is linear in
    the lengths (and the root), so one EKF step must be the exact Bayesian posterior."""
    rng = np.random.default_rng(seed)
    model = ChainModel(3, "2d", root, (12.0,) if root == "fixed" else ())
    lay = model.layout(True)
    problem = _problem(model, obs_std=1.5)
    mean = np.zeros(lay.size)
    mean[lay.theta] = rng.uniform(0.2, 2.5, 3)
    mean[lay.dtheta] = rng.normal(scale=0.05, size=3)
    mean[lay.r] = rng.uniform(30.0, 70.0, 3)
    mean[lay.t] = rng.uniform(-50.0, 50.0, lay.t.stop - lay.t.start)
    std = np.zeros(lay.size)
    std[lay.r] = rng.uniform(3.0, 20.0, 3)
    std[lay.t] = 8.0
    hyp = ekf.initial_hypothesis(mean, std)
    # the truth and its observation
    x_true = mean.copy()
    x_true[lay.theta] += x_true[lay.dtheta]  # what the prediction moves to
    x_true[lay.r] += rng.normal(size=3) * std[lay.r]
    x_true[lay.t] += rng.normal(size=lay.t.stop - lay.t.start) * 8.0
    points = model.observe_points(x_true, lay) + rng.normal(scale=1.5, size=(4, 1))
    (post,) = ekf.step(problem, [hyp], points, ekf.EKFConfig(beam=1, mirror=False, truncate=False))

    # direct computation over the free variables z = (u0?, r1, r2, r3)
    theta_star = np.cumsum(mean[lay.theta] + mean[lay.dtheta])
    rows = np.tril(np.ones((4, 3)), -1) * np.cos(theta_star)[None, :]  # u_i - u0
    free = np.r_[np.arange(lay.t.start, lay.t.stop), np.arange(lay.r.start, lay.r.stop)]
    if root == "free":
        A = np.hstack([np.ones((4, 1)), rows])
        y = points[:, 0]
    else:
        A = rows[1:]
        y = points[1:, 0] - 12.0
    m_z, P_z = _linear_bayes(mean[free], np.diag(std[free] ** 2), A, y, 1.5**2)
    np.testing.assert_allclose(post.gaussian.mean[free], m_z, rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(post.gaussian.cov[np.ix_(free, free)], P_z, rtol=1e-9, atol=1e-9)
    # the known angles stay known: θ moved by θ̇ (the prediction), θ̇ unchanged
    g = post.gaussian
    np.testing.assert_allclose(g.mean[lay.theta], mean[lay.theta] + mean[lay.dtheta])
    np.testing.assert_allclose(g.mean[lay.dtheta], mean[lay.dtheta])
    fixed = np.arange(lay.theta.start, lay.dtheta.stop)
    assert np.abs(g.cov[np.ix_(fixed, fixed)]).max() < 1e-12


@pytest.mark.parametrize("seed", range(5))
def test_linearised_update_is_the_bayes_posterior_of_the_linearised_model(seed):
    """With angles uncertain, the update linearised at any point ``a`` (the prediction, or its
    mirror) is the Gaussian posterior of ``y = h(a) + C (x - a) + w`` (``C`` by differences)."""
    rng = np.random.default_rng(100 + seed)
    model = ChainModel(3, "2d", "fixed")
    lay = model.layout(True)
    problem = _problem(model, obs_std=2.0)
    m = np.r_[rng.uniform(0.3, 2.0, 3), rng.normal(scale=0.05, size=3), rng.uniform(30, 70, 3)]
    L = rng.normal(size=(lay.size, lay.size)) * 0.1
    P = L @ L.T + np.diag(np.r_[np.full(3, 0.05), np.full(3, 1e-3), np.full(3, 25.0)])
    a = m + rng.normal(size=lay.size) * np.sqrt(np.diag(P))
    y = model.observe_points(m, lay)[1:, 0] + rng.normal(scale=2.0, size=3)
    points = np.r_[[0.0], y][:, None]
    post = ekf._update(problem, Gaussian(m, P), a, None, points)

    def h(x):
        return model.observe_points(x, lay)[1:, 0]

    eps = 1e-6
    C = np.array([(h(a + eps * e) - h(a - eps * e)) / (2 * eps) for e in np.eye(lay.size)]).T
    mean, cov = _linear_bayes(m, P, C, y - h(a) + C @ a, 4.0)
    np.testing.assert_allclose(post.mean, mean, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(post.cov, cov, rtol=1e-6, atol=1e-8)


def test_joseph_covariance_stays_symmetric_psd_over_many_random_steps():
    rng = np.random.default_rng(7)
    model = ChainModel(3, "2d", "fixed")
    lay = model.layout(True)
    # table-4.1-like constraints so that the truncation runs as well
    phi = np.zeros((4, lay.size))
    phi[0, lay.theta.start + 1], phi[0, lay.theta.start + 2] = 1.0, -1.0
    phi[1] = -phi[0]
    phi[2, lay.r.start + 2] = -1.0
    phi[3, lay.r.start + 2] = 1.0
    b = np.array([math.pi / 6, math.pi / 6, -25.0, 70.0])
    # the observations have 3 px of noise: consistent with the first filter, grossly
    # over-confident (1e-3 px, r1 diverges, huge C) and under-confident in the others
    for obs_std, acc in [(math.sqrt(5.0), 0.01), (1e-3, 0.3), (50.0, 1e-4)]:
        problem = _problem(model, phi, b, obs_std=obs_std, acc=acc)
        mean = np.r_[0.8, 0.7, 0.9, 0.0, 0.0, 0.0, 60.0, 50.0, 45.0]
        hyps = [
            ekf.initial_hypothesis(
                mean, np.r_[np.full(3, 0.45), np.full(3, 0.05), np.full(3, 20.0)]
            )
        ]
        x = mean.copy()
        for _ in range(150):
            x[lay.theta] += rng.normal(scale=0.05, size=3)
            points = model.observe_points(x, lay) + rng.normal(scale=3.0, size=(4, 1))
            hyps = ekf.step(problem, hyps, points, ekf.EKFConfig(beam=1, mirror=False))
            cov = hyps[0].gaussian.cov
            assert np.all(np.isfinite(cov))
            np.testing.assert_array_equal(cov, cov.T)
            w = np.linalg.eigvalsh(cov)
            assert w.min() >= -1e-10 * max(w.max(), 1.0), w


@pytest.mark.parametrize("seed", range(8))
def test_mirror_keeps_the_observation_and_flips_the_depth_of_one_link(seed):
    rng = np.random.default_rng(200 + seed)
    model = ChainModel(3, "2d", "free")
    lay = model.layout(True)
    problem = _problem(model)
    x = np.zeros(lay.size)
    x[lay.t] = rng.uniform(-20, 20)
    x[lay.theta] = rng.uniform(-3.0, 3.0, 3)
    x[lay.dtheta] = rng.normal(scale=0.1, size=3)
    x[lay.r] = rng.uniform(20, 70, 3)
    D = np.tril(np.ones((3, 3)))
    for link in (1, 2, 3):
        M, c = ekf._mirror(problem, link, x)
        xm = M @ x + c
        np.testing.assert_allclose(
            model.observe_points(xm, lay), model.observe_points(x, lay), atol=1e-9
        )
        seg = np.diff(model.joint_positions(x, lay), axis=0)  # link vectors (u, depth)
        seg_m = np.diff(model.joint_positions(xm, lay), axis=0)
        for j in range(3):
            np.testing.assert_allclose(seg_m[j, 0], seg[j, 0], atol=1e-9)
            sign = -1.0 if j == link - 1 else 1.0
            np.testing.assert_allclose(seg_m[j, 1], sign * seg[j, 1], atol=1e-9)
        # the link's direction goes to 2nπ - θ*, its angular velocity changes sign
        ts, tsm = D @ x[lay.theta], D @ xm[lay.theta]
        n_pi = round(ts[link - 1] / math.pi)
        np.testing.assert_allclose(tsm[link - 1], 2 * n_pi * math.pi - ts[link - 1], atol=1e-12)
        vs, vsm = D @ x[lay.dtheta], D @ xm[lay.dtheta]
        expected = vs.copy()
        expected[link - 1] *= -1.0
        np.testing.assert_allclose(vsm, expected, atol=1e-12)
        np.testing.assert_array_equal(xm[lay.r], x[lay.r])
        # an involution: mirroring again gives the state back
        M2, c2 = ekf._mirror(problem, link, xm)
        np.testing.assert_allclose(M2 @ xm + c2, x, atol=1e-12)


def test_branches_are_all_subsets_of_the_parallel_links():
    model = ChainModel(3, "2d", "fixed")
    lay = model.layout(True)
    problem = _problem(model)
    config = ekf.EKFConfig(parallel_threshold=0.3)
    P = np.diag(np.r_[np.full(3, 0.04), np.full(3, 0.01), np.full(3, 4.0)])
    # θ* = (0.1, 3.1, 3.3): all three links parallel to the image -> 2^3 predictions
    x = np.r_[0.1, 3.0, 0.2, 0.0, 0.0, 0.0, 50.0, 40.0, 30.0]
    branches = ekf._branches(problem, Gaussian(x, P), config)
    assert sorted(mir for _, mir in branches) == sorted(
        [(), (1,), (2,), (3,), (1, 2), (1, 3), (2, 3), (1, 2, 3)]
    )
    for g, _ in branches:
        np.testing.assert_allclose(
            model.observe_points(g.mean, lay), model.observe_points(x, lay), atol=1e-9
        )
        assert np.linalg.eigvalsh(g.cov).min() > 0
    # one parallel link only
    x2 = np.r_[0.8, 0.9, 1.3, 0.0, 0.0, 0.0, 50.0, 40.0, 30.0]  # θ* = (0.8, 1.7, 3.0)
    assert [mir for _, mir in ekf._branches(problem, Gaussian(x2, P), config)] == [(), (3,)]
    assert len(ekf._branches(problem, Gaussian(x, P), ekf.EKFConfig(mirror=False))) == 1


def test_a_constraint_far_from_the_mean_leaves_the_hypothesis_unchanged():
    rng = np.random.default_rng(3)
    model = ChainModel(3, "2d", "fixed")
    lay = model.layout(True)
    mean = np.r_[0.8, 0.7, 0.9, 0.0, 0.0, 0.0, 60.0, 50.0, 45.0]
    std = np.r_[np.full(3, 0.3), np.full(3, 0.05), np.full(3, 10.0)]
    points = model.observe_points(mean, lay) + rng.normal(scale=2.0, size=(4, 1))
    phi = np.zeros((2, lay.size))
    phi[0, lay.r.start] = 1.0  # r1 <= 10000
    phi[1, lay.theta.start + 1], phi[1, lay.theta.start + 2] = -1.0, 1.0  # θ3 - θ2 <= 50
    far = _problem(model, phi, [1e4, 50.0], acc=0.01)
    free = _problem(model, acc=0.01)
    for config in (ekf.EKFConfig(beam=1, mirror=False), ekf.EKFConfig(beam=4, mirror=True)):
        a = ekf.step(far, [ekf.initial_hypothesis(mean, std)], points, config)
        b = ekf.step(free, [ekf.initial_hypothesis(mean, std)], points, config)
        assert len(a) == len(b)
        for ha, hb in zip(a, b, strict=True):
            np.testing.assert_array_equal(ha.gaussian.mean, hb.gaussian.mean)
            np.testing.assert_array_equal(ha.gaussian.cov, hb.gaussian.cov)


def test_far_violation_keeps_the_truncated_estimate_of_a_single_ekf():
    """A single EKF has nothing to fall back on: it truncates, it does not drop its estimate."""
    model = ChainModel(3, "2d", "fixed")
    lay = model.layout(True)
    phi = np.zeros((1, lay.size))
    phi[0, lay.r.start] = 1.0  # r1 <= 40, the estimate says 60 ± 1
    problem = _problem(model, phi, [40.0], acc=0.01)
    mean = np.r_[0.8, 0.7, 0.9, 0.0, 0.0, 0.0, 60.0, 50.0, 45.0]
    std = np.r_[np.full(3, 0.3), np.full(3, 0.05), np.full(3, 1.0)]
    points = model.observe_points(mean, lay)
    (h,) = ekf.step(
        problem, [ekf.initial_hypothesis(mean, std)], points, ekf.EKFConfig(beam=1, mirror=False)
    )
    assert h.gaussian.mean[lay.r.start] <= 40.0 + 1e-6


@pytest.mark.parametrize("beam", [1, 2, 3, 5])
def test_beam_size_is_respected(beam):
    rng = np.random.default_rng(11)
    model = ChainModel(3, "2d", "fixed")
    lay = model.layout(True)
    problem = _problem(model, obs_std=2.0, acc=0.02)
    x = np.r_[0.1, 3.0, 0.2, 0.0, 0.0, 0.0, 50.0, 40.0, 30.0]  # every link near parallel
    hyps = [ekf.initial_hypothesis(x, np.r_[np.full(3, 0.1), np.full(3, 0.02), np.full(3, 5.0)])]
    config = ekf.EKFConfig(beam=beam, mirror=True, parallel_threshold=0.3)
    counts = []
    for _ in range(6):
        points = model.observe_points(x, lay) + rng.normal(scale=2.0, size=(4, 1))
        hyps = ekf.step(problem, hyps, points, config)
        counts.append(len(hyps))
        assert 1 <= len(hyps) <= beam
        assert hyps[0].log_score == 0.0
        assert all(h.log_score <= 0.0 for h in hyps)
    assert max(counts) == beam  # eight candidates per hypothesis fill any of these beams


@pytest.mark.parametrize("root", ["fixed", "free"])
@pytest.mark.parametrize("links", [1, 2, 3, 5])
def test_chain_2d_is_the_models_observation_and_jacobian(root, links):
    """The step's own 2d observation and Jacobian are the model's, to the last bit."""
    rng = np.random.default_rng(links)
    model = ChainModel(links, "2d", root, (7.5,) if root == "fixed" else ())
    lay = model.layout(True)
    problem = _problem(model)
    for _ in range(20):
        x = rng.normal(size=lay.size)
        x[lay.theta] = rng.uniform(-4.0, 4.0, links)
        x[lay.r] = rng.uniform(10.0, 90.0, links)
        h, J = ekf._chain_2d(problem, x)
        np.testing.assert_array_equal(h, model.observe_points(x, lay)[:, 0])
        np.testing.assert_array_equal(J, model.point_jacobian(x, lay)[:, 0, :])
        np.testing.assert_array_equal(ekf._chain_2d(problem, x, jacobian=False)[0], h)


@pytest.mark.parametrize("space", ["2d", "3d"])
@pytest.mark.parametrize("root", ["fixed", "free"])
def test_observation_skips_missing_coordinates_and_a_fixed_root(space, root):
    rng = np.random.default_rng(11)
    model = ChainModel(3, space, root)
    lay = model.layout(True)
    problem = _problem(model)
    x = np.r_[rng.normal(size=lay.size - 3), rng.uniform(30.0, 70.0, 3)]
    q = np.array([0.9, 0.2, -0.3, 0.1]) if space == "3d" else None
    q = None if q is None else q / np.linalg.norm(q)
    pts = model.observe_points(x, lay, q) + rng.normal(size=(4, model.image_dim))
    h_all = model.observe_points(x, lay, q)
    J_all = model.point_jacobian(x, lay, q)
    for missing in [(), ((2, 0),), ((1, 0), (3, model.image_dim - 1)), ((0, 0),)]:
        p = pts.copy()
        for idx in missing:
            p[idx] = np.nan
        mask = np.isfinite(p)
        if root == "fixed":
            mask[0] = False
        y, h, J = ekf._observation(problem, x, q, p)
        np.testing.assert_array_equal(y, p[mask])
        np.testing.assert_allclose(h, h_all[mask], rtol=0, atol=1e-12)
        np.testing.assert_allclose(J, J_all[mask], rtol=0, atol=1e-12)
        np.testing.assert_allclose(
            ekf._residual(problem, x, q, p), p[mask] - h_all[mask], rtol=0, atol=1e-12
        )


@pytest.mark.parametrize("seed", range(6))
def test_truncate_is_truncate_all(seed):
    """The step's truncation cuts the same faces in the same order as
    :func:`artipose.truncation.truncate_all`: the same moments (to rounding), an exactly
    symmetric covariance, the same standardised distances."""
    from artipose.truncation import truncate_all

    rng = np.random.default_rng(300 + seed)
    model = ChainModel(3, "2d", "fixed")
    lay = model.layout(True)
    n = lay.size
    # table-4.1-like sparse rows and a few dense ones, some violated by the mean
    rows, b = [], []
    for i, j in [(0, 1), (1, 2)]:
        for sign in (1.0, -1.0):
            row = np.zeros(n)
            row[i], row[j] = sign, -sign
            rows.append(row)
            b.append(rng.uniform(0.05, 0.5))
    for i in range(n):
        row = np.zeros(n)
        row[i] = 1.0
        rows.append(row)
        b.append(rng.normal(scale=0.5))
    for _ in range(3):
        rows.append(rng.normal(size=n))
        b.append(rng.normal())
    phi, b = np.array(rows), np.array(b)
    problem = _problem(model, phi, b)
    L = rng.normal(size=(n, n)) * 0.3
    cov = L @ L.T + 0.01 * np.eye(n)
    cov = 0.5 * (cov + cov.T)
    g = Gaussian(rng.normal(scale=0.3, size=n), cov)
    ref, c_ref = truncate_all(g, phi, b)
    got, c = ekf._truncate(problem, g)
    np.testing.assert_allclose(c, c_ref, rtol=1e-12, atol=1e-12)
    scale = np.abs(cov).max()
    np.testing.assert_allclose(got.mean, ref.mean, rtol=0, atol=1e-12 * max(scale, 1.0))
    np.testing.assert_allclose(got.cov, ref.cov, rtol=0, atol=1e-12 * scale)
    np.testing.assert_array_equal(got.cov, got.cov.T)
    assert got.cov.flags.c_contiguous
    # nothing within 8 σ of a face: the Gaussian itself comes back
    far = _problem(model, phi, phi @ g.mean + 9.0 * np.sqrt(np.diag(phi @ cov @ phi.T)))
    same, _ = ekf._truncate(far, g)
    assert same is g


def test_solve_spd_is_the_solve_and_survives_an_indefinite_matrix():
    rng = np.random.default_rng(5)
    A = rng.normal(size=(4, 4))
    S = A @ A.T + 2.0 * np.eye(4)
    B = rng.normal(size=(4, 9))
    np.testing.assert_allclose(ekf._solve_spd(S, B, 2.0), np.linalg.solve(S, B), rtol=1e-12)
    # numerically indefinite: the eigenvalues are raised to the floor
    w = np.array([-1e-9, 1.0, 3.0, 10.0])
    V = np.linalg.qr(rng.normal(size=(4, 4)))[0]
    X = ekf._solve_spd(V @ np.diag(w) @ V.T, B, 0.5)
    np.testing.assert_allclose(X, V @ np.diag(1.0 / np.maximum(w, 0.5)) @ V.T @ B, atol=1e-10)


def test_ekf_truncation_loses_link_3():
    m = run_experiment("ekf-truncation")
    assert m["lost_frame"] is not None, m
    assert m["max_hypotheses"] == 1


def test_ekf_multi_keeps_link_3():
    m = run_experiment("ekf-multi")
    assert m["lost_frame"] is None, m
    assert m["max_hypotheses"] >= 2, m
    assert set(m["final_abs_error"]) == {"theta1", "theta2", "theta3", "r1", "r2", "r3"}
    assert all(math.isfinite(v) for v in m["final_abs_error"].values())


def test_ekf_vs_ellipsoid_ekf_lost_after_the_vibration():
    m = run_experiment("ekf-vs-ellipsoid")
    assert m["ekf_lost_frame"] is not None and m["ekf_lost_frame"] > 90, m
    assert m["ekf_max_hypotheses"] == 1, m  # the mirrored hypothesis is never generated
    assert m["ellipsoid_containment"] == 1.0, m


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_ekf_sequence_satisfies_table_41_and_the_step_bound(seed):
    from artipose.experiments import _ekf_sequence, _truth_states

    seq, mean, std, problem = _ekf_sequence(seed)
    truth = _truth_states(seq, True)
    assert np.all(truth @ problem.phi.T <= problem.b + 1e-12)
    assert np.abs(np.diff(seq.theta, axis=0)).max() <= 0.1
    lay = problem.layout
    # table 4.1 initial estimate: angles truth ± 0.2 rad, lengths truth ± 10 px
    np.testing.assert_allclose(np.abs(mean[lay.theta] - truth[0][lay.theta]), 0.2)
    np.testing.assert_allclose(np.abs(mean[lay.r] - truth[0][lay.r]), 10.0)
    np.testing.assert_allclose(std[lay.theta] ** 2, 0.2)
    np.testing.assert_allclose(std[lay.r] ** 2, 400.0)
    assert problem.observation_std**2 == pytest.approx(5.0)


def test_initial_hypothesis_checks_its_orientation():
    q = ekf.initial_hypothesis(np.zeros(3), np.ones(3), [2.0, 0.0, 0.0, 0.0]).orientation
    np.testing.assert_array_equal(q, [1.0, 0.0, 0.0, 0.0])
    for bad in (np.zeros(4), [1.0, 0.0, np.inf, 0.0], np.ones(5)):
        with pytest.raises(ValueError, match="quaternion"):
            ekf.initial_hypothesis(np.zeros(3), np.ones(3), bad)


@pytest.mark.parametrize("space, root", [("2d", "fixed"), ("3d", "free")])
def test_prediction_matches_a_monte_carlo_of_the_motion_model(space, root):
    """``predict`` against samples of the model it assumes: each angle moves by its rate
    plus half a random acceleration ``a ~ N(0, q)`` held over the frame, the rate by
    ``a``; a free root and the plane's rotation take a random step of their own std; the
    lengths stay. Mean and covariance of 200,000 propagated samples (from a random
    Gaussian) agree with the prediction within a few standard errors."""
    rng = np.random.default_rng(3)
    model = ChainModel(3, space, root)
    n = model.layout(True).size
    problem = ekf.EKFProblem(
        model, np.zeros((0, n)), np.zeros(0), 2.0, 0.07, root_std=0.5, rotation_std=0.02
    )
    lay = problem.layout
    L = rng.normal(size=(n, n)) * 0.1
    g = Gaussian(rng.normal(size=n), L @ L.T + 0.01 * np.eye(n))
    m = 200_000
    x = rng.multivariate_normal(g.mean, g.cov, size=m)
    a = rng.normal(0.0, problem.acceleration_std, (m, model.links))
    y = x.copy()
    y[:, lay.theta] = x[:, lay.theta] + x[:, lay.dtheta] + 0.5 * a
    y[:, lay.dtheta] = x[:, lay.dtheta] + a
    y[:, lay.t] += rng.normal(0.0, problem.root_std, (m, lay.t.stop - lay.t.start))
    y[:, lay.omega] += rng.normal(0.0, problem.rotation_std, (m, lay.omega.stop - lay.omega.start))
    pred = ekf.predict(problem, g)
    se_mean = np.sqrt(np.diag(pred.cov) / m)
    assert np.all(np.abs(y.mean(axis=0) - pred.mean) <= 5 * se_mean + 1e-12)
    cov = np.cov(y, rowvar=False)
    d = np.sqrt(np.diag(pred.cov))
    se_cov = np.sqrt((pred.cov**2 + np.outer(d**2, d**2)) / m)  # Gaussian sample covariance
    assert np.all(np.abs(cov - pred.cov) <= 5 * se_cov + 1e-12)
