"""Synthetic chain motions and observations with ground truth (thesis sec. 4.5, 5.7).

Motions satisfy the linear constraints in every frame and change each joint
angle by at most ``max_step`` rad per frame; observations are the projected
joints plus bounded noise (uniform in ``[-bound, bound]``) or Gaussian noise
(EKF experiments). Everything random comes in as ``rng`` and goes through
``np.random.default_rng``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .chain import ChainModel

__all__ = [
    "ChainSequence",
    "smooth_motion",
    "keyframe_motion",
    "rotation_motion",
    "observe",
    "make_sequence",
]


@dataclass(frozen=True)
class ChainSequence:
    """A simulated sequence.

    Attributes
    ----------
    model : ChainModel
    theta : (T, n) array
        True relative joint angles per frame, rad.
    r : (n,) array
        True link lengths, px.
    points : (T, n+1, d) array
        Observed image points (with noise), px; NaN where unobserved.
    clean : (T, n+1, d) array
        Noise-free image points, px.
    """

    model: ChainModel
    theta: NDArray[np.float64]
    r: NDArray[np.float64]
    points: NDArray[np.float64]
    clean: NDArray[np.float64]

    def state(self, frame: int, velocities: bool = False) -> NDArray[np.float64]:
        """True state vector of ``frame`` in the model's layout."""
        lay = self.model.layout(velocities)
        x = np.zeros(lay.size)
        x[lay.theta] = self.theta[frame]
        x[lay.r] = self.r
        if lay.dtheta is not None and frame > 0:
            x[lay.dtheta] = self.theta[frame] - self.theta[frame - 1]
        return x


def _feasible(
    theta: NDArray[np.float64], phi: NDArray[np.float64], b: NDArray[np.float64], margin: float
) -> bool:
    return bool(np.all(phi @ theta <= b - margin))


def smooth_motion(
    theta0: ArrayLike,
    frames: int,
    phi: ArrayLike,
    b: ArrayLike,
    *,
    max_step: float = 0.08,
    smoothness: float = 0.9,
    margin: float = 0.01,
    rng: int | np.random.Generator | None = None,
) -> NDArray[np.float64]:
    """Random smooth joint-angle motion inside ``phi @ θ <= b``.

    The velocity is an AR(1) process (``smoothness`` its coefficient) capped at
    ``max_step`` rad per frame; a step that would leave the constraints (by
    ``margin``) reverses the velocity and is retried with fresh noise; the
    angle stays put if no step is found.

    Returns
    -------
    (frames, n) array of angles, rad.
    """
    rng = np.random.default_rng(rng)
    theta = np.array(theta0, dtype=float)
    phi = np.asarray(phi, dtype=float)
    b = np.asarray(b, dtype=float)
    if not _feasible(theta, phi, b, 0.0):
        raise ValueError("initial angles violate the constraints")
    v = np.zeros_like(theta)
    out = np.empty((frames, theta.size))
    out[0] = theta
    for f in range(1, frames):
        for attempt in range(30):
            noise = rng.normal(scale=max_step * 0.6, size=theta.size)
            cand_v = np.clip(smoothness * v + (1 - smoothness) * 3.0 * noise, -max_step, max_step)
            cand = theta + cand_v
            if _feasible(cand, phi, b, margin):
                break
            v = -v if attempt % 2 == 0 else v * 0.5
        else:
            cand_v, cand = np.zeros_like(theta), theta
        v, theta = cand_v, cand
        out[f] = theta
    return out


def rotation_motion(start: ArrayLike, stop: ArrayLike, frames: int) -> NDArray[np.float64]:
    """Linear interpolation of joint angles from ``start`` to ``stop`` over ``frames``."""
    start = np.asarray(start, dtype=float)
    stop = np.asarray(stop, dtype=float)
    s = np.linspace(0.0, 1.0, frames)[:, None]
    return start + s * (stop - start)


def observe(
    model: ChainModel,
    theta: NDArray[np.float64],
    r: ArrayLike,
    *,
    noise: str = "uniform",
    bound: float = 3.0,
    std: float = 1.0,
    rng: int | np.random.Generator | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Image points of a 2d chain for each frame, clean and noisy.

    ``noise="uniform"``: uniform in ``[-bound, bound]`` (bounded, the
    set-membership assumption); ``"gauss"``: ``N(0, std²)``. A fixed root is
    observed exactly at its known position.

    Returns ``(noisy, clean)``, each (T, n+1, d).
    """
    rng = np.random.default_rng(rng)
    lay = model.layout(False)
    T = theta.shape[0]
    x = np.zeros((T, lay.size))
    x[:, lay.theta] = theta
    x[:, lay.r] = np.asarray(r, dtype=float)
    if model.root == "free":
        x[:, lay.t] = np.asarray(model.root_position)
    clean = model.observe_points(x, lay)
    if noise == "uniform":
        eps = rng.uniform(-bound, bound, size=clean.shape)
    elif noise == "gauss":
        eps = rng.normal(scale=std, size=clean.shape)
    else:
        raise ValueError(f"noise must be 'uniform' or 'gauss', got {noise!r}")
    if model.root == "fixed":
        eps[:, 0] = 0.0
    return clean + eps, clean


def make_sequence(
    model: ChainModel,
    theta: NDArray[np.float64],
    r: ArrayLike,
    **observe_kwargs,
) -> ChainSequence:
    """Bundle a motion with its observations (see :func:`observe`)."""
    noisy, clean = observe(model, theta, r, **observe_kwargs)
    return ChainSequence(model, np.asarray(theta, float), np.asarray(r, float), noisy, clean)


def keyframe_motion(
    frames: int,
    ranges: ArrayLike,
    phi: ArrayLike,
    b: ArrayLike,
    *,
    max_step: float = 0.08,
    limit_prob: float = 0.7,
    hold: tuple[int, int] = (3, 15),
    margin: float = 0.02,
    start: ArrayLike | None = None,
    rng: int | np.random.Generator | None = None,
) -> NDArray[np.float64]:
    """Varied motion through random key poses, many of them at the joint limits.

    The feasible set is the polytope ``ranges`` (n, 2) ∩ ``phi @ θ <= b``. With
    probability ``limit_prob`` a key pose is a vertex of it (the maximiser of a
    random direction, by linear programming: joints at their limits and at the
    limits of their correlations), pulled ``margin`` towards the centre;
    otherwise it is uniform inside (rejection sampling). Consecutive key poses
    are joined by a cosine ease whose speed never exceeds ``max_step`` rad per
    frame (the set is convex, so every pose in between is feasible), and each
    key pose is held for a random number of frames in ``hold`` (near-static
    stretches).

    Returns (frames, n) angles, rad.
    """
    from scipy.optimize import linprog

    rng = np.random.default_rng(rng)
    ranges = np.asarray(ranges, dtype=float)
    phi = np.asarray(phi, dtype=float).reshape(-1, ranges.shape[0])
    b = np.asarray(b, dtype=float)
    n = ranges.shape[0]
    lo, hi = ranges[:, 0] + margin, ranges[:, 1] - margin
    bm = b - margin
    center = None

    def inside(p: NDArray[np.float64]) -> bool:
        return bool(np.all(phi @ p <= bm) and np.all(p >= lo) and np.all(p <= hi))

    def draw() -> NDArray[np.float64]:
        nonlocal center
        if rng.random() < limit_prob:
            res = linprog(
                -rng.normal(size=n),
                A_ub=phi,
                b_ub=bm,
                bounds=list(zip(lo, hi, strict=True)),
                method="highs",
            )
            if res.status == 0:
                return np.asarray(res.x)
        for _ in range(10000):
            p = rng.uniform(lo, hi)
            if inside(p):
                return p
        raise ValueError("no key pose satisfies the constraints")

    cur = draw() if start is None else np.asarray(start, dtype=float)
    if not (np.all(phi @ cur <= b) and np.all(cur >= ranges[:, 0]) and np.all(cur <= ranges[:, 1])):
        raise ValueError("start pose violates the constraints")
    out = [cur]
    while len(out) < frames:
        nxt = draw()
        dist = float(np.max(np.abs(nxt - cur)))
        # cosine ease: peak speed = (π/2) dist / steps
        steps = max(1, int(np.ceil(0.5 * np.pi * dist / max_step)))
        s = 0.5 - 0.5 * np.cos(np.pi * np.arange(1, steps + 1) / steps)
        out.extend(cur + s[:, None] * (nxt - cur))
        out.extend([nxt] * int(rng.integers(hold[0], hold[1] + 1)))
        cur = nxt
    return np.asarray(out[:frames])
