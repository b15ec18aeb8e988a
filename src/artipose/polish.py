"""A pixel polish of stage 1's chosen poses (beyond the thesis).

Stage 1 scores candidates by part (sec. 2.6): the palm by its overhang, a finger by its
protrusion's tip and axis or, without one, by its own overhang; fingers 2-5 bend with
equal flexion angles (sec. 2.5.1). A finger with no protrusion is then free anywhere
inside the silhouette, and the silhouette it leaves uncovered counts only in the
whole-hand re-ranking. The polish takes one chosen pose and lowers the whole hand's pixel
disagreement with the silhouette,

    d(θ) = |model(θ) \\ S| + |S ∩ H \\ model(θ)|   (px², on a grid of ``step_px``)

the model's pixels outside the silhouette ``S`` plus the silhouette's pixels on the hand's
side ``H`` of the wrist line (the starting pose's, so that the arm does not count) that
the model leaves uncovered, by coordinate descent: per pass, a line search of each of
the palm's five parameters, a grid over the thumb's CMC flexion, CMC abduction and
distal flexion (MCP = IP, as the tracker's thumb), then a line search of each of fingers
2-5 along its equal flexion. Every grid holds the current pose, so ``d`` never grows;
every angle stays within its joint range (:func:`artipose.hand.pose_limits`). The
abductions of fingers 2-5 are left as they are.

``PolishConfig.finger_split`` searches fingers 2-5 on a grid over MCP and PIP flexion
instead (the DIP at ``dip_ratio`` of the PIP, the hand's coupling). Measured on the four
simulated scenarios, it gives slightly lower keypoint errors but higher joint-angle
errors: with the tracker's phalanx lengths off by up to 15 %, the split bends a finger to
put its joints where the wrong lengths cannot, so it is not the default.

:class:`artipose.rough.RoughTracker` polishes the poses of its output
(:attr:`artipose.rough.TrackConfig.polish`): each frame's hypothesis on the smoothed path
and its best one. Inside the search (:attr:`artipose.rough.TrackConfig.search_polish`)
each frame's best hypothesis is polished as well, and the polished pose joins the beam
beside the one found, so that the next frame's predictions start from both.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .hand import HandShape, palm_rotation, pose_limits
from .render import batch_window, image_window, render_masks, sample_mask

__all__ = ["PolishConfig", "disagreement", "disagreement_share", "polish_pose"]

_DEG = np.pi / 180.0


@dataclass(frozen=True)
class PolishConfig:
    """Settings of :func:`polish_pose` (angles in degrees, lengths in px).

    ``palm_steps``: the line-search step of the wrist's ``u``, ``v`` and of ``phi``,
    ``psi``, ``chi``, each searched ``palm_reach`` steps either way; ``finger_step`` and
    ``finger_reach``: the steps of fingers 2-5 (along their equal flexion, or on both axes
    of the MCP-PIP grid); ``thumb_steps`` and ``thumb_reach``: the thumb's grid over CMC
    flexion, CMC abduction and distal flexion; ``passes``: at most this many rounds (it
    stops after a round that moved nothing);
    ``finger_split``: fingers 2-5 on the MCP-PIP grid (the DIP at ``dip_ratio`` of the
    PIP), or, when False, along their equal flexion only (the tracker's own restriction).
    """

    step_px: float = 2.0
    passes: int = 3
    palm_steps: tuple[float, float, float, float, float] = (1.0, 1.0, 2.0, 3.0, 3.0)
    palm_reach: int = 3
    finger_step: float = 6.0
    finger_reach: int = 2
    thumb_steps: tuple[float, float, float] = (5.0, 5.0, 6.0)
    thumb_reach: int = 1
    dip_ratio: float = 2.0 / 3.0
    finger_split: bool = False

    def __post_init__(self) -> None:
        if self.step_px <= 0 or self.passes < 0:
            raise ValueError("step_px must be > 0 and passes >= 0")
        if min(self.palm_reach, self.finger_reach, self.thumb_reach) < 0:
            raise ValueError("the reaches must be >= 0")


def _hand_side(reference: NDArray[np.float64], u: NDArray, v: NDArray) -> NDArray[np.bool_]:
    """(len(v), len(u)) the grid points on the hand's side of ``reference``'s wrist line."""
    axis = palm_rotation(reference[2:5])[:2, 1]
    axis = axis / max(float(np.hypot(*axis)), 1e-9)
    return ((u[None, :] - reference[0]) * axis[0] + (v[:, None] - reference[1]) * axis[1]) >= 0.0


def disagreement(
    shape: HandShape,
    poses: NDArray[np.float64],
    mask: NDArray[np.bool_],
    reference: NDArray[np.float64],
    step_px: float = 2.0,
) -> NDArray[np.float64]:
    """(N,) the pixel disagreement ``d`` (module notes, px²) of ``poses`` (N, 25) with the
    silhouette ``mask`` (H, W), the hand's side taken from ``reference`` (25,). Counted on
    the grid of the whole frame's multiples of ``step_px`` (rounded to an integer); the
    model is rendered only in a window around the poses."""
    reference = np.asarray(reference, float)
    return _Scorer(shape, mask, reference, step_px)(poses)


def disagreement_share(
    shape: HandShape, pose: NDArray[np.float64], mask: NDArray[np.bool_], step_px: float = 2.0
) -> float:
    """The pixel disagreement ``d`` of one ``pose`` (25,) with the silhouette ``mask``
    (H, W) (its own wrist line taken for the hand's side) over the silhouette's area on
    the hand's side: 0 where model and silhouette agree; a diagnostic of how well a pose
    explains its frame that needs no ground truth. NaN where the hand's side holds no
    silhouette."""
    pose = np.asarray(pose, float)
    scorer = _Scorer(shape, mask, pose, step_px)
    if scorer.on_side == 0:
        return float("nan")
    return float(scorer(pose[None])[0] / (scorer.on_side * scorer.step**2))


class _Scorer:
    """:func:`disagreement` for one silhouette and reference, the frame's count of
    silhouette points on the hand's side computed once."""

    def __init__(self, shape: HandShape, mask, reference, step_px: float) -> None:
        self.shape, self.mask, self.reference = shape, mask, reference
        h, w = mask.shape
        full = image_window(w, h, max(1, int(round(step_px))))
        self.step = full.step
        sil = sample_mask(mask, full)
        self.on_side = int((sil & _hand_side(reference, *full.points())).sum())

    def __call__(self, poses: NDArray[np.float64]) -> NDArray[np.float64]:
        poses = np.atleast_2d(np.asarray(poses, float))
        step = self.step
        win = batch_window(self.shape, poses, step=step, margin=3.0)
        model = render_masks(self.shape, poses, win, single=True)
        sil = sample_mask(self.mask, win)
        side = _hand_side(self.reference, *win.points())
        over = (model & ~sil[None]).sum(axis=(1, 2))
        covered = (model & (sil & side)[None]).sum(axis=(1, 2))
        return (over + self.on_side - covered).astype(float) * step * step


def _block(
    pose: NDArray[np.float64], cols: list[int], steps: NDArray[np.float64], reach: int
) -> NDArray[np.float64]:
    """(G, 25): ``pose`` first, then the full grid ``pose[cols] + k * steps``, |k| <= reach."""
    offs = np.arange(-reach, reach + 1)
    grid = np.stack(np.meshgrid(*[offs * s for s in steps], indexing="ij"), -1)
    grid = grid.reshape(-1, len(cols))
    cand = np.repeat(pose[None], len(grid) + 1, axis=0)
    cand[1:, cols] += grid
    return cand


def polish_pose(
    shape: HandShape,
    pose: NDArray[np.float64],
    mask: NDArray[np.bool_],
    config: PolishConfig | None = None,
) -> tuple[NDArray[np.float64], float, float]:
    """Polish ``pose`` (25,) against the silhouette ``mask`` (module notes).

    Returns the polished pose (25,) and the disagreement ``d`` (px²) before and after.
    """
    config = config or PolishConfig()
    start = np.asarray(pose, float).copy()
    lim = pose_limits()
    score = _Scorer(shape, mask, start, config.step_px)
    current = start.copy()
    first = float(score(current[None])[0])
    best = first

    def scored(cand: NDArray[np.float64]) -> NDArray[np.float64]:
        cand[:, 5:] = np.clip(cand[:, 5:], lim[5:, 0], lim[5:, 1])
        return score(cand)

    def choose(cand: NDArray[np.float64], d: NDArray[np.float64] | None = None) -> None:
        nonlocal current, best
        d = scored(cand) if d is None else d
        i = int(np.argmin(d))  # the current pose is row 0: d never grows
        if d[i] < best:
            current, best = cand[i].copy(), float(d[i])

    palm_steps = np.array(config.palm_steps) * np.array([1, 1, _DEG, _DEG, _DEG])
    step = config.finger_step * _DEG
    for _ in range(config.passes):
        before_pass = best
        # the palm: every single-parameter move in one batch, the best one taken
        palm = [current[None]]
        for k in range(5):
            palm.append(_block(current, [k], palm_steps[k : k + 1], config.palm_reach)[1:])
        choose(np.concatenate(palm))
        thumb = _block(current, [5, 6, 7], np.array(config.thumb_steps) * _DEG, config.thumb_reach)
        thumb[1:, 8] = thumb[1:, 7]
        choose(thumb)
        # fingers 2-5: their moves in one batch, each finger's best taken together when
        # that lowers d further than the best single move (they barely overlap)
        blocks, owner = [current[None]], [-1]
        for f in range(1, 5):
            b = 5 + 4 * f
            if config.finger_split:
                cand = _block(current, [b, b + 2], np.array([step, step]), config.finger_reach)
                cand[1:, b + 3] = config.dip_ratio * np.clip(cand[1:, b + 2], lim[b + 2, 0], None)
            else:
                cand = _block(current, [b], np.array([step]), config.finger_reach)
                cand[1:, b + 2] = cand[1:, b + 3] = cand[1:, b]
            blocks.append(cand[1:])
            owner += [f] * (len(cand) - 1)
        cand = np.concatenate(blocks)
        d = scored(cand)
        owner_arr = np.array(owner)
        joint = current.copy()
        for f in range(1, 5):
            idx = np.flatnonzero(owner_arr == f)
            if len(idx) and d[idx].min() < d[0]:
                cols = 5 + 4 * f + np.arange(4)
                joint[cols] = cand[idx[np.argmin(d[idx])], cols]
        choose(cand, d)
        if not np.array_equal(joint, current):
            choose(np.stack([current, joint]))
        if best == before_pass:  # a pass that moved nothing: the next would not either
            break
    return current, first, best
