"""A point estimate of each finger's angles from stage 2's observations: a small robust
least-squares fit per finger and frame (all solved at once), then a temporal smoother.

Stage 1 (:mod:`artipose.rough`) searches fingers 2-5 with their three flexion joints at
one shared angle on a quantised grid. Stage 2 (:mod:`artipose.handrefine`) has, per
finger and frame, the image point of the joint that the matched protrusion ends at and
the protrusion's central axis near that end (a line), and the finger's frame from stage
1's palm orientation. This module fits, per finger and frame, the parameters

    x = (θ1, θ2, θ3, α, δ_u, δ_v)

(flexions ``mcp_flex, pip, dip``, thumb ``cmc_flex, mcp, ip``, and the abduction ``α``,
rad; ``δ`` px a shift of stage 1's base joint) of the planar finger chain of
:func:`artipose.hand.finger_planes`. In image coordinates (px; orthographic projection)
its joints are ::

    J_0 = b + δ,   J_i = J_0 + Σ_{j<=i} r_j (cos Θ_j c_0(α) + sin Θ_j c_1),
    Θ_j = θ1 + ... + θj,   c_0(α) = sin α F_lat + cos α F_long,   c_1 = F_flex,

with ``b`` (2,) stage 1's image point of the base joint, ``F`` (2, 3) the image rows of
the finger's frame ``(lat, long, flex)`` at zero abduction (the abduction turns the long
axis about the flex axis, as :func:`artipose.hand.finger_planes` does) and ``r`` (3,) the
phalanx lengths (px). The residuals (:func:`fit_residuals`), each divided by its scale of
:class:`FitConfig`:

* ``J_m - e`` (2): the observed joint ``m`` (1..3) at the protrusion's end ``e`` (px), in
  the axis' frame: across the axis with the tip scale, along it widened by the lengths'
  error (a phalanx of stage 1's hand is up to 15-25 % off, which a fit on the lengths it
  assumes would otherwise read as a flexion);
* ``n·J_{m-1} + c`` and ``n·J_m + c`` (2): both ends of the link ending at ``m`` on the
  axis line ``n·q + c = 0`` (unit ``n``, px);
* ``θ3 - κ θ2`` (1): the DIP-PIP coupling of the hand constraints (fingers 2-5) as a soft
  prior (``κ = 2/3``);
* ``x - x_0`` (6): a weak pull towards stage 1 (its angles, no base shift), which also
  picks between the mirror solutions that an orthographic view leaves.

The two observation blocks (tip, line) carry a Cauchy loss (a wrong match of stage 1, a
protrusion that ends at a knuckle it did not guess, is pulled on only weakly); the angles
stay within the joint ranges. :func:`fit_fingers` minimises the cost by a projected
Levenberg-Marquardt iteration vectorised over all ``N`` problems (6 unknowns each).
:func:`smooth_angles` then averages each angle over neighbouring frames (weights
``w, 1, w``): the fits are independent per frame, while a finger moves little from one
frame to the next.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "FitConfig",
    "FitProblem",
    "chain_joints",
    "fit_residuals",
    "fit_cost",
    "fit_fingers",
    "smooth_angles",
]

PARAMETERS = 6  # θ1, θ2, θ3 (rad), abduction α (rad), base shift δ (2, px)
RESIDUALS = 11  # tip (2), line (2), coupling (1), prior (6)


@dataclass(frozen=True)
class FitConfig:
    """Scales of the fit's residuals (palm lengths ``P`` or radians), its iteration and the
    temporal smoother.

    Attributes
    ----------
    tip_scale : float
        Error of the protrusion's end as the image point of its joint, P.
    line_scale : float
        Distance of a link's end from the protrusion's axis line, P.
    coupling_scale : float
        Deviation of ``θ3`` from ``κ θ2`` (fingers 2-5), rad.
    coupling : float
        ``κ``, the DIP-PIP ratio of the hand constraints.
    prior_scale : float
        Pull of each flexion angle towards stage 1's, rad.
    abduction_scale : float
        Pull of the abduction towards stage 1's, rad.
    base_scale : float
        Pull of the base joint's image point towards stage 1's, P.
    length_scale : float
        Relative error of stage 1's phalanx lengths: widens the tip's error along the axis
        line by this fraction of the chain's length up to the observed joint.
    robust : float
        Cauchy loss parameter of the two observation blocks (tip, line), in units of
        their scales (``inf``: plain least squares).
    iterations : int
        Levenberg-Marquardt iterations.
    smoothing : float
        Weight ``w`` of each neighbouring frame in :func:`smooth_angles`.
    """

    tip_scale: float = 0.05
    line_scale: float = 0.02
    coupling_scale: float = 0.2
    coupling: float = 2.0 / 3.0
    prior_scale: float = 0.35
    abduction_scale: float = 0.3
    base_scale: float = 0.1
    length_scale: float = 0.1
    robust: float = 1.0
    iterations: int = 30
    smoothing: float = 0.5


@dataclass(frozen=True)
class FitProblem:
    """``N`` independent finger fits (arrays with a leading axis of ``N``).

    ``base`` (N, 2) stage 1's image point of the base joint (px); ``frame`` (N, 2, 3) the
    image rows of the finger's frame at zero abduction (lateral, long, flex) in the camera
    (:func:`artipose.hand.finger_planes` turns the long axis by the abduction about the
    flex axis); ``lengths`` (N, 3) px; ``joint`` (N,) int the observed joint (1..3);
    ``end`` (N, 2) its image point (px); ``normal`` (N, 2) and ``offset`` (N,) the axis
    line (px), ``has_line`` (N,) bool whether there is one; ``prior`` (N, 4) stage 1's
    three flexion angles and abduction (rad); ``coupled`` (N,) bool whether the DIP-PIP
    prior applies; ``lower``/``upper`` (N, 4) the joint ranges (rad); ``palm`` (N,) the
    palm length (px) that scales the image residuals.
    """

    base: NDArray[np.float64]
    frame: NDArray[np.float64]
    lengths: NDArray[np.float64]
    joint: NDArray[np.int64]
    end: NDArray[np.float64]
    normal: NDArray[np.float64]
    offset: NDArray[np.float64]
    has_line: NDArray[np.bool_]
    prior: NDArray[np.float64]
    coupled: NDArray[np.bool_]
    lower: NDArray[np.float64]
    upper: NDArray[np.float64]
    palm: NDArray[np.float64]

    def __len__(self) -> int:
        return len(self.base)


_LINKS = np.zeros((4, 3, 3))  # [joint i, link j, angle l]: link j moves with θ_l, l <= j
for _i in range(1, 4):
    for _j in range(_i):
        _LINKS[_i, _j, : _j + 1] = 1.0


def chain_joints(
    x: NDArray[np.float64],
    base: NDArray[np.float64],
    frame: NDArray[np.float64],
    lengths: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Image joints ``J`` (N, 4, 2) px of the chains with parameters ``x`` (N, 6) (θ1..θ3,
    α rad, δ px; module notes) and ``dJ`` (N, 4, 2, 6): ``dJ[:, i, :, l] = ∂J_i/∂x_l``."""
    cum = np.cumsum(x[:, :3], axis=1)
    cos, sin = np.cos(cum), np.sin(cum)
    ca, sa = np.cos(x[:, 3]), np.sin(x[:, 3])
    c0 = frame[:, :, 0] * sa[:, None] + frame[:, :, 1] * ca[:, None]  # (N, 2)
    dc0 = frame[:, :, 0] * ca[:, None] - frame[:, :, 1] * sa[:, None]
    c1 = frame[:, :, 2]
    rc, rs = lengths * cos, lengths * sin  # (N, 3)
    u = rc[..., None] * c0[:, None] + rs[..., None] * c1[:, None]  # (N, 3, 2) link steps
    v = -rs[..., None] * c0[:, None] + rc[..., None] * c1[:, None]  # ∂ step / ∂Θ_j
    w = rc[..., None] * dc0[:, None]  # ∂ step / ∂α
    base = base + x[:, 4:6]
    J = np.concatenate([base[:, None], base[:, None] + np.cumsum(u, axis=1)], axis=1)
    dJ = np.zeros((len(x), 4, 2, PARAMETERS))
    dJ[..., :3] = np.einsum("ijl,nja->nial", _LINKS, v)
    dJ[:, 1:, :, 3] = np.cumsum(w, axis=1)
    dJ[:, :, 0, 4] = 1.0
    dJ[:, :, 1, 5] = 1.0
    return J, dJ


def fit_residuals(
    x: NDArray[np.float64], problem: FitProblem, config: FitConfig
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Scaled residuals (N, 11) (module notes; zero where switched off) at parameters
    ``x`` (N, 6) and their Jacobian (N, 11, 6)."""
    n = len(problem)
    J, dJ = chain_joints(x, problem.base, problem.frame, problem.lengths)
    idx = np.arange(n)
    m = problem.joint
    res = np.zeros((n, RESIDUALS))
    jac = np.zeros((n, RESIDUALS, PARAMETERS))
    # the tip in the axis' frame: along it (where the lengths' error shows), across it
    along = np.stack([problem.normal[:, 1], -problem.normal[:, 0]], axis=1)
    along[~problem.has_line] = (1.0, 0.0)
    rot = np.stack([along, np.where(problem.has_line[:, None], problem.normal, (0.0, 1.0))], 1)
    s_tip = config.tip_scale * problem.palm
    reach = np.cumsum(problem.lengths, axis=1)[idx, m - 1]
    s_along = np.hypot(s_tip, np.where(problem.has_line, config.length_scale * reach, 0.0))
    s = np.stack([s_along, s_tip], axis=1)
    res[:, 0:2] = np.einsum("nab,nb->na", rot, J[idx, m] - problem.end) / s
    jac[:, 0:2] = np.einsum("nab,nbl->nal", rot, dJ[idx, m]) / s[..., None]
    w_line = problem.has_line / (config.line_scale * problem.palm)
    for r, joint in ((2, m - 1), (3, m)):
        res[:, r] = w_line * (np.einsum("na,na->n", problem.normal, J[idx, joint]) + problem.offset)
        jac[:, r] = w_line[:, None] * np.einsum("na,nal->nl", problem.normal, dJ[idx, joint])
    w_c = problem.coupled / config.coupling_scale
    res[:, 4] = w_c * (x[:, 2] - config.coupling * x[:, 1])
    jac[:, 4, 1] = -config.coupling * w_c
    jac[:, 4, 2] = w_c
    scale = np.empty((n, PARAMETERS))
    scale[:, :3] = config.prior_scale
    scale[:, 3] = config.abduction_scale
    scale[:, 4:] = (config.base_scale * problem.palm)[:, None]
    target = np.concatenate([problem.prior, np.zeros((n, 2))], axis=1)
    res[:, 5:] = (x - target) / scale
    jac[:, 5:] = np.eye(PARAMETERS) / scale[:, None, :]
    return res, jac


def _robust(res: NDArray[np.float64], jac: NDArray[np.float64], c: float):
    """Cauchy loss on the observation blocks (tip: residuals 0-1, line: 2-3): the cost
    (N,) and the residuals and Jacobian rescaled so that Gauss-Newton on them is the
    IRLS step of the loss (``c`` in residual units; ``inf``: plain least squares)."""
    cost = np.einsum("nr,nr->n", res[:, 4:], res[:, 4:])
    scale = np.ones(res.shape)
    for sl in (slice(0, 2), slice(2, 4)):
        sq = np.einsum("nr,nr->n", res[:, sl], res[:, sl])
        if np.isinf(c):
            cost = cost + sq
            continue
        cost = cost + c * c * np.log1p(sq / (c * c))
        scale[:, sl] = np.sqrt(1.0 / (1.0 + sq / (c * c)))[:, None]
    return cost, res * scale, jac * scale[..., None]


def fit_cost(x: NDArray[np.float64], problem: FitProblem, config: FitConfig) -> NDArray[np.float64]:
    """(N,) the fit's cost at parameters ``x`` (N, 6): squared residuals, with the Cauchy
    loss on the tip and line blocks."""
    return _robust(*fit_residuals(x, problem, config), config.robust)[0]


def fit_fingers(problem: FitProblem, config: FitConfig | None = None) -> NDArray[np.float64]:
    """(N, 6) parameters ``x`` (module notes) minimising :func:`fit_cost` within the joint
    ranges, started from stage 1's (projected Levenberg-Marquardt: each problem accepts
    only steps that lower its own cost, so its cost never exceeds that of stage 1's angles
    clipped to the ranges)."""
    config = config or FitConfig()
    n = len(problem)
    lower = np.concatenate([problem.lower, np.full((n, 2), -np.inf)], axis=1)
    upper = np.concatenate([problem.upper, np.full((n, 2), np.inf)], axis=1)
    x = np.clip(np.concatenate([problem.prior, np.zeros((n, 2))], axis=1), lower, upper)
    if n == 0:
        return x
    cost, res, jac = _robust(*fit_residuals(x, problem, config), config.robust)
    lam = np.full(n, 1e-2)
    eye = np.eye(PARAMETERS)
    for _ in range(config.iterations):
        jtj = np.einsum("nrl,nrk->nlk", jac, jac)
        g = np.einsum("nrl,nr->nl", jac, res)
        a = jtj + lam[:, None, None] * (eye * np.diagonal(jtj, axis1=1, axis2=2)[:, None] + eye)
        trial = np.clip(x - np.linalg.solve(a, g[..., None])[..., 0], lower, upper)
        c2, r2, j2 = _robust(*fit_residuals(trial, problem, config), config.robust)
        better = c2 < cost
        x = np.where(better[:, None], trial, x)
        res = np.where(better[:, None], r2, res)
        jac = np.where(better[:, None, None], j2, jac)
        cost = np.where(better, c2, cost)
        lam = np.where(better, lam * 0.3, lam * 10.0).clip(1e-7, 1e7)
    return x


def smooth_angles(angles: NDArray[np.float64], weight: float) -> NDArray[np.float64]:
    """``angles`` (T, A) (rad; rows of NaN: no estimate) averaged over each run of
    consecutive estimated frames with the weights ``weight, 1, weight`` (the end frames of
    a run count their own value for the missing neighbour); ``weight = 0`` returns a copy."""
    a = np.array(angles, dtype=float)
    if weight <= 0 or len(a) < 2:
        return a
    ok = np.isfinite(a).all(axis=1)
    prev = np.roll(a, 1, axis=0)
    nxt = np.roll(a, -1, axis=0)
    has_prev = np.roll(ok, 1) & ok
    has_next = np.roll(ok, -1) & ok
    has_prev[0] = False
    has_next[-1] = False
    prev = np.where(has_prev[:, None], prev, a)
    nxt = np.where(has_next[:, None], nxt, a)
    return (weight * prev + a + weight * nxt) / (1.0 + 2.0 * weight)
