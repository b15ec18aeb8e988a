"""The combined system (thesis ch. 6): stage 1 (:mod:`artipose.rough`) into the hand's
stage 2 (:mod:`artipose.handrefine`) on one sequence — the ``artipose run`` job.

Data flow: frames -> silhouettes -> features -> beam of rough poses and the smoothed
best path (stage 1, written to ``DIR/stage1``) -> per finger, the observations that the
path's correspondences fix (base joint, matched protrusion end, axis line) -> guaranteed
bounds on the phalanx lengths and flexion angles -> the refined pose (stage 1's palm; each
observed finger's flexions and abduction fitted to its protrusion's end and axis
(:mod:`artipose.handfit`) and smoothed over time, the flexions clipped to their bounds;
lengths at the middle of their final bounds) -> keypoints in 2-D and 3-D with a depth
range -> files in ``DIR``:

* ``refined.json``: per finger the initial and final length bounds (px), per frame the
  bounds of the three flexion angles (rad) and the lengths, the number of regions (the
  depth-flip hypotheses of stage 2) and which joint the silhouette fixed;
* ``keypoints.json`` / ``keypoints.csv``: per frame the 21 keypoints (MediaPipe order)
  of the refined model in 2-D (px) and 3-D (camera frame, px; depth relative to the
  wrist) with each finger joint's sampled depth range;
* ``lengths.png``, ``angles.png``: the bounds over time (and the truth when known);
* ``metrics.json`` when ``truth.json`` is beside INPUT: ``rough`` (stage 1's smoothed
  path) and ``refined`` errors with the same keys, and ``lengths`` (containment of the
  true phalanx lengths in the final bounds, widths against the initial widths).
"""

from __future__ import annotations

import csv
import io
import math
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .hand import (
    ANGLE_NAMES,
    FINGERS,
    FLEXION_NAMES,
    KEYPOINT_NAMES,
    HandShape,
    keypoints,
)
from .handrefine import (
    ANGLE_INDEX,
    FingerObservation,
    HandRefineConfig,
    HandRefinement,
    contains_truth,
    refine_hand,
)
from .rough import Track, TrackConfig

__all__ = [
    "PipelineReport",
    "default_sequence",
    "run_pipeline",
    "evaluate_refinement",
    "bound_widths",
]

PHALANX_NAMES = (
    ("metacarpal", "proximal", "distal"),
    *((("proximal", "middle", "distal"),) * 4),
)


def default_sequence() -> Path:
    """The bundled sequence ``artipose run`` uses without INPUT: the simulated
    ``finger-bend`` scenario (seed 0, 40 frames of 320x240 silhouettes and truth.json)."""
    return Path(str(resources.files("artipose") / "data" / "sequences" / "finger-bend"))


@dataclass(frozen=True)
class PipelineReport:
    """The result of :func:`run_pipeline`: the output folder, the files written (relative
    to it), the metrics (None without truth), a summary (frames, statuses, each stage's
    seconds per frame, ``truth_note``) and the stage-2 result itself."""

    out_dir: Path
    written: tuple[str, ...]
    metrics: dict[str, Any] | None
    summary: dict[str, Any] = field(default_factory=dict)
    refinement: HandRefinement | None = field(default=None, repr=False)


# ----------------------------------------------------------------------------- evaluation
def _refined_poses(track: Track, ref: HandRefinement) -> list[NDArray[np.float64] | None]:
    out: list[NDArray[np.float64] | None] = []
    for k in range(len(track.frames)):
        pose = track.path_pose(k)
        out.append(None if pose is None else ref.refined_pose(k, pose))
    return out


def _flexion_error(poses: Sequence[NDArray[np.float64] | None], truth: Mapping[str, Any]):
    idx = np.array([5 + 4 * f + a for f in range(5) for a in ANGLE_INDEX])
    errs = [
        np.abs(p[idx] - np.asarray(fr["pose"], float)[idx])
        for p, fr in zip(poses, truth["frames"], strict=False)
        if p is not None
    ]
    return math.degrees(float(np.mean(errs))) if errs else None


def evaluate_refinement(
    track: Track, ref: HandRefinement, truth: Mapping[str, Any]
) -> dict[str, Any]:
    """``metrics.json`` of a run against the truth of :func:`artipose.handsim.load_truth`.

    ``rough`` and ``refined`` hold the same keys (stage 1's, plus
    ``mean_flexion_error_deg`` over the 15 flexion angles that stage 2 bounds); the
    refined keypoints use the refined lengths. ``lengths``: per phalanx whether its final
    bound holds the true length, ``contained_fraction``, ``mean_width_px`` against
    ``initial_mean_width_px`` and their ``width_ratio``. ``state_containment``: per
    finger the fraction of frames with regions whose regions hold the finger's whole
    true state (base point, plane rotation, angles, lengths).
    """
    from .track import best_pose, pose_errors, summarise_errors

    true_lengths = np.asarray(truth["lengths"], float)
    rough = [best_pose(track, k, "smoothed") for k in range(len(track.frames))]
    refined = _refined_poses(track, ref)
    m_rough = summarise_errors(pose_errors(track.shape, rough, truth))
    m_rough["mean_flexion_error_deg"] = _flexion_error(rough, truth)
    m_ref = summarise_errors(pose_errors(ref.refined_shape(), refined, truth))
    m_ref["mean_flexion_error_deg"] = _flexion_error(refined, truth)

    final = ref.final_lengths()
    init = ref.initial_lengths
    inside = (final[..., 0] <= true_lengths + 1e-9) & (true_lengths <= final[..., 1] + 1e-9)
    width = final[..., 1] - final[..., 0]
    init_width = init[..., 1] - init[..., 0]
    true_shape = _true_shape(track.shape, truth)
    poses = [np.asarray(fr["pose"], float) for fr in truth["frames"]]
    state = {}
    for f, ft in enumerate(ref.fingers):
        held = [
            contains_truth(ft, k, true_shape, poses[k], f)
            for k in range(min(len(poses), len(ft.regions)))
        ]
        known = [h for h in held if h is not None]
        state[FINGERS[f]] = float(np.mean(known)) if known else None
    return {
        "scenario": truth.get("scenario"),
        "seed": truth.get("seed"),
        "frames": len(track.frames),
        "rough": m_rough,
        "refined": m_ref,
        "lengths": {
            "contained": {
                FINGERS[f]: {PHALANX_NAMES[f][j]: bool(inside[f, j]) for j in range(3)}
                for f in range(5)
            },
            "contained_fraction": float(inside.mean()),
            "mean_width_px": float(width.mean()),
            "initial_mean_width_px": float(init_width.mean()),
            "width_ratio": float(width.mean() / init_width.mean()),
            "true_px": true_lengths,
            "final_px": final,
        },
        "state_containment": state,
    }


def _true_shape(shape: HandShape, truth: Mapping[str, Any]) -> HandShape:
    """Stage 1's hand with the truth's palm length, phalanx lengths and radii."""
    from dataclasses import replace

    scaled = shape.scaled(float(truth["palm_length"]) / shape.palm_length)
    return replace(
        scaled,
        lengths=np.asarray(truth["lengths"], float),
        radii=np.asarray(truth["radii"], float),
    )


# ----------------------------------------------------------------------------- outputs
def _depth_ranges(ref: HandRefinement, k: int, samples: int = 128) -> NDArray[np.float64]:
    """(5, 3, 2) depth range of each finger's three outer joints relative to its base
    (px, + away from the camera), sampled over the guide box of each region at frame
    ``k`` (with its corners in the angles); NaN without regions. Sampled, not bounded."""
    from .geometry import matrix_from_quaternion, matrix_from_rotation_vector

    out = np.full((5, 3, 2), np.nan)
    rng = np.random.default_rng(k)
    for f, ft in enumerate(ref.fingers):
        regs = ft.regions[k]
        if not regs:
            continue
        lay = ft.problem.layout
        n = lay.size
        depths = []
        for r in regs:
            lo, hi = r.lower[:n], r.upper[:n]
            X = rng.uniform(lo, hi, (samples, n))
            X[0] = r.center.clip(lo, hi)
            rot = matrix_from_quaternion(r.orientation) @ matrix_from_rotation_vector(
                X[:, lay.omega]
            )
            ts = np.cumsum(X[:, lay.theta], axis=1)
            rr = X[:, lay.r]
            z = rr * (rot[:, 2, 0, None] * np.cos(ts) + rot[:, 2, 1, None] * np.sin(ts))
            depths.append(np.cumsum(z, axis=1))
        d = np.concatenate(depths)
        out[f, :, 0], out[f, :, 1] = d.min(axis=0), d.max(axis=0)
    return out


def _refined_json(
    ref: HandRefinement,
    truth: Mapping[str, Any] | None,
    refined: Sequence[NDArray[np.float64] | None],
):
    fingers = []
    final = ref.final_lengths()
    for f, ft in enumerate(ref.fingers):
        lo, hi = ft.bounds()
        counts = ft.counts()
        rejected = np.zeros(len(ft.regions), bool) if ft.rejected is None else ft.rejected
        frames = []
        for k in range(len(ft.regions)):
            o = ft.observations[k]
            entry: dict[str, Any] = {"frame": k, "regions": int(counts[k])}
            if counts[k]:
                entry["angles"] = {FLEXION_NAMES[f][j]: [lo[k, j], hi[k, j]] for j in range(3)}
                entry["lengths"] = {
                    PHALANX_NAMES[f][j]: [lo[k, 3 + j], hi[k, 3 + j]] for j in range(3)
                }
            pose = refined[k] if k < len(refined) else None
            if pose is not None:  # the point estimate: the fit, flexions within the bounds
                entry["refined"] = {
                    ANGLE_NAMES[4 * f + a]: float(pose[5 + 4 * f + a]) for a in range(4)
                }
            entry["observed"] = (
                None if o is None else {"matched_joint": o.joint, "lines": len(o.lines) - 2}
            )
            entry["rejected"] = bool(rejected[k])
            frames.append(entry)
        fingers.append(
            {
                "finger": FINGERS[f],
                "phalanges": list(PHALANX_NAMES[f]),
                "angles": list(FLEXION_NAMES[f]),
                "initial_lengths_px": ref.initial_lengths[f],
                "final_lengths_px": final[f],
                "true_lengths_px": None if truth is None else np.asarray(truth["lengths"])[f],
                "max_regions": int(counts.max()) if len(counts) else 0,
                "rejected_frames": [int(k) for k in np.flatnonzero(rejected)],
                "frames": frames,
            }
        )
    return {
        "units": {"lengths": "px", "angles": "rad"},
        "palm_length_px": ref.shape.palm_length,
        "fingers": fingers,
    }


def _keypoints_json(ref: HandRefinement, refined) -> tuple[dict, str]:
    shape = ref.refined_shape()
    rows = []
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["frame", "keypoint", "u", "v", "depth", "depth_min", "depth_max"])
    for k, pose in enumerate(refined):
        if pose is None:
            rows.append({"frame": k, "keypoints": None})
            continue
        kp = keypoints(shape, pose)
        kp[:, 2] -= kp[0, 2]
        rng = _depth_ranges(ref, k)
        base_depth = kp[1::4, 2]  # thumb CMC, index MCP, ...
        dmin = np.full(21, np.nan)
        dmax = np.full(21, np.nan)
        for f in range(5):
            for j in range(3):
                i = 2 + 4 * f + j
                dmin[i] = base_depth[f] + rng[f, j, 0]
                dmax[i] = base_depth[f] + rng[f, j, 1]
        rows.append(
            {
                "frame": k,
                "keypoints": [
                    {
                        "name": KEYPOINT_NAMES[i],
                        "uv": kp[i, :2],
                        "xyz": kp[i],
                        "depth_range": [dmin[i], dmax[i]],
                    }
                    for i in range(21)
                ],
            }
        )
        for i in range(21):
            w.writerow(
                [k, KEYPOINT_NAMES[i]]
                + [f"{v:.3f}" if np.isfinite(v) else "" for v in (*kp[i], dmin[i], dmax[i])]
            )
    doc = {
        "coordinates": "camera (x right, y down, z away from the camera), px; depth relative "
        "to the wrist; depth_range sampled over stage 2's regions (finger joints only)",
        "keypoint_names": list(KEYPOINT_NAMES),
        "frames": rows,
    }
    return doc, buf.getvalue()


def finger_seen(o: FingerObservation | None) -> bool:
    """Whether an observation shows the finger itself: its protrusion's end matched to a
    joint or its axis (a line beyond the base joint's two), not only its base from the
    palm."""
    return o is not None and (o.joint > 0 or len(o.lines) > 2)


def _plot(
    path: Path,
    ref: HandRefinement,
    truth,
    which: str,
    refined: Sequence[NDArray[np.float64] | None] = (),
) -> None:
    """``lengths.png`` or ``angles.png``: per phalanx the bounds over time (the band),
    with the colours of ``report.html``: the refined angles (the fit) in black, the
    truth green and dashed; the initial length bounds dotted; the frames where the
    silhouette showed nothing of the finger (:func:`finger_seen`: its base only, or no
    observation) shaded, those rejected as outliers (rule 3) ticked red."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    from .output import atomic_path, figure
    from .viz import flag_runs

    fig, axes = figure(5, 3, figsize=(11, 11.5), sharex=True, layout="constrained")
    T = len(ref.fingers[0].regions)
    t = np.arange(T)
    true_lengths = None if truth is None else np.asarray(truth["lengths"], float)
    true_poses = None if truth is None else np.array([fr["pose"] for fr in truth["frames"]])
    shown = {"bounds"}
    for f, ft in enumerate(ref.fingers):
        lo, hi = ft.bounds()
        unseen = np.array([not finger_seen(o) for o in ft.observations], bool)
        rejected = np.zeros(T, bool) if ft.rejected is None else np.asarray(ft.rejected, bool)
        for j in range(3):
            ax = axes[f, j]
            for a, b in flag_runs(unseen):
                ax.axvspan(a - 0.5, b + 0.5, color="0.5", alpha=0.15, lw=0)
                shown.add("unseen")
            if rejected.any():
                ax.plot(
                    t[rejected],
                    np.zeros(int(rejected.sum())),
                    "|",
                    color="tab:red",
                    ms=8,
                    mew=1.5,
                    transform=ax.get_xaxis_transform(),
                    clip_on=False,
                )
                shown.add("rejected")
            col = 3 + j if which == "lengths" else j
            scale = 1.0 if which == "lengths" else 180.0 / math.pi
            ax.fill_between(
                t,
                lo[:, col] * scale,
                hi[:, col] * scale,
                alpha=0.3,
                step="mid",
                color="tab:blue",
                lw=0,
            )
            if which == "lengths":  # drawn over the band, which often reaches them
                for bound in ref.initial_lengths[f, j]:
                    ax.axhline(bound, color="0.2", lw=0.9, ls=":", zorder=3)
                shown.add("initial")
                if true_lengths is not None:
                    ax.axhline(true_lengths[f, j], color="#2e9e44", lw=1.4, ls="--", zorder=4)
                ax.set_title(f"{FINGERS[f]} {PHALANX_NAMES[f][j]} (px)", fontsize=9)
            else:
                a = 5 + 4 * f + ANGLE_INDEX[j]
                est = np.array([np.nan if p is None else p[a] for p in refined] or [np.nan])
                if np.isfinite(est).any():
                    ax.plot(t[: len(est)], np.degrees(est), color="#1d232b", lw=1.0)
                    shown.add("estimate")
                if true_poses is not None:
                    n = min(T, len(true_poses))
                    ax.plot(t[:n], np.degrees(true_poses[:n, a]), color="#2e9e44", lw=1.2, ls="--")
                ax.set_title(f"{FLEXION_NAMES[f][j]} (deg)", fontsize=9)
    from matplotlib.ticker import MaxNLocator

    for ax in axes[-1]:
        ax.set_xlabel("frame")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    if truth is not None:
        shown.add("truth")
    legend = {
        "bounds": Patch(color="tab:blue", alpha=0.3, label="bounds (all regions)"),
        "initial": Line2D([], [], color="0.2", lw=0.9, ls=":", label="initial bounds"),
        "estimate": Line2D([], [], color="#1d232b", lw=1.0, label="refined (the fit)"),
        "truth": Line2D([], [], color="#2e9e44", lw=1.4, ls="--", label="truth"),
        "unseen": Patch(color="0.5", alpha=0.15, label="finger not seen (its base only)"),
        "rejected": Line2D(
            [],
            [],
            color="tab:red",
            marker="|",
            ls="",
            ms=8,
            mew=1.5,
            label="observation rejected (rule 3)",
        ),
    }
    handles = [h for key, h in legend.items() if key in shown]
    fig.legend(
        handles=handles, loc="outside lower center", ncol=len(handles), fontsize=8, frameon=False
    )
    fig.suptitle(
        f"stage 2: {'phalanx lengths' if which == 'lengths' else 'flexion angles'} over time"
    )
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=90, format="png")


def _report(
    out: Path, track: Track, ref: HandRefinement, truth, metrics, refined, title: str
) -> None:
    """``DIR/report.html``: stage 1's page (overlays, beam, beam tree) with stage 2's
    bounds of every phalanx length and flexion angle (one band per region), its regions
    per finger in each frame's table, and the stage-2 figures."""
    from dataclasses import replace

    from .report import RangeSeries, report_from_track, write_report

    base = report_from_track(out / "stage1", truth=truth, title=title)
    T = len(track.frames)
    frames = np.arange(T)
    true_poses = None if truth is None else np.array([fr["pose"] for fr in truth["frames"]])
    true_lengths = None if truth is None else np.asarray(truth["lengths"], float)
    series = []
    for f, ft in enumerate(ref.fingers):
        lay = ft.problem.layout
        R = max(1, int(ft.counts().max()))
        for j in range(3):
            for kind in ("length", "angle"):
                idx = (lay.r if kind == "length" else lay.theta).start + j
                lo = np.full((T, R), np.nan)
                hi = np.full((T, R), np.nan)
                for k, regs in enumerate(ft.regions):
                    for r, reg in enumerate(regs[:R]):
                        lo[k, r], hi[k, r] = reg.lower[idx], reg.upper[idx]
                if kind == "length":
                    truth_line = None
                    if true_lengths is not None:
                        truth_line = np.full(T, true_lengths[f, j])
                    series.append(
                        RangeSeries(
                            f"{FINGERS[f]} {PHALANX_NAMES[f][j]}",
                            frames,
                            lo,
                            hi,
                            truth=truth_line,
                            unit="px",
                            group="stage 2: phalanx lengths (px)",
                        )
                    )
                    continue
                a = 5 + 4 * f + ANGLE_INDEX[j]
                est = np.array([np.nan if p is None else p[a] for p in refined])
                truth_line = None
                if true_poses is not None:
                    truth_line = np.full(T, np.nan)
                    n = min(T, len(true_poses))
                    truth_line[:n] = true_poses[:n, a]
                series.append(
                    RangeSeries(
                        FLEXION_NAMES[f][j],
                        frames,
                        np.degrees(lo),
                        np.degrees(hi),
                        truth=None if truth_line is None else np.degrees(truth_line),
                        estimate=np.degrees(est),
                        unit="deg",
                        group="stage 2: flexion angles (deg)",
                    )
                )
    shown = [fr.index for fr in base.frames]
    rows = []
    for i, k in enumerate(shown):
        extra = []
        for f, ft in enumerate(ref.fingers):
            o = ft.observations[k] if k < len(ft.observations) else None
            rejected = ft.rejected is not None and k < len(ft.rejected) and bool(ft.rejected[k])
            if o is None:
                seen = "none"
            elif not o.joint:
                seen = "base only"
            else:
                seen = f"end at joint {o.joint}" + (" (tip)" if o.joint == 3 else "")
            extra.append(
                {
                    "#": f"stage 2: {FINGERS[f]}",
                    "regions": len(ft.regions[k]) if k < len(ft.regions) else 0,
                    "observation": seen + (", rejected (rule 3)" if rejected else ""),
                    "axis lines": None if o is None else len(o.lines) - 2,
                }
            )
        old = list(base.hypotheses[i]) if base.hypotheses else []
        rows.append(old + extra)
    summary = dict(base.summary)
    if metrics is not None:
        ln = metrics["lengths"]
        summary["stage 2: true lengths in bounds"] = f"{ln['contained_fraction']:.0%} of 15"
        summary["stage 2: mean length width (px)"] = (
            f"{ln['mean_width_px']:.3g} of {ln['initial_mean_width_px']:.3g} initially"
        )
        for key in ("rough", "refined"):
            summary[f"{key}: joint angle error (deg)"] = metrics[key]["mean_joint_angle_error_deg"]
    figures = dict(base.figures)
    figures["Stage 2: phalanx lengths"] = out / "lengths.png"
    figures["Stage 2: flexion angles"] = out / "angles.png"
    report = replace(
        base,
        ranges=[*series, *base.ranges],
        hypotheses=rows,
        summary=summary,
        figures=figures,
        notes=(base.notes + " " if base.notes else "")
        + "Stage 2 bounds: one band per region (depth-flip hypotheses); the estimate is "
        "the finger's fit to its protrusion (from stage 1's angles, smoothed over time) "
        "clipped to its bound. Stage 2's rows: the finger's regions at the frame, what "
        "stage 1 fixed (none; the base joint only; the base and the protrusion's end at "
        "the finger's joint 1-3, 3 the tip; rejected: no region fits it, left out) and "
        "how many axis lines.",
    )
    write_report(out / "report.html", report)


# ----------------------------------------------------------------------------- the job
# every file run_pipeline may write into DIR beside stage1/ (one left by an earlier run
# and not written is removed)
OUTPUTS = (
    "refined.json",
    "keypoints.json",
    "keypoints.csv",
    "lengths.png",
    "angles.png",
    "metrics.json",
    "report.html",
)


def run_pipeline(
    input_path: str | os.PathLike[str] | None,
    out_dir: str | os.PathLike[str],
    *,
    beam: int = 5,
    side: str = "right",
    as_mask: bool = False,
    constraints: str | os.PathLike[str] | None = None,
    config: HandRefineConfig | None = None,
    progress: bool = True,
    track_config: TrackConfig | None = None,
    two_way: bool = False,
    select: range | None = None,
    dark_hand: bool = False,
) -> PipelineReport:
    """Stage 1 then stage 2 on INPUT (None: :func:`default_sequence`); results in DIR.

    ``two_way``: stage 1 forwards and backwards (:func:`artipose.track.run_track`); stage
    2 then takes each frame's observations from the pass the path takes it from.
    ``as_mask``, ``dark_hand``: how frames become silhouettes, as for ``run_track``.

    ``constraints``: a hand constraints file (default: the packaged one, see
    :func:`artipose.skeletons.finger_rules`); ``track_config``: stage 1's settings (its
    ``beam`` and ``side`` replaced by the arguments); a bad file raises
    :class:`artipose.modelfile.InputError` before any frame is read. The stage-1 outputs
    go to ``DIR/stage1`` (see :func:`artipose.track.run_track`).
    """
    from .frames import truth_path
    from .handsim import load_truth
    from .modelfile import InputError
    from .output import atomic_path, staged_dir, write_json
    from .track import OUTPUTS as TRACK_OUTPUTS
    from .track import run_track, select_truth

    if input_path is None:
        input_path = default_sequence()
        as_mask, dark_hand = True, False  # the bundled sequence's frames are masks
    rules = _load_rules(constraints)
    final = Path(out_dir)
    managed = (*OUTPUTS, *(f"stage1/{name}" for name in TRACK_OUTPUTS))
    # into a folder of its own first: an interrupted run leaves DIR as it was
    with staged_dir(final, managed) as out:
        t0 = time.perf_counter()
        stage1 = run_track(
            input_path,
            out / "stage1",
            beam=beam,
            side=side,
            as_mask=as_mask,
            progress=progress,
            config=track_config,
            two_way=two_way,
            select=select,
            dark_hand=dark_hand,
        )
        t1 = time.perf_counter()
        track = stage1.track
        started = track is not None and track.shape is not None
        if started:
            ref = refine_hand(track, rules, config, progress=progress)
            t2 = time.perf_counter()
            tpath = truth_path(input_path)
            truth = select_truth(load_truth(tpath), select) if tpath is not None else None
            if stage1.metrics is None:
                truth = None  # stage 1 did not compare it (another image size)
            written = [f"stage1/{name}" for name in stage1.written]
            refined = _refined_poses(track, ref)
            write_json(out / "refined.json", _refined_json(ref, truth, refined))
            written.append("refined.json")
            doc, table = _keypoints_json(ref, refined)
            write_json(out / "keypoints.json", doc)
            with atomic_path(out / "keypoints.csv") as tmp:
                tmp.write_text(table)
            written += ["keypoints.json", "keypoints.csv"]
            for which in ("lengths", "angles"):
                _plot(out / f"{which}.png", ref, truth, which, refined)
                written.append(f"{which}.png")
            metrics = None
            if truth is not None:
                metrics = evaluate_refinement(track, ref, truth)
                metrics["input"] = os.fspath(input_path)
                write_json(out / "metrics.json", metrics)
                written.append("metrics.json")
            _report(out, track, ref, truth, metrics, refined, Path(os.fspath(input_path)).name)
            written.append("report.html")
    if not started:  # stage 1's results are written, and an earlier run's stage 2 removed
        raise InputError(
            f"{os.fspath(input_path)}: stage 1 never found the open palm it starts from, so "
            f"there is nothing for stage 2 to refine (stage 1's results are in "
            f"{final / 'stage1'})"
            + (f". {why}" if (why := stage1.summary.get("untracked")) else "")
        )
    out = final
    n = max(1, len(track.frames))
    summary = {
        "input": os.fspath(input_path),
        "frames": len(track.frames),
        "stage1_seconds_per_frame": (t1 - t0) / n,
        "stage2_seconds_per_frame": (t2 - t1) / n,
        "statuses": stage1.summary.get("statuses", {}),
        "truth_note": stage1.summary.get("truth_note"),
        "unreadable": stage1.summary.get("unreadable", []),
        "restarts": stage1.summary.get("restarts", []),
        "disagreement_median": stage1.summary.get("disagreement_median"),
        "poor_fit_frames": stage1.summary.get("poor_fit_frames", []),
        **bound_widths(ref),
        "observed_finger_frames": int(
            sum(o is not None for ft in ref.fingers for o in ft.observations)
        ),
        # of those, the finger-frames where the silhouette showed the finger itself
        "seen_finger_frames": int(
            sum(finger_seen(o) for ft in ref.fingers for o in ft.observations)
        ),
        "rejected_finger_frames": int(
            sum(int(ft.rejected.sum()) for ft in ref.fingers if ft.rejected is not None)
        ),
    }
    return PipelineReport(out, tuple(written), metrics, summary, ref)


def bound_widths(ref: HandRefinement) -> dict[str, float | None]:
    """How much stage 2 narrowed its bounds, with no truth needed: ``length_width_px``
    and ``initial_length_width_px`` (the mean over the 15 phalanges at the last frame
    and at the start), ``angle_width_deg`` (the mean width of the flexion bounds over
    the frames that have them) and ``joint_range_deg`` (the mean width that the
    constraints alone allow those flexions: the widest any bound can be); None where
    there is nothing to average."""
    from .intervals import propagate

    final, start = ref.final_lengths(), ref.initial_lengths
    widths, ranges = [], []
    for f, ft in enumerate(ref.fingers):
        lo, hi = ft.bounds()
        ok = np.isfinite(lo[:, 0])
        widths.append((hi[ok, :3] - lo[ok, :3]).ravel())
        lay, problem = ft.problem.layout, ft.problem
        box_lo, box_hi = np.full(lay.size, -1e9), np.full(lay.size, 1e9)
        box_lo[lay.theta], box_hi[lay.theta] = -np.pi, np.pi
        box_lo[lay.r], box_hi[lay.r] = start[f, :, 0], start[f, :, 1]
        box = propagate(box_lo, box_hi, problem.phi, problem.b)
        rng = (box.upper - box.lower)[lay.theta]
        ranges.append(np.tile(rng, int(ok.sum())))
    w, r = np.concatenate(widths), np.concatenate(ranges)
    return {
        "length_width_px": float(np.mean(final[..., 1] - final[..., 0])),
        "initial_length_width_px": float(np.mean(start[..., 1] - start[..., 0])),
        "angle_width_deg": float(np.degrees(w.mean())) if w.size else None,
        "joint_range_deg": float(np.degrees(r.mean())) if r.size else None,
    }


def _load_rules(path: str | os.PathLike[str] | None) -> dict[str, list[str]]:
    """Per-finger rules from a hand constraints file (the packaged one by default), each
    checked against the finger chain's parameters: InputError (one line, naming the file)
    for a file that cannot be read or a rule that does not parse."""
    from .chain import ChainModel
    from .constraints import parse_rules
    from .modelfile import InputError
    from .skeletons import finger_rules

    rules = finger_rules(path)
    names = ChainModel(3, "3d", "free").layout(False).names
    where = "the packaged hand constraints" if path is None else os.fspath(path)
    for finger, texts in rules.items():
        if finger not in FINGERS:
            raise InputError(f"{where}: unknown finger {finger!r}; known: {', '.join(FINGERS)}")
        try:
            parse_rules(list(texts), names)
        except ValueError as err:
            raise InputError(f"{where}: finger {finger}: {err}") from None
    return rules


# ----------------------------------------------------------------------------- evaluation
REFINE_FIELDS = (
    "root_bound",
    "tip_bound",
    "line_bound",
    "length_spread",
    "orientation_bound",
    "angle_change",
    "rotation_change",
    "root_change",
)

KNOWN_JOINTS_UNUSED = ("root_bound", "tip_bound", "line_bound", "orientation_bound")
"""The :data:`REFINE_FIELDS` that ``--known-joints`` does not read: its points are bounded
by the noise, it observes no lines, and its first region starts at the true plane."""


def parse_refine_overrides(items: Sequence[str]) -> dict[str, float]:
    """``NAME=VALUE`` strings to numeric :class:`HandRefineConfig` fields (one of
    :data:`REFINE_FIELDS`, VALUE a finite non-negative number). Raises ValueError naming
    what is wrong."""
    from .evaluation import split_override

    out: dict[str, float] = {}
    for item in items:
        name, text = split_override(item, REFINE_FIELDS)
        try:
            value = float(text)
        except ValueError:
            raise ValueError(f"--set {item!r}: {text.strip()!r} is not a number") from None
        if not (math.isfinite(value) and value >= 0.0):
            raise ValueError(f"--set {item!r}: the value must be finite and non-negative")
        out[name] = value
    return out


def _evaluate_one(job: tuple[str, int, int, Mapping[str, float], bool]) -> dict[str, Any]:
    from .handsim import truth_json
    from .track import simulate_and_track

    name, seed, beam, overrides, two_way = job
    seq, track = simulate_and_track(name, seed, beam)
    if two_way:
        from .twoway import two_way_track

        track = two_way_track(track, seq.masks, TrackConfig(beam=beam))
    t0 = time.perf_counter()
    ref = refine_hand(track, _load_rules(None), HandRefineConfig(**overrides))
    seconds = (time.perf_counter() - t0) / max(1, len(seq.masks))
    m = evaluate_refinement(track, ref, truth_json(seq))
    m["stage2_seconds_per_frame"] = seconds
    return m


def evaluate_scenarios(
    scenarios: Sequence[str],
    seeds: Sequence[int],
    beam: int = 5,
    jobs: int = 1,
    progress: bool = True,
    overrides: Mapping[str, float] | None = None,
    two_way: bool = False,
) -> list[dict[str, Any]]:
    """The run's ``metrics.json`` on every simulated (scenario, seed), simulated in
    memory; ``jobs`` worker processes; ``overrides``: :class:`HandRefineConfig` fields
    (:func:`parse_refine_overrides`); ``two_way``: stage 1 forwards and backwards
    (:func:`artipose.twoway.two_way_track`)."""
    from .evaluation import map_jobs

    o = dict(overrides or {})
    HandRefineConfig(**o)  # an unknown field fails here (TypeError), before any work
    work = [(n, s, beam, o, two_way) for n in scenarios for s in seeds]
    return map_jobs(_evaluate_one, work, jobs, progress)


KNOWN_JOINTS = {"all": (0, 1, 2, 3), "base-tip": (0, 3)}


def _known_joints_one(job: tuple[str, int, float, str, Mapping[str, float]]) -> dict[str, Any]:
    from .hand import default_hand
    from .handrefine import refine_known_joints
    from .handsim import make_hand_sequence

    name, seed, noise, joints, overrides = job
    seq = make_hand_sequence(name, seed)
    config = HandRefineConfig(**overrides)
    model = default_hand(seq.shape.palm_length, seq.shape.side)
    init = np.stack(
        [
            model.lengths * (1.0 - config.length_spread),
            model.lengths * (1.0 + config.length_spread),
        ],
        axis=-1,
    )
    rng = np.random.default_rng([seed, 7])
    final = refine_known_joints(
        seq.shape, seq.poses, init, noise, rng, KNOWN_JOINTS[joints], _load_rules(None), config
    )
    true = seq.shape.lengths
    inside = (final[..., 0] <= true + 1e-9) & (true <= final[..., 1] + 1e-9)
    width = final[..., 1] - final[..., 0]
    return {
        "scenario": name,
        "seed": seed,
        "noise_px": noise,
        "joints": joints,
        "contained_fraction": float(inside.mean()),
        "mean_width_px": float(width.mean()),
        "initial_mean_width_px": float((init[..., 1] - init[..., 0]).mean()),
        "width_ratio_per_phalanx": (width / (init[..., 1] - init[..., 0])).tolist(),
    }


def evaluate_known_joints(
    scenarios: Sequence[str],
    seeds: Sequence[int],
    noise: float,
    joints: str = "all",
    jobs: int = 1,
    progress: bool = True,
    overrides: Mapping[str, float] | None = None,
) -> list[dict[str, Any]]:
    """Stage 2's length bounds when every frame's true joints are observed within
    ``±noise`` px (:func:`artipose.handrefine.refine_known_joints`, the packaged rules,
    :class:`HandRefineConfig`'s motion bounds and ``length_spread``, with ``overrides``)
    on every simulated (scenario, seed): what the estimator could learn from
    observations far better than stage 1's. ``joints``: a key of :data:`KNOWN_JOINTS`."""
    from .evaluation import map_jobs

    if joints not in KNOWN_JOINTS:
        raise ValueError(f"joints must be one of {', '.join(KNOWN_JOINTS)}, not {joints!r}")
    o = dict(overrides or {})
    HandRefineConfig(**o)  # an unknown field fails here (TypeError), before any work
    work = [(n, s, float(noise), joints, o) for n in scenarios for s in seeds]
    return map_jobs(_known_joints_one, work, jobs, progress)


def summarise(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The combined system's criteria over runs: containment of the true lengths over every
    phalanx of every run, the mean final width against the initial, the share of frames
    whose regions hold a finger's whole true state (``state_containment``), and per scenario
    the rough and refined joint-angle, flexion and keypoint errors and whether the refined
    joint-angle error is below the rough one (means over seeds)."""
    inside = [
        v for m in rows for fingers in m["lengths"]["contained"].values() for v in fingers.values()
    ]
    width = float(np.mean([m["lengths"]["mean_width_px"] for m in rows]))
    state = [v for m in rows for v in m.get("state_containment", {}).values() if v is not None]
    init = float(np.mean([m["lengths"]["initial_mean_width_px"] for m in rows]))
    per = {}
    for name in sorted({m["scenario"] for m in rows}):
        sel = [m for m in rows if m["scenario"] == name]

        def mean(key: str, which: str, sel=sel) -> float:
            vals = [m[which][key] for m in sel if m[which][key] is not None]
            return float(np.mean(vals)) if vals else float("nan")

        per[name] = {
            "rough_angle_error_deg": mean("mean_joint_angle_error_deg", "rough"),
            "refined_angle_error_deg": mean("mean_joint_angle_error_deg", "refined"),
            "rough_flexion_error_deg": mean("mean_flexion_error_deg", "rough"),
            "refined_flexion_error_deg": mean("mean_flexion_error_deg", "refined"),
            "rough_keypoint_error_rel": mean("mean_keypoint_error_rel", "rough"),
            "refined_keypoint_error_rel": mean("mean_keypoint_error_rel", "refined"),
        }
        per[name]["refined_lower"] = (
            per[name]["refined_angle_error_deg"] < per[name]["rough_angle_error_deg"]
        )
    return {
        "runs": len(rows),
        "length_containment": float(np.mean(inside)) if inside else None,
        "mean_width_px": width,
        "initial_mean_width_px": init,
        "width_ratio": width / init if init else None,
        # the mean over runs and fingers of the share of frames whose regions hold the
        # finger's whole true state
        "state_containment": float(np.mean(state)) if state else None,
        "scenarios": per,
        "stage2_seconds_per_frame": float(
            np.mean([m.get("stage2_seconds_per_frame", np.nan) for m in rows])
        ),
    }


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m artipose.pipeline``: the combined system's criteria over scenarios and
    seeds (simulated in memory)."""
    import argparse
    import sys

    from .cli import positive_int
    from .evaluation import add_run_arguments

    parser = argparse.ArgumentParser(
        prog="python -m artipose.pipeline",
        description="Run stage 1 and stage 2 on the simulated scenarios and print the "
        "combined system's criteria per run and over all runs.",
    )
    add_run_arguments(parser, range(10))
    parser.add_argument(
        "--beam", type=positive_int, default=5, help="stage 1's beam width (default 5)"
    )
    parser.add_argument("--json", help="also write the per-run metrics and the summary here")
    parser.add_argument(
        "--known-joints",
        type=float,
        nargs="+",
        metavar="NOISE",
        help="instead of stage 1, give stage 2 the true image joints within ±NOISE px "
        "in every frame, for each NOISE (a measurement of what stage 2 can learn); with "
        "--json, a figure of the width ratios beside it (.png)",
    )
    parser.add_argument(
        "--joints",
        choices=list(KNOWN_JOINTS),
        help="with --known-joints: which joints of each finger are observed (default all)",
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help=f"change a stage-2 setting (HandRefineConfig): one of {', '.join(REFINE_FIELDS)}",
    )
    parser.add_argument(
        "--two-way",
        action="store_true",
        help="stage 1 forwards and then backwards, each frame from the better pass",
    )
    args = parser.parse_args(argv)
    try:
        args.overrides = parse_refine_overrides(args.set)
    except ValueError as err:
        parser.error(str(err))
    if args.known_joints is None and args.joints is not None:
        parser.error("--joints applies with --known-joints only")
    if args.known_joints is not None:
        args.joints = args.joints or "all"
        bad = [v for v in args.known_joints if not v > 0]
        if bad:
            parser.error(f"--known-joints must be positive, not {bad[0]:g}")
        unused = [k for k in args.overrides if k in KNOWN_JOINTS_UNUSED]
        if unused:
            parser.error(
                f"--set {unused[0]} has no effect with --known-joints (the joints are "
                "bounded by the noise and there are no lines or stage-1 plane); settings "
                "it uses: " + ", ".join(k for k in REFINE_FIELDS if k not in KNOWN_JOINTS_UNUSED)
            )
        return _main_known_joints(args)
    rows = evaluate_scenarios(
        args.scenarios,
        args.seeds,
        args.beam,
        args.jobs,
        overrides=args.overrides,
        two_way=args.two_way,
    )
    print(
        f"{'scenario':17s} {'seed':>4s} {'contained':>9s} {'width':>6s} {'init':>6s} "
        f"{'angle rough':>11s} {'refined':>8s} {'stage-2 s/frame':>15s}"
    )
    for m in rows:
        ln = m["lengths"]
        ra, fa = (
            m["rough"]["mean_joint_angle_error_deg"],
            m["refined"]["mean_joint_angle_error_deg"],
        )
        print(
            f"{m['scenario']:17s} {m['seed']:4d} {ln['contained_fraction']:9.2f} "
            f"{ln['mean_width_px']:6.2f} {ln['initial_mean_width_px']:6.2f} "
            f"{(ra if ra is not None else float('nan')):11.2f} "
            f"{(fa if fa is not None else float('nan')):8.2f} "
            f"{m['stage2_seconds_per_frame']:15.3f}"
        )
    summary = summarise(rows)
    print(
        f"over {summary['runs']} runs: true length inside the final bounds for "
        f"{summary['length_containment']:.1%} of phalanges; mean width "
        f"{summary['mean_width_px']:.2f} px of {summary['initial_mean_width_px']:.2f} px "
        f"initially (ratio {summary['width_ratio']:.2f})"
        + (
            ""
            if summary["state_containment"] is None
            else f"; the regions hold a finger's whole true state in "
            f"{summary['state_containment']:.1%} of its frames"
        )
    )
    for name, s in summary["scenarios"].items():
        print(
            f"  {name:17s} joint angle error rough {s['rough_angle_error_deg']:.2f} deg, "
            f"refined {s['refined_angle_error_deg']:.2f} deg "
            f"({'lower' if s['refined_lower'] else 'not lower'}); keypoint error rough "
            f"{s['rough_keypoint_error_rel']:.3f}, refined {s['refined_keypoint_error_rel']:.3f} "
            "palm lengths"
        )
    if args.json:
        from .output import write_json

        write_json(args.json, {"runs": rows, "summary": summary})
    sys.stdout.flush()
    return 0


def known_joints_summary(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Per noise level of :func:`evaluate_known_joints`' rows (in their order): runs,
    containment over every phalanx, mean width against the initial, and the mean width
    ratio of the proximal, middle and distal phalanges."""
    out = []
    for noise in dict.fromkeys(m["noise_px"] for m in rows):
        sel = [m for m in rows if m["noise_px"] == noise]
        width = float(np.mean([m["mean_width_px"] for m in sel]))
        init = float(np.mean([m["initial_mean_width_px"] for m in sel]))
        per = np.mean([m["width_ratio_per_phalanx"] for m in sel], axis=0)  # (5, 3)
        out.append(
            {
                "noise_px": noise,
                "runs": len(sel),
                "length_containment": float(np.mean([m["contained_fraction"] for m in sel])),
                "mean_width_px": width,
                "initial_mean_width_px": init,
                "width_ratio": width / init,
                "width_ratio_by_phalanx": per.mean(axis=0).tolist(),
            }
        )
    return out


def _plot_known_joints(path: Path, summary: Sequence[Mapping[str, Any]], title: str) -> None:
    from .output import atomic_path, figure

    noise = [s["noise_px"] for s in summary]
    fig, ax = figure(figsize=(6, 4), layout="constrained")
    ax.plot(noise, [s["width_ratio"] for s in summary], "ko-", label="all phalanges")
    for j, name in enumerate(("proximal", "middle", "distal")):
        ax.plot(noise, [s["width_ratio_by_phalanx"][j] for s in summary], ".--", label=name)
    ax.axhline(0.5, color="r", lw=0.8, ls=":", label="target 0.5")
    ax.set_xscale("log")
    ax.set_xticks(noise, [f"{v:g}" for v in noise])
    ax.minorticks_off()
    ax.set_ylim(0.0, 1.05)
    ax.set_xlabel("observation noise of the true joints (±px, log)")
    ax.set_ylabel("final / initial width of the length bounds")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=90, format="png")


def _main_known_joints(args) -> int:
    import sys

    rows = []
    for noise in args.known_joints:
        rows += evaluate_known_joints(
            args.scenarios, args.seeds, noise, args.joints, args.jobs, overrides=args.overrides
        )
    print(
        f"{'scenario':17s} {'seed':>4s} {'noise':>5s} {'contained':>9s} {'width':>6s} "
        f"{'init':>6s} {'ratio':>6s}"
    )
    for m in rows:
        print(
            f"{m['scenario']:17s} {m['seed']:4d} {m['noise_px']:5g} "
            f"{m['contained_fraction']:9.2f} {m['mean_width_px']:6.2f} "
            f"{m['initial_mean_width_px']:6.2f} "
            f"{m['mean_width_px'] / m['initial_mean_width_px']:6.2f}"
        )
    summary = known_joints_summary(rows)
    for s in summary:
        print(
            f"over {s['runs']} runs, joints {args.joints} known within ±{s['noise_px']:g} px: "
            f"true length inside the final bounds for {s['length_containment']:.1%} of "
            f"phalanges; mean width {s['mean_width_px']:.2f} px of "
            f"{s['initial_mean_width_px']:.2f} px initially (ratio {s['width_ratio']:.2f}); "
            "by phalanx (proximal, middle, distal) "
            + ", ".join(f"{v:.2f}" for v in s["width_ratio_by_phalanx"])
        )
    if args.json:
        from .output import write_json

        path = Path(args.json)
        write_json(
            path,
            {
                "joints": args.joints,
                "overrides": args.overrides,
                "runs": rows,
                "summary": summary,
            },
        )
        settings = ", ".join(f"{k}={v:g}" for k, v in args.overrides.items()) or "defaults"
        _plot_known_joints(
            path.with_suffix(".png"),
            summary,
            f"stage 2 given the true joints ({args.joints}; {len(args.scenarios)} scenarios × "
            f"{len(args.seeds)} seeds; {settings})",
        )
    sys.stdout.flush()
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(main())
