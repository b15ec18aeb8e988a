"""How much of each finger's pose a silhouette fixes, and how much of that stage 1 uses.

A diagnostic for the simulated sequences (it needs the true pose). For one frame and one
finger, the finger's four angles are drawn uniformly within its joint ranges
(:func:`artipose.hand.pose_limits`), the rest of the hand kept at the true pose, and every
draw is rendered with the true hand (:func:`artipose.render.render_masks`, noise-free).
The draws whose silhouette differs from the true one in at most ``tolerance_px`` pixels
are the finger poses this silhouette cannot tell from the truth (the true pose is always
among them). Over that *consistent set*:

* ``uniform`` — the mean error of its members: what a pick at random from the set costs;
* ``medoid`` — the error of the member closest on average to all the others: what the
  best single guess from the silhouette alone costs, were the truth anywhere in the set.

Errors are the finger's share of the 21-keypoint mean error of stage 1's metrics
(:func:`artipose.track.evaluate_track`): the summed image distance of its three distal
keypoints (PIP, DIP, tip; thumb MCP, IP, tip) divided by 21 and by the palm length. The
five shares of a frame add up to the part of ``mean_keypoint_error_rel`` that the fingers'
angles make.

Because the rest of the hand is held at the truth, the set is the ambiguity of one finger
alone; when the palm and the other fingers are unknown too, more poses fit. And it is a
single frame's: a tracker also has the frames before. Both make the figures a floor of
what the silhouette leaves open, not a bound on what a tracker can reach.

``python -m artipose.ambiguity --scenario random --seeds 0 1 --out DIR`` compares, per
finger, that floor with stage 1's own share of the error (the smoothed path of the default
tracker, frames not lost) and writes ``ambiguity.json``, ``ambiguity.csv`` and
``ambiguity.png``.
"""

from __future__ import annotations

import csv
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .hand import FINGERS, HandShape, keypoints, pose_limits
from .render import batch_window, render_masks

__all__ = ["FingerAmbiguity", "DISTAL_KEYPOINTS", "finger_ambiguity", "finger_shares", "main"]

DISTAL_KEYPOINTS = np.array([[4 * f + 2, 4 * f + 3, 4 * f + 4] for f in range(5)])
"""(5, 3) each finger's three distal keypoints in the 21-keypoint order."""


@dataclass(frozen=True)
class FingerAmbiguity:
    """One finger at one frame: ``consistent`` of ``samples`` draws fit the silhouette;
    ``uniform`` and ``medoid`` their errors (shares of the 21-keypoint mean, palm lengths;
    see the module notes)."""

    consistent: int
    samples: int
    uniform: float
    medoid: float


def finger_shares(
    kp: NDArray[np.float64], kp_true: NDArray[np.float64], palm_length: float
) -> NDArray[np.float64]:
    """(..., 5) each finger's share of the mean keypoint error: keypoints ``kp`` and
    ``kp_true`` (..., 21, 2) px; the summed distance of the finger's distal keypoints
    divided by 21 and ``palm_length``."""
    d = np.linalg.norm(np.asarray(kp, float) - np.asarray(kp_true, float), axis=-1)
    return d[..., DISTAL_KEYPOINTS].sum(axis=-1) / (21.0 * palm_length)


def finger_ambiguity(
    shape: HandShape,
    pose: NDArray[np.float64],
    finger: int,
    rng: np.random.Generator,
    *,
    samples: int = 1000,
    tolerance_px: int = 20,
) -> FingerAmbiguity:
    """The consistent set of ``finger`` (0 thumb … 4 little) at the true ``pose`` (25,) of
    the true hand ``shape``: ``samples`` draws of its four angles within the joint ranges
    (the first draw is the truth itself), kept where the rendered silhouette differs from
    the truth's in at most ``tolerance_px`` pixels."""
    if not 0 <= finger < 5:
        raise ValueError(f"finger must be 0..4, got {finger}")
    if samples < 2:
        raise ValueError(f"samples must be at least 2, got {samples}")
    pose = np.asarray(pose, float)
    lim = pose_limits()[5 + 4 * finger : 9 + 4 * finger]
    cand = np.repeat(pose[None], samples, axis=0)
    cand[1:, 5 + 4 * finger : 9 + 4 * finger] = rng.uniform(lim[:, 0], lim[:, 1], (samples - 1, 4))
    window = batch_window(shape, cand, step=1.0, margin=3.0)
    masks = render_masks(shape, cand, window)
    differ = (masks != masks[0]).sum(axis=(1, 2))
    kp = keypoints(shape, cand)[..., :2]
    keep = np.flatnonzero(differ <= tolerance_px)
    err = finger_shares(kp[keep], kp[0], shape.palm_length)[:, finger]
    pts = kp[keep][:, DISTAL_KEYPOINTS[finger]]  # (C, 3, 2)
    pair = np.linalg.norm(pts[:, None] - pts[None], axis=-1).sum(axis=-1)  # (C, C)
    medoid = int(np.argmin(pair.mean(axis=1)))
    return FingerAmbiguity(len(keep), samples, float(err.mean()), float(err[medoid]))


# ----------------------------------------------------------------------------- the command
def _one(job: tuple[str, int, int, int]) -> dict[str, Any]:
    from .handsim import truth_json
    from .track import LOST_THRESHOLD, frame_errors, simulate_and_track

    name, seed, samples, tolerance = job
    seq, track = simulate_and_track(name, seed)
    rng = np.random.default_rng([seed, 20261221])
    palm = seq.shape.palm_length
    true_kp = keypoints(seq.shape, seq.poses)[..., :2]
    errors = frame_errors(track, truth_json(seq), "smoothed")
    rows = []
    for k in range(seq.frames):
        amb = [
            finger_ambiguity(
                seq.shape, seq.poses[k], f, rng, samples=samples, tolerance_px=tolerance
            )
            for f in range(5)
        ]
        row: dict[str, Any] = {
            "frame": k,
            "consistent": [a.consistent for a in amb],
            "uniform": [a.uniform for a in amb],
            "medoid": [a.medoid for a in amb],
            "tracker": None,
            "lost": None,
        }
        if k < len(errors) and errors[k]["rel"] is not None:
            h = track.path_hypothesis(k)
            est = keypoints(track.shape, track.path_pose(k))[..., :2]
            row["tracker"] = finger_shares(est, true_kp[k], palm).tolist()
            row["featureless"] = [a < 0 for a in h.assignment]
            row["lost"] = errors[k]["rel"] > LOST_THRESHOLD
        rows.append(row)
    return {"scenario": name, "seed": seed, "samples": samples, "tolerance_px": tolerance,
            "frames": rows}  # fmt: skip


def summarise(run: dict[str, Any]) -> dict[str, Any]:
    """Per finger over one run's frames that are not lost: the mean ``uniform``,
    ``medoid`` and stage-1 share, and stage 1's share on the frames where the finger had
    no feature."""
    rows = [r for r in run["frames"] if r["tracker"] is not None and not r["lost"]]
    out: dict[str, Any] = {"scenario": run["scenario"], "seed": run["seed"], "frames": len(rows)}
    if not rows:
        return out
    for key in ("uniform", "medoid", "tracker"):
        out[key] = np.mean([r[key] for r in rows], axis=0).tolist()
    tr = np.array([r["tracker"] for r in rows])
    hidden = np.array([r["featureless"] for r in rows])
    out["tracker_featureless"] = [
        float(tr[hidden[:, f], f].mean()) if hidden[:, f].any() else None for f in range(5)
    ]
    return out


def _plot(path: Path, summaries: Sequence[dict[str, Any]]) -> None:
    from .output import atomic_path, figure

    good = [s for s in summaries if "tracker" in s]
    fig, ax = figure(figsize=(7, 3.6))
    x = np.arange(5)
    for i, (key, label) in enumerate(
        (
            ("medoid", "silhouette floor (medoid)"),
            ("uniform", "random consistent pick"),
            ("tracker", "stage 1"),
        )  # fmt: skip
    ):
        vals = np.mean([s[key] for s in good], axis=0) if good else np.zeros(5)
        ax.bar(x + (i - 1) * 0.27, vals, 0.27, label=label)
    ax.set_xticks(x, FINGERS)
    ax.set_ylabel("share of mean keypoint error (palm lengths)")
    ax.set_title("finger error: what one frame's silhouette leaves open vs stage 1")
    ax.legend(fontsize=8)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=120)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m artipose.ambiguity``: the per-finger silhouette floor against stage 1."""
    import argparse

    from .cli import add_seeds_argument, positive_int
    from .evaluation import map_jobs
    from .handsim import SCENARIOS
    from .output import atomic_path, out_dir_problem, write_json

    parser = argparse.ArgumentParser(
        prog="python -m artipose.ambiguity",
        description="Per finger: what one frame's silhouette leaves open, against stage 1.",
    )
    parser.add_argument("--scenario", default="random", choices=SCENARIOS)
    add_seeds_argument(parser, [0, 1])
    parser.add_argument(
        "--samples", type=int, default=1000, help="draws of each finger's angles (default 1000)"
    )
    parser.add_argument(
        "--tolerance-px",
        type=int,
        default=20,
        help="pixels a draw's silhouette may differ from the true one (default 20)",
    )
    parser.add_argument("--jobs", type=positive_int, default=1)
    parser.add_argument("--out", required=True, help="folder for the results")
    args = parser.parse_args(argv)
    if args.samples < 2 or args.tolerance_px < 0:
        parser.error("--samples must be >= 2 and --tolerance-px >= 0")
    out = Path(args.out)
    if problem := out_dir_problem(out):
        parser.error(f"--out {out}: {problem}")
    work = [(args.scenario, s, args.samples, args.tolerance_px) for s in args.seeds]
    runs = map_jobs(_one, work, args.jobs, progress=True)
    summaries = [summarise(r) for r in runs]
    write_json(out / "ambiguity.json", {"summary": summaries, "runs": runs})
    with atomic_path(out / "ambiguity.csv") as tmp, open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["scenario", "seed", "frame", "finger", "consistent", "uniform", "medoid",
                    "tracker", "featureless", "lost"])  # fmt: skip
        for run in runs:
            for r in run["frames"]:
                for f in range(5):
                    tr = r["tracker"]
                    w.writerow([
                        run["scenario"], run["seed"], r["frame"], FINGERS[f], r["consistent"][f],
                        f"{r['uniform'][f]:.5f}", f"{r['medoid'][f]:.5f}",
                        "" if tr is None else f"{tr[f]:.5f}",
                        "" if tr is None else int(r["featureless"][f]),
                        "" if r["lost"] is None else int(r["lost"]),
                    ])  # fmt: skip
    _plot(out / "ambiguity.png", summaries)
    print(f"{'seed':>4s} {'frames':>6s}  finger: medoid / uniform / stage 1 (featureless)")
    for s in summaries:
        if "tracker" not in s:
            print(f"{s['seed']:4d} {s['frames']:6d}  (no tracked frame)")
            continue
        cells = [
            f"{FINGERS[f]} {s['medoid'][f]:.3f}/{s['uniform'][f]:.3f}/{s['tracker'][f]:.3f}"
            + (
                ""
                if s["tracker_featureless"][f] is None
                else f" ({s['tracker_featureless'][f]:.3f})"
            )
            for f in range(5)
        ]
        print(f"{s['seed']:4d} {s['frames']:6d}  " + "  ".join(cells))
    return 0


if __name__ == "__main__":
    sys.exit(main())
