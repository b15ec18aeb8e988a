"""Compiled kernels of the hot paths (the same arithmetic as the NumPy path).

A frame of :mod:`artipose.setmember` runs dozens of slab fusions and interval
propagations on vectors of 3 to 12 numbers; in NumPy their cost is the per-call
overhead of small array operations, not the arithmetic. The functions here do the
same arithmetic as :func:`artipose.ellipsoid.fuse_slab`, ``setmember._fuse_interval``,
``setmember._fuse_guides``, ``setmember._tighten_guides`` and
:func:`artipose.intervals.propagate`, written as scalar loops that Numba compiles
(``numba.njit``, cached on disk). The NumPy functions stay the reference path:
``SetMemberConfig(kernel="numpy")`` runs them, and the tests check that both paths
give the same regions to rounding (the kernels sum in a different order).

Stage 1's :func:`artipose.partscore.capsule_overhang` (the overhang of featureless fingers,
eq. 2.5, over sample lattices of G x 3 capsules) has its sums in :func:`capsule_sums`,
without the (G, S, A, W) temporaries (``TrackConfig.kernel``).

Without Numba installed, :data:`AVAILABLE` is False and ``kernel="auto"`` runs NumPy.

Status codes returned by the fusion kernels: ``EMPTY`` (the slab misses the
ellipsoid: the region is empty), ``UNCHANGED`` (the slab holds the whole ellipsoid,
or cuts less than ``min_cut``), ``FUSED`` (new centre and shape), ``BAD_NORMAL``
(``m^T P m`` is not positive: the NumPy path raises).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .ellipsoid import MIN_HALF_WIDTH

try:  # an optional accelerator: the NumPy path gives the same numbers without it
    import numba
except ImportError:  # pragma: no cover - exercised where Numba is absent
    numba = None

__all__ = [
    "AVAILABLE",
    "EMPTY",
    "UNCHANGED",
    "FUSED",
    "BAD_NORMAL",
    "resolve",
    "fuse_interval",
    "fuse_slab_scaled",
    "fuse_guides",
    "tighten_guides",
    "propagate_box",
    "capsule_sums",
]

AVAILABLE: bool = numba is not None
KERNELS = ("auto", "numpy", "numba")

EMPTY, UNCHANGED, FUSED, BAD_NORMAL = 0, 1, 2, 3
_EPS = float(np.finfo(float).eps)  # machine epsilon of float64


def resolve(kernel: str) -> bool:
    """Whether the setting ``kernel`` ("auto", "numpy" or "numba") runs the compiled path.

    Raises ValueError for an unknown name, and for "numba" where Numba is not installed.
    """
    if kernel not in KERNELS:
        raise ValueError(f"kernel must be one of {KERNELS}, got {kernel!r}")
    if kernel == "numba" and not AVAILABLE:
        raise ValueError("kernel='numba' needs Numba installed (pip install numba)")
    return kernel != "numpy" and AVAILABLE


def _jit(func):
    """``numba.njit`` with the compiled code cached on disk (next to this file, or in
    Numba's user cache where that is read-only); uncached where no cache can be written."""
    if not AVAILABLE:
        return func
    try:
        return numba.njit(cache=True, nogil=True)(func)
    except RuntimeError:  # "cannot cache function ...: no locator available"
        return numba.njit(cache=False, nogil=True)(func)


# ----------------------------------------------------------------------------- scalars
@_jit
def _nan_max(x: float, y: float) -> float:
    """``np.maximum`` of two floats (NaN propagates)."""
    if x != x or y != y:
        return math.nan
    return x if x >= y else y


@_jit
def _nan_min(x: float, y: float) -> float:
    """``np.minimum`` of two floats (NaN propagates)."""
    if x != x or y != y:
        return math.nan
    return x if x <= y else y


@_jit
def _positive_root(b1: float, b2: float, b3: float, hi: float) -> float:
    """``ellipsoid._positive_root``: Newton safeguarded by bisection on ``(0, hi)``.

    Where the NumPy path would fall back to Brent's method (never seen), this returns
    the bracket's midpoint: every λ >= 0 gives an outer ellipsoid, so it stays sound."""
    lo = 0.0
    lam = 0.5 * hi
    for _ in range(100):
        f = ((lam + b1) * lam + b2) * lam + b3
        if f > 0.0:
            hi = lam
        else:
            lo = lam
        df = (3.0 * lam + 2.0 * b1) * lam + b2
        step = f / df if df > 0.0 else math.inf
        new = lam - step
        if not (lo < new < hi):
            new = 0.5 * (lo + hi)
        if abs(new - lam) <= 1e-13 * max(new, 1e-300) or hi - lo <= 1e-13 * hi:
            return new
        lam = new
    return 0.5 * (lo + hi)


@_jit
def _min_trace_lambda(mu: float, gamma: float, eps: float, c: float) -> float:
    """``ellipsoid.min_trace_lambda`` with ``G = 1`` (the normalised slab)."""
    c2, e2 = c * c, eps * eps
    if mu * (c2 - e2) >= gamma:
        return 0.0
    D = mu - gamma
    if D <= 0.0:
        return 1.0 / c if c > 0 else math.inf
    den = c2 * D
    b1 = 3.0
    b2 = (mu * (3.0 * c2 - e2) - gamma * (2.0 * (c2 - e2) + 1.0)) / den
    b3 = (mu * (c2 - e2) - gamma) / den
    hi = 1.0 + max(abs(b1), abs(b2), abs(b3))
    return _positive_root(b1, b2, b3, hi)


@_jit
def _min_det_lambda(eps: float, c: float, n: int) -> float:
    """``ellipsoid.min_det_lambda`` with ``G = 1``."""
    c2, e2 = c * c, eps * eps
    a3 = n * (c2 - e2) - 1.0
    if a3 >= 0.0:
        return 0.0
    a1 = (n - 1) * c2
    a2 = (2 * n - 1) * c2 - 1.0 + e2
    if a1 == 0.0:
        return -a3 / a2 if a2 > 0 else (1.0 / c if c > 0 else math.inf)
    return -2.0 * a3 / (a2 + math.sqrt(a2 * a2 - 4.0 * a1 * a3))


# ----------------------------------------------------------------------------- fusion
@_jit
def fuse_slab_scaled(
    center: NDArray[np.float64],
    shape: NDArray[np.float64],
    m: NDArray[np.float64],
    rho: float,
    half_width: float,
    sc: NDArray[np.float64],
    trace: bool,
    clip: bool,
) -> tuple[int, NDArray[np.float64], NDArray[np.float64]]:
    """``fuse_slab(center / sc, shape / sc sc^T, m * sc, rho, half_width)`` mapped back by
    ``sc`` (n,): the fusion of ``|m^T x - rho| <= half_width`` with its trace measured in
    units of ``sc`` (``setmember._fuse``; ``sc = 1`` is the plain fusion).

    Returns ``(status, center (n,), shape (n, n))``; the inputs are not modified.
    """
    n = center.shape[0]
    cs = np.empty(n)
    ms = np.empty(n)
    for i in range(n):
        cs[i] = center[i] / sc[i]
        ms[i] = m[i] * sc[i]
    Ps = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            Ps[i, j] = shape[i, j] / (sc[i] * sc[j])
    Pm = np.zeros(n)
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += Ps[i, j] * ms[j]
        Pm[i] = acc
    G = 0.0
    mc = 0.0
    for i in range(n):
        G += ms[i] * Pm[i]
        mc += ms[i] * cs[i]
    if not G > 0.0:
        return BAD_NORMAL, center, shape
    sqrt_g = math.sqrt(G)
    eps = (rho - mc) / sqrt_g
    c = half_width / sqrt_g
    if abs(eps) > c + 1.0:
        return EMPTY, center, shape
    if c >= abs(eps) + 1.0:
        return UNCHANGED, center, shape
    if clip:
        lo, hi = max(eps - c, -1.0), min(eps + c, 1.0)
        eps, c = 0.5 * (lo + hi), 0.5 * (hi - lo)
    u = Pm / sqrt_g
    c = max(c, MIN_HALF_WIDTH)
    if trace:
        mu = 0.0
        gamma = 0.0
        for i in range(n):
            mu += Ps[i, i]
            gamma += u[i] * u[i]
        lam = _min_trace_lambda(mu, gamma, eps, c)
    else:
        lam = _min_det_lambda(eps, c, n)
    k = lam / (1.0 + lam)
    z = 1.0 + lam * c * c - k * eps * eps
    z *= 1.0 + 4.0 * n * _EPS * (1.0 + lam)
    new_center = np.empty(n)
    for i in range(n):
        new_center[i] = (cs[i] + (k * eps) * u[i]) * sc[i]
    new_shape = np.empty((n, n))
    for i in range(n):
        for j in range(i, n):
            a = z * (Ps[i, j] - k * (u[i] * u[j]))
            b = z * (Ps[j, i] - k * (u[j] * u[i]))
            s = 0.5 * (a + b) * (sc[i] * sc[j])
            new_shape[i, j] = s
            new_shape[j, i] = s
    return FUSED, new_center, new_shape


@_jit
def fuse_interval(
    center: NDArray[np.float64],
    shape: NDArray[np.float64],
    m: NDArray[np.float64],
    lo: float,
    hi: float,
    sc: NDArray[np.float64],
    trace: bool,
    clip: bool,
    min_cut: float,
) -> tuple[int, NDArray[np.float64], NDArray[np.float64]]:
    """``setmember._fuse_interval``: fuse ``lo <= m^T x <= hi`` (either side may be
    infinite), skipped when it cuts less than ``min_cut`` of the half-width along ``m``."""
    n = center.shape[0]
    G = 0.0
    mc = 0.0
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += shape[i, j] * m[j]
        G += m[i] * acc
        mc += m[i] * center[i]
    s = math.sqrt(G)
    lo = max(lo, mc - s)
    hi = min(hi, mc + s)
    if lo > hi:
        return EMPTY, center, shape
    if lo <= mc - s + min_cut * s and hi >= mc + s - min_cut * s:
        return UNCHANGED, center, shape
    return fuse_slab_scaled(center, shape, m, 0.5 * (lo + hi), 0.5 * (hi - lo), sc, trace, clip)


@_jit
def _form_extent(
    G: NDArray[np.float64], center: NDArray[np.float64], shape: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``G @ center`` and ``sqrt(max(diag(G shape G^T), 0))``: each guide form's centre
    and the ellipsoid's half-width along it."""
    K, n = G.shape
    c = np.empty(K)
    half = np.empty(K)
    for s in range(K):
        acc = 0.0
        q = 0.0
        for i in range(n):
            gi = G[s, i]
            acc += gi * center[i]
            if gi != 0.0:
                row = 0.0
                for j in range(n):
                    row += shape[i, j] * G[s, j]
                q += gi * row
        c[s] = acc
        half[s] = math.sqrt(max(q, 0.0))
    return c, half


@_jit
def fuse_guides(
    center: NDArray[np.float64],
    shape: NDArray[np.float64],
    lower: NDArray[np.float64],
    upper: NDArray[np.float64],
    G: NDArray[np.float64],
    sc: NDArray[np.float64],
    trace: bool,
    clip: bool,
    min_cut: float,
) -> tuple[int, NDArray[np.float64], NDArray[np.float64]]:
    """``setmember._fuse_guides``: fuse, in order, every guide interval (rows of ``G``
    (K, n), bounds ``lower``/``upper`` (K,)) that cuts the ellipsoid, as a slab."""
    c, half = _form_extent(G, center, shape)
    K = G.shape[0]
    cut = np.zeros(K, dtype=np.bool_)
    for s in range(K):
        cut[s] = (lower[s] > c[s] - half[s] + 1e-9 * half[s]) or (
            upper[s] < c[s] + half[s] - 1e-9 * half[s]
        )
    status = UNCHANGED
    for s in range(K):
        if not cut[s]:
            continue
        code, nc, ns = fuse_interval(
            center, shape, G[s], lower[s], upper[s], sc, trace, clip, min_cut
        )
        if code == EMPTY or code == BAD_NORMAL:
            return code, center, shape
        if code == FUSED:
            center, shape, status = nc, ns, FUSED
    return status, center, shape


# ----------------------------------------------------------------------------- guides
@_jit
def propagate_box(
    lower: NDArray[np.float64],
    upper: NDArray[np.float64],
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    max_sweeps: int,
    tol: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """:func:`artipose.intervals.propagate` on the box ``[lower, upper]`` (k,) and the rows
    ``a`` (K, k) ``<= b`` (K,): the contracted ``(lower, upper)`` (new arrays)."""
    lo = lower.copy()
    hi = upper.copy()
    K, k = a.shape
    if K == 0:
        return lo, hi
    mins = np.empty((K, k))
    nlo = np.empty(k)
    nhi = np.empty(k)
    for _ in range(max_sweeps):
        for r in range(K):
            for j in range(k):
                v = a[r, j]
                mins[r, j] = v * lo[j] if v > 0.0 else (v * hi[j] if v < 0.0 else 0.0)
        for j in range(k):
            nlo[j] = -math.inf
            nhi[j] = math.inf
        for r in range(K):
            total = 0.0
            for j in range(k):
                total += mins[r, j]
            for j in range(k):
                v = a[r, j]
                if v < 0.0:
                    nlo[j] = _nan_max(nlo[j], (b[r] - (total - mins[r, j])) / v)
                elif v > 0.0:
                    nhi[j] = _nan_min(nhi[j], (b[r] - (total - mins[r, j])) / v)
        up = -math.inf  # the largest move of a lower bound, and of an upper bound
        down = -math.inf
        crossed = False
        for j in range(k):
            new_lo = _nan_max(lo[j], nlo[j])
            new_hi = _nan_min(hi[j], nhi[j])
            up = _nan_max(up, new_lo - lo[j])
            down = _nan_max(down, hi[j] - new_hi)
            lo[j], hi[j] = new_lo, new_hi
            if new_lo > new_hi + tol:
                crossed = True
        change = down if down > up else up  # the builtin max of the NumPy path
        if change <= tol or crossed:
            break
    return lo, hi


@_jit
def tighten_guides(
    center: NDArray[np.float64],
    shape: NDArray[np.float64],
    lower: NDArray[np.float64],
    upper: NDArray[np.float64],
    G: NDArray[np.float64],
    rows: NDArray[np.float64],
    b: NDArray[np.float64],
) -> tuple[bool, NDArray[np.float64], NDArray[np.float64]]:
    """``setmember._tighten_guides``: the guides ``lower``/``upper`` (K,) cut to the
    ellipsoid's extent along each form of ``G`` (K, n), then propagated through the
    constraint ``rows`` (K', K) ``<= b``. Returns ``(non-empty, lower, upper)``."""
    c, half = _form_extent(G, center, shape)
    K = G.shape[0]
    lo = np.empty(K)
    hi = np.empty(K)
    for s in range(K):
        lo[s] = max(lower[s], c[s] - half[s])
        hi[s] = min(upper[s], c[s] + half[s])
        if lo[s] > hi[s]:
            return False, lo, hi
    lo, hi = propagate_box(lo, hi, rows, b, 30, 1e-9)
    for s in range(K):
        if lo[s] > hi[s]:
            return False, lo, hi
    return True, lo, hi


# ----------------------------------------------------------------------------- stage 1
@_jit
def capsule_sums(
    start: NDArray[np.float64],
    end: NDArray[np.float64],
    radius: NDArray[np.float64],
    code: NDArray[np.uint8],
    along: int,
    across: int,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The overhang area and contact length of :func:`artipose.partscore.capsule_overhang`.

    ``start``, ``end`` (G, S, 2) segment ends (u, v); ``radius`` (S,) px; ``code``
    (H + 2, W + 2) the silhouette in bit 0 and the band around it in bit 1, with a border of
    neither. The lattice points and their tests are the NumPy path's expressions, point by
    point; only the order of the final sums differs. Returns ``(area (G,), contact (G,))``.
    """
    G, S = start.shape[0], start.shape[1]
    h, w = code.shape[0] - 2, code.shape[1] - 2
    area = np.zeros(G)
    contact = np.zeros(G)
    for g in range(G):
        for s in range(S):
            du = end[g, s, 0] - start[g, s, 0]
            dv = end[g, s, 1] - start[g, s, 1]
            length = math.sqrt(du * du + dv * dv)
            scale = max(length, 1e-9)
            uu, uv = du / scale, dv / scale
            r = radius[s]
            ext = length + 2 * r
            weight = (ext / along) * (2 * r / across)
            if s > 0:
                au, av = start[g, s - 1, 0], start[g, s - 1, 1]
                abu = end[g, s - 1, 0] - au
                abv = end[g, s - 1, 1] - av
                len2 = max(abu * abu + abv * abv, 1e-12)
                r_prev2 = radius[s - 1] ** 2
            out_n = 0
            touch_n = 0
            for ia in range(along):
                pos = -r + ext * ((ia + 0.5) / along)
                axial = pos - min(max(pos, 0.0), length)
                for iw in range(across):
                    off = r * (((iw + 0.5) / across) * 2 - 1)
                    if not axial**2 + off**2 <= r**2:
                        continue
                    pu = (start[g, s, 0] + uu * pos) + (-uv) * off
                    pv = (start[g, s, 1] + uv * pos) + uu * off
                    if s > 0:
                        ru, rv = pu - au, pv - av
                        tt = min(max((ru * abu + rv * abv) / len2, 0.0), 1.0)
                        eu, ev = ru - tt * abu, rv - tt * abv
                        if eu**2 + ev**2 <= r_prev2:
                            continue  # in the previous capsule of the chain
                    col = int(min(max(np.rint(pu), -1.0), w) + 1.0)
                    row = int(min(max(np.rint(pv), -1.0), h) + 1.0)
                    seen = code[row, col]
                    if (seen & 1) == 0:
                        out_n += 1
                    if (seen & 2) != 0:
                        touch_n += 1
            area[g] += weight * out_n
            contact[g] += weight * touch_n
    return area, contact
