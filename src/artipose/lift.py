"""Lifting 2-D keypoints to 3-D planar chains under an orthographic camera, with guarantees.

Model
-----
A chain of ``n`` rigid bones moves in one plane in space (thesis eq. 4.5-4.6 with
``space="3d"``, see :mod:`artipose.chain`); the camera is orthographic (``L = [[1,0,0],
[0,1,0]]``), so joint ``k`` is seen at the image point ``y_k = L X_k`` up to an error of at
most ``observation_bound`` px in each coordinate. Camera frame: ``u`` right, ``v`` down,
depth ``z`` away from the camera. Bone ``i`` joins joint ``i-1`` to joint ``i``; its image
vector is ``p_i = y_i - y_{i-1}``, its length ``r_i`` (constant, px) and its depth
difference ``z_i = ±sqrt(r_i² - |p_i|²)``. Its *depth sign* is ``+`` when its end is
farther from the camera than its start, ``-`` when nearer. The joint angle ``theta_i``
(``i >= 2``) is the signed angle from bone ``i-1`` to bone ``i`` in the chain's plane.

Two facts of this camera shape the output:

* Mirroring the whole chain in depth (``z -> -z``) changes no image point and no joint
  angle: every depth-sign pattern comes with its mirror (``+-+`` and ``-+-``), and both
  are always reported.
* The sign of ``theta_i`` is only defined relative to the orientation of the chain's
  plane, which is unknown: a configuration with angles ``theta`` is also one with
  ``-theta`` (the plane turned over). Both readings are tried; the constraints decide
  (``0 <= theta2`` keeps one), and the reported bounds are over the readings they allow.
  ``theta1``, the first bone's angle in the plane, has no meaning without a model of
  what the chain hangs from (palm, torso): rules that use it are skipped, and listed.

Method: bounded-error set inversion over the lengths
----------------------------------------------------
The lengths are the only unknowns shared by all frames. A box of lengths
``[a_i, c_i]`` is *consistent with a frame* if, for some depth-sign pattern and plane
reading, interval arithmetic over the box and the observation boxes
``p_i ∈ p_obs ± 2 bound`` cannot exclude (1) ``r_i >= |p_i|``, (2) ``|cos| <= 1`` for
``cos theta_i = (p_{i-1}·p_i + z_{i-1} z_i) / (r_{i-1} r_i)``, (3) for three bones, the
coplanarity ``det[v_1, v_2, v_3] = 0`` with ``v_i = (p_i, z_i)``, and (4) every rule
(:mod:`artipose.constraints`). Every test is an outer bound, so a box holding the true
lengths is never dropped. Frames are taken in order; boxes inconsistent with a frame are
dropped and the rest bisected (widest relative side first) down to ``relative_width``
or ``max_boxes``, each new box being checked against every frame so far (SIVIA, Jaulin
& Walter 1993). The union of the boxes after frame ``t`` bounds the lengths given frames
``0..t``; after the last frame it bounds them given all. Per frame the joint angles and
the depth signs are then bounded over the final boxes (the constraints cut the angles),
so that every frame profits from the lengths learned in all of them. A frame without
observations keeps every pattern; its angles are bounded by the constraints alone, or,
with ``angle_change``, by the neighbouring frames (``|Δtheta_i| <= angle_change`` per
frame, propagated forward and backward).

Lengths are bounded from below by what the images show; from above only by
``max_length`` (default: the diagonal of the keypoints' bounding box over the sequence),
by the length rules and, for three bones, by coplanarity: a bone that always points at
the camera may be longer than any image shows, and no method can tell.

Why not the guided ellipsoids of :mod:`artipose.setmember`: on a 3-link chain in space
with free root, their orientation guides ``ω`` are not cut by the observations (each
link's mode ``(ω, θ*_i, r_i)`` leaves ``ω`` free along a curve); measured, they widen by
the full rotation bound every frame (0.2 -> 1.84 rad over 40 frames, even with the
lengths given to ±1 px), the joint-angle bounds reach the constraint ranges, and every
depth flip stays alive. The lengths, the only shared unknowns, can be bounded directly.
"""

from __future__ import annotations

import csv
import itertools
import math
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from tqdm import tqdm

from .constraints import parse_rules
from .intervals import propagate
from .keypoints import Keypoints
from .modelfile import frame_span_problem
from .output import atomic_path, write_json
from .skeletons import Skeleton, constraints_source, get_skeleton, load_constraints

__all__ = [
    "LiftConfig",
    "ChainLift",
    "LiftResult",
    "lift_chain",
    "lift",
    "unknown_chain",
    "depth_patterns",
    "result_json",
    "write_lift",
]


@dataclass(frozen=True)
class LiftConfig:
    """Settings of the lifting.

    Attributes
    ----------
    observation_bound : float
        Max ``|error|`` of each observed image coordinate, px (> 0).
    max_length : float or None
        Upper bound on every bone, px; None: the diagonal of the bounding box of all
        observed keypoints over the sequence (an assumption: no bone is longer than the
        whole object ever looks).
    chain_max_length : tuple of (chain name, px)
        Upper bounds on the bones of single chains, in place of ``max_length`` there
        (a limb's bones are far shorter than the torso's sides).
    relative_width : float
        Boxes are bisected until each side is at most this fraction of its lower end ...
    min_width : float or None
        ... or this many px (default ``observation_bound / 2``), whichever is larger.
    max_boxes : int
        At most this many boxes per chain (beyond, bisection stops: still sound, looser).
    angle_change : float or None
        Max ``|Δtheta_i|`` per frame, rad; used to bound the angles of frames (and chains)
        without observations from their neighbours, and to tighten the others. None: no
        assumption on the motion.
    chunk : int
        Frames evaluated together (memory: about ``max_boxes * chunk * 2^n`` entries).
    """

    observation_bound: float = 3.0
    max_length: float | None = None
    chain_max_length: tuple[tuple[str, float], ...] = ()
    relative_width: float = 0.03
    min_width: float | None = None
    max_boxes: int = 2000
    angle_change: float | None = None
    chunk: int = 32

    def __post_init__(self) -> None:
        if not (math.isfinite(self.observation_bound) and self.observation_bound > 0):
            raise ValueError(f"observation_bound must be > 0, got {self.observation_bound!r}")
        if self.max_length is not None and not (
            math.isfinite(self.max_length) and self.max_length > 0
        ):
            raise ValueError(f"max_length must be > 0, got {self.max_length!r}")
        for name, value in self.chain_max_length:
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"the max length of {name} must be > 0, got {value!r}")
        if not 0 < self.relative_width < 1:
            raise ValueError(f"relative_width must be in (0, 1), got {self.relative_width!r}")
        if self.min_width is not None and not (
            math.isfinite(self.min_width) and self.min_width > 0
        ):
            raise ValueError(f"min_width must be > 0, got {self.min_width!r}")
        if self.max_boxes < 1 or self.chunk < 1:
            raise ValueError("max_boxes and chunk must be positive")
        if self.angle_change is not None and not (
            math.isfinite(self.angle_change) and self.angle_change > 0
        ):
            raise ValueError(f"angle_change must be > 0, got {self.angle_change!r}")


@dataclass(frozen=True)
class ChainLift:
    """What the lifting learned about one chain.

    Attributes
    ----------
    name : str
    joints : tuple of str
        Keypoint names root..end (``n + 1``).
    frames : (T,) int array
        Every frame number from the first to the last.
    observed : (T,) bool array
        Whether the frame observed at least one bone of the chain.
    bones_observed : (T, n) bool array
        Whether the frame observed each bone (both its end points).
    outliers : (T,) bool array
        Observed frames that no lengths were consistent with (skipped; reported like
        frames without observations).
    lengths : (n, 2) array
        Lower and upper bound of each bone length, px, given all frames.
    running : (T, n, 2) array
        The same given frames up to each frame (the first frames only).
    angles : (T, n-1, 2) array
        Bounds of ``theta_2..theta_n`` per frame, rad, in ``[-pi, pi]``.
    depth : (T, n, 2) array
        Bounds of ``|z_i|``, the bone's depth difference, px, per frame.
    hypotheses : tuple of tuple of str
        Per frame the depth-sign patterns still consistent, e.g. ``("++-", "--+")``.
    rules : tuple of str
        The rules applied; ``ignored`` those skipped (they use ``theta1``).
    boxes : int
        Number of length boxes kept at the end.
    """

    name: str
    joints: tuple[str, ...]
    frames: NDArray[np.int64]
    observed: NDArray[np.bool_]
    bones_observed: NDArray[np.bool_]
    outliers: NDArray[np.bool_]
    lengths: NDArray[np.float64]
    running: NDArray[np.float64]
    angles: NDArray[np.float64]
    depth: NDArray[np.float64]
    hypotheses: tuple[tuple[str, ...], ...]
    rules: tuple[str, ...] = ()
    ignored: tuple[str, ...] = ()
    boxes: int = 0

    @property
    def links(self) -> int:
        """Number of bones of the chain."""
        return len(self.joints) - 1

    def contains_lengths(self, r: ArrayLike, tol: float = 1e-9) -> bool:
        """Whether the true lengths ``r`` (n,) lie within the bounds."""
        r = np.asarray(r, dtype=float)
        return bool(np.all(self.lengths[:, 0] - tol <= r) and np.all(r <= self.lengths[:, 1] + tol))

    def contains_angles(self, theta: ArrayLike, tol: float = 1e-9) -> NDArray[np.bool_]:
        """Per frame, whether ``theta_2..theta_n`` (T, n-1) lie within the bounds."""
        th = np.asarray(theta, dtype=float).reshape(len(self.frames), -1)
        inside = (self.angles[..., 0] - tol <= th) & (th <= self.angles[..., 1] + tol)
        return np.all(inside, axis=-1)


@dataclass(frozen=True)
class LiftResult:
    """The lifting of every chain of a skeleton (``max_length``: the bound used, px)."""

    skeleton: str
    layout: str
    frames: NDArray[np.int64]
    chains: tuple[ChainLift, ...]
    config: LiftConfig
    source: str = ""
    format: str = ""
    tables: Mapping[str, Sequence[str]] = field(default_factory=dict)
    max_length: float = math.nan  # the upper bound used for every bone, px
    # what was read from the keypoint file (Keypoints.selection) and the constraints file
    selection: Mapping[str, Any] = field(default_factory=dict)
    constraints: str = ""

    def chain(self, name: str) -> ChainLift:
        """The chain called ``name``; KeyError listing the chains otherwise."""
        for c in self.chains:
            if c.name == name:
                return c
        raise KeyError(f"no chain {name!r}; known: {', '.join(c.name for c in self.chains)}")


# ------------------------------------------------------------------------------ intervals


def _imul(al, ah, bl, bh):
    """Interval product ``[al, ah] * [bl, bh]`` (elementwise)."""
    p1, p2, p3, p4 = al * bl, al * bh, ah * bl, ah * bh
    return np.minimum(np.minimum(p1, p2), np.minimum(p3, p4)), np.maximum(
        np.maximum(p1, p2), np.maximum(p3, p4)
    )


def _isq(lo, hi):
    """Interval square."""
    straddle = (lo <= 0) & (hi >= 0)
    return np.where(straddle, 0.0, np.minimum(lo * lo, hi * hi)), np.maximum(lo * lo, hi * hi)


def _pairs(n: int) -> list[tuple[int, int]]:
    return [(i, j) for i in range(n) for j in range(i + 1, n)]


def depth_patterns(n: int) -> NDArray[np.int64]:
    """The ``2^(n-1)`` depth-sign patterns with a ``+`` first bone, ``(S, n)`` of ±1.

    The others are their mirrors (every sign flipped), which no image can tell apart.
    """
    return np.array([(1, *s) for s in itertools.product((1, -1), repeat=n - 1)], dtype=np.int64)


def _pattern_text(s: Sequence[int]) -> str:
    return "".join("+" if v > 0 else "-" for v in s)


@dataclass(frozen=True)
class _Bones:
    """Interval data of the bones of one chain in every frame (T frames, n bones).

    ``plo, phi`` (T, n, 2): the image vectors ``p_i`` within ``±2 bound`` (an unobserved
    bone: ``±max_length``); ``sq`` (T, n) bounds of ``|p_i|²``; ``dot``/``cross`` (T, P)
    bounds of ``p_i·p_j`` and ``p_i × p_j`` for the pairs ``_pairs(n)``.
    """

    plo: NDArray[np.float64]
    phi: NDArray[np.float64]
    sq_lo: NDArray[np.float64]
    sq_hi: NDArray[np.float64]
    dot_lo: NDArray[np.float64]
    dot_hi: NDArray[np.float64]
    cross_lo: NDArray[np.float64]
    cross_hi: NDArray[np.float64]
    observed: NDArray[np.bool_]  # (T, n)


def _bones(points: NDArray[np.float64], bound: float, rmax: float) -> _Bones:
    p = points[:, 1:] - points[:, :-1]  # (T, n, 2)
    known = np.all(np.isfinite(p), axis=-1)
    plo = np.where(known[..., None], p - 2 * bound, -rmax)
    phi = np.where(known[..., None], p + 2 * bound, rmax)
    sq_lo, sq_hi = _isq(plo, phi)
    n = p.shape[1]
    dl, dh, cl, ch = [], [], [], []
    for i, j in _pairs(n):
        lo, hi = _imul(plo[:, i], phi[:, i], plo[:, j], phi[:, j])
        dl.append(lo.sum(-1))
        dh.append(hi.sum(-1))
        a = _imul(plo[:, i, 0], phi[:, i, 0], plo[:, j, 1], phi[:, j, 1])
        b = _imul(plo[:, i, 1], phi[:, i, 1], plo[:, j, 0], phi[:, j, 0])
        cl.append(a[0] - b[1])
        ch.append(a[1] - b[0])
    empty = np.zeros((p.shape[0], 0))

    def stack(v):
        return np.stack(v, axis=-1) if v else empty

    return _Bones(
        plo,
        phi,
        sq_lo.sum(-1),
        sq_hi.sum(-1),
        stack(dl),
        stack(dh),
        stack(cl),
        stack(ch),
        known,
    )


@dataclass(frozen=True)
class _Rules:
    """Rule rows over ``(theta_2..theta_n, r_1..r_n)``, split by sign for interval minima."""

    a: NDArray[np.float64]  # (K, m)
    b: NDArray[np.float64]  # (K,)
    pos: NDArray[np.float64]
    neg: NDArray[np.float64]
    used: tuple[str, ...]
    ignored: tuple[str, ...]


def _rules(texts: Sequence[str], n: int) -> _Rules:
    names = [f"theta{i}" for i in range(1, n + 1)] + [f"r{i}" for i in range(1, n + 1)]
    used, ignored, rows, bs = [], [], [], []
    for text in texts:
        c = parse_rules([text], names)
        if np.any(c.phi[:, 0] != 0):
            ignored.append(text)
            continue
        used.append(text)
        rows.append(c.phi[:, 1:])
        bs.append(c.b)
    a = np.vstack(rows) if rows else np.zeros((0, 2 * n - 1))
    b = np.concatenate(bs) if bs else np.zeros(0)
    return _Rules(a, b, np.maximum(a, 0), np.minimum(a, 0), tuple(used), tuple(ignored))


@dataclass(frozen=True)
class _Eval:
    """One evaluation of ``B`` length boxes on ``t`` frames, ``S`` patterns, 2 readings."""

    feasible: NDArray[np.bool_]  # (B, t, S, 2)
    theta_lo: NDArray[np.float64] | None = None  # (B, t, S, 2, n-1)
    theta_hi: NDArray[np.float64] | None = None
    z_lo: NDArray[np.float64] | None = None  # (B, t, n)
    z_hi: NDArray[np.float64] | None = None


def _evaluate(
    bones: _Bones,
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
    idx: NDArray[np.intp],
    rules: _Rules,
    *,
    detail: bool = False,
) -> _Eval:
    """Consistency of the length boxes ``[lo, hi]`` (B, n) with the frames ``idx`` (t,).

    All tests are interval outer bounds (see the module docstring); a box holding the true
    lengths passes, with the true pattern (or its mirror) and the true plane reading.
    """
    n = lo.shape[1]
    B, t = lo.shape[0], len(idx)
    a = lo[:, None, :]  # (B, 1, n)
    c = hi[:, None, :]
    sq_lo, sq_hi = bones.sq_lo[idx], bones.sq_hi[idx]  # (t, n)
    ok = np.all(c * c >= sq_lo, axis=-1)  # r_i >= |p_i| possible
    z_lo = np.sqrt(np.maximum(a * a - sq_hi, 0.0))  # (B, t, n): bounds of |z_i|
    z_hi = np.sqrt(np.maximum(c * c - sq_lo, 0.0))
    pairs = _pairs(n)
    pats = depth_patterns(n)
    S = len(pats)
    feasible = np.zeros((B, t, S, 2), dtype=bool)
    m = n - 1
    th_lo = np.zeros((B, t, S, 2, m)) if detail else None
    th_hi = np.zeros((B, t, S, 2, m)) if detail else None
    r_min = a @ rules.pos[:, m:].T + c @ rules.neg[:, m:].T  # (B, 1, K): lengths' share
    # the unit vectors b_i = (p_i, z_i) / r_i: their depth share w_i = |z_i| / r_i
    w_lo = np.sqrt(np.maximum(1.0 - sq_hi / (a * a), 0.0))
    w_hi = np.sqrt(np.maximum(1.0 - sq_lo / (c * c), 0.0))
    # the image share of b_i·b_j: (p_i·p_j) / (r_i r_j)
    image = {}
    for q, (i, j) in enumerate(pairs):
        dl, dh = bones.dot_lo[idx, q], bones.dot_hi[idx, q]
        rl, rh = a[..., i] * a[..., j], c[..., i] * c[..., j]
        image[i, j] = (np.minimum(dl / rl, dl / rh), np.maximum(dh / rl, dh / rh))
    for k, s in enumerate(pats):
        f = ok.copy()
        cos = {}  # b_i·b_j = (p_i·p_j) / (r_i r_j) + s_i s_j w_i w_j, within [-1, 1]
        for i, j in pairs:
            wl, wh = w_lo[..., i] * w_lo[..., j], w_hi[..., i] * w_hi[..., j]
            if s[i] * s[j] < 0:
                wl, wh = -wh, -wl
            cl, ch = image[i, j][0] + wl, image[i, j][1] + wh
            f &= (cl <= 1.0) & (ch >= -1.0)
            cos[i, j] = (np.clip(cl, -1.0, 1.0), np.clip(ch, -1.0, 1.0))
        alpha_lo = [np.arccos(cos[i, i + 1][1]) for i in range(m)]  # angle between bones
        alpha_hi = [np.arccos(cos[i, i + 1][0]) for i in range(m)]
        if m == 0:
            theta_lo = theta_hi = np.zeros((B, t, 0))
        else:
            theta_lo, theta_hi = [alpha_lo[0]], [alpha_hi[0]]
            if n == 3:
                f &= _coplanar(bones, idx, z_lo, z_hi, s)
                # sign of theta3 relative to theta2: (b1 x b2)·(b2 x b3)
                #   = (b1·b2)(b2·b3) - (b1·b3)
                m1 = _imul(*cos[0, 1], *cos[1, 2])
                t_lo, t_hi = m1[0] - cos[0, 2][1], m1[1] - cos[0, 2][0]
                theta_lo.append(np.where(t_lo > 0, alpha_lo[1], -alpha_hi[1]))
                theta_hi.append(np.where(t_hi < 0, -alpha_lo[1], alpha_hi[1]))
            theta_lo, theta_hi = np.stack(theta_lo, -1), np.stack(theta_hi, -1)
        for reading in range(2):  # the plane as it is, or turned over (theta -> -theta)
            if reading == 0:
                l, h = theta_lo, theta_hi
            else:
                l, h = -theta_hi, -theta_lo
            mins = l @ rules.pos[:, :m].T + h @ rules.neg[:, :m].T + r_min  # (B, t, K)
            feasible[:, :, k, reading] = f & np.all(mins <= rules.b + 1e-9, axis=-1)
            if detail:
                th_lo[:, :, k, reading] = l
                th_hi[:, :, k, reading] = h
    if m == 0:
        feasible[..., 1] = False  # a single bone has no angle: one reading is enough
    if detail:
        return _Eval(feasible, th_lo, th_hi, z_lo, z_hi)
    return _Eval(feasible)


def _coplanar(bones: _Bones, idx, z_lo, z_hi, s) -> NDArray[np.bool_]:
    """Whether ``det[v1, v2, v3] = z1 (p2×p3) - z2 (p1×p3) + z3 (p1×p2)`` can vanish."""

    def z(i):
        return (z_lo[..., i], z_hi[..., i]) if s[i] > 0 else (-z_hi[..., i], -z_lo[..., i])

    # pairs of 3 bones: (0,1), (0,2), (1,2)
    c12 = (bones.cross_lo[idx, 0], bones.cross_hi[idx, 0])
    c13 = (bones.cross_lo[idx, 1], bones.cross_hi[idx, 1])
    c23 = (bones.cross_lo[idx, 2], bones.cross_hi[idx, 2])
    t1, t2, t3 = _imul(*z(0), *c23), _imul(*z(1), *c13), _imul(*z(2), *c12)
    return (t1[0] - t2[1] + t3[0] <= 0.0) & (t1[1] - t2[0] + t3[1] >= 0.0)


def _consistent(
    bones: _Bones, lo, hi, frames: NDArray[np.intp], rules: _Rules, chunk: int
) -> NDArray[np.bool_]:
    """(B,) whether each box is consistent with every frame of ``frames`` (early exit)."""
    keep = np.ones(lo.shape[0], dtype=bool)
    for start in range(0, len(frames), chunk):
        alive = np.flatnonzero(keep)
        if alive.size == 0:
            break
        ev = _evaluate(bones, lo[alive], hi[alive], frames[start : start + chunk], rules)
        keep[alive[~np.all(np.any(ev.feasible, axis=(2, 3)), axis=1)]] = False
    return keep


def _bisect(lo, hi, config: LiftConfig, floor: float, budget: int):
    """Split the boxes wider than the target along their relatively widest side.

    Returns ``(kept_lo, kept_hi, new_lo, new_hi)``: the boxes left as they are and the
    halves of the split ones (at most ``budget`` boxes are split).
    """
    target = np.maximum(floor, config.relative_width * lo)
    excess = (hi - lo) / target
    wide = np.flatnonzero(np.max(excess, axis=1) > 1.0)
    if wide.size > budget:
        wide = wide[np.argsort(-np.max(excess[wide], axis=1), kind="stable")[:budget]]
    if wide.size == 0:
        return lo, hi, lo[:0], hi[:0]
    rest = np.ones(lo.shape[0], dtype=bool)
    rest[wide] = False
    axis = np.argmax(excess[wide], axis=1)
    rows = np.arange(wide.size)
    mid = 0.5 * (lo[wide, axis] + hi[wide, axis])
    lo1, hi1 = lo[wide].copy(), hi[wide].copy()
    hi1[rows, axis] = mid
    lo2, hi2 = lo[wide].copy(), hi[wide].copy()
    lo2[rows, axis] = mid
    return lo[rest], hi[rest], np.vstack([lo1, lo2]), np.vstack([hi1, hi2])


def _refine(bones, lo, hi, seen: NDArray[np.intp], rules, config, floor):
    """Bisect and re-check against the frames ``seen`` until narrow or at ``max_boxes``."""
    while lo.shape[0] < config.max_boxes:
        budget = config.max_boxes - lo.shape[0]
        keep_lo, keep_hi, new_lo, new_hi = _bisect(lo, hi, config, floor, budget)
        if new_lo.shape[0] == 0:
            break
        ok = _consistent(bones, new_lo, new_hi, seen, rules, config.chunk)
        lo = np.vstack([keep_lo, new_lo[ok]])
        hi = np.vstack([keep_hi, new_hi[ok]])
        if lo.shape[0] == 0:
            break
    return lo, hi


def _contract_lengths(lo, hi, rules: _Rules, m: int):
    """Cut a length box by the rules that use lengths only."""
    only_r = np.all(rules.a[:, :m] == 0, axis=1)
    if not only_r.any():
        return lo, hi
    box = propagate(lo, hi, rules.a[only_r, m:], rules.b[only_r])
    return box.lower, box.upper


def lift_chain(
    points: ArrayLike,
    rules: Sequence[str] = (),
    *,
    frames: ArrayLike | None = None,
    config: LiftConfig | None = None,
    joints: Sequence[str] | None = None,
    name: str = "chain",
    max_length: float | ArrayLike | None = None,
    progress: bool = False,
    on_frame: Callable[[], object] | None = None,
) -> ChainLift:
    """Bound the bone lengths, joint angles and depth signs of one chain over a sequence.

    Parameters
    ----------
    points : (T, n+1, 2) array
        Image points of the joints root..end per frame, px; NaN where unobserved.
        ``n`` is 1, 2 or 3.
    rules : sequence of str
        Constraints over ``theta1..theta_n, r1..r_n`` (rules using ``theta1`` are skipped).
    frames : (T,) int array, optional
        Strictly increasing frame numbers; the gaps are output as frames without
        observations. Default ``0..T-1``.
    config : LiftConfig
    joints : names of the joints (default ``j0..jn``); ``name`` the chain's name.
    max_length : float or (n,) array, optional
        Upper bound of each bone, px; overrides ``config.max_length`` (this function
        lifts one chain: ``config.chain_max_length`` is :func:`lift`'s to apply).
    progress : show a progress bar over the frames; ``on_frame`` is called after each
        frame (an outer progress bar's update).

    A frame that no box of lengths is consistent with (an error beyond the bound) is
    treated as an outlier, as :func:`artipose.setmember.step` does (thesis sec. 5.6,
    rule 3): it prunes nothing and is reported like a frame without observations
    (``ChainLift.outliers``). Raises ValueError if the constraints and ``max_length``
    leave no lengths at all, or if every observed frame is an outlier (then the
    assumptions, not the frames, are wrong).
    """
    config = config or LiftConfig()
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 3 or pts.shape[1] < 2 or pts.shape[2] != 2 or pts.shape[0] < 1:
        raise ValueError(f"points must have shape (T, n+1, 2) with n >= 1, got {pts.shape}")
    n = pts.shape[1] - 1
    if n > 3:
        raise ValueError(f"chains of at most 3 bones are supported, got {n}")
    rows = np.arange(pts.shape[0]) if frames is None else np.asarray(frames, dtype=np.int64)
    if rows.shape != (pts.shape[0],) or np.any(np.diff(rows) <= 0):
        raise ValueError("frames must be strictly increasing, one per row of points")
    span = frame_span_problem(rows, "rows of points", per_row=100, extra=10_000)
    if span is not None:
        raise ValueError(span)
    full = np.arange(rows[0], rows[-1] + 1, dtype=np.int64)
    grid = np.full((full.size, n + 1, 2), np.nan)
    grid[rows - rows[0]] = pts
    bound = config.observation_bound
    limit = max_length if max_length is not None else config.max_length
    visible = np.isfinite(pts).all(axis=-1)
    if limit is None and not (visible[:, 1:] & visible[:, :-1]).any():
        raise ValueError(
            f"{name}: no bone observed (both its ends in one frame) and no max_length: "
            "nothing bounds the lengths"
        )
    upper = np.broadcast_to(
        np.asarray(_extent(grid) if limit is None else limit, dtype=float), (n,)
    ).copy()
    if not np.all(np.isfinite(upper) & (upper > 0)):
        raise ValueError(f"max_length must be positive, got {limit!r}")
    r = _rules(rules, n)
    bones = _bones(grid, bound, float(upper.max()))
    floor = config.min_width if config.min_width is not None else 0.5 * bound
    T = full.size

    # the initial box: at most the upper bound, and obeying the length rules
    lo = np.minimum(np.full(n, floor), 1e-3 * upper)
    lo, hi = _contract_lengths(lo, upper, r, n - 1)
    if np.any(lo > hi):
        raise ValueError(f"{name}: the length rules leave no lengths below max_length")
    lo, hi = lo[None, :], hi[None, :]
    running = np.full((T, n, 2), np.nan)
    seen_bones = bones.observed.copy()
    observed = np.any(seen_bones, axis=1)
    outliers = np.zeros(T, dtype=bool)
    seen: list[int] = []
    for t in tqdm(range(T), disable=not progress, desc=name, unit="frame", leave=False):
        if observed[t]:
            # r_i >= |p_i| (a contraction), then the consistency test
            nlo = np.maximum(lo, np.sqrt(bones.sq_lo[t])[None, :])
            good = np.all(nlo <= hi, axis=1)
            good[good] = _consistent(bones, nlo[good], hi[good], np.array([t]), r, config.chunk)
            kept = None
            if good.any():
                # boxes that each fit every frame alone may have no part that fits them
                # all together: then the frame is an outlier too
                kept = _refine(bones, nlo[good], hi[good], np.array([*seen, t]), r, config, floor)
            if kept is not None and kept[0].shape[0]:
                seen.append(t)
                lo, hi = kept
            else:
                outliers[t] = True  # nothing consistent: keep the boxes, skip the frame
        running[t, :, 0] = lo.min(axis=0)
        running[t, :, 1] = hi.max(axis=0)
        if on_frame is not None:
            on_frame()
    # every box left is consistent with every frame: each was checked against the frames
    # before it was made and against each frame that came after
    if outliers.any() and not seen:
        raise ValueError(
            f"{name}: no lengths are consistent with any frame (is the observation bound "
            f"of {bound:g} px too small, a bone longer than max_length {upper.max():g} px, "
            "or are the constraints wrong?)"
        )
    if outliers.any():  # outliers are reported as frames without observations
        grid[outliers] = np.nan
        bones = _bones(grid, bound, float(upper.max()))
    angles, depth, hyps = _per_frame(bones, lo, hi, r, config, observed & ~outliers)
    return ChainLift(
        name=name,
        joints=tuple(joints) if joints is not None else tuple(f"j{k}" for k in range(n + 1)),
        frames=full,
        observed=observed,
        bones_observed=seen_bones,
        outliers=outliers,
        lengths=np.stack([lo.min(axis=0), hi.max(axis=0)], axis=-1),
        running=running,
        angles=angles,
        depth=depth,
        hypotheses=hyps,
        rules=r.used,
        ignored=r.ignored,
        boxes=int(lo.shape[0]),
    )


def _extent(points: NDArray[np.float64]) -> float:
    """Diagonal of the bounding box of the finite points, px (at least 1)."""
    finite = points[np.all(np.isfinite(points), axis=-1)]
    if finite.size == 0:
        return 1.0
    return max(1.0, float(np.linalg.norm(finite.max(axis=0) - finite.min(axis=0))))


def _per_frame(bones, lo, hi, rules: _Rules, config: LiftConfig, observed):
    """Angle bounds, depth bounds and patterns per frame over the final boxes."""
    n = lo.shape[1]
    m = n - 1
    T = bones.plo.shape[0]
    pats = depth_patterns(n)
    angles = np.empty((T, m, 2))
    angles[..., 0], angles[..., 1] = -math.pi, math.pi
    depth = np.empty((T, n, 2))
    hyps: list[tuple[str, ...]] = []
    r_hi = hi.max(axis=0)
    all_patterns = tuple(_pattern_text(q) for s in pats for q in (s, -s))
    for start in range(0, T, config.chunk):
        idx = np.arange(start, min(T, start + config.chunk))
        ev = _evaluate(bones, lo, hi, idx, rules, detail=True)
        for j, t in enumerate(idx):
            feas = ev.feasible[:, j]  # (B, S, 2)
            box = np.any(feas, axis=(1, 2))
            depth[t, :, 0] = ev.z_lo[box, j].min(axis=0) if box.any() else 0.0
            depth[t, :, 1] = ev.z_hi[box, j].max(axis=0) if box.any() else r_hi
            alive = [k for k in range(len(pats)) if feas[:, k].any()]
            hyps.append(
                tuple(_pattern_text(q) for k in alive for q in (pats[k], -pats[k]))
                if observed[t]
                else all_patterns
            )
            if m == 0:
                continue
            th_lo, th_hi = np.full(m, np.inf), np.full(m, -np.inf)
            for k in range(len(pats)):
                for reading in range(2):
                    sel = feas[:, k, reading]
                    if not sel.any():
                        continue
                    # hull over the boxes of this pattern and reading, cut by the rules
                    zl = np.concatenate(
                        [ev.theta_lo[sel, j, k, reading].min(axis=0), lo[sel].min(0)]
                    )
                    zh = np.concatenate(
                        [ev.theta_hi[sel, j, k, reading].max(axis=0), hi[sel].max(0)]
                    )
                    zl[:m] = np.maximum(zl[:m], -math.pi)
                    zh[:m] = np.minimum(zh[:m], math.pi)
                    cut = propagate(zl, zh, rules.a, rules.b)
                    if cut.empty:
                        continue
                    th_lo = np.minimum(th_lo, cut.lower[:m])
                    th_hi = np.maximum(th_hi, cut.upper[:m])
            if np.all(np.isfinite(th_lo)):
                angles[t, :, 0], angles[t, :, 1] = th_lo, th_hi
    if config.angle_change is not None and m:
        angles = _propagate_motion(angles, config.angle_change)
    return angles, depth, tuple(hyps)


def _propagate_motion(angles: NDArray[np.float64], delta: float) -> NDArray[np.float64]:
    """Intersect each frame's bounds with its neighbours' widened by ``delta`` per frame."""
    out = angles.copy()
    for t in range(1, out.shape[0]):  # forward
        out[t, :, 0] = np.maximum(out[t, :, 0], out[t - 1, :, 0] - delta)
        out[t, :, 1] = np.minimum(out[t, :, 1], out[t - 1, :, 1] + delta)
    for t in range(out.shape[0] - 2, -1, -1):  # backward
        out[t, :, 0] = np.maximum(out[t, :, 0], out[t + 1, :, 0] - delta)
        out[t, :, 1] = np.minimum(out[t, :, 1], out[t + 1, :, 1] + delta)
    return out


# ------------------------------------------------------------------------------ skeletons


def unknown_chain(skeleton: Skeleton, name: str) -> str | None:
    """Why ``name`` is no chain of ``skeleton`` (naming its chains), or None if it is one."""
    names = [c.name for c in skeleton.chains]
    if name in names:
        return None
    return f"no chain {name!r} in the {skeleton.name} skeleton (its chains: {', '.join(names)})"


def lift(
    keypoints: Keypoints,
    skeleton: str | Skeleton,
    rules: Mapping[str, Sequence[str]] | None = None,
    *,
    config: LiftConfig | None = None,
    progress: bool = False,
) -> LiftResult:
    """Lift every chain of a skeleton from its keypoints.

    Parameters
    ----------
    keypoints : Keypoints
        From :func:`artipose.keypoints.read_keypoints`; ``K`` must match one of the
        skeleton's layouts (else ValueError, one line, saying what was found and needed).
    skeleton : ``"hand"``, ``"body"`` or a :class:`~artipose.skeletons.Skeleton`.
    rules : ``{table: [rule, ...]}``, default the skeleton's packaged constraints
        (:func:`artipose.skeletons.load_constraints`).
    config : LiftConfig
        ``max_length`` None: the diagonal of the bounding box of all keypoints of the
        sequence, the same for every bone.
    """
    config = config or LiftConfig()
    sk = get_skeleton(skeleton) if isinstance(skeleton, str) else skeleton
    layout = sk.layout_for(keypoints.count)
    problem = frame_span_problem(keypoints.frames)
    if problem:
        hint = {
            "coco": " (COCO image ids?)",
            "coco-wholebody": " (COCO image ids?)",
            "openpose": " (numbers in the file names, or the frames' own, that are not frame "
            "numbers?)",
            "mmpose": " (frame_id values, or numbers in the file names, that are not frame "
            "numbers?)",
            "mediapipe": " (the frames' numbers, or numbers in the file names, that are not "
            "frame numbers?)",
        }.get(keypoints.format, "")
        raise ValueError(f"{problem}{hint}")
    tables = load_constraints(sk) if rules is None else {k: list(v) for k, v in rules.items()}
    missing = [c.table for c in sk.chains if c.table not in tables]
    if missing:
        raise ValueError(f"no rules for the table(s) {', '.join(dict.fromkeys(missing))}")
    if not np.isfinite(keypoints.points).all(axis=-1).any():
        raise ValueError("no keypoint is observed in any frame (all missing or NaN)")
    limit = config.max_length if config.max_length is not None else _extent(keypoints.points)
    per_chain = dict(config.chain_max_length)
    for name in per_chain:
        problem = unknown_chain(sk, name)
        if problem:
            raise ValueError(problem)
    chains = []
    span = int(keypoints.frames[-1] - keypoints.frames[0] + 1)
    # one bar over every chain's frames: nested bars move the cursor
    with tqdm(total=span * len(sk.chains), disable=not progress, desc="lift", unit="frame") as bar:
        for chain in sk.chains:
            bar.set_postfix_str(chain.name, refresh=False)
            pts = keypoints.points[:, list(sk.indices(layout, chain))]
            chains.append(
                lift_chain(
                    pts,
                    tables[chain.table],
                    frames=keypoints.frames,
                    config=config,
                    joints=chain.joints,
                    name=chain.name,
                    max_length=per_chain.get(chain.name, limit),
                    on_frame=bar.update,
                )
            )
    return LiftResult(
        skeleton=sk.name,
        layout=layout,
        frames=chains[0].frames,
        chains=tuple(chains),
        config=config,
        source=keypoints.path,
        format=keypoints.format,
        tables=tables,
        max_length=float(limit),
        selection=keypoints.selection(),
        constraints="" if rules is not None else constraints_source(sk),
    )


# ------------------------------------------------------------------------------ output

CONVENTIONS = {
    "camera": "orthographic: image point (u, v) = (X, Y); depth Z away from the camera",
    "lengths": "px (image units; the object's scale is whatever the camera makes it)",
    "angles": "rad in [-pi, pi]; theta_i is the flexion at joint i of the chain (from its "
    "root), its sign relative to the chain's plane as the constraints fix it",
    "depth": "per frame and bone, bounds of |z|: how far (px) its end lies from its start "
    "along the viewing direction, whichever way (the sign is in the hypotheses)",
    "hypotheses": "one character per bone: '+' its end is farther from the camera than its "
    "start, '-' nearer; every pattern comes with its mirror (orthographic camera)",
}


def _bone_names(c: ChainLift) -> list[str]:
    return [f"r{i}" for i in range(1, c.links + 1)]


def _angle_names(c: ChainLift) -> list[str]:
    return [f"theta{i}" for i in range(2, c.links + 1)]


def _pairs_of(values: NDArray[np.float64]) -> list[list[float]]:
    return [[float(lo), float(hi)] for lo, hi in values]


def result_json(result: LiftResult) -> dict:
    """A JSON-ready dict of the result (see ``write_lift``)."""
    cfg = result.config
    chains = []
    for c in result.chains:
        frames = []
        for t, f in enumerate(c.frames):
            frames.append(
                {
                    "frame": int(f),
                    "observed": bool(c.observed[t]),
                    "bones_observed": [bool(v) for v in c.bones_observed[t]],
                    "outlier": bool(c.outliers[t]),
                    "angles": dict(zip(_angle_names(c), _pairs_of(c.angles[t]), strict=True)),
                    "depth": dict(zip(_bone_names(c), _pairs_of(c.depth[t]), strict=True)),
                    "hypotheses": list(c.hypotheses[t]),
                    "lengths_so_far": dict(
                        zip(_bone_names(c), _pairs_of(c.running[t]), strict=True)
                    ),
                }
            )
        chains.append(
            {
                "name": c.name,
                "joints": list(c.joints),
                "bones": [
                    {
                        "name": name,
                        "from": c.joints[i],
                        "to": c.joints[i + 1],
                        "lower": float(c.lengths[i, 0]),
                        "upper": float(c.lengths[i, 1]),
                    }
                    for i, name in enumerate(_bone_names(c))
                ],
                "rules": list(c.rules),
                "ignored_rules": list(c.ignored),
                "boxes": c.boxes,
                "frames": frames,
            }
        )
    return {
        "method": "interval set inversion over the bone lengths (artipose.lift)",
        "keypoints": result.source,
        "format": result.format,
        "selection": dict(result.selection),
        "constraints": result.constraints,
        "skeleton": result.skeleton,
        "layout": result.layout,
        "conventions": CONVENTIONS,
        "config": {
            "observation_bound": cfg.observation_bound,
            "max_length": result.max_length,
            "max_length_from": "given" if cfg.max_length is not None else "bounding box",
            "chain_max_length": dict(cfg.chain_max_length),
            "relative_width": cfg.relative_width,
            "max_boxes": cfg.max_boxes,
            "angle_change": cfg.angle_change,
        },
        "frames": [int(f) for f in result.frames],
        "chains": chains,
    }


def _write_csv(path: Path, header: Sequence[str], rows: Sequence[Sequence[object]]) -> None:
    with atomic_path(path) as tmp:
        with open(tmp, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(header)
            w.writerows(rows)


def _num(v: float) -> str:
    return f"{v:.6g}"


#: Every file :func:`write_lift` may write.
LIFT_OUTPUTS = (
    "lift.json",
    "lengths.csv",
    "angles.csv",
    "hypotheses.csv",
    "lengths.png",
    "angles.png",
)


def write_lift(
    result: LiftResult, out: str | os.PathLike[str], *, figures: bool = True
) -> list[str]:
    """Write the result into the folder ``out``; returns the file names written.

    * ``lift.json``: everything (:func:`result_json`);
    * ``lengths.csv``: ``chain,bone,from,to,lower_px,upper_px``;
    * ``angles.csv``: ``frame,chain,observed,angle,joint,lower_rad,upper_rad``
      (``observed`` 1 where the frame saw both bones of the angle and was no outlier;
      elsewhere the bounds come from the lengths, the rules and ``--angle-change``);
    * ``hypotheses.csv``: ``frame,chain,observed,count,patterns`` (space-separated);
    * ``lengths.png`` (the length bounds given the frames so far) and ``angles.png``.

    Every file is written to a temporary name and renamed.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "lift.json", result_json(result))
    written = ["lift.json"]
    rows = [
        [c.name, f"r{i + 1}", c.joints[i], c.joints[i + 1], _num(lo), _num(hi)]
        for c in result.chains
        for i, (lo, hi) in enumerate(c.lengths)
    ]
    header = ["chain", "bone", "from", "to", "lower_px", "upper_px"]
    _write_csv(out / "lengths.csv", header, rows)
    rows = [
        [
            int(f),
            c.name,
            int(c.bones_observed[t, i] and c.bones_observed[t, i + 1] and not c.outliers[t]),
            f"theta{i + 2}",
            c.joints[i + 1],
            _num(lo),
            _num(hi),
        ]
        for c in result.chains
        for t, f in enumerate(c.frames)
        for i, (lo, hi) in enumerate(c.angles[t])
    ]
    header = ["frame", "chain", "observed", "angle", "joint", "lower_rad", "upper_rad"]
    _write_csv(out / "angles.csv", header, rows)
    rows = [
        [int(f), c.name, int(c.observed[t] and not c.outliers[t]), len(h), " ".join(h)]
        for c in result.chains
        for t, (f, h) in enumerate(zip(c.frames, c.hypotheses, strict=True))
    ]
    _write_csv(out / "hypotheses.csv", ["frame", "chain", "observed", "count", "patterns"], rows)
    written += ["lengths.csv", "angles.csv", "hypotheses.csv"]
    if figures:
        written += _figures(result, out)
    return written


def _figures(result: LiftResult, out: Path) -> list[str]:
    from . import viz

    frames = result.frames
    names, lo, hi, hidden = [], [], [], []
    for c in result.chains:
        for i in range(c.links):
            names.append(f"{c.name} r{i + 1} [px]")
            lo.append(c.running[:, i, 0])
            hi.append(c.running[:, i, 1])
            hidden.append(~c.bones_observed[:, i] | c.outliers)
    viz.plot_ranges(
        out / "lengths.png",
        frames,
        names,
        np.stack(lo, axis=1),
        np.stack(hi, axis=1),
        title=f"bone lengths given the frames so far: {Path(result.source).name}",
        unobserved=np.stack(hidden, axis=1),
        log_y=True,  # the upper bounds are often the assumed max length, far above
        lower_line=True,
        columns=max(c.links for c in result.chains),  # a chain's bones on one row
    )
    written = ["lengths.png"]
    names, lo, hi, hidden = [], [], [], []
    for c in result.chains:
        for i in range(c.links - 1):
            names.append(f"{c.name} theta{i + 2} [rad]")
            lo.append(c.angles[:, i, 0])
            hi.append(c.angles[:, i, 1])
            hidden.append(~(c.bones_observed[:, i] & c.bones_observed[:, i + 1]) | c.outliers)
    if names:
        viz.plot_ranges(
            out / "angles.png",
            frames,
            names,
            np.stack(lo, axis=1),
            np.stack(hi, axis=1),
            title=f"joint angles: {Path(result.source).name}",
            unobserved=np.stack(hidden, axis=1),
            columns=max(c.links for c in result.chains) - 1,
        )
        written.append("angles.png")
    return written
