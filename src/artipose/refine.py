"""Stage-2 drivers: run an estimator over a sequence of observations.

The estimators themselves are pure step functions (:func:`artipose.setmember.step`,
:func:`artipose.ekf.step`); this module loops them over frames (frame gaps
are predicted through), collects the per-frame regions or hypotheses, and
turns them into named, machine-readable summaries.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from tqdm import tqdm

from . import ekf, setmember
from .geometry import (
    quaternion_from_rotation_vector,
    quaternion_multiply,
    rotation_vector_from_quaternion,
)
from .modelfile import frame_span_problem
from .setmember import ChainProblem, Region, SetMemberConfig

__all__ = [
    "SetMemberTrack",
    "EKFTrack",
    "run_setmember",
    "run_ekf",
]


@dataclass(frozen=True)
class SetMemberTrack:
    """Regions per frame of a set-membership run.

    Attributes
    ----------
    problem : ChainProblem
    frames : (T,) int array
    regions : list of lists of Region, one list per frame
    rejected : (T,) bool array or None
        Frames whose observations were rejected as outliers (:attr:`rejected_frames`).
    observed : (T,) bool array or None
        Frames that observed a coordinate (a fixed root's point is not one).
    """

    problem: ChainProblem
    frames: NDArray[np.int64]
    regions: list[list[Region]]
    rejected: NDArray[np.bool_] | None = None
    observed: NDArray[np.bool_] | None = None

    @property
    def names(self) -> tuple[str, ...]:
        """Names of the bounded quantities: the state, then ``theta_star2..``."""
        return self.problem.guide_names

    @property
    def rejected_frames(self) -> NDArray[np.int64]:
        """Frame numbers whose observations no region was consistent with (rule 3, sec.
        5.6: the prediction was kept, the observations left out)."""
        if self.rejected is None:
            return np.zeros(0, dtype=np.int64)
        return self.frames[self.rejected]

    def bounds(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Union over regions of the guide bounds per frame: ``lower, upper`` of shape (T, k).

        In 3d the bounds of ``ω`` are relative to each region's own orientation
        (see ``to_json``, which reports it): their union is only indicative.
        """
        lo = np.array([np.min([r.lower for r in regs], axis=0) for regs in self.regions])
        hi = np.array([np.max([r.upper for r in regs], axis=0) for regs in self.regions])
        return lo, hi

    def counts(self) -> NDArray[np.int64]:
        """Number of regions per frame, (T,)."""
        return np.array([len(r) for r in self.regions])

    def contains(self, truth: ArrayLike) -> NDArray[np.bool_]:
        """Whether some region of each frame holds the true state; truth (T, n).

        In 3d the truth's ``ω`` is its absolute rotation vector (relative to the
        identity); a region's ``ω`` is relative to the region's own orientation
        ``q``, so the truth is re-expressed as ``log(q⁻¹ ⊗ q(ω_true))`` per region.
        """
        truth = np.asarray(truth, dtype=float)
        n = self.problem.layout.size
        if truth.shape != (len(self.regions), n):
            raise ValueError(
                f"truth must be (T, n) = ({len(self.regions)}, {n}): one state "
                f"{self.problem.layout.names} per frame, got {truth.shape}"
            )
        return np.array(
            [
                any(
                    setmember.region_contains_point(self.problem, r, self._in_frame(r, x))
                    for r in regs
                )
                for regs, x in zip(self.regions, truth, strict=True)
            ]
        )

    def _in_frame(self, region: Region, x: NDArray[np.float64]) -> NDArray[np.float64]:
        if self.problem.model.space != "3d":
            return x
        return relative_truth(x, self.problem.layout.omega, region.orientation)

    def to_json(self) -> dict:
        """Per frame, every region with its centre and its lower/upper bound per name.

        ``center`` is the ellipsoid's centre clipped to the region's bounds.
        """
        names = self.names
        G = self.problem.guide_matrix
        frames = []
        for f, regs in zip(self.frames, self.regions, strict=True):
            out = []
            for r in regs:
                # the ellipsoid's centre, clipped to the guides (the region is E ∩ box, and
                # the centre of E need not lie in the box)
                c = np.clip(G @ r.center, r.lower, r.upper)
                out.append(
                    {
                        "center": dict(zip(names, map(float, c), strict=True)),
                        "lower": dict(zip(names, map(float, r.lower), strict=True)),
                        "upper": dict(zip(names, map(float, r.upper), strict=True)),
                    }
                )
            frames.append({"frame": int(f), "regions": out})
        return {"method": "ellipsoid", "names": list(names), "frames": frames}


def relative_truth(
    x: NDArray[np.float64], omega: slice, orientation: NDArray[np.float64]
) -> NDArray[np.float64]:
    """The true 3d state ``x`` with its absolute rotation vector ``x[omega]`` re-expressed
    relative to an estimate's ``orientation`` (a unit quaternion w, x, y, z), as the
    estimate's own ``ω`` is: ``log(q⁻¹ ⊗ q(ω_true))``."""
    q_inv = np.asarray(orientation, float) * np.array([1.0, -1.0, -1.0, -1.0])
    q_rel = quaternion_multiply(q_inv, quaternion_from_rotation_vector(x[omega]))
    out = np.array(x, dtype=float)
    out[omega] = rotation_vector_from_quaternion(q_rel)
    return out


@dataclass(frozen=True)
class EKFTrack:
    """Hypotheses per frame of an EKF run."""

    problem: ekf.EKFProblem
    frames: NDArray[np.int64]
    hypotheses: list[list[ekf.Hypothesis]]

    @property
    def names(self) -> tuple[str, ...]:
        """Names of the state with velocities (:attr:`EKFProblem.layout`)."""
        return self.problem.layout.names

    def best(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Mean and standard deviation of the best hypothesis per frame, (T, n) each."""
        mean = np.array([h[0].gaussian.mean for h in self.hypotheses])
        std = np.array(
            [np.sqrt(np.maximum(np.diag(h[0].gaussian.cov), 0)) for h in self.hypotheses]
        )
        return mean, std

    def counts(self) -> NDArray[np.int64]:
        """Number of hypotheses per frame, (T,)."""
        return np.array([len(h) for h in self.hypotheses])

    def held(self, truth: ArrayLike, forms: ArrayLike, k: float = 2.0) -> NDArray[np.bool_]:
        """Whether some hypothesis has every linear form of the truth within ``k`` σ, per frame.

        ``forms`` (m, n): rows ``a`` of the quantities ``a^T x`` checked (e.g. a unit row
        for one parameter, a row of ones over θ_1..θ_i for the cumulative angle θ*_i).
        """
        truth = np.asarray(truth, dtype=float)
        A = np.atleast_2d(np.asarray(forms, dtype=float))
        out = []
        for hyps, x in zip(self.hypotheses, truth, strict=True):
            ok = False
            for h in hyps:
                sd = np.sqrt(np.maximum(np.einsum("ki,ij,kj->k", A, h.gaussian.cov, A), 0))
                if np.all(np.abs(A @ (h.gaussian.mean - x)) <= k * sd):
                    ok = True
                    break
            out.append(ok)
        return np.array(out)

    def holds(self, truth: ArrayLike, k: float = 2.0) -> NDArray[np.bool_]:
        """Whether some hypothesis has every parameter of the true state within ``k`` of
        its standard deviations, per frame; truth (T, n) over the state without
        velocities (``problem.model.layout(False).names``), as :meth:`SetMemberTrack.contains`
        takes it.

        In 3d the truth's ``ω`` is its absolute rotation vector and a hypothesis' ``ω`` is
        relative to its own ``orientation``, so the truth is re-expressed per hypothesis as
        ``log(q⁻¹ ⊗ q(ω_true))``.
        """
        truth, cols, seen_by = self._plain_truth(truth)
        out = np.zeros(len(self.hypotheses), dtype=bool)
        for t, (hyps, x) in enumerate(zip(self.hypotheses, truth, strict=True)):
            for h in hyps:
                g = h.gaussian
                sd = np.sqrt(np.maximum(np.diag(g.cov)[cols], 0.0))
                if np.all(np.abs(g.mean[cols] - seen_by(x, h)) <= k * sd):
                    out[t] = True
                    break
        return out

    def best_errors(self, truth: ArrayLike) -> NDArray[np.float64]:
        """The best hypothesis' mean minus the true state per frame, (T, n) over the
        state without velocities (truth as :meth:`holds` takes it; in 3d the ``ω`` part
        is the rotation from the true orientation to the hypothesis' own, as a rotation
        vector, rad)."""
        truth, cols, seen_by = self._plain_truth(truth)
        out = np.empty_like(truth)
        for t, (hyps, x) in enumerate(zip(self.hypotheses, truth, strict=True)):
            out[t] = hyps[0].gaussian.mean[cols] - seen_by(x, hyps[0])
        return out

    def _plain_truth(
        self, truth: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.intp], Callable[..., NDArray[np.float64]]]:
        """The truth (T, n) over the state without velocities, checked; the columns of
        that state in the layout with velocities; and ``seen_by(x, h)``: a frame's true
        state as hypothesis ``h`` expresses it (in 3d ``ω`` relative to its orientation)."""
        model = self.problem.model
        plain = model.layout(False)
        truth = np.asarray(truth, dtype=float)
        if truth.shape != (len(self.hypotheses), len(plain.names)):
            raise ValueError(
                f"truth must be (T, n) = ({len(self.hypotheses)}, {len(plain.names)}): one "
                f"state {plain.names} per frame, got {truth.shape}"
            )
        cols = np.array([self.problem.layout.names.index(s) for s in plain.names])

        def seen_by(x: NDArray[np.float64], h: ekf.Hypothesis) -> NDArray[np.float64]:
            return relative_truth(x, plain.omega, h.orientation) if model.space == "3d" else x

        return truth, cols, seen_by

    def to_json(self) -> dict:
        """Per frame, every hypothesis with its mean and standard deviation per name (the
        state with velocities), its log score and its mirrored links, as ``estimate.json``
        holds them."""
        names = self.names
        frames = []
        for f, hyps in zip(self.frames, self.hypotheses, strict=True):
            frames.append(
                {
                    "frame": int(f),
                    "hypotheses": [
                        {
                            "mean": dict(zip(names, map(float, h.gaussian.mean), strict=True)),
                            "std": dict(
                                zip(
                                    names,
                                    map(float, np.sqrt(np.maximum(np.diag(h.gaussian.cov), 0))),
                                    strict=True,
                                )
                            ),
                            "log_score": float(h.log_score),
                            "mirrored_links": list(h.mirrored),
                        }
                        for h in hyps
                    ],
                }
            )
        return {"method": "ekf", "names": list(names), "frames": frames}


def _frame_numbers(points: NDArray[np.float64], frames: ArrayLike | None) -> NDArray[np.int64]:
    if frames is None:
        return np.arange(points.shape[0])
    raw = np.asarray(frames)
    whole = raw.dtype.kind in "iu" or (raw.dtype.kind == "f" and np.all(np.mod(raw, 1) == 0))
    if raw.ndim != 1 or not whole:
        raise ValueError("frames must be a 1-D array of whole frame numbers")
    frames = raw.astype(np.int64)
    if frames.size and frames.min() < 0:
        raise ValueError(f"frames must be >= 0, got {int(frames.min())}")
    if frames.shape[0] != points.shape[0] or np.any(np.diff(frames) <= 0):
        raise ValueError("frames must be strictly increasing, one per observation row")
    problem = frame_span_problem(frames, "observation rows", per_row=100, extra=10_000)
    if problem is not None:
        raise ValueError(problem)
    return frames


def _check_points(points: ArrayLike, model) -> NDArray[np.float64]:
    """``points`` as (T, links+1, d) float, T >= 1; ValueError naming the shape wanted."""
    arr = np.asarray(points, dtype=float)
    want = (model.links + 1, model.image_dim)
    if arr.ndim != 3 or arr.shape[1:] != want or arr.shape[0] < 1:
        raise ValueError(
            f"points must be (T, {want[0]}, {want[1]}) for a {model.links}-link {model.space} "
            f"chain (T frames, the root and every joint, image coordinates), got {arr.shape}"
        )
    if np.isinf(arr).any():
        t = int(np.flatnonzero(np.isinf(arr).any(axis=(1, 2)))[0])
        raise ValueError(f"points of row {t} hold inf: a point is finite, or NaN where unobserved")
    return arr


def _loop(step, state, points, frames, progress: bool, desc: str) -> list:
    """Step an estimator over frames 1.. (``state`` is that of frame 0); frame gaps are
    predicted through with ``step(state, None)``. Returns the state of every frame."""
    out = [state]
    total = int(frames[-1] - frames[0]) + 1 if len(frames) else 0
    with tqdm(total=total, disable=not progress, desc=desc, unit="frame") as bar:
        bar.update(min(1, total))  # frame 0, done by the caller
        for t in range(1, len(frames)):
            for _ in range(int(frames[t] - frames[t - 1]) - 1):
                state = step(state, None)
                bar.update()
            state = step(state, points[t])
            out.append(state)
            bar.update()
    return out


def run_setmember(
    problem: ChainProblem,
    lower: ArrayLike,
    upper: ArrayLike,
    points: ArrayLike,
    *,
    frames: ArrayLike | None = None,
    config: SetMemberConfig | None = None,
    orientation: ArrayLike | None = None,
    progress: bool = False,
) -> SetMemberTrack:
    """Guided-ellipsoid estimation over a sequence.

    Parameters
    ----------
    problem : ChainProblem
    lower, upper : (n,) arrays
        Initial interval of each state variable (:meth:`ChainModel.layout` order; px
        for the root and the lengths, rad for the angles).
    points : (T, links+1, d) array
        Observed image points per frame, px (the chain's own units), NaN where
        unobserved.
    frames : (T,) int array, optional
        Frame numbers (gaps are predicted through without observation).

    Observations that no region is consistent with are left out (rule 3, sec. 5.6) and
    named by :attr:`SetMemberTrack.rejected_frames`: the bounds hold only when the
    model's bounds hold, so a rejected frame says that one of them may not.
    """
    if not isinstance(problem, ChainProblem):
        raise TypeError(
            f"run_setmember needs a setmember.ChainProblem, got {type(problem).__name__} "
            "(run_ekf takes an ekf.EKFProblem)"
        )
    config = config or SetMemberConfig()
    points = _check_points(points, problem.model)
    frames = _frame_numbers(points, frames)
    region = setmember.initial_region(problem, lower, upper, orientation, config)
    root = 1 if problem.model.root == "fixed" else 0  # a fixed root's point is not used
    observed = np.isfinite(points[:, root:]).any(axis=(1, 2))
    first = setmember.update_regions(problem, region, points[0], config)
    rejected = [not first]  # rule 3 at frame 0 too: the initial region is kept
    regions = first or [region]

    def step(state, obs):
        state, outlier = setmember.step_outlier(problem, state, obs, config)
        if obs is not None:  # one call per row of ``points``, in order
            rejected.append(outlier)
        return state

    out = _loop(step, regions, points, frames, progress, "ellipsoid")
    # a frame with nothing observed is not rejected (the constraints alone emptied it)
    return SetMemberTrack(problem, frames, out, np.array(rejected, dtype=bool) & observed, observed)


def run_ekf(
    problem: ekf.EKFProblem,
    mean: ArrayLike,
    std: ArrayLike,
    points: ArrayLike,
    *,
    frames: ArrayLike | None = None,
    config: ekf.EKFConfig | None = None,
    orientation: ArrayLike | None = None,
    progress: bool = False,
) -> EKFTrack:
    """EKF (with truncation and mirrored hypotheses) over a sequence.

    ``mean`` and ``std`` (n,) give the initial Gaussian over the state with velocities.
    """
    if not isinstance(problem, ekf.EKFProblem):
        raise TypeError(
            f"run_ekf needs an ekf.EKFProblem with the initial mean and std over the state "
            f"with velocities, got {type(problem).__name__} (run_setmember takes a "
            "setmember.ChainProblem and the initial intervals)"
        )
    config = config or ekf.EKFConfig()
    points = _check_points(points, problem.model)
    frames = _frame_numbers(points, frames)
    names = problem.layout.names
    for what, v in (("mean", mean), ("std", std)):
        arr = np.asarray(v, dtype=float)
        if arr.shape != (len(names),):
            raise ValueError(
                f"{what} must be ({len(names)},) over the state with velocities "
                f"({', '.join(names)}), got {arr.shape}"
            )
        if not np.isfinite(arr).all():
            raise ValueError(
                f"{what} of {names[int(np.flatnonzero(~np.isfinite(arr))[0])]} is not finite"
            )
    if (np.asarray(std, dtype=float) < 0).any():
        raise ValueError("std must be >= 0")
    hyp = ekf.initial_hypothesis(mean, std, orientation)
    hyps = [hyp]
    # the first frame goes through a whole step too: its prediction moves the angles by the
    # initial velocities and adds one frame of process noise, negligible next to the initial
    # spread
    hyps = ekf.step(problem, hyps, points[0], config)

    def step(state, obs):
        return ekf.step(problem, state, obs, config)

    out = _loop(step, hyps, points, frames, progress, "ekf")
    return EKFTrack(problem, frames, out)
