"""Orthographic silhouettes of the hand model, for whole batches of candidate poses.

Under orthographic projection (appendix A.1) the parts project exactly to simple shapes:

* the **palm plate** (a convex prism) projects to the convex hull of its two faces'
  projections. That hull is the intersection of the half-planes ``d . p <= h(d)`` over the
  face polygon's edge normals and the two normals of the thickness direction, with
  ``h`` the support function over all vertices — a half-plane test broadcast over
  candidates and pixels, with no per-candidate hull computation;
* a **phalanx** is a capsule (segment and radius), and a capsule projects to the 2-D
  capsule of the projected segment with the same radius: a point-to-segment distance.

Pixels are sampled at their centres on a :class:`Window` (a crop of the image, possibly
subsampled), so the search can render at reduced resolution (SPEC sec. 2, speed notes).
Labels: 0 background, 1 palm, ``2 + 3 f + s`` for phalanx ``s`` of finger ``f``
(thumb 0 .. little 4), 17 forearm; a pixel shows the part nearest the camera.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .hand import HandShape, finger_segments, keypoints, palm_plate, palm_rotation

__all__ = [
    "Window",
    "PALM",
    "FOREARM",
    "part_label",
    "image_window",
    "batch_window",
    "palm_halfplanes",
    "render_masks",
    "render_labels",
    "projected_keypoints",
    "projected_axes",
    "forearm_segment",
]

PALM = 1
FOREARM = 17
FOREARM_RADIUS = 0.27  # palm lengths: half the wrist breadth (ANSUR, about 0.27 hand lengths)


def part_label(finger: int, segment: int) -> int:
    """Label of phalanx ``segment`` (0..2) of ``finger`` (0 thumb .. 4 little)."""
    return 2 + 3 * finger + segment


@dataclass(frozen=True)
class Window:
    """A pixel grid: columns ``u0 + step * j`` (j < width), rows ``v0 + step * i`` (i < height)."""

    u0: float
    v0: float
    width: int
    height: int
    step: float = 1.0

    def points(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Pixel-centre coordinates ``u`` (width,) and ``v`` (height,)."""
        return (
            self.u0 + self.step * np.arange(self.width),
            self.v0 + self.step * np.arange(self.height),
        )


def image_window(width: int, height: int, step: int = 1) -> Window:
    """The whole ``width x height`` image sampled every ``step`` pixels."""
    return Window(0.0, 0.0, -(-width // step), -(-height // step), float(step))


def batch_window(
    shape: HandShape, poses: ArrayLike, step: float = 1.0, margin: float = 2.0
) -> Window:
    """A window on the integer-spaced grid (spacing ``step``) that holds every candidate's
    palm and fingers."""
    kp = keypoints(shape, np.atleast_2d(poses))
    plate = palm_plate(shape, np.atleast_2d(poses))
    pts = np.concatenate([kp[..., :2].reshape(-1, 2), plate[..., :2].reshape(-1, 2)])
    pad = float(shape.radii.max()) + margin
    lo = np.floor((pts.min(axis=0) - pad) / step) * step
    hi = np.ceil((pts.max(axis=0) + pad) / step) * step
    n = ((hi - lo) / step).astype(int) + 1
    return Window(float(lo[0]), float(lo[1]), int(n[0]), int(n[1]), float(step))


def palm_halfplanes(
    shape: HandShape, poses: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The projected palm plate as half-planes ``normals . p <= offsets``.

    Returns normals (N, M, 2) and offsets (N, M) with ``M = 2 K + 2`` for a K-gon plate;
    degenerate directions are zero vectors with offset 0 (always satisfied).
    """
    verts = palm_plate(shape, np.atleast_2d(poses))[..., :2]  # (N, 2, K, 2)
    face = verts[:, 0]
    edges = np.roll(face, -1, axis=1) - face  # (N, K, 2)
    normals = np.stack([edges[..., 1], -edges[..., 0]], axis=-1)
    rot = palm_rotation(np.atleast_2d(poses)[:, 2:5])
    thick = rot[:, :2, 2]  # projected palmar axis (N, 2)
    thick_normal = np.stack([thick[:, 1], -thick[:, 0]], axis=-1)[:, None]
    dirs = np.concatenate([normals, -normals, thick_normal, -thick_normal], axis=1)
    norm = np.linalg.norm(dirs, axis=-1, keepdims=True)
    scale = shape.palm_length * 1e-9
    dirs = np.where(norm > scale, dirs / np.maximum(norm, scale), 0.0)
    allv = verts.reshape(verts.shape[0], -1, 2)
    offsets = np.einsum("nmd,nkd->nmk", dirs, allv).max(axis=2)
    return dirs, offsets


def forearm_segment(
    shape: HandShape, poses: ArrayLike, length: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """The forearm as a capsule from the wrist back along the arm: start, end (N, 3), radius."""
    p = np.atleast_2d(np.asarray(poses, float))
    rot = palm_rotation(p[:, 2:5])
    start = np.zeros((len(p), 3))
    start[:, :2] = p[:, :2]
    end = start - length * rot[:, :, 1]
    return start, end, FOREARM_RADIUS * shape.palm_length


def _capsule_distance2(
    u: NDArray[np.float64],
    v: NDArray[np.float64],
    a: NDArray[np.float64],
    b: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Squared image distance of pixels to projected segments, and the segment parameter.

    ``a``, ``b``: (N, S, 2+) segment ends; returns (N, S, H, W) arrays.
    """
    ab = b[..., :2] - a[..., :2]
    len2 = np.maximum((ab**2).sum(-1), 1e-12)[..., None, None]
    du = u[None, None, None, :] - a[..., 0, None, None]
    dv = v[None, None, :, None] - a[..., 1, None, None]
    t = np.clip((du * ab[..., 0, None, None] + dv * ab[..., 1, None, None]) / len2, 0.0, 1.0)
    ex = du - t * ab[..., 0, None, None]
    ey = dv - t * ab[..., 1, None, None]
    return ex * ex + ey * ey, t


def _palm_inside(
    shape: HandShape, poses: NDArray[np.float64], u: NDArray[np.float64], v: NDArray[np.float64]
) -> NDArray[np.bool_]:
    dirs, offsets = palm_halfplanes(shape, poses)
    tol = 1e-9 * shape.palm_length
    inside = np.ones((len(poses), len(v), len(u)), dtype=bool)
    for m in range(dirs.shape[1]):  # M ~ 20 half-planes; each is one broadcast compare
        du = dirs[:, m, 0, None, None] * u[None, None, :]
        dv = dirs[:, m, 1, None, None] * v[None, :, None]
        inside &= du + dv <= offsets[:, m, None, None] + tol
    return inside


def render_masks(
    shape: HandShape,
    poses: ArrayLike,
    window: Window,
    *,
    palm: bool = True,
    fingers: ArrayLike | None = None,
    forearm: float = 0.0,
    single: bool = False,
) -> NDArray[np.bool_]:
    """Binary silhouettes (N, height, width) of the candidates ``poses`` (N, 25).

    ``fingers``: (5,) bools choosing the fingers drawn (default all); ``palm``: draw the
    palm plate; ``forearm``: length (px) of the forearm capsule drawn from the wrist
    (0: none); ``single``: test the capsules in float32 (twice as fast; pixels within
    about 1e-4 px of a rim may differ).
    """
    p = np.atleast_2d(np.asarray(poses, float))
    u, v = window.points()
    mask = _palm_inside(shape, p, u, v) if palm else np.zeros((len(p), len(v), len(u)), bool)
    chosen = np.ones(5, bool) if fingers is None else np.asarray(fingers, bool)
    if chosen.any():
        start, end, radius = finger_segments(shape, p)
        seg = np.repeat(chosen, 3)
        a, b, uu, vv = start[:, seg], end[:, seg], u, v
        if single:
            a, b, uu, vv = (x.astype(np.float32) for x in (a, b, u, v))
        d2, _ = _capsule_distance2(uu, vv, a, b)
        mask |= (d2 <= (radius[seg] ** 2)[None, :, None, None]).any(axis=1)
    if forearm > 0:
        a, b, r = forearm_segment(shape, p, forearm)
        d2, _ = _capsule_distance2(u, v, a[:, None], b[:, None])
        mask |= d2[:, 0] <= r * r
    return mask


def render_labels(
    shape: HandShape, poses: ArrayLike, window: Window, *, forearm: float = 0.0
) -> tuple[NDArray[np.int8], NDArray[np.float64]]:
    """Per-part label images (N, H, W) and the depth (N, H, W) of the visible surface.

    A pixel is labelled with the part whose front surface is nearest the camera (smallest
    ``z``); background is 0 with depth ``+inf``.
    """
    p = np.atleast_2d(np.asarray(poses, float))
    u, v = window.points()
    n = len(p)
    labels = np.zeros((n, len(v), len(u)), np.int8)
    depth = np.full((n, len(v), len(u)), np.inf)

    # Palm: the front of the two faces' planes, clipped to the plate's depth range.
    inside = _palm_inside(shape, p, u, v)
    plate = palm_plate(shape, p)  # (N, 2, K, 3)
    rot = palm_rotation(p[:, 2:5])
    normal = rot[:, :, 2]  # palmar axis in the camera frame (N, 3)
    zs = []
    for face in range(2):
        x0 = plate[:, face, 0]
        nz = np.where(np.abs(normal[:, 2]) > 1e-6, normal[:, 2], 1e-6)
        z = (
            x0[:, 2, None, None]
            - (
                normal[:, 0, None, None] * (u[None, None, :] - x0[:, 0, None, None])
                + normal[:, 1, None, None] * (v[None, :, None] - x0[:, 1, None, None])
            )
            / nz[:, None, None]
        )
        zs.append(z)
    zlo = plate[..., 2].min(axis=(1, 2))[:, None, None]
    zhi = plate[..., 2].max(axis=(1, 2))[:, None, None]
    zpalm = np.clip(np.minimum(zs[0], zs[1]), zlo, zhi)
    labels[inside] = PALM
    depth[inside] = zpalm[inside]

    start, end, radius = finger_segments(shape, p)
    parts = [(start, end, np.broadcast_to(radius, (15,)), np.arange(2, 17))]
    if forearm > 0:
        a, b, r = forearm_segment(shape, p, forearm)
        parts.append((a[:, None], b[:, None], np.array([r]), np.array([FOREARM])))
    for a, b, rad, labs in parts:
        for s in range(a.shape[1]):
            d2, t = _capsule_distance2(u, v, a[:, s : s + 1], b[:, s : s + 1])
            d2, t = d2[:, 0], t[:, 0]
            r2 = rad[s] ** 2
            hit = d2 <= r2
            z = (
                a[:, s, 2, None, None]
                + t * (b[:, s, 2] - a[:, s, 2])[:, None, None]
                - np.sqrt(np.maximum(r2 - d2, 0.0))
            )
            front = hit & (z < depth)
            labels[front] = labs[s]
            depth[front] = z[front]
    return labels, depth


def projected_keypoints(shape: HandShape, poses: ArrayLike) -> NDArray[np.float64]:
    """(N, 21, 2) image keypoints (u, v) in MediaPipe's order."""
    return keypoints(shape, np.atleast_2d(poses))[..., :2]


def projected_axes(shape: HandShape, poses: ArrayLike) -> NDArray[np.float64]:
    """(N, 5, 4, 2) projected central axis of each finger: base, two joints, tip (u, v)."""
    kp = projected_keypoints(shape, poses)
    return kp[:, 1:].reshape(-1, 5, 4, 2)
