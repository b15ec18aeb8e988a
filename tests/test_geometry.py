"""Rotations and projections (artipose.geometry) against SciPy and matrix exponentials.

Ground truth: ``scipy.spatial.transform.Rotation`` (scalar-LAST quaternions),
``scipy.linalg.expm`` of the cross-product matrix and ``numpy.cross``.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import expm
from scipy.spatial.transform import Rotation

from artipose.geometry import (
    check_quaternion,
    matrix_from_quaternion,
    matrix_from_rotation_vector,
    projection_matrix,
    quaternion_from_rotation_vector,
    quaternion_identity,
    quaternion_multiply,
    rotation_vector_from_quaternion,
    skew,
)

SEEDS = st.integers(0, 2**32 - 1)
FAST = settings(max_examples=60, deadline=None)


def random_quaternion(rng: np.random.Generator) -> np.ndarray:
    """Uniform random unit quaternion (w, x, y, z)."""
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


def random_rotation_vector(rng: np.random.Generator, max_angle: float) -> np.ndarray:
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    return axis * rng.uniform(0.0, max_angle)


def to_scipy(q: np.ndarray) -> Rotation:
    """Our (w, x, y, z) -> SciPy's scalar-last (x, y, z, w)."""
    return Rotation.from_quat(np.asarray(q)[[1, 2, 3, 0]])


def same_rotation_quaternion(q1: np.ndarray, q2: np.ndarray, atol: float) -> bool:
    """q and -q are the same rotation."""
    return min(np.abs(q1 - q2).max(), np.abs(q1 + q2).max()) <= atol


# ---------------------------------------------------------------- projection / skew


def test_projection_matrix_shapes_and_values():
    L2 = projection_matrix("2d")
    L3 = projection_matrix("3d")
    assert L2.shape == (1, 2)
    assert L3.shape == (2, 3)
    assert L2.dtype == np.float64 and L3.dtype == np.float64
    # keeps the image coordinates, drops depth (the last world axis)
    p2 = np.array([3.0, -7.0])
    p3 = np.array([3.0, -7.0, 11.0])
    np.testing.assert_array_equal(L2 @ p2, [3.0])
    np.testing.assert_array_equal(L3 @ p3, [3.0, -7.0])
    np.testing.assert_array_equal(L2 @ np.array([0.0, 1.0]), [0.0])
    np.testing.assert_array_equal(L3 @ np.array([0.0, 0.0, 1.0]), [0.0, 0.0])


@pytest.mark.parametrize("bad", ["1d", "4d", "3D", "", None, 3])
def test_projection_matrix_rejects_bad_space(bad):
    with pytest.raises(ValueError, match="space"):
        projection_matrix(bad)


@FAST
@given(seed=SEEDS)
def test_skew_is_cross_product(seed):
    rng = np.random.default_rng(seed)
    v, p = rng.normal(size=(2, 3)) * rng.uniform(0.1, 100.0)
    K = skew(v)
    assert K.shape == (3, 3)
    np.testing.assert_allclose(K @ p, np.cross(v, p), rtol=1e-13, atol=1e-12 * np.abs(v).max())
    np.testing.assert_array_equal(K, -K.T)
    np.testing.assert_allclose(K @ v, 0.0, atol=1e-12 * np.dot(v, v))


def test_skew_batch_matches_single():
    rng = np.random.default_rng(1)
    v = rng.normal(size=(4, 5, 3))
    p = rng.normal(size=(4, 5, 3))
    K = skew(v)
    assert K.shape == (4, 5, 3, 3)
    np.testing.assert_allclose(np.einsum("...ij,...j->...i", K, p), np.cross(v, p), atol=1e-13)
    for idx in np.ndindex(4, 5):
        np.testing.assert_array_equal(K[idx], skew(v[idx]))


# ---------------------------------------------------------------- quaternions


def test_identity_quaternion():
    q = quaternion_identity()
    np.testing.assert_array_equal(q, [1.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(matrix_from_quaternion(q), np.eye(3))
    rng = np.random.default_rng(2)
    p = random_quaternion(rng)
    np.testing.assert_allclose(quaternion_multiply(q, p), p, atol=1e-15)
    np.testing.assert_allclose(quaternion_multiply(p, q), p, atol=1e-15)
    np.testing.assert_array_equal(rotation_vector_from_quaternion(q), np.zeros(3))
    np.testing.assert_array_equal(quaternion_from_rotation_vector(np.zeros(3)), q)


@FAST
@given(seed=SEEDS)
def test_matrix_from_quaternion_is_rotation_and_matches_scipy(seed):
    rng = np.random.default_rng(seed)
    q = random_quaternion(rng)
    R = matrix_from_quaternion(q)
    assert R.shape == (3, 3)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-14)
    assert abs(np.linalg.det(R) - 1.0) < 1e-13
    np.testing.assert_allclose(R, to_scipy(q).as_matrix(), atol=1e-14)
    # q and -q give the same rotation
    np.testing.assert_allclose(matrix_from_quaternion(-q), R, atol=1e-15)


def test_matrix_from_quaternion_known_rotation():
    # 90 degrees about z: active rotation maps x to y
    q = np.array([np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)])
    R = matrix_from_quaternion(q)
    np.testing.assert_allclose(R @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(R @ [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], atol=1e-15)


@FAST
@given(seed=SEEDS)
def test_quaternion_multiply_composes_rotations(seed):
    rng = np.random.default_rng(seed)
    q1, q2 = random_quaternion(rng), random_quaternion(rng)
    q12 = quaternion_multiply(q1, q2)
    assert abs(np.linalg.norm(q12) - 1.0) < 1e-14
    R1, R2 = matrix_from_quaternion(q1), matrix_from_quaternion(q2)
    np.testing.assert_allclose(matrix_from_quaternion(q12), R1 @ R2, atol=1e-14)
    # SciPy: (r1 * r2) applies r2 first, then r1
    expected = (to_scipy(q1) * to_scipy(q2)).as_matrix()
    np.testing.assert_allclose(matrix_from_quaternion(q12), expected, atol=1e-14)


def test_quaternion_multiply_batch():
    rng = np.random.default_rng(3)
    q1 = rng.normal(size=(6, 4))
    q2 = rng.normal(size=(6, 4))
    out = quaternion_multiply(q1, q2)
    assert out.shape == (6, 4)
    for i in range(6):
        np.testing.assert_allclose(out[i], quaternion_multiply(q1[i], q2[i]), atol=1e-15)
    # broadcasting one against many
    np.testing.assert_allclose(
        quaternion_multiply(q1[0], q2), np.stack([quaternion_multiply(q1[0], b) for b in q2])
    )


@FAST
@given(seed=SEEDS, log_angle=st.floats(-10.0, np.log10(np.pi - 1e-3)))
def test_rotation_vector_round_trip(seed, log_angle):
    rng = np.random.default_rng(seed)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    omega = axis * 10.0**log_angle  # angle in (1e-10, pi - 1e-3): unique representation
    q = quaternion_from_rotation_vector(omega)
    assert q.shape == (4,)
    assert abs(np.linalg.norm(q) - 1.0) < 1e-15
    assert q[0] > 0.0
    np.testing.assert_allclose(rotation_vector_from_quaternion(q), omega, rtol=1e-9, atol=1e-15)
    # SciPy's rotation vector <-> quaternion agrees (up to the sign of q)
    q_ref = Rotation.from_rotvec(omega).as_quat()[[3, 0, 1, 2]]
    assert same_rotation_quaternion(q, q_ref, 1e-14)


@FAST
@given(seed=SEEDS)
def test_quaternion_round_trip(seed):
    rng = np.random.default_rng(seed)
    q = random_quaternion(rng)
    omega = rotation_vector_from_quaternion(q)
    angle = np.linalg.norm(omega)
    assert 0.0 <= angle <= np.pi + 1e-15
    assert same_rotation_quaternion(quaternion_from_rotation_vector(omega), q, 1e-12)
    np.testing.assert_allclose(omega, to_scipy(q).as_rotvec(), atol=1e-12)
    # q and -q are the same rotation (away from angle pi, where +-omega coincide)
    if angle < np.pi - 1e-6:
        np.testing.assert_allclose(rotation_vector_from_quaternion(-q), omega, atol=1e-12)


def test_rotation_vector_beyond_pi_gives_equivalent_rotation():
    rng = np.random.default_rng(4)
    for _ in range(20):
        omega = random_rotation_vector(rng, 3 * np.pi)
        back = rotation_vector_from_quaternion(quaternion_from_rotation_vector(omega))
        assert np.linalg.norm(back) <= np.pi + 1e-12
        np.testing.assert_allclose(
            matrix_from_rotation_vector(back), matrix_from_rotation_vector(omega), atol=1e-12
        )


def test_rotation_vector_batch():
    rng = np.random.default_rng(5)
    omega = rng.normal(size=(3, 7, 3))
    omega[0, 0] = 0.0  # the small-angle branch inside a batch
    q = quaternion_from_rotation_vector(omega)
    assert q.shape == (3, 7, 4)
    for idx in np.ndindex(3, 7):
        np.testing.assert_allclose(q[idx], quaternion_from_rotation_vector(omega[idx]), atol=0)
    back = rotation_vector_from_quaternion(q)
    assert back.shape == (3, 7, 3)
    R = matrix_from_rotation_vector(omega)
    assert R.shape == (3, 7, 3, 3)
    np.testing.assert_allclose(
        R, Rotation.from_rotvec(omega.reshape(-1, 3)).as_matrix().reshape(3, 7, 3, 3), atol=1e-14
    )


@FAST
@given(seed=SEEDS, log_angle=st.floats(-9.0, 1.0))
def test_matrix_from_rotation_vector_is_expm_of_skew(seed, log_angle):
    rng = np.random.default_rng(seed)
    axis = rng.normal(size=3)
    omega = axis / np.linalg.norm(axis) * 10.0**log_angle  # angles up to 10 rad
    R = matrix_from_rotation_vector(omega)
    np.testing.assert_allclose(R, expm(skew(omega)), atol=1e-13)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-14)
    assert abs(np.linalg.det(R) - 1.0) < 1e-13
    # the axis is fixed by the rotation
    np.testing.assert_allclose(R @ omega, omega, atol=1e-13 * (1 + np.linalg.norm(omega)))


def test_small_angle_is_first_order():
    # exp([w]x) = I + [w]x + O(|w|^2)
    omega = np.array([1e-7, -2e-7, 3e-7])
    R = matrix_from_rotation_vector(omega)
    np.testing.assert_allclose(R, np.eye(3) + skew(omega), atol=1e-13)


# ---------------------------------------------------------------- check_quaternion


def test_check_quaternion_normalises_to_float64():
    q = check_quaternion([2, 0, 0, 0])
    assert q.dtype == np.float64 and q.shape == (4,)
    np.testing.assert_array_equal(q, [1.0, 0.0, 0.0, 0.0])
    rng = np.random.default_rng(6)
    raw = rng.normal(size=4) * 37.0
    q = check_quaternion(raw)
    assert abs(np.linalg.norm(q) - 1.0) < 1e-15
    np.testing.assert_allclose(q * np.linalg.norm(raw), raw, rtol=1e-14)


def test_check_quaternion_does_not_modify_input():
    raw = np.array([3.0, 0.0, 4.0, 0.0])
    copy = raw.copy()
    check_quaternion(raw)
    np.testing.assert_array_equal(raw, copy)


@pytest.mark.parametrize(
    "bad",
    [
        [1.0, 0.0, 0.0],
        [1.0, 0.0, 0.0, 0.0, 0.0],
        [[1.0, 0.0, 0.0, 0.0]],
        np.zeros((4, 1)),
        1.0,
    ],
)
def test_check_quaternion_rejects_bad_shape(bad):
    with pytest.raises(ValueError, match="shape"):
        check_quaternion(bad)


@pytest.mark.parametrize(
    "bad",
    [
        [0.0, 0.0, 0.0, 0.0],
        [1e-13, 0.0, 0.0, 0.0],
        [np.nan, 0.0, 0.0, 1.0],
        [np.inf, 0.0, 0.0, 1.0],
    ],
)
def test_check_quaternion_rejects_zero_or_non_finite(bad):
    with pytest.raises(ValueError, match="non-zero finite"):
        check_quaternion(bad)
