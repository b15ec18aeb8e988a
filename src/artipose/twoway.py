"""Stage 1 run forwards and then backwards, each frame's pose taken from the pass that
fits the silhouettes around it better (beyond the thesis; ``--two-way`` of ``artipose
track`` and ``artipose run``, not the default: it takes a second tracking run).

The tracker (:class:`artipose.rough.RoughTracker`) only looks back: once its palm has
drifted through a stretch of ambiguous silhouettes it may need many frames to find the
hand again, and the frames in between are lost. Run from the other end, the same
stretch is entered from the side where the track is good. :func:`backward_pass` starts a
second tracker at the forward track's last beam (its hand shape, no velocity) and steps
through the frames in reverse; :func:`two_way_path` keeps, per frame, the smoothed path
pose of the pass with the lower pixel disagreement (:func:`artipose.polish.disagreement`)
with the silhouettes of the :data:`WINDOW` frames around it; :func:`two_way_track` puts
both into a :class:`artipose.rough.Track` (``reverse``, ``path_source``, ``path_poses``),
whose :meth:`~artipose.rough.Track.path_frame` and
:meth:`~artipose.rough.Track.path_hypothesis` then read the pass each frame came from, so
that stage 2 takes a frame's features and feature assignment from one pass.

``python -m artipose.twoway --seeds 0 1 2 --jobs 2`` prints, per simulated scenario and
seed, the lost frames and keypoint error of the forward path, the backward path and the
two-way choice (:func:`evaluate_two_way`).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .polish import disagreement
from .rough import RoughTracker, Track, TrackConfig, reverse_index

__all__ = [
    "BackwardPass",
    "TwoWayPath",
    "backward_pass",
    "start_frame",
    "two_way_path",
    "two_way_track",
    "evaluate_two_way",
]

FORWARD, BACKWARD, NONE = 0, 1, -1  # TwoWayPath.source
WINDOW = 5  # frames whose disagreements decide a frame's pass (two_way_path)


@dataclass(frozen=True)
class BackwardPass:
    """The tracker run backwards from frame ``start`` of a forward track: ``track``'s
    frame ``j`` is the forward frame ``start - j``."""

    track: Track
    start: int

    def pose(self, k: int) -> NDArray[np.float64] | None:
        """(25,) the backward smoothed path's pose at forward frame ``k`` (None without)."""
        j = reverse_index(self.start, k, len(self.track.frames))
        return None if j is None else self.track.path_pose(j)


@dataclass(frozen=True)
class TwoWayPath:
    """Per frame the chosen pose (T, 25; NaN rows without one), the pass it came from
    (T,): :data:`FORWARD`, :data:`BACKWARD` or :data:`NONE`, and the two passes' pixel
    disagreements (T, 2) px² (NaN where a pass has no pose)."""

    poses: NDArray[np.float64]
    source: NDArray[np.int64]
    disagreement: NDArray[np.float64]

    def pose(self, k: int) -> NDArray[np.float64] | None:
        """(25,) the chosen pose at frame ``k`` (None where neither pass has one)."""
        return None if self.source[k] == NONE else self.poses[k]


def start_frame(forward: Track) -> int | None:
    """The frame a backward pass of ``forward`` starts from: its last frame with a beam
    (None when it has no shape or no such frame)."""
    if forward.shape is None:
        return None
    return next(
        (k for k in range(len(forward.frames) - 1, -1, -1) if forward.frames[k].hypotheses), None
    )


def backward_pass(
    masks: Sequence[NDArray[np.bool_] | None],
    forward: Track,
    config: TrackConfig | None = None,
) -> BackwardPass:
    """Track ``masks`` (T, H, W; None for an unreadable frame) backwards, starting from
    the beam of the forward track's last frame that has one (:meth:`RoughTracker.resume`,
    with that frame's observed wrist), through that frame again and down to frame 0.
    Raises ValueError when the forward track has no shape or no frame with a beam."""
    if forward.shape is None:
        raise ValueError("the forward track never initialised: nothing to start from")
    start = start_frame(forward)
    if start is None:
        raise ValueError("the forward track has no frame with hypotheses")
    fr = forward.frames[start]
    tracker = RoughTracker(config)
    tracker.resume(forward.shape, fr.hypotheses, None if fr.features is None else fr.features.wrist)
    for k in range(start, -1, -1):
        tracker.step(masks[k], None if masks[k] is not None else "unreadable frame")
    return BackwardPass(tracker.result(), start)


def _check_window(window: int) -> None:
    if not (isinstance(window, int) and window >= 1 and window % 2 == 1):
        raise ValueError(f"window must be an odd number of frames >= 1, not {window!r}")


def two_way_path(
    forward: Track,
    backward: BackwardPass,
    masks: Sequence[NDArray[np.bool_] | None],
    step_px: float = 2.0,
    window: int = WINDOW,
) -> TwoWayPath:
    """Per frame, the smoothed path pose of the pass that disagrees less with the
    silhouettes (:func:`artipose.polish.disagreement` on the forward hand's shape, the
    hand's side from the forward pose, a grid of ``step_px``), summed over the ``window``
    frames centred on it (odd; 1: the frame alone) where both passes have a pose; the
    forward pose on a tie or where it is the only one, the backward pose where only it
    exists. A pass is lost over a stretch of frames, while one frame's disagreement can
    favour the wrong pass by chance (the palm's depth flip has the same outline), so the
    choice looks at the frames around."""
    _check_window(window)
    T = len(forward.frames)
    poses = np.full((T, 25), np.nan)
    source = np.full(T, NONE, dtype=np.int64)
    d = np.full((T, 2), np.nan)
    pf = [forward.path_pose(k) for k in range(T)]
    pb = [backward.pose(k) for k in range(T)]
    for k in range(T):
        if pf[k] is not None and pb[k] is not None and masks[k] is not None:
            d[k] = disagreement(forward.shape, np.stack([pf[k], pb[k]]), masks[k], pf[k], step_px)
    both = ~np.isnan(d).any(axis=1)
    half = window // 2
    for k in range(T):
        if pf[k] is None and pb[k] is None:
            continue
        if pf[k] is None or pb[k] is None:
            poses[k], source[k] = (pf[k], FORWARD) if pf[k] is not None else (pb[k], BACKWARD)
            continue
        near = np.arange(max(0, k - half), min(T, k + half + 1))
        near = near[both[near]]
        total = d[near].sum(axis=0) if len(near) else np.zeros(2)
        if total[1] < total[0]:
            poses[k], source[k] = pb[k], BACKWARD
        else:
            poses[k], source[k] = pf[k], FORWARD
    return TwoWayPath(poses, source, d)


def _passes(
    forward: Track,
    masks: Sequence[NDArray[np.bool_] | None],
    config: TrackConfig | None,
    window: int,
) -> tuple[BackwardPass, TwoWayPath] | None:
    """:func:`backward_pass` and :func:`two_way_path`; None when the forward track has no
    shape or no beam to start from."""
    if start_frame(forward) is None:
        return None
    back = backward_pass(masks, forward, config)
    return back, two_way_path(forward, back, masks, window=window)


def two_way_track(
    forward: Track,
    masks: Sequence[NDArray[np.bool_] | None],
    config: TrackConfig | None = None,
    window: int = WINDOW,
) -> Track:
    """``forward`` with its path taken from both passes: :func:`backward_pass` from its
    last beam, then :func:`two_way_path`; the returned :class:`artipose.rough.Track`
    keeps the forward beams and ``best``, and carries the backward pass (``reverse``),
    the chosen poses (``path_poses``) and each frame's pass (``path_source``). A forward
    track with no shape or no beam is returned as it is."""
    passes = _passes(forward, masks, config, window)
    if passes is None:
        return forward
    back, both = passes
    return replace(
        forward,
        path_poses=both.poses,
        reverse=back.track,
        reverse_start=back.start,
        path_source=both.source,
    )


# ----------------------------------------------------------------------------- evaluation
SUMMARY_KEYS = ("mean_keypoint_error_rel", "lost_frames", "lost_frame_indices")


def _errors(shape, poses: Sequence[NDArray[np.float64] | None], truth: dict[str, Any]):
    """The :data:`SUMMARY_KEYS` of stage 1's metrics for a list of poses, and (T,) each
    pose's keypoint error in true palm lengths (inf where None)."""
    from .track import pose_errors, summarise_errors

    rows = pose_errors(shape, poses, truth)
    summary = summarise_errors(rows)
    rel = np.array([np.inf if r["rel"] is None else r["rel"] for r in rows])
    return {key: summary[key] for key in SUMMARY_KEYS}, rel


def _listed(values: NDArray[np.float64]) -> list:
    """Nested lists of floats, None for NaN and inf (JSON has neither)."""
    return [_listed(v) if np.ndim(v) else (float(v) if np.isfinite(v) else None) for v in values]


def evaluate_two_way(job: tuple[str, int, int, dict[str, Any], int]) -> dict[str, Any]:
    """``(scenario, seed, beam, TrackConfig overrides, window)``: the simulated sequence
    tracked forwards and backwards; the keypoint error (palm lengths) and lost frames of
    the forward path, the backward path and the two-way choice (:func:`two_way_path`
    with ``window``), the share of frames taken from the backward pass, and per frame
    (``per_frame``) both passes' disagreements, both keypoint errors and the choice."""
    from .handsim import truth_json
    from .track import simulate_and_track

    name, seed, beam, overrides, window = job
    seq, forward = simulate_and_track(name, seed, beam, overrides)
    truth = truth_json(seq)
    T = len(forward.frames)
    out: dict[str, Any] = {"scenario": name, "seed": seed, "beam": beam, "frames": T}
    out["forward"], rel_f = _errors(forward.shape, [forward.path_pose(k) for k in range(T)], truth)
    passes = _passes(forward, seq.masks, TrackConfig(beam=beam, **overrides), window)
    if passes is None:
        out["backward"] = out["two_way"] = out["forward"]
        out["backward_share"] = 0.0
        return out
    back, both = passes
    out["backward"], rel_b = _errors(forward.shape, [back.pose(k) for k in range(T)], truth)
    out["two_way"], _ = _errors(forward.shape, [both.pose(k) for k in range(T)], truth)
    out["backward_share"] = float(np.mean(both.source == BACKWARD))
    out["per_frame"] = {
        "disagreement_px2": _listed(both.disagreement),
        "keypoint_error_rel": _listed(np.stack([rel_f, rel_b], axis=1)),
        "source": both.source.tolist(),
    }
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m artipose.twoway``: forward, backward and two-way paths over scenarios
    and seeds."""
    import argparse

    from .cli import positive_int
    from .evaluation import add_run_arguments, map_jobs, total_interval
    from .track import add_track_overrides, parse_overrides

    parser = argparse.ArgumentParser(
        prog="python -m artipose.twoway",
        description="Track the simulated scenarios forwards and backwards and print the "
        "lost frames and keypoint errors of both paths and of the per-frame choice.",
    )
    add_run_arguments(parser, range(6))
    parser.add_argument("--beam", type=positive_int, default=5, help="beam width (default 5)")
    parser.add_argument(
        "--window",
        type=int,
        default=WINDOW,
        help=f"frames whose disagreements decide each frame's pass (odd; default {WINDOW})",
    )
    parser.add_argument("--json", help="also write the per-run numbers to this file")
    add_track_overrides(parser)
    args = parser.parse_args(argv)
    try:
        overrides = parse_overrides(args.set)
        TrackConfig(beam=args.beam, **overrides)
        _check_window(args.window)
    except (ValueError, TypeError) as err:
        parser.error(str(err))
    work = [(n, s, args.beam, overrides, args.window) for n in args.scenarios for s in args.seeds]
    rows = map_jobs(evaluate_two_way, work, args.jobs, progress=True)
    heads = "".join(f"{p + ' lost/rel':>20s}" for p in ("forward", "backward", "two-way"))
    print(f"{'scenario':17s} {'seed':>4s}{heads}{'from backward':>15s}")
    for m in rows:
        cells = ""
        for p in ("forward", "backward", "two_way"):
            rel = m[p]["mean_keypoint_error_rel"]
            cells += f"{m[p]['lost_frames']:13d} {float('nan') if rel is None else rel:6.3f}"
        print(f"{m['scenario']:17s} {m['seed']:4d}{cells}{m['backward_share']:15.0%}")
    for name in args.scenarios:
        sel = [m for m in rows if m["scenario"] == name]
        parts = []
        for p in ("forward", "backward", "two_way"):
            lost = [m[p]["lost_frames"] for m in sel]
            rel = [
                m[p]["mean_keypoint_error_rel"]
                for m in sel
                if m[p]["mean_keypoint_error_rel"] is not None
            ]
            lo, hi = total_interval(lost)
            parts.append(f"{p} lost {sum(lost)} (95 % {lo:.0f}-{hi:.0f}), rel {np.mean(rel):.3f}")
        print(f"total {name:17s} over {len(sel)} seeds: " + "; ".join(parts))
    if args.json:
        from .output import write_json

        write_json(args.json, rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
