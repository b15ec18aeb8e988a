"""The planar chain (artipose.chain) against explicit loops, SciPy and finite differences."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import expm
from scipy.spatial.transform import Rotation

from artipose.chain import ChainModel, StateLayout, cumulative_matrix
from artipose.geometry import skew

SEEDS = st.integers(0, 2**32 - 1)
CONFIGS = dict(
    links=st.integers(1, 5),
    space=st.sampled_from(["2d", "3d"]),
    root=st.sampled_from(["fixed", "free"]),
    velocities=st.booleans(),
)


def make_case(seed, links, space, root, velocities):
    """A random chain, its layout, a random state and a random unit orientation quaternion."""
    rng = np.random.default_rng(seed)
    d = 1 if space == "2d" else 2
    root_position = tuple(rng.uniform(-200.0, 200.0, size=d)) if root == "fixed" else ()
    model = ChainModel(links=links, space=space, root=root, root_position=root_position)
    layout = model.layout(velocities=velocities)
    x = np.zeros(layout.size)
    x[layout.t] = rng.uniform(-200.0, 200.0, size=layout.t.stop - layout.t.start)
    x[layout.omega] = rng.normal(size=layout.omega.stop - layout.omega.start)
    x[layout.theta] = rng.uniform(-np.pi, np.pi, size=links)
    if layout.dtheta is not None:
        x[layout.dtheta] = rng.normal(size=links)
    x[layout.r] = rng.uniform(5.0, 60.0, size=links)
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    return model, layout, x, (q if space == "3d" else None), rng


def root_of(model, layout, x):
    return np.asarray(x[layout.t] if model.root == "free" else model.root_position)


def central_difference(f, x, h):
    """d f / d x by central differences, step h[j] on coordinate j; shape f(x).shape + (size,)."""
    cols = []
    for j in range(x.size):
        e = np.zeros_like(x)
        e[j] = h[j]
        cols.append((f(x + e) - f(x - e)) / (2.0 * h[j]))
    return np.stack(cols, axis=-1)


def fd_steps(layout: StateLayout, x: np.ndarray) -> np.ndarray:
    # angles in rad: 1e-6; positions and lengths in px: 1e-6 relative
    return np.where(layout.is_angle(), 1e-6, 1e-6 * np.maximum(1.0, np.abs(x)))


# ---------------------------------------------------------------- Jacobians


@settings(max_examples=80, deadline=None)
@given(seed=SEEDS, **CONFIGS)
def test_point_jacobian_matches_central_differences(seed, links, space, root, velocities):
    model, layout, x, q, _ = make_case(seed, links, space, root, velocities)
    J = model.point_jacobian(x, layout, q)
    assert J.shape == (links + 1, model.image_dim, layout.size)
    Jfd = central_difference(lambda y: model.observe_points(y, layout, q), x, fd_steps(layout, x))
    # central differences: truncation O(h^2 |h'''|) ~ 1e-12 * 300 px, roundoff ~ 1e-16 * 300 / 1e-6
    np.testing.assert_allclose(J, Jfd, rtol=0, atol=1e-6)
    if layout.dtheta is not None:  # the observation does not depend on the velocities
        np.testing.assert_array_equal(J[..., layout.dtheta], 0.0)


@settings(max_examples=80, deadline=None)
@given(seed=SEEDS, **CONFIGS)
def test_line_jacobian_matches_central_differences(seed, links, space, root, velocities):
    model, layout, x, q, _ = make_case(seed, links, space, root, velocities)
    J = model.line_jacobian(x, layout, q)
    assert J.shape == (links, model.image_dim + 1, layout.size)
    Jfd = central_difference(lambda y: model.line_observation(y, layout, q), x, fd_steps(layout, x))
    # rho ~ |m| |p| ~ 300 * 500 px^2: roundoff ~ 1e-16 * 1.5e5 / 1e-6 ~ 1e-5
    scale = max(1.0, np.abs(J).max())
    np.testing.assert_allclose(J, Jfd, rtol=0, atol=1e-8 * scale + 1e-5)


@pytest.mark.parametrize("root", ["fixed", "free"])
def test_point_jacobian_3d_at_zero_rotation_vector(root):
    # omega = 0 exactly: the small-angle branch of the right Jacobian
    model = ChainModel(links=3, space="3d", root=root)
    layout = model.layout()
    rng = np.random.default_rng(11)
    x = np.zeros(layout.size)
    x[layout.theta] = rng.uniform(-2, 2, 3)
    x[layout.r] = rng.uniform(10, 40, 3)
    for omega in (np.zeros(3), np.array([1e-9, -2e-9, 5e-10])):
        x[layout.omega] = omega
        q = Rotation.random(random_state=12).as_quat()[[3, 0, 1, 2]]
        J = model.point_jacobian(x, layout, q)
        Jfd = central_difference(
            lambda y, q=q: model.observe_points(y, layout, q), x, fd_steps(layout, x)
        )
        np.testing.assert_allclose(J, Jfd, rtol=0, atol=1e-6)


# ---------------------------------------------------------------- kinematics


@settings(max_examples=60, deadline=None)
@given(seed=SEEDS, **CONFIGS)
def test_link_lengths_are_preserved(seed, links, space, root, velocities):
    model, layout, x, q, _ = make_case(seed, links, space, root, velocities)
    X = model.joint_positions(x, layout, q)
    assert X.shape == (links + 1, model.world_dim)
    lengths = np.linalg.norm(np.diff(X, axis=0), axis=1)
    np.testing.assert_allclose(lengths, x[layout.r], rtol=1e-12)
    # the root is the image position t with depth 0
    t = root_of(model, layout, x)
    np.testing.assert_allclose(X[0], np.concatenate([t, [0.0]]), atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(seed=SEEDS, links=st.integers(1, 5), velocities=st.booleans())
def test_theta_star_rows_give_each_link_direction(seed, links, velocities):
    """``theta_star_rows() @ x`` is the direction of links 2..n in the chain's plane, read
    off the joint positions (2d: image axis u and depth)."""
    model, layout, x, _, _ = make_case(seed, links, "2d", "free", velocities)
    rows = layout.theta_star_rows()
    assert rows.shape == (links - 1, layout.size)
    X = model.joint_positions(x, layout)
    d = np.diff(X, axis=0)[1:]  # links 2..n
    direction = np.arctan2(d[:, 1], d[:, 0])
    wrapped = (rows @ x - direction + np.pi) % (2 * np.pi) - np.pi
    np.testing.assert_allclose(wrapped, 0.0, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(seed=SEEDS, links=st.integers(1, 5), root=st.sampled_from(["fixed", "free"]))
def test_2d_image_coordinate_and_depth_explicit_loop(seed, links, root):
    model, layout, x, _, _ = make_case(seed, links, "2d", root, False)
    theta = x[layout.theta]
    r = x[layout.r]
    u0 = float(root_of(model, layout, x)[0])
    theta_star = []
    acc = 0.0
    for th in theta:  # θ*_i = Σ_{k<=i} θ_k
        acc += th
        theta_star.append(acc)
    u = [u0]
    depth = [0.0]
    for i in range(links):
        u.append(u[-1] + r[i] * np.cos(theta_star[i]))
        depth.append(depth[-1] + r[i] * np.sin(theta_star[i]))
    X = model.joint_positions(x, layout)
    np.testing.assert_allclose(X[:, 0], u, rtol=1e-13, atol=1e-11)
    np.testing.assert_allclose(X[:, 1], depth, rtol=1e-13, atol=1e-11)
    h = model.observe_points(x, layout)
    assert h.shape == (links + 1, 1)
    np.testing.assert_allclose(h[:, 0], u, rtol=1e-13, atol=1e-11)


@settings(max_examples=60, deadline=None)
@given(seed=SEEDS, links=st.integers(1, 5), root=st.sampled_from(["fixed", "free"]))
def test_3d_joint_positions_against_scipy(seed, links, root):
    model, layout, x, q, _ = make_case(seed, links, "3d", root, False)
    theta = x[layout.theta]
    r = x[layout.r]
    R = Rotation.from_quat(q[[1, 2, 3, 0]]).as_matrix() @ expm(skew(x[layout.omega]))
    t = root_of(model, layout, x)
    expected = [np.array([t[0], t[1], 0.0])]
    acc_angle = 0.0
    acc_vec = np.zeros(3)
    for i in range(links):
        acc_angle += theta[i]
        acc_vec = acc_vec + r[i] * np.array([np.cos(acc_angle), np.sin(acc_angle), 0.0])
        expected.append(R @ acc_vec + np.array([t[0], t[1], 0.0]))
    X = model.joint_positions(x, layout, q)
    np.testing.assert_allclose(X, np.array(expected), rtol=0, atol=1e-11)
    np.testing.assert_allclose(model.observe_points(x, layout, q), X[:, :2], atol=0)


def test_3d_default_orientation_is_identity():
    model = ChainModel(links=2, space="3d", root="free")
    layout = model.layout()
    x = np.array([10.0, -5.0, 0.0, 0.0, 0.0, 0.3, 0.5, 20.0, 30.0])
    np.testing.assert_allclose(
        model.joint_positions(x, layout),
        model.joint_positions(x, layout, [1.0, 0.0, 0.0, 0.0]),
        atol=0,
    )
    # with no rotation the chain lies in the image plane (depth 0)
    np.testing.assert_allclose(model.joint_positions(x, layout)[:, 2], 0.0, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(seed=SEEDS, links=st.integers(1, 5), root=st.sampled_from(["fixed", "free"]))
def test_2d_mirroring_theta_star_keeps_image_and_flips_depth(seed, links, root):
    model, layout, x, _, rng = make_case(seed, links, "2d", root, False)
    theta_star = np.cumsum(x[layout.theta])
    # mirror all links: depth flips sign, image unchanged
    x_all = x.copy()
    x_all[layout.theta] = np.diff(np.concatenate([[0.0], -theta_star]))
    X, X_all = model.joint_positions(x, layout), model.joint_positions(x_all, layout)
    np.testing.assert_allclose(X_all[:, 0], X[:, 0], rtol=1e-13, atol=1e-11)
    np.testing.assert_allclose(X_all[:, 1], -X[:, 1], rtol=1e-13, atol=1e-11)
    # mirror any subset of links (each one's depth flip): image still unchanged
    flip = rng.random(links) < 0.5
    new_star = np.where(flip, -theta_star, theta_star)
    x_sub = x.copy()
    x_sub[layout.theta] = np.diff(np.concatenate([[0.0], new_star]))
    np.testing.assert_allclose(
        model.observe_points(x_sub, layout), model.observe_points(x, layout), atol=1e-11
    )
    np.testing.assert_allclose(
        model.line_observation(x_sub, layout), model.line_observation(x, layout), atol=1e-8
    )


def test_2d_parallel_link_has_zero_image_derivative():
    # θ* = 0 or π: the link is parallel to the image, ∂u/∂θ = 0 for the joints it moves
    model = ChainModel(links=2, space="2d", root="fixed", root_position=(3.0,))
    layout = model.layout()
    for th1 in (0.0, np.pi):
        x = np.array([th1, 0.0, 20.0, 10.0])
        J = model.point_jacobian(x, layout)
        np.testing.assert_allclose(J[:, 0, layout.theta], 0.0, atol=1e-12)


def test_batch_states_match_single_states():
    rng = np.random.default_rng(21)
    for space in ("2d", "3d"):
        model = ChainModel(links=3, space=space, root="free")
        layout = model.layout(velocities=True)
        xs = rng.normal(size=(4, 2, layout.size))
        xs[..., layout.r] = rng.uniform(5, 30, size=(4, 2, 3))
        q = Rotation.random(random_state=3).as_quat()[[3, 0, 1, 2]] if space == "3d" else None
        X = model.joint_positions(xs, layout, q)
        L = model.line_observation(xs, layout, q)
        assert X.shape == (4, 2, 4, model.world_dim)
        assert L.shape == (4, 2, 3, model.image_dim + 1)
        for idx in np.ndindex(4, 2):
            np.testing.assert_allclose(
                X[idx], model.joint_positions(xs[idx], layout, q), atol=1e-12
            )
            np.testing.assert_allclose(
                L[idx], model.line_observation(xs[idx], layout, q), atol=1e-9
            )


def test_inputs_are_not_modified():
    model, layout, x, q, _ = make_case(5, 3, "3d", "free", True)
    x0, q0 = x.copy(), q.copy()
    model.joint_positions(x, layout, q)
    model.point_jacobian(x, layout, q)
    model.line_jacobian(x, layout, q)
    np.testing.assert_array_equal(x, x0)
    np.testing.assert_array_equal(q, q0)


# ---------------------------------------------------------------- line observation


@settings(max_examples=40, deadline=None)
@given(seed=SEEDS, **CONFIGS)
def test_line_observation_definition_and_far_end(seed, links, space, root, velocities):
    """What holds: m_i = L X_i - L X_{i-1}, and m_i^T p + ρ_i = 0 at p = L X_i."""
    model, layout, x, q, _ = make_case(seed, links, space, root, velocities)
    pts = model.observe_points(x, layout, q)
    line = model.line_observation(x, layout, q)
    d = model.image_dim
    for i in range(1, links + 1):
        m, rho = line[i - 1, :d], line[i - 1, d]
        np.testing.assert_allclose(m, pts[i] - pts[i - 1], atol=1e-11)
        assert abs(m @ pts[i] + rho) <= 1e-9 * (1.0 + abs(rho))
        # at the near end the residual is -|m|^2 (m is the link direction, eq. 4.10 as printed)
        np.testing.assert_allclose(m @ pts[i - 1] + rho, -(m @ m), atol=1e-9 * (1.0 + abs(rho)))


# ---------------------------------------------------------------- layout and helpers


@pytest.mark.parametrize("n", [1, 2, 5])
def test_cumulative_matrix(n):
    D = cumulative_matrix(n)
    assert D.shape == (n, n)
    rng = np.random.default_rng(n)
    theta = rng.normal(size=n)
    expected = [sum(theta[: i + 1]) for i in range(n)]
    np.testing.assert_allclose(D @ theta, expected, atol=1e-14)
    np.testing.assert_allclose(np.linalg.solve(D, expected), theta, atol=1e-13)


@pytest.mark.parametrize("links", [1, 3])
@pytest.mark.parametrize("space", ["2d", "3d"])
@pytest.mark.parametrize("root", ["fixed", "free"])
@pytest.mark.parametrize("velocities", [False, True])
def test_layout_names_and_slices(links, space, root, velocities):
    model = ChainModel(links=links, space=space, root=root)
    lay = model.layout(velocities=velocities)
    t_names = {"2d": ["u0"], "3d": ["u0", "v0"]}[space] if root == "free" else []
    o_names = ["omega_x", "omega_y", "omega_z"] if space == "3d" else []
    th = [f"theta{i}" for i in range(1, links + 1)]
    dth = [f"dtheta{i}" for i in range(1, links + 1)] if velocities else []
    rr = [f"r{i}" for i in range(1, links + 1)]
    expected = t_names + o_names + th + dth + rr
    assert lay.names == tuple(expected)
    assert lay.size == len(expected)
    names = np.array(lay.names, dtype=object)
    assert list(names[lay.t]) == t_names
    assert list(names[lay.omega]) == o_names
    assert list(names[lay.theta]) == th
    assert list(names[lay.r]) == rr
    if velocities:
        assert list(names[lay.dtheta]) == dth
    else:
        assert lay.dtheta is None
    for i, name in enumerate(expected):
        assert lay.index(name) == i
    with pytest.raises(ValueError, match="unknown parameter"):
        lay.index("theta0")
    mask = lay.is_angle()
    assert mask.dtype == bool and mask.shape == (lay.size,)
    assert [lay.names[i] for i in np.flatnonzero(mask)] == o_names + th + dth


def test_root_position_default_and_fixed_root():
    assert ChainModel(links=2).root_position == (0.0,)
    assert ChainModel(links=2, space="3d").root_position == (0.0, 0.0)
    model = ChainModel(links=1, space="3d", root="fixed", root_position=(4, -2))
    assert model.root_position == (4.0, -2.0)
    layout = model.layout()
    x = np.zeros(layout.size)
    x[layout.r] = 7.0
    h = model.observe_points(x, layout)
    np.testing.assert_allclose(h, [[4.0, -2.0], [11.0, -2.0]], atol=1e-14)
    # a fixed root is not in the state, so its Jacobian has no t block
    assert layout.t == slice(0, 0)


@pytest.mark.parametrize("links", [0, -1, 2.0, "3", None])
def test_bad_links(links):
    with pytest.raises(ValueError, match="links"):
        ChainModel(links=links)


@pytest.mark.parametrize("space", ["1d", "4d", "3D", None])
def test_bad_space(space):
    with pytest.raises(ValueError, match="space"):
        ChainModel(links=2, space=space)


@pytest.mark.parametrize("root", ["loose", "Free", None])
def test_bad_root(root):
    with pytest.raises(ValueError, match="root"):
        ChainModel(links=2, root=root)


@pytest.mark.parametrize(
    ("space", "pos"), [("2d", (1.0, 2.0)), ("3d", (1.0,)), ("3d", (1.0, 2.0, 3.0))]
)
def test_bad_root_position(space, pos):
    with pytest.raises(ValueError, match="root_position"):
        ChainModel(links=2, space=space, root="fixed", root_position=pos)
