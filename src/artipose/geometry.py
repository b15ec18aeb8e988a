"""Projections and rotations (thesis appendix A).

Conventions
-----------
* Quaternions are ``(w, x, y, z)`` (scalar first), Hamilton product, unit norm.
* Rotation matrices act on column vectors (active rotation): ``p' = R @ p``.
* A rotation vector ``omega`` (rad) has direction = axis and norm = angle.
* Orthographic projection ``L = [[1, 0, 0], [0, 1, 0]]`` for a 2-D image
  (eq. A.1); ``L = [1, 0]`` for the thesis' planar object seen by a 1-D camera,
  whose second coordinate is depth.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "projection_matrix",
    "skew",
    "quaternion_identity",
    "check_quaternion",
    "quaternion_multiply",
    "quaternion_from_rotation_vector",
    "rotation_vector_from_quaternion",
    "matrix_from_quaternion",
    "matrix_from_rotation_vector",
]


def projection_matrix(space: str) -> NDArray[np.float64]:
    """Orthographic projection for ``space`` ``"2d"`` (shape (1, 2)) or ``"3d"`` (shape (2, 3))."""
    if space == "2d":
        return np.array([[1.0, 0.0]])
    if space == "3d":
        return np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    raise ValueError(f"space must be '2d' or '3d', got {space!r}")


def skew(v: ArrayLike) -> NDArray[np.float64]:
    """Cross-product matrix ``[v]x`` with ``[v]x @ p = v x p``; ``v`` of shape (..., 3)."""
    v = np.asarray(v, dtype=float)
    out = np.zeros(v.shape[:-1] + (3, 3))
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    out[..., 0, 1], out[..., 0, 2] = -w, y
    out[..., 1, 0], out[..., 1, 2] = w, -x
    out[..., 2, 0], out[..., 2, 1] = -y, x
    return out


def quaternion_identity() -> NDArray[np.float64]:
    """The unit quaternion of no rotation, ``(1, 0, 0, 0)``."""
    return np.array([1.0, 0.0, 0.0, 0.0])


def check_quaternion(q: ArrayLike) -> NDArray[np.float64]:
    """Return ``q`` as float64 of shape (4,) normalised; ValueError on bad shape or zero norm."""
    q = np.asarray(q, dtype=float)
    if q.shape != (4,):
        raise ValueError(f"expected a quaternion of shape (4,), got shape {q.shape}")
    norm = np.linalg.norm(q)
    if not np.isfinite(norm) or norm < 1e-12:
        raise ValueError(f"expected a non-zero finite quaternion, got {q}")
    return q / norm


def quaternion_multiply(q1: ArrayLike, q2: ArrayLike) -> NDArray[np.float64]:
    """Hamilton product ``q1 ⊗ q2`` (eq. A.9); rotation by ``q2`` first, then ``q1``."""
    q1 = np.asarray(q1, dtype=float)
    q2 = np.asarray(q2, dtype=float)
    s1, v1 = q1[..., 0], q1[..., 1:]
    s2, v2 = q2[..., 0], q2[..., 1:]
    s = s1 * s2 - np.sum(v1 * v2, axis=-1)
    v = s1[..., None] * v2 + s2[..., None] * v1 + np.cross(v1, v2)
    return np.concatenate([s[..., None], v], axis=-1)


def quaternion_from_rotation_vector(omega: ArrayLike) -> NDArray[np.float64]:
    """Unit quaternion of the rotation vector ``omega`` (rad), shape (..., 3) -> (..., 4).

    ``s = cos(|ω|/2)``, ``v = ω/|ω| sin(|ω|/2)`` (eq. A.2-A.3, with the axis normalised).
    """
    omega = np.asarray(omega, dtype=float)
    angle = np.linalg.norm(omega, axis=-1)
    half = 0.5 * angle
    # sin(a/2)/a -> 1/2 as a -> 0
    scale = np.where(angle > 1e-8, np.sin(half) / np.where(angle > 1e-8, angle, 1.0), 0.5)
    return np.concatenate([np.cos(half)[..., None], omega * scale[..., None]], axis=-1)


def rotation_vector_from_quaternion(q: ArrayLike) -> NDArray[np.float64]:
    """Rotation vector (rad, angle in [0, π]) of the unit quaternion ``q``, (..., 4) -> (..., 3)."""
    q = np.asarray(q, dtype=float)
    q = np.where(q[..., :1] < 0, -q, q)
    s, v = q[..., 0], q[..., 1:]
    sin_half = np.linalg.norm(v, axis=-1)
    angle = 2.0 * np.arctan2(sin_half, s)
    scale = np.where(sin_half > 1e-12, angle / np.where(sin_half > 1e-12, sin_half, 1.0), 2.0)
    return v * scale[..., None]


def matrix_from_quaternion(q: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrix of a unit quaternion (eq. A.4), shape (..., 4) -> (..., 3, 3)."""
    q = np.asarray(q, dtype=float)
    s, l, m, n = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty(q.shape[:-1] + (3, 3))
    out[..., 0, 0] = s * s + l * l - m * m - n * n
    out[..., 0, 1] = 2 * (l * m - s * n)
    out[..., 0, 2] = 2 * (l * n + s * m)
    out[..., 1, 0] = 2 * (l * m + s * n)
    out[..., 1, 1] = s * s - l * l + m * m - n * n
    out[..., 1, 2] = 2 * (m * n - s * l)
    out[..., 2, 0] = 2 * (l * n - s * m)
    out[..., 2, 1] = 2 * (m * n + s * l)
    out[..., 2, 2] = s * s - l * l - m * m + n * n
    return out


def matrix_from_rotation_vector(omega: ArrayLike) -> NDArray[np.float64]:
    """Exact rotation matrix ``exp([ω]x)`` of a rotation vector, (..., 3) -> (..., 3, 3)."""
    return matrix_from_quaternion(quaternion_from_rotation_vector(omega))
