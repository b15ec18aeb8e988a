"""Extended Kalman filter baseline for a chain's shape and pose (thesis ch. 4).

State ``x = (t, ω, θ_1..θ_n, θ̇_1..θ̇_n, r_1..r_n)`` (see :mod:`artipose.chain`
with ``velocities=True``); constant-velocity dynamics ``x_{t+1} = A x_t + u_t``
(eq. 4.2-4.3) with white acceleration noise on the angles and none on the
lengths; the EKF update linearised at the prediction (eq. 4.12-4.18, Joseph
form); linear inequality constraints by truncating the Gaussian (sec. 4.4,
:mod:`artipose.truncation`); and several hypotheses (sec. 4.6): when link
``i`` is nearly parallel to the image at the prediction (eq. 4.31,
``|sin θ*_i| <= parallel_threshold``) the observation is also linearised at the
prediction with link ``i`` mirrored through the image plane: the mirrored
prediction (mean and covariance mapped by the mirror) is updated with the
observation linearised at its mean, as the prediction itself is; hypotheses
that violate a constraint by more than ``reject_sigma`` standard deviations are
dropped, and the ``beam`` best by the likelihood of their mean under the
prediction and the observation are kept.

The mirrored linearisation exists for 2d chains (the mirror of one link is
``θ*_i -> -θ*_i``); a 3d chain runs one hypothesis.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import cho_factor, cho_solve

from .chain import ChainModel, StateLayout, cumulative_matrix
from .geometry import quaternion_from_rotation_vector, quaternion_multiply
from .truncation import Gaussian, truncate_all

__all__ = ["EKFConfig", "EKFProblem", "Hypothesis", "initial_hypothesis", "predict", "step"]


@dataclass(frozen=True)
class EKFConfig:
    """Settings of the EKF baseline.

    Attributes
    ----------
    beam : int
        Hypotheses kept per frame (1 with ``mirror=False`` is the single EKF).
    mirror : bool
        Generate mirrored linearisations near parallel links (sec. 4.6).
    parallel_threshold : float
        ``|sin θ*_i|`` at or below which link ``i`` counts as parallel (eq. 4.31).
    reject_sigma : float
        Drop a hypothesis whose mean violates a constraint by more than this
        many standard deviations before truncation.
    truncate : bool
        Apply the constraints by truncation (sec. 4.4).
    """

    beam: int = 4
    mirror: bool = True
    parallel_threshold: float = 0.3
    reject_sigma: float = 3.0
    truncate: bool = True


@dataclass(frozen=True)
class EKFProblem:
    """What stays fixed over a sequence for the EKF.

    Parameters
    ----------
    model : ChainModel
    phi, b : (K, n) and (K,) arrays
        Constraints ``phi @ x <= b`` over the state *with* velocities.
    observation_std : float
        Standard deviation of each observed image coordinate, px.
    acceleration_std : float
        Standard deviation of the per-frame change of each joint velocity, rad/frame².
    root_std, rotation_std : float
        Random-walk standard deviations of the root (px) and of ``ω`` (rad) per frame.
    """

    model: ChainModel
    phi: NDArray[np.float64]
    b: NDArray[np.float64]
    observation_std: float
    acceleration_std: float
    root_std: float = 0.0
    rotation_std: float = 0.0

    @property
    def layout(self) -> StateLayout:
        return self.model.layout(velocities=True)


@dataclass(frozen=True)
class Hypothesis:
    """One Gaussian hypothesis with its running log score and orientation (3d)."""

    gaussian: Gaussian
    log_score: float = 0.0
    orientation: NDArray[np.float64] = field(
        default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0])
    )
    mirrored: tuple[int, ...] = ()


def _dynamics(problem: EKFProblem) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``A`` (eq. 4.3) and the process noise ``U`` (piecewise-constant acceleration)."""
    lay = problem.layout
    n = lay.size
    A = np.eye(n)
    th = np.arange(lay.theta.start, lay.theta.stop)
    dth = np.arange(lay.dtheta.start, lay.dtheta.stop)
    A[th, dth] = 1.0
    U = np.zeros((n, n))
    q = problem.acceleration_std**2
    U[th, th] = 0.25 * q
    U[th, dth] = U[dth, th] = 0.5 * q
    U[dth, dth] = q
    t = np.arange(lay.t.start, lay.t.stop)
    U[t, t] = problem.root_std**2
    w = np.arange(lay.omega.start, lay.omega.stop)
    U[w, w] = problem.rotation_std**2
    return A, U


def initial_hypothesis(
    mean: ArrayLike, std: ArrayLike, orientation: ArrayLike | None = None
) -> Hypothesis:
    """A hypothesis ``N(mean, diag(std²))``; mean and std of shape (n,)."""
    mean = np.asarray(mean, dtype=float)
    std = np.asarray(std, dtype=float)
    q = np.array([1.0, 0, 0, 0]) if orientation is None else np.asarray(orientation, float)
    return Hypothesis(Gaussian(mean, np.diag(std * std)), 0.0, q / np.linalg.norm(q))


def predict(problem: EKFProblem, g: Gaussian) -> Gaussian:
    """``x̃ = A x̂`` (eq. 4.13), ``M = A P A^T + U`` (eq. 4.16)."""
    A, U = _dynamics(problem)
    return Gaussian(A @ g.mean, A @ g.cov @ A.T + U)


def _mirror(problem: EKFProblem, link: int, x: NDArray[np.float64]):
    """Affine mirror of link ``link`` (1-based) through the image plane, about its nearest
    parallel pose ``nπ``: ``θ*_i -> 2nπ - θ*_i`` and ``θ̇*_i -> -θ̇*_i``, the other links'
    cumulative angles unchanged. Returns ``(M, c)`` with ``x' = M x + c``."""
    lay = problem.layout
    n = problem.model.links
    D = cumulative_matrix(n)
    S = np.eye(n)
    S[link - 1, link - 1] = -1.0
    B = np.linalg.solve(D, S @ D)  # θ -> D^{-1} S D θ
    M = np.eye(lay.size)
    M[lay.theta, lay.theta] = B
    M[lay.dtheta, lay.dtheta] = B
    theta_star = float(np.sum(x[lay.theta][:link]))
    shift = np.zeros(n)
    shift[link - 1] = 2.0 * math.pi * round(theta_star / math.pi)
    c = np.zeros(lay.size)
    c[lay.theta] = np.linalg.solve(D, shift)
    return M, c


def _observation(problem: EKFProblem, x, orientation, points):
    """Stack the observed coordinates: ``y``, ``h(x)`` and ``∂h/∂x`` over non-NaN entries."""
    model, lay = problem.model, problem.layout
    pts = np.asarray(points, dtype=float).reshape(model.links + 1, model.image_dim)
    mask = np.isfinite(pts)
    if model.root == "fixed":
        mask[0] = False  # the root is known, not observed
    h = model.observe_points(x, lay, orientation)
    J = model.point_jacobian(x, lay, orientation)
    return pts[mask], h[mask], J[mask]


def _update(
    problem: EKFProblem,
    pred: Gaussian,
    at: NDArray[np.float64],
    orientation,
    points,
    score_under: Gaussian | None = None,
) -> tuple[Gaussian, float] | None:
    """EKF update of ``pred`` with the observation linearised at ``at`` (eq. 4.12-4.18).

    Returns the posterior and its score ``log p(y | x̂) + log N(x̂; x̃, M)``: the
    likelihood of its mean under the prediction ``score_under`` (default ``pred``),
    or None when nothing is observed.
    """
    y, h, C = _observation(problem, at, orientation, points)
    if y.size == 0:
        return None
    R = problem.observation_std**2
    # linearised innovation: y - h(at) - C (x̃ - at)
    innov = y - h - C @ (pred.mean - at)
    M = pred.cov
    S = C @ M @ C.T + R * np.eye(y.size)  # C M C^T + W
    cf = cho_factor(S)
    K = cho_solve(cf, C @ M).T  # K = M C^T S^{-1}   (eq. 4.18)
    mean = pred.mean + K @ innov  # (eq. 4.14)
    IKC = np.eye(M.shape[0]) - K @ C
    cov = IKC @ M @ IKC.T + R * (K @ K.T)  # Joseph form of (I - KC) M (eq. 4.15), stays PSD
    cov = 0.5 * (cov + cov.T)
    # score of the posterior mean: observation fit plus prior density under the prediction
    _, h_post, _ = _observation(problem, mean, orientation, points)
    r = y - h_post
    ref = pred if score_under is None else score_under
    d = mean - ref.mean
    cf_m = cho_factor(ref.cov + 1e-12 * np.eye(M.shape[0]))
    score = -0.5 * float(r @ r) / R - 0.5 * float(d @ cho_solve(cf_m, d))
    return Gaussian(mean, cov), score


def _parallel_links(problem: EKFProblem, x: NDArray[np.float64], config: EKFConfig) -> list[int]:
    lay = problem.layout
    theta_star = np.cumsum(x[lay.theta])
    return [i + 1 for i, ts in enumerate(theta_star) if abs(math.sin(ts)) <= config.parallel_threshold]


def _recentre(problem: EKFProblem, hyp: Hypothesis) -> Hypothesis:
    """3d: fold ``ω̂`` into the orientation and rotate its covariance (eq. A.8, A.10)."""
    lay = problem.layout
    w = hyp.gaussian.mean[lay.omega]
    if not np.any(w):
        return hyp
    qw = quaternion_from_rotation_vector(w)
    from .geometry import matrix_from_quaternion

    Rw = matrix_from_quaternion(qw)
    mean = hyp.gaussian.mean.copy()
    mean[lay.omega] = 0.0
    T = np.eye(mean.size)
    T[lay.omega, lay.omega] = Rw
    cov = T @ hyp.gaussian.cov @ T.T
    q = quaternion_multiply(hyp.orientation, qw)
    return Hypothesis(Gaussian(mean, cov), hyp.log_score, q / np.linalg.norm(q), hyp.mirrored)


def step(
    problem: EKFProblem,
    hypotheses: Sequence[Hypothesis],
    points: ArrayLike | None,
    config: EKFConfig | None = None,
) -> list[Hypothesis]:
    """One frame: predict, update (with mirrored linearisations), truncate, rank, keep the beam.

    ``points`` (n+1, d) with NaN for unobserved coordinates, or None (prediction only).
    """
    config = config or EKFConfig()
    children: list[Hypothesis] = []
    rejected: list[tuple[float, Hypothesis]] = []
    for hyp in hypotheses:
        pred = predict(problem, hyp.gaussian)
        if points is None:
            children.append(Hypothesis(pred, hyp.log_score, hyp.orientation, hyp.mirrored))
            continue
        points_of = np.asarray(points, dtype=float)
        # the prediction, and for every link parallel to the image its mirror through the
        # image plane (the other depth branch), each linearised at its own mean
        branches = [(pred, ())]
        if config.mirror and problem.model.space == "2d":
            for link in _parallel_links(problem, pred.mean, config):
                Mx, cx = _mirror(problem, link, pred.mean)
                branches.append((Gaussian(Mx @ pred.mean + cx, Mx @ pred.cov @ Mx.T), (link,)))
        for prior, mirrored in branches:
            res = _update(problem, prior, prior.mean, hyp.orientation, points_of, score_under=pred)
            if res is None:
                children.append(Hypothesis(pred, hyp.log_score, hyp.orientation, hyp.mirrored))
                break
            post, score = res
            if config.truncate and problem.phi.shape[0]:
                post, c = truncate_all(post, problem.phi, problem.b)
                if np.any(c < -config.reject_sigma):
                    rejected.append((float(np.min(c)), Hypothesis(
                        post, hyp.log_score + score, hyp.orientation, hyp.mirrored + mirrored)))
                    continue
            children.append(
                Hypothesis(post, hyp.log_score + score, hyp.orientation, hyp.mirrored + mirrored)
            )
    if not children:
        # every hypothesis violates the constraints: keep the truncated posteriors
        children = [h for _, h in rejected]
    children.sort(key=lambda h: -h.log_score)
    kept = _distinct(children, config.beam)
    best = kept[0].log_score
    kept = [Hypothesis(h.gaussian, h.log_score - best, h.orientation, h.mirrored) for h in kept]
    if problem.model.space == "3d":
        kept = [_recentre(problem, h) for h in kept]
    return kept


def _distinct(children: list[Hypothesis], beam: int) -> list[Hypothesis]:
    """The ``beam`` best hypotheses, skipping near-duplicates of a better one."""
    kept: list[Hypothesis] = []
    for h in children:
        dup = False
        for k in kept:
            d = h.gaussian.mean - k.gaussian.mean
            sd = np.sqrt(np.maximum(np.diag(k.gaussian.cov), 1e-18))
            if np.all(np.abs(d) <= 0.05 * sd + 1e-12):
                dup = True
                break
        if not dup:
            kept.append(h)
        if len(kept) == beam:
            break
    return kept
