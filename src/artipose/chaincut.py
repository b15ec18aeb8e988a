"""Whole-chain interval cut of a planar chain seen by a 1-D camera (branch and prune).

The guided ellipsoids of :mod:`artipose.setmember` observe a chain link by link: the
differenced observation of link ``i`` constrains ``(θ*_i, r_i)`` only (sec. 5.5). What
the links imply *together* in one frame (a joint's image position bounded by the links
before it and by the links after it; a link's length bounded by its image extent and
the range of its direction) is lost. This module recovers it, beyond the thesis, with
rigorous interval arithmetic.

The relative angles ``θ_1..θ_n`` of the region's guides are split into cells, refined
where the cell survives. In a cell each cumulative angle lies in an interval (the sum of
the cells' intervals, cut by its own guide), so ``cos θ*_j`` lies in an exact interval;
the image positions of the joints, the link extents ``p_j = r_j cos θ*_j`` and the lengths
are then carried as intervals down the chain and back:

* forward: ``u_j ∈ (u_{j-1} + p_j) ∩ [y_j - δ, y_j + δ]``;
* backward: ``p_j ∈ u_j - u_{j-1}``, ``u_{j-1} ∈ u_j - p_j`` and ``r_j`` from ``p_j`` and
  ``cos θ*_j`` (``r > 0``).

A cell is dropped when any interval empties or a constraint on the angles alone cannot
hold anywhere in it. Every state of the region that is consistent with the frame lies in
some cell and satisfies every interval relation of that cell, so the hull of the cells
left contains all of them: the cut is guaranteed, with no sampling margin.

Angles in radians, lengths and image coordinates in px.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["ChainBox", "cos_range", "cut_chain_box"]


@dataclass(frozen=True)
class ChainBox:
    """Interval bounds of one planar chain (all arrays ``(n,)`` for ``n`` links).

    Attributes
    ----------
    theta_lo, theta_hi : relative joint angles ``θ_i``, rad.
    star_lo, star_hi : cumulative angles ``θ*_i``, rad (``θ*_1 = θ_1``).
    r_lo, r_hi : link lengths, px (``r_lo > 0``).
    root_lo, root_hi : image coordinate ``u_0`` of the root, px (equal for a fixed root).
    u_lo, u_hi : (n+1,) bounds of the joints' image coordinates ``u_0..u_n`` in this frame
        already known (None: unknown), px.
    """

    theta_lo: NDArray[np.float64]
    theta_hi: NDArray[np.float64]
    star_lo: NDArray[np.float64]
    star_hi: NDArray[np.float64]
    r_lo: NDArray[np.float64]
    r_hi: NDArray[np.float64]
    root_lo: float
    root_hi: float
    u_lo: NDArray[np.float64] | None = None
    u_hi: NDArray[np.float64] | None = None


def cos_range(
    lo: NDArray[np.float64], hi: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Exact range ``(min, max)`` of ``cos`` over ``[lo, hi]`` (elementwise, ``lo <= hi``)."""
    clo = np.minimum(np.cos(lo), np.cos(hi))
    chi = np.maximum(np.cos(lo), np.cos(hi))
    two_pi = 2.0 * math.pi
    chi = np.where(np.ceil(lo / two_pi) * two_pi <= hi, 1.0, chi)
    clo = np.where(np.ceil((lo - math.pi) / two_pi) * two_pi + math.pi <= hi, -1.0, clo)
    return clo, chi


def _product(alo, ahi, blo, bhi):
    c = np.stack([alo * blo, alo * bhi, ahi * blo, ahi * bhi])
    return c.min(axis=0), c.max(axis=0)


def _lengths(plo, phi, clo, chi, rlo, rhi):
    """``r ∈ [rlo, rhi]`` with ``r c ∈ [plo, phi]`` for some ``c ∈ [clo, chi]`` (``r > 0``).

    Returns the narrowed ``(lo, hi)`` and where no ``c`` of the needed sign exists.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        lo = np.where((plo > 0) & (chi > 0), np.maximum(rlo, plo / chi), rlo)
        lo = np.where((phi < 0) & (clo < 0), np.maximum(lo, phi / clo), lo)
        hi = np.where(clo > 0, np.minimum(rhi, phi / clo), rhi)
        hi = np.where(chi < 0, np.minimum(hi, plo / chi), hi)
    impossible = ((plo > 0) & (chi <= 0)) | ((phi < 0) & (clo >= 0))
    return lo, hi, impossible


def _evaluate(box: ChainBox, y_lo, y_hi, rows, rows_b, alo, ahi, sweeps: int):
    """Per cell (``alo, ahi``: ``(N, n)`` bounds of ``θ``): alive, ``θ*`` and ``r`` bounds."""
    N, n = alo.shape
    alive = np.ones(N, dtype=bool)
    if rows.shape[0]:
        low = np.where(rows[None] > 0, rows[None] * alo[:, None], rows[None] * ahi[:, None])
        alive &= np.all(low.sum(axis=2) <= rows_b[None] + 1e-12, axis=1)
    slo = np.maximum(np.cumsum(alo, axis=1), box.star_lo)
    shi = np.minimum(np.cumsum(ahi, axis=1), box.star_hi)
    alive &= np.all(slo <= shi, axis=1)
    clo, chi = cos_range(slo, np.maximum(slo, shi))
    ulo = np.empty((N, n + 1))
    uhi = np.empty((N, n + 1))
    ulo[:, 0] = max(box.root_lo, y_lo[0])
    uhi[:, 0] = min(box.root_hi, y_hi[0])
    ulo[:, 1:] = y_lo[1:]
    uhi[:, 1:] = y_hi[1:]
    if box.u_lo is not None and box.u_hi is not None:
        ulo[:] = np.maximum(ulo, box.u_lo)
        uhi[:] = np.minimum(uhi, box.u_hi)
    rlo = np.broadcast_to(box.r_lo, (N, n)).copy()
    rhi = np.broadcast_to(box.r_hi, (N, n)).copy()
    plo, phi = _product(rlo, rhi, clo, chi)
    for _ in range(sweeps):
        for j in range(n):  # forward
            ulo[:, j + 1] = np.maximum(ulo[:, j + 1], ulo[:, j] + plo[:, j])
            uhi[:, j + 1] = np.minimum(uhi[:, j + 1], uhi[:, j] + phi[:, j])
        for j in range(n - 1, -1, -1):  # backward
            plo[:, j] = np.maximum(plo[:, j], ulo[:, j + 1] - uhi[:, j])
            phi[:, j] = np.minimum(phi[:, j], uhi[:, j + 1] - ulo[:, j])
            ulo[:, j] = np.maximum(ulo[:, j], ulo[:, j + 1] - phi[:, j])
            uhi[:, j] = np.minimum(uhi[:, j], uhi[:, j + 1] - plo[:, j])
            lo, hi, impossible = _lengths(
                plo[:, j], phi[:, j], clo[:, j], chi[:, j], rlo[:, j], rhi[:, j]
            )
            rlo[:, j], rhi[:, j] = lo, hi
            alive &= ~impossible
        a, b = _product(rlo, rhi, clo, chi)
        plo, phi = np.maximum(plo, a), np.minimum(phi, b)
        alive &= np.all(ulo <= uhi, axis=1) & np.all(plo <= phi, axis=1)
        alive &= np.all(rlo <= rhi, axis=1)
    return alive, slo, shi, rlo, rhi, ulo, uhi


def cut_chain_box(
    box: ChainBox,
    observed: NDArray[np.float64],
    bound: float,
    angle_rows: NDArray[np.float64] | None = None,
    angle_b: NDArray[np.float64] | None = None,
    step: float = 0.04,
    levels: int = 3,
    max_cells: int = 200_000,
    max_per_axis: int = 64,
    sweeps: int = 2,
) -> ChainBox | None:
    """``box`` cut by one frame's observation of the whole chain; None when nothing is left.

    Parameters
    ----------
    box : the region's bounds.
    observed : (n+1,) observed image coordinates ``u_0..u_n`` of the joints, px; NaN where
        a joint is not observed.
    bound : max ``|error|`` of an observed coordinate, px.
    angle_rows, angle_b : (K, n), (K,) constraints ``angle_rows @ θ <= angle_b`` on the
        relative angles alone (others are not used here).
    step : initial cell width along each ``θ_i``, rad (at most ``max_per_axis`` cells
        per axis); each of ``levels`` refinements halves the surviving cells along every
        axis while the number of cells stays within ``max_cells``.

    Returns
    -------
    The hull of the surviving cells, intersected with ``box``, with the joints' image
    bounds ``u_lo, u_hi`` this frame implies.
    """
    n = box.theta_lo.shape[0]
    y = np.asarray(observed, dtype=float).reshape(n + 1)
    seen = np.isfinite(y)
    y_lo = np.where(seen, y - bound, -np.inf)
    y_hi = np.where(seen, y + bound, np.inf)
    rows = np.zeros((0, n)) if angle_rows is None else np.asarray(angle_rows, dtype=float)
    rows_b = np.zeros(0) if angle_b is None else np.asarray(angle_b, dtype=float)
    width = box.theta_hi - box.theta_lo
    counts = np.clip(np.ceil(width / step), 1, max_per_axis).astype(int)
    if int(np.prod(counts)) > max_cells:
        counts = np.maximum(1, (counts * (max_cells / np.prod(counts)) ** (1.0 / n)).astype(int))
    edges = [np.linspace(box.theta_lo[k], box.theta_hi[k], counts[k] + 1) for k in range(n)]
    index = np.stack([g.ravel() for g in np.meshgrid(*map(np.arange, counts), indexing="ij")], 1)
    alo = np.stack([edges[k][index[:, k]] for k in range(n)], axis=1)
    ahi = np.stack([edges[k][index[:, k] + 1] for k in range(n)], axis=1)
    corners = ((np.arange(2**n)[:, None] >> np.arange(n)[None]) & 1).astype(bool)  # (2^n, n)
    for level in range(levels + 1):
        alive, slo, shi, rlo, rhi, ulo, uhi = _evaluate(
            box, y_lo, y_hi, rows, rows_b, alo, ahi, sweeps
        )
        if not alive.any():
            return None
        alo, ahi = alo[alive], ahi[alive]
        slo, shi, rlo, rhi = slo[alive], shi[alive], rlo[alive], rhi[alive]
        ulo, uhi = ulo[alive], uhi[alive]
        if level == levels or alo.shape[0] * 2**n > max_cells:
            break
        mid = 0.5 * (alo + ahi)
        alo = np.where(corners[:, None], mid[None], alo[None]).reshape(-1, n)
        ahi = np.where(corners[:, None], ahi[None], mid[None]).reshape(-1, n)
    return ChainBox(
        theta_lo=np.maximum(box.theta_lo, alo.min(axis=0)),
        theta_hi=np.minimum(box.theta_hi, ahi.max(axis=0)),
        star_lo=np.maximum(box.star_lo, slo.min(axis=0)),
        star_hi=np.minimum(box.star_hi, shi.max(axis=0)),
        r_lo=np.maximum(box.r_lo, rlo.min(axis=0)),
        r_hi=np.minimum(box.r_hi, rhi.max(axis=0)),
        root_lo=max(box.root_lo, float(ulo[:, 0].min())),
        root_hi=min(box.root_hi, float(uhi[:, 0].max())),
        u_lo=ulo.min(axis=0),
        u_hi=uhi.max(axis=0),
    )
