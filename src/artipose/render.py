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
subsampled), so the search can render at reduced resolution (rendering is stage 1's main cost).
:func:`render_masks` evaluates these tests only near each part: both shapes are convex, so
a part covers one span of columns per pixel row, and the spans (bounded in float64 with a
margin far above the tests' rounding) tell which pixels pass or fail for sure; the test
itself runs on the others. The masks are those of testing every pixel, bit for bit
(:func:`_render_masks_dense`).
Labels: 0 background, 1 palm, ``2 + 3 f + s`` for phalanx ``s`` of finger ``f``
(thumb 0 .. little 4), 17 forearm; a pixel shows the part nearest the camera.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .hand import HandShape, _as_batch, finger_segments, keypoints, palm_plate, palm_rotation

__all__ = [
    "Window",
    "PALM",
    "FOREARM",
    "part_label",
    "image_window",
    "batch_window",
    "palm_window",
    "palm_halfplanes",
    "render_masks",
    "sample_mask",
    "render_labels",
    "projected_keypoints",
    "projected_axes",
    "forearm_segment",
    "halfplane_spans",
    "uncertain_pixels",
    "SPAN_MARGIN32",
    "SPAN_MARGIN64",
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

    def __post_init__(self) -> None:
        if not (self.step > 0 and math.isfinite(self.step)):
            raise ValueError(f"step must be > 0 px, got {self.step!r}")
        if self.width < 0 or self.height < 0:
            raise ValueError(f"width and height must be >= 0, got {self.width} x {self.height}")

    def points(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Pixel-centre coordinates ``u`` (width,) and ``v`` (height,)."""
        return (
            self.u0 + self.step * np.arange(self.width),
            self.v0 + self.step * np.arange(self.height),
        )


def image_window(width: int, height: int, step: int = 1) -> Window:
    """The whole ``width x height`` image sampled every ``step`` pixels (whole numbers > 0)."""
    for name, v in (("width", width), ("height", height), ("step", step)):
        if isinstance(v, bool) or not float(v).is_integer() or v < 1:
            raise ValueError(f"{name} must be a whole number >= 1, got {v!r}")
    width, height, step = int(width), int(height), int(step)
    return Window(0.0, 0.0, -(-width // step), -(-height // step), float(step))


def _finite_poses(poses: ArrayLike, *, empty: bool = True) -> NDArray[np.float64]:
    """``poses`` as (N, 25) float (:func:`artipose.hand` checks the shape); ValueError for
    a pose with NaN/inf, which no pixel grid can hold, and with ``empty`` False for none."""
    p, _ = _as_batch(poses)
    if not empty and len(p) == 0:
        raise ValueError("poses: no pose to hold")
    bad = ~np.isfinite(p).all(axis=1)
    if bad.any():
        raise ValueError(f"poses: pose {int(np.flatnonzero(bad)[0])} has NaN or inf values")
    return p


def batch_window(
    shape: HandShape, poses: ArrayLike, step: float = 1.0, margin: float = 2.0
) -> Window:
    """A window on the integer-spaced grid (spacing ``step``) that holds every candidate's
    palm and fingers."""
    p = _finite_poses(poses, empty=False)
    kp = keypoints(shape, p)
    plate = palm_plate(shape, p)
    pts = np.concatenate([kp[..., :2].reshape(-1, 2), plate[..., :2].reshape(-1, 2)])
    return _window_around(shape, pts, step, margin)


def palm_window(
    shape: HandShape, poses: ArrayLike, step: float = 1.0, margin: float = 2.0
) -> Window:
    """:func:`batch_window` for the palm plates alone: the same grid points (the grid is
    anchored at multiples of ``step``), with as wide a border around every plate."""
    p = _finite_poses(poses, empty=False)
    plate = palm_plate(shape, p)
    return _window_around(shape, plate[..., :2].reshape(-1, 2), step, margin)


def _window_around(
    shape: HandShape, pts: NDArray[np.float64], step: float, margin: float
) -> Window:
    """The window on the grid of spacing ``step`` holding ``pts`` (K, 2) with a border of the
    largest phalanx radius plus ``margin`` px."""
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


# ---------------------------------------------------------------------------------------
# Sparse evaluation of the shape tests
#
# A pixel's test (half-planes of the palm, distance to a capsule's segment) is evaluated by
# exactly the formula the dense broadcast would use, but only at the pixels where its outcome
# is not known beforehand. Per candidate and pixel row, a part covers one span of columns
# (its shapes are convex); the span is bounded in float64 with a margin far larger than the
# rounding error of the test, so pixels outside the outer span provably fail and pixels inside
# the inner span provably pass (the palm; a capsule's pixels are all tested within its outer
# span). The masks are therefore the dense ones, bit for bit.
# ---------------------------------------------------------------------------------------

# Relative margins of the spans (see halfplane_spans): far above the rounding error of
# ``a u + b v`` in float32 (2^-23) and float64 (2^-52), and of the span arithmetic itself.
SPAN_MARGIN32 = 2.0**-16
SPAN_MARGIN64 = 2.0**-40
_CAPSULE_MARGIN = 1.0  # px added to a capsule's radius for its outer span


def halfplane_spans(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    c: NDArray[np.float64],
    u: NDArray[np.float64],
    v: NDArray[np.float64],
    rel: float,
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]]:
    """Column spans of the intersection of half-planes ``a u + b v <= c`` per pixel row.

    ``a``, ``b``, ``c`` (N, M): the constraints as the test evaluates them (float64 copies
    of the values it uses); ``u`` (W,) evenly spaced and ``v`` (H,) the pixel centres.
    With the margin ``mu = rel (|a| max|u| + |b| max|v| + |c|)`` a pixel with
    ``a u + b v - c <= -mu`` for every constraint passes the test and one with
    ``a u + b v - c > mu`` for some constraint fails it. Returns the inner span
    ``lo_in..hi_in`` (sure to pass) and the outer span ``lo_out..hi_out`` (all pixels that
    may pass), each (N, H) column indices; an empty span has ``lo > hi``.
    """
    width = len(u)
    u0 = float(u[0])
    step = float(u[-1] - u[0]) / (width - 1) if width > 1 else 1.0
    umax = float(np.abs(u).max())
    vmax = float(np.abs(v).max())
    mu = rel * (np.abs(a) * umax + np.abs(b) * vmax + np.abs(c))  # (N, M)
    # Constraints with a > 0 bound the columns from above, those with a < 0 from below;
    # each group is gathered into (N, P) with neutral padding. The boundary column in row
    # v is j = ((c - b v) / a - u0) / step, its margin mu / (|a| step): any few-ulp
    # evaluation of j does, the margin dwarfs its rounding. With |a| < 1e-200 a constraint
    # counts as one of v alone (no overflow in j).
    pos, neg = a > 1e-200, a < -1e-200
    inv = np.where(pos | neg, 1.0 / np.where(pos | neg, a, 1.0), 0.0) / step
    k0 = c * inv - u0 / step
    k1 = b * inv
    e = mu * np.abs(inv)
    order = np.argsort(np.where(pos, 0, np.where(neg, 1, 2)), axis=1, kind="stable")
    n_pos, n_neg = pos.sum(axis=1), neg.sum(axis=1)
    rows = np.arange(len(a))[:, None]

    def group(
        first: NDArray[np.intp], count: NDArray[np.intp], pad: float
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Boundary columns (N, P, H) and margins (N, P, 1) of one group."""
        slot = np.arange(max(int(count.max()) if count.size else 0, 1))[None]
        idx = order[rows, np.minimum(first[:, None] + slot, a.shape[1] - 1)]
        valid = slot < count[:, None]
        g0 = np.where(valid, k0[rows, idx], pad)
        g1 = np.where(valid, k1[rows, idx], 0.0)
        ge = np.where(valid, e[rows, idx], 0.0)
        return g0[..., None] - g1[..., None] * v, ge[..., None]

    ju, eu = group(np.zeros_like(n_pos), n_pos, np.inf)
    jl, el = group(n_pos, n_neg, -np.inf)
    flat = ~pos & ~neg
    room = None
    if flat.any():  # a u <= room, with |a u| at most |a| max|u|
        room = c[..., None] - b[..., None] * v
        slack = (mu + np.abs(a) * umax)[..., None]
    spans: list[NDArray[np.intp]] = []
    for sign in (-1.0, 1.0):  # inner, outer
        hi = np.floor((ju + sign * eu).min(axis=1))
        lo = np.ceil((jl - sign * el).max(axis=1))
        lo = np.clip(lo, 0.0, width).astype(np.intp)
        hi = np.clip(hi, -1.0, width - 1.0).astype(np.intp)
        if room is not None:
            # constraints that do not depend on u hold for the whole row or for none of it
            fail = (flat[..., None] & (room + sign * slack < 0)).any(axis=1)
            hi[fail] = -1
            lo[fail] = 0
        spans += [lo, hi]
    return spans[0], spans[1], spans[2], spans[3]


def uncertain_pixels(
    lo_in: NDArray[np.intp],
    hi_in: NDArray[np.intp],
    lo_out: NDArray[np.intp],
    hi_out: NDArray[np.intp],
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Pixels of the outer spans outside the inner ones: flat (candidate x row) index and
    column of each."""
    inner = lo_in <= hi_in
    # left part: lo_out .. min(lo_in, hi_out + 1) - 1; right part: max(hi_in + 1, lo_out) .. hi_out
    l_end = np.where(inner, np.minimum(lo_in, hi_out + 1), hi_out + 1)
    r_start = np.where(inner, np.maximum(hi_in + 1, lo_out), hi_out + 1)
    starts = np.concatenate([lo_out.ravel(), r_start.ravel()])
    counts = np.maximum(
        np.concatenate([(l_end - lo_out).ravel(), (hi_out + 1 - r_start).ravel()]), 0
    )
    rows = np.tile(np.arange(lo_out.size), 2)
    return _expand(rows, starts, counts)


def _expand(
    keys: NDArray[np.intp], starts: NDArray[np.intp], counts: NDArray[np.intp]
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Ragged ranges ``starts[k] .. starts[k] + counts[k] - 1``: owner key and value of each."""
    total = int(counts.sum())
    if total == 0:
        return np.zeros(0, np.intp), np.zeros(0, np.intp)
    owner = np.repeat(np.arange(len(counts)), counts)
    first = np.cumsum(counts) - counts
    vals = starts[owner] + (np.arange(total) - first[owner])
    return keys[owner], vals


def _palm_spans(
    shape: HandShape, poses: NDArray[np.float64], u: NDArray[np.float64], v: NDArray[np.float64]
) -> tuple[tuple[NDArray[np.intp], ...], NDArray[np.float64], NDArray[np.float64]]:
    """The palm test of :func:`render_masks` (float64 half-planes ``dirs . p <= offsets +
    tol``) as per-row spans: ((lo_in, hi_in, lo_out, hi_out) (N, H), dirs (N, M, 2),
    bounds (N, M))."""
    dirs, offsets = palm_halfplanes(shape, poses)
    bounds = offsets + 1e-9 * shape.palm_length
    spans = halfplane_spans(dirs[..., 0], dirs[..., 1], bounds, u, v, SPAN_MARGIN64)
    return spans, dirs, bounds


def _palm_fill(
    shape: HandShape, poses: NDArray[np.float64], u: NDArray[np.float64], v: NDArray[np.float64]
) -> NDArray[np.bool_]:
    """Dense palm masks (N, H, W), equal to the broadcast half-plane test of
    :func:`_palm_inside`."""
    (lo_in, hi_in, lo_out, hi_out), dirs, bounds = _palm_spans(shape, poses, u, v)
    cols = np.arange(len(u))
    mask = (cols >= lo_in[..., None]) & (cols <= hi_in[..., None])
    key, col = uncertain_pixels(lo_in, hi_in, lo_out, hi_out)
    if key.size:
        n, row = np.divmod(key, len(v))
        ok = np.ones(key.size, bool)
        for m in range(dirs.shape[1]):
            ok &= dirs[n, m, 0] * u[col] + dirs[n, m, 1] * v[row] <= bounds[n, m]
        mask.reshape(-1, len(u))[key[ok], col[ok]] = True
    return mask


def _capsule_spans(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    radius: NDArray[np.float64],
    u: NDArray[np.float64],
    v: NDArray[np.float64],
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]]:
    """Column spans holding every pixel within ``radius`` (S,) of the projected segments
    ``a``-``b`` (N, S, 2+), with :data:`_CAPSULE_MARGIN` px to spare: the segment's
    bounding box grown by the radius, cut to the strip along its line.

    Returns, for every pixel row the grown box reaches, the capsule (flat index ``n S + s``),
    the row and the span ``lo..hi`` of columns (empty when ``lo > hi``), each (T,).
    """
    width, height = len(u), len(v)
    u0, v0 = float(u[0]), float(v[0])
    if width > 1:
        step = float(u[-1] - u[0]) / (width - 1)
    else:
        step = float(v[-1] - v[0]) / (height - 1) if height > 1 else 1.0
    r = np.broadcast_to(np.asarray(radius, float) + _CAPSULE_MARGIN, a.shape[:2]).reshape(-1)
    ax, ay = a[..., 0].reshape(-1), a[..., 1].reshape(-1)
    bx, by = b[..., 0].reshape(-1), b[..., 1].reshape(-1)
    first = np.clip(np.ceil((np.minimum(ay, by) - r - v0) / step), 0.0, height)
    last = np.clip(np.floor((np.maximum(ay, by) + r - v0) / step), -1.0, height - 1.0)
    first = first.astype(np.intp)
    cap, row = _expand(np.arange(len(r)), first, np.maximum(last.astype(np.intp) - first + 1, 0))
    ax, ay, bx, by, r = ax[cap], ay[cap], bx[cap], by[cap], r[cap]
    dx, dy = bx - ax, by - ay
    length = np.hypot(dx, dy)
    lo_u = np.minimum(ax, bx) - r
    hi_u = np.maximum(ax, bx) + r
    # the strip |dx (v - ay) - dy (u - ax)| <= r L, where it is well conditioned in u
    tilted = np.abs(dy) > 1e-3 * length
    sdy = np.where(tilted, dy, 1.0)
    along = dx * (v[row] - ay)
    e1 = ax + (along - r * length) / sdy
    e2 = ax + (along + r * length) / sdy
    lo_u = np.where(tilted, np.maximum(np.minimum(e1, e2), lo_u), lo_u)
    hi_u = np.where(tilted, np.minimum(np.maximum(e1, e2), hi_u), hi_u)
    lo = np.clip(np.ceil((lo_u - u0) / step), 0.0, width).astype(np.intp)
    hi = np.clip(np.floor((hi_u - u0) / step), -1.0, width - 1.0).astype(np.intp)
    return cap, row, lo, hi


def _capsule_fill(
    mask: NDArray[np.bool_],
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    radius: NDArray[np.float64],
    u: NDArray[np.float64],
    v: NDArray[np.float64],
    single: bool,
) -> None:
    """Set ``mask`` (N, H, W) where a pixel lies within ``radius`` (S,) of a segment
    ``a``-``b`` (N, S, 2+): the test of :func:`_capsule_distance2` (in float32 with
    ``single``), evaluated on the spans of :func:`_capsule_spans` only."""
    n_cand, n_seg = a.shape[:2]
    h, w = len(v), len(u)
    cap, row, lo, hi = _capsule_spans(a, b, radius, u, v)
    counts = np.maximum(hi - lo + 1, 0)
    total = int(counts.sum())
    if total == 0:
        return
    aa, bb, uu, vv = a[..., :2], b[..., :2], u, v
    if single:
        aa, bb, uu, vv = (x.astype(np.float32) for x in (aa, bb, u, v))
    ab = bb - aa
    len2 = np.maximum((ab**2).sum(-1), 1e-12).reshape(-1)
    r2 = np.broadcast_to(np.asarray(radius, float) ** 2, (n_cand, n_seg)).reshape(-1)
    # per span: the segment and the row's offset; per pixel: the column's offset
    ax, ay = aa[..., 0].reshape(-1)[cap], aa[..., 1].reshape(-1)[cap]
    abx, aby = ab[..., 0].reshape(-1)[cap], ab[..., 1].reshape(-1)[cap]
    dv = vv[row] - ay
    col = np.repeat(lo - np.cumsum(counts) + counts, counts) + np.arange(total)
    du = uu[col] - np.repeat(ax, counts)
    abx_p, aby_p, dv_p = np.repeat(abx, counts), np.repeat(aby, counts), np.repeat(dv, counts)
    t = np.clip((du * abx_p + dv_p * aby_p) / np.repeat(len2[cap], counts), 0.0, 1.0)
    ex = du - t * abx_p
    ey = dv_p - t * aby_p
    hit = ex * ex + ey * ey <= np.repeat(r2[cap], counts)
    cell = (cap // n_seg * h + row) * w  # start of the span's mask row
    mask.reshape(-1)[np.repeat(cell, counts)[hit] + col[hit]] = True


def sample_mask(mask: NDArray[np.bool_], window: Window) -> NDArray[np.bool_]:
    """The silhouette at the window's pixel centres (nearest pixel; outside = False)."""
    u, v = window.points()
    cols = np.rint(u).astype(int)
    rows = np.rint(v).astype(int)
    okc = (cols >= 0) & (cols < mask.shape[1])
    okr = (rows >= 0) & (rows < mask.shape[0])
    out = np.zeros((len(rows), len(cols)), bool)
    out[np.ix_(okr, okc)] = mask[np.ix_(rows[okr], cols[okc])]
    return out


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
    (0: none); ``single``: test the capsules in float32 (pixels within about 1e-4 px of a
    rim may differ from the float64 test).

    Each part's test is evaluated only near the part (see :func:`halfplane_spans` and
    :func:`_capsule_spans`); the masks are those of the dense test of every pixel.
    """
    p = _finite_poses(poses)
    u, v = window.points()
    if len(p) == 0:
        return np.zeros((0, len(v), len(u)), bool)
    if fingers is not None and np.shape(fingers) != (5,):
        raise ValueError(f"fingers must be 5 bools (thumb..little), got shape {np.shape(fingers)}")
    if not (math.isfinite(forearm) and forearm >= 0):
        raise ValueError(f"forearm must be a length >= 0 px, got {forearm!r}")
    if palm:
        mask = _palm_fill(shape, p, u, v)
    else:
        mask = np.zeros((len(p), len(v), len(u)), bool)
    chosen = np.ones(5, bool) if fingers is None else np.asarray(fingers, bool)
    if chosen.any():
        start, end, radius = finger_segments(shape, p)
        seg = np.repeat(chosen, 3)
        _capsule_fill(mask, start[:, seg], end[:, seg], radius[seg], u, v, single)
    if forearm > 0:
        a, b, r = forearm_segment(shape, p, forearm)
        _capsule_fill(mask, a[:, None], b[:, None], np.array([r]), u, v, False)
    return mask


def _render_masks_dense(
    shape: HandShape,
    poses: ArrayLike,
    window: Window,
    *,
    palm: bool = True,
    fingers: ArrayLike | None = None,
    forearm: float = 0.0,
    single: bool = False,
) -> NDArray[np.bool_]:
    """:func:`render_masks` by testing every pixel against every part (the reference the
    sparse evaluation must equal)."""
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
