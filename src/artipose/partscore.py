"""Part scores of stage 1 (thesis sec. 2.6) and their likelihoods (eq. 2.5-2.9).

Pure functions on arrays, for a batch of candidates at once: the mean overhang length
``x_p`` of rendered masks (eq. 2.5, :func:`mean_overhang`) and of the palm plate sampled
without a raster (:func:`palm_overhang`); the tip and axis scores ``x_ft``, ``x_fa`` of a
finger matched to a protrusion feature (eq. 2.6-2.7, :func:`tip_axis_scores`); the
overhang of a finger without a feature from its capsules' sample points
(:func:`capsule_overhang`, compiled in :func:`artipose.kernels.capsule_sums`); and a part
score's likelihood averaged over the quantisation cell (eq. 2.8-2.9,
:func:`cell_likelihood`). :class:`artipose.rough.RoughTracker` combines them into the
whole-hand posterior.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from . import kernels
from .hand import HandShape
from .render import (
    SPAN_MARGIN32,
    batch_window,
    halfplane_spans,
    palm_halfplanes,
    palm_window,
    sample_mask,
    uncertain_pixels,
)
from .silhouette import Protrusion

__all__ = [
    "mean_overhang",
    "tip_axis_scores",
    "pull_back",
    "capsule_overhang",
    "palm_overhang",
    "cell_likelihood",
    "dilate_square",
    "mean_length",
]

_BLOCK = 512  # candidates per block of the sample-point arrays of capsule_overhang


def dilate_square(masks: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """3 x 3 binary dilation of each mask (N, H, W), outside = False: ``binary_dilation``
    with a (1, 3, 3) block of ones, as a row pass and a column pass."""
    rows = masks.copy()
    rows[..., 1:] |= masks[..., :-1]
    rows[..., :-1] |= masks[..., 1:]
    out = rows.copy()
    out[..., 1:, :] |= rows[..., :-1, :]
    out[..., :-1, :] |= rows[..., 1:, :]
    return out


def mean_length(
    area: NDArray[np.float64], contact: NDArray[np.float64], c_scale: float
) -> NDArray[np.float64]:
    """Eq. 2.5's ratio ``area / (c_scale contact)``: 0 with no area, ``inf`` with area but
    no contact."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(area > 0, area / (c_scale * contact), 0.0)


def mean_overhang(
    model: NDArray[np.bool_], silhouette: NDArray[np.bool_], c_scale: float, step: float = 1.0
) -> NDArray[np.float64]:
    """Mean overhang length ``x_p`` (eq. 2.5) of model silhouettes (N, H, W) on one input
    silhouette (H, W) sampled on the same grid of spacing ``step`` px.

    ``sum_i S_p(i)`` is the area of ``model & ~silhouette``; ``sum_i L_p(i)`` the number of
    those pixels 4-adjacent to the silhouette (the regions' contact length). Only the sums
    enter eq. 2.5, so the regions need not be labelled. No overhang gives 0; overhang with
    no contact (a model apart from the silhouette) gives ``inf``.
    """
    outside = ~silhouette
    near = outside & ndimage.binary_dilation(silhouette)
    over = model & outside
    area = over.sum(axis=(-2, -1)) * step * step
    contact = (model & near).sum(axis=(-2, -1)) * step
    return mean_length(area, contact, c_scale)


def _along(points: NDArray[np.float64], s: NDArray[np.float64]) -> NDArray[np.float64]:
    """Points at arc lengths ``s`` (G, M) along polylines ``points`` (G, J, 2)."""
    seg = np.diff(points, axis=1)
    seglen = np.linalg.norm(seg, axis=-1)  # (G, J-1)
    cum = np.concatenate([np.zeros((len(points), 1)), np.cumsum(seglen, axis=1)], axis=1)
    idx = (cum[:, None, 1:-1] <= s[..., None]).sum(-1)  # segment index (G, M)
    g = np.arange(len(points))[:, None]
    t = (s - cum[g, idx]) / np.maximum(seglen[g, idx], 1e-12)
    t = np.clip(t, 0.0, 1.0)[..., None]
    return points[g, idx] + t * seg[g, idx]


def _along_one(points: NDArray[np.float64], s: NDArray[np.float64]) -> NDArray[np.float64]:
    """:func:`_along` for one polyline ``points`` (J, 2) shared by all G rows of ``s``
    (G, M): the same numbers, with the polyline's lengths computed once."""
    seg = np.diff(points, axis=0)
    seglen = np.linalg.norm(seg, axis=-1)  # (J-1,)
    cum = np.concatenate([np.zeros(1), np.cumsum(seglen)])
    # the number of interior cumulative lengths <= s (cum is non-decreasing)
    idx = np.searchsorted(cum[1:-1], s, side="right")
    t = (s - cum[idx]) / np.maximum(seglen[idx], 1e-12)
    t = np.clip(t, 0.0, 1.0)[..., None]
    return points[idx] + t * seg[idx]


def tip_axis_scores(
    joints: NDArray[np.float64],
    feature: Protrusion,
    c_scale: float,
    radius: float = 0.0,
    samples: int = 12,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]]:
    """``x_ft`` (eq. 2.6) and ``x_fa`` (eq. 2.7) of finger candidates against one feature.

    ``joints`` (G, 4, 2): projected base, two joints and tip of each candidate. The
    feature's tip-side end is matched to the model's tip or either joint (fig. 2.19); the
    model is shifted by that offset and the central axes are compared at equal arc length
    from the matched point over the shorter of the two lengths. Returns ``x_ft`` and
    ``x_fa`` in palm lengths for each of the 3 matches (G, 3) and the matched joint index
    (3,) = (3, 2, 1).

    The silhouette's extremity lies one finger ``radius`` (px) beyond the joint centre, so
    the feature's tip-side end is pulled back by ``radius`` along its axis before matching.
    """
    g = len(joints)
    if g > _BLOCK:  # rows are independent: blocks that stay in the cache
        parts = [
            tip_axis_scores(joints[k : k + _BLOCK], feature, c_scale, radius, samples)
            for k in range(0, g, _BLOCK)
        ]
        return (
            np.concatenate([x[0] for x in parts]),
            np.concatenate([x[1] for x in parts]),
            parts[0][2],
        )
    tip, axis_pts = pull_back(feature, radius)
    feat = axis_pts[None]  # (1, K, 2)
    flen = float(np.linalg.norm(np.diff(axis_pts, axis=0), axis=1).sum())
    x_ft = np.empty((g, 3))
    x_fa = np.empty((g, 3))
    matches = np.array([3, 2, 1])
    for c, m in enumerate(matches):
        offset = tip[None] - joints[:, m]
        x_ft[:, c] = np.linalg.norm(offset, axis=1) / c_scale
        model = joints[:, m::-1] + offset[:, None]  # from the matched point to the base
        mlen = np.linalg.norm(np.diff(model, axis=1), axis=-1).sum(axis=1)
        length = np.minimum(mlen, flen)
        s = length[:, None] * np.linspace(0.0, 1.0, samples)[None]
        pm = _along(model, s)
        pf = _along_one(feat[0], s)
        x_fa[:, c] = np.linalg.norm(pm - pf, axis=-1).mean(axis=1) / c_scale
    return x_ft, x_fa, matches


def pull_back(
    feature: Protrusion, radius: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The feature's tip moved ``radius`` px back along its axis, and the axis from there."""
    axis = np.asarray(feature.axis, float)
    tip = np.asarray(feature.tip, float)
    if radius <= 0 or len(axis) < 2:
        return tip, np.vstack([tip, axis]) if len(axis) < 2 else axis
    d = np.linalg.norm(axis - tip, axis=1)
    far = np.flatnonzero(d > radius)
    if far.size == 0:
        return axis[-1], axis[-1:].repeat(2, axis=0)
    ref = axis[far[0]]
    direction = (tip - ref) / max(float(np.linalg.norm(tip - ref)), 1e-9)
    new_tip = tip - radius * direction
    return new_tip, np.vstack([new_tip, axis[far]])


def _lookup_code(silhouette: NDArray[np.bool_], near: NDArray[np.bool_]) -> NDArray[np.uint8]:
    """(H + 2, W + 2): the silhouette (bit 0) and the band (bit 1), with one pixel of
    neither around the image: a point off the image reads the border, as the in-image test
    of a plain lookup gives."""
    h, w = silhouette.shape
    code = np.zeros((h + 2, w + 2), np.uint8)
    code[1:-1, 1:-1] = silhouette | (near.astype(np.uint8) << 1)
    return code


def capsule_overhang(
    start: NDArray[np.float64],
    end: NDArray[np.float64],
    radius: NDArray[np.float64],
    silhouette: NDArray[np.bool_],
    near: NDArray[np.bool_],
    c_scale: float,
    along: int = 16,
    across: int = 7,
    kernel: str = "auto",
) -> NDArray[np.float64]:
    """Mean overhang length (eq. 2.5) of chains of 2-D capsules, without a raster.

    ``start``, ``end`` (G, S, 2) segment ends (u, v), ``radius`` (S,) px. Each capsule is
    covered by an ``along x across`` lattice of sample points, each standing for its share
    of the capsule's area (points that fall in the previous capsule of the chain are
    dropped, so joints are not counted twice); the overhang area is the area of the points
    outside ``silhouette``, the contact length the area of those on ``near`` (the one
    pixel wide band outside the silhouette that touches it) divided by one pixel — the
    sums eq. 2.5 needs, as :func:`mean_overhang` counts them on a pixel grid. ``kernel``:
    "numpy" (the reference), "numba" or "auto" (:func:`artipose.kernels.capsule_sums`, the
    same points and tests with the sums in another order, where Numba is installed).
    """
    if kernels.resolve(kernel):
        code = _lookup_code(silhouette, near)
        area, contact = kernels.capsule_sums(
            np.ascontiguousarray(start, dtype=float), np.ascontiguousarray(end, dtype=float),
            np.ascontiguousarray(radius, dtype=float), code, along, across,
        )  # fmt: skip
        return mean_length(area, contact, c_scale)
    if len(start) > _BLOCK:  # rows are independent: blocks that stay in the cache
        return np.concatenate(
            [
                capsule_overhang(
                    start[k : k + _BLOCK],
                    end[k : k + _BLOCK],
                    radius,
                    silhouette,
                    near,
                    c_scale,
                    along,
                    across,
                    "numpy",
                )
                for k in range(0, len(start), _BLOCK)
            ]
        )
    g, n_seg = start.shape[:2]
    d = end - start
    length = np.linalg.norm(d, axis=-1)  # (G, S)
    unit = d / np.maximum(length, 1e-9)[..., None]
    r = np.asarray(radius, float)[None, :]
    ext = length + 2 * r
    sa = (np.arange(along) + 0.5) / along  # (A,)
    sw = ((np.arange(across) + 0.5) / across) * 2 - 1  # (W,)
    pos = -r[..., None] + ext[..., None] * sa  # (G, S, A) along the axis from start
    off = r[..., None] * sw  # (1, S, W)
    # the lattice points (G, S, A, W), one coordinate at a time; normal = (-unit_v, unit_u)
    pos4, off4 = pos[..., None], off[:, :, None, :]
    pu = (start[..., 0, None, None] + unit[..., 0, None, None] * pos4) + (
        -unit[..., 1, None, None]
    ) * off4
    pv = (start[..., 1, None, None] + unit[..., 1, None, None] * pos4) + (
        unit[..., 0, None, None] * off4
    )
    weight = (ext / along)[..., None, None] * (2 * r / across)[..., None, None]
    # inside this capsule's stadium
    t = np.clip(pos, 0.0, length[..., None])
    axial = pos - t  # distance beyond the segment's ends along the axis
    inside = axial[..., None] ** 2 + off4**2 <= (r**2)[..., None, None]
    # not inside the previous capsule of the chain
    if n_seg > 1:
        prev_a, prev_b = start[:, :-1], end[:, :-1]
        ab = prev_b - prev_a
        len2 = np.maximum((ab**2).sum(-1), 1e-12)[:, :, None, None]
        abu, abv = ab[..., 0, None, None], ab[..., 1, None, None]
        ru = pu[:, 1:] - prev_a[..., 0, None, None]
        rv = pv[:, 1:] - prev_a[..., 1, None, None]
        tt = np.clip((ru * abu + rv * abv) / len2, 0.0, 1.0)
        eu = ru - tt * abu
        ev = rv - tt * abv
        dup = eu**2 + ev**2 <= (r[:, :-1] ** 2)[..., None, None]
        inside[:, 1:] &= ~dup
    h, w = silhouette.shape
    code = _lookup_code(silhouette, near)
    # nearest pixel, clipped to the border (in float: the values are whole numbers)
    col = np.clip(np.rint(pu), -1.0, w) + 1.0
    row = np.clip(np.rint(pv), -1.0, h) + 1.0
    seen = code.ravel()[(row * (w + 2) + col).astype(np.intp)]
    out = inside & ((seen & 1) == 0)
    touch = inside & ((seen & 2) != 0)
    wts = np.broadcast_to(weight, inside.shape)
    area = np.where(out, wts, 0.0).sum(axis=(1, 2, 3))
    contact = np.where(touch, wts, 0.0).sum(axis=(1, 2, 3))
    return mean_length(area, contact, c_scale)


def palm_overhang(
    shape: HandShape, poses: NDArray[np.float64], mask: NDArray[np.bool_], step: float
) -> NDArray[np.float64]:
    """Mean overhang length ``x_p`` (eq. 2.5) of the palm plates of candidates (N, 25).

    The same numbers as :func:`mean_overhang` on :func:`~artipose.render.render_masks`
    (palm only) at spacing ``step``, with the plate's half-planes tested in float32 at the
    grid points outside the silhouette, the only ones that can overhang. The test is
    evaluated only where its outcome is not already known from the plate's span in each
    pixel row (:func:`~artipose.render.halfplane_spans`); inside the spans the points are
    counted from running sums along the rows. The grid is that of
    :func:`~artipose.render.batch_window`, cut to the plates
    (:func:`~artipose.render.palm_window`): a plate's points and their neighbours lie
    well inside either window.
    """
    win = palm_window(shape, poses, step=step)
    sil = sample_mask(mask, win)
    outside = ~sil
    near = ndimage.binary_dilation(sil) & outside
    u, v = win.points()
    pu, pv = u.astype(np.float32), v.astype(np.float32)
    normals, offsets = palm_halfplanes(shape, poses)
    normals = normals.astype(np.float32)
    tol = np.float32(1e-9 * shape.palm_length)
    bounds = (offsets + tol).astype(np.float32)  # (N, M)
    lo_in, hi_in, lo_out, hi_out = halfplane_spans(
        normals[..., 0].astype(float),
        normals[..., 1].astype(float),
        bounds.astype(float),
        pu.astype(float),
        pv.astype(float),
        SPAN_MARGIN32,
    )
    h = len(v)
    rows = np.arange(h)[None]
    area = np.zeros(len(poses), np.intp)
    contact = np.zeros(len(poses), np.intp)
    inner = lo_in <= hi_in
    for flags, total in ((outside, area), (near, contact)):
        run = np.zeros((h, len(u) + 1), np.intp)
        np.cumsum(flags, axis=1, out=run[:, 1:])
        total += np.where(inner, run[rows, hi_in + 1] - run[rows, lo_in], 0).sum(axis=1)
    key, col = uncertain_pixels(lo_in, hi_in, lo_out, hi_out)
    n, row = np.divmod(key, h)
    keep = outside[row, col]
    n, row, col = n[keep], row[keep], col[keep]
    if n.size:
        ok = np.ones(n.size, bool)
        for m in range(normals.shape[1]):
            ok &= normals[n, m, 0] * pu[col] + normals[n, m, 1] * pv[row] <= bounds[n, m]
        area += np.bincount(n[ok], minlength=len(poses))
        contact += np.bincount(n[ok & near[row, col]], minlength=len(poses))
    return mean_length(area * step * step, contact * step, shape.palm_length)


def _palm_overhang_dense(
    shape: HandShape, poses: NDArray[np.float64], mask: NDArray[np.bool_], step: float
) -> NDArray[np.float64]:
    """:func:`palm_overhang` by testing every grid point outside the silhouette (the
    reference the span evaluation must equal)."""
    win = batch_window(shape, poses, step=step)
    sil = sample_mask(mask, win)
    near = ndimage.binary_dilation(sil) & ~sil
    rows, cols = np.nonzero(~sil)
    u, v = win.points()
    pu, pv = u[cols].astype(np.float32), v[rows].astype(np.float32)
    is_near = near[rows, cols]
    normals, offsets = palm_halfplanes(shape, poses)
    normals = normals.astype(np.float32)
    tol = np.float32(1e-9 * shape.palm_length)
    inside = np.ones((len(poses), len(pu)), bool)
    for m in range(normals.shape[1]):
        inside &= normals[:, m, 0, None] * pu[None] + normals[:, m, 1, None] * pv[None] <= (
            offsets[:, m, None] + tol
        ).astype(np.float32)
    area = inside.sum(axis=1) * step * step
    contact = (inside & is_near[None]).sum(axis=1) * step
    return mean_length(area, contact, shape.palm_length)


def cell_likelihood(
    x: NDArray[np.float64], x_star: NDArray[np.float64], sigma: float
) -> NDArray[np.float64]:
    """Log of eq. 2.9: ``N(x; x*(theta), sigma^2)`` (eq. 2.8) averaged over samples of the
    quantisation cell. ``x`` (...,), ``x_star`` (..., S) the ideal scores at S points of
    the cell; returns (...,) log densities."""
    z = (np.asarray(x)[..., None] - x_star) / sigma
    logs = -0.5 * z * z - np.log(sigma * np.sqrt(2 * np.pi))
    top = logs.max(axis=-1, keepdims=True)
    top = np.where(np.isfinite(top), top, 0.0)
    return np.log(np.exp(logs - top).mean(axis=-1)) + top[..., 0]
