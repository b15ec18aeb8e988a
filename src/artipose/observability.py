"""How far the silhouettes themselves fix the phalanx lengths: a floor under the width of
any guaranteed length bound.

A diagnostic for the simulated sequences (it needs the truth). A guaranteed bound that
depends only on the data must hold every length that could have produced that data: were
such a length the truth, the same silhouettes could have been seen. So the set of lengths
*consistent* with a sequence is a floor under the width of every guaranteed bound, whatever
the estimator.

Consistency is decided by the noise model of the simulation itself
(:func:`artipose.handsim.noisy_silhouette`): the observed silhouette is the clean one with
its boundary moved in or out by at most ``amplitude`` px. A pixel outside a clean model
mask can turn on only if it lies less than ``amplitude + 0.5`` px from one of its pixels; a
pixel inside can turn off only if it lies at most ``amplitude + 0.5`` px from a pixel
outside it. A model mask *could have produced* the observed one when every pixel where they
differ passes that test (:func:`violations` counts those that do not). The smoothness of
the simulated noise and its largest-component step are not used, so a few more masks pass
than strictly could; the true hand's own masks pass in every frame (tested).

For one phalanx, :func:`length_consistency` changes its length (the rest of the hand, the
palm, the other fingers and this finger's other phalanges, at the truth) and searches, frame
by frame, the finger's four angles for a pose whose mask could have produced the observed
silhouette (:func:`fit_finger`: coordinate descent from the last frame's answer and from
the truth, within the joint ranges and the hand rules' DIP-PIP coupling). A length is
consistent with the sequence when every frame has such a pose and its ratios to the
neighbouring phalanges keep the hand rules (the packaged ``hand.toml``). The search can miss
a pose that exists, and the rest of the hand is given at the truth, so the consistent set
found is smaller than the true one: its span is a *lower* bound on the width of any
guaranteed bound that uses these silhouettes.

``python -m artipose.observability --seeds 0 1 --jobs 2 --out DIR`` writes
``observability.json``, ``observability.csv`` and ``observability.png``: per phalanx the
consistent span found, against the initial width of stage 2 (the model hand's lengths
``± length_spread``, as ``python -m artipose.pipeline --known-joints`` uses).
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from .constraints import LinearConstraints
from .hand import FINGERS, HandShape, default_hand, keypoints, pose_limits
from .render import Window, render_masks

__all__ = [
    "LengthConsistency",
    "violations",
    "fit_finger",
    "length_consistency",
    "main",
]

_DEG = np.pi / 180.0
_STEPS_DEG = (8.0, 4.0, 2.0, 1.0, 0.5)  # the coordinate descent's line-search steps
_REACH = 3  # ... each searched this many steps either way
_COUPLING = 30.0 * _DEG  # |DIP - 2/3 PIP| of fingers 2-5 (hand.toml)


def _offsets(radius: float, strict: bool) -> NDArray[np.bool_]:
    """(k, k) the structuring element of the pixel offsets closer than ``radius`` (``strict``)
    or at most ``radius`` from the centre."""
    n = int(np.ceil(radius))
    d2 = np.add.outer(np.arange(-n, n + 1) ** 2, np.arange(-n, n + 1) ** 2)
    return d2 < radius * radius if strict else d2 <= radius * radius + 1e-9


def violations(
    observed: NDArray[np.bool_],
    models: NDArray[np.bool_],
    count: NDArray[np.bool_] | None = None,
    amplitude: float = 1.5,
) -> NDArray[np.int64]:
    """(N,) the pixels where ``observed`` (H, W) could not have come from each clean mask of
    ``models`` (N, H, W) under a boundary noise of at most ``amplitude`` px (module notes):
    observed pixels not within ``amplitude + 0.5`` px (strictly) of the model, plus model
    pixels not observed that lie deeper than ``amplitude + 0.5`` px inside it. Only pixels
    of ``count`` (H, W) are counted (default all). Outside the arrays the model is taken to
    go on as it is at their border (so a border cuts no boundary)."""
    models = np.asarray(models, bool)
    if models.ndim == 2:
        models = models[None]
    reach = amplitude + 0.5
    near = ndimage.binary_dilation(models, _offsets(reach, strict=True)[None])
    pad = int(np.ceil(reach))
    padded = np.pad(models, ((0, 0), (pad, pad), (pad, pad)), mode="edge")
    deep = ndimage.binary_erosion(padded, _offsets(reach, strict=False)[None])
    deep = deep[:, pad:-pad, pad:-pad]
    bad = (observed[None] & ~near) | (deep & ~observed[None])
    if count is not None:
        bad &= count[None]
    return bad.sum(axis=(1, 2))


@dataclass(frozen=True)
class _Frame:
    """One frame of one finger's search: the window, the observed silhouette and the rest
    of the hand's mask in it, the pixels counted, and the clean true mask (the search's
    tie-break)."""

    window: Window
    observed: NDArray[np.bool_]
    rest: NDArray[np.bool_]
    count: NDArray[np.bool_]
    clean: NDArray[np.bool_]


def _frame(
    true_shape: HandShape,
    pose: NDArray[np.float64],
    finger: int,
    observed: NDArray[np.bool_],
    forearm: float,
    reach: float,
) -> _Frame:
    """The window (clipped to the image) of every pixel ``finger`` can cover at the true
    ``pose`` with its base where it is and its lengths at most ``reach`` px in all, and
    the masks in it."""
    h, w = observed.shape
    base = keypoints(true_shape, pose)[1 + 4 * finger, :2]
    lo = np.maximum(np.floor(base - reach), 0).astype(int)
    hi = np.minimum(np.ceil(base + reach) + 1, [w, h]).astype(int)
    win = Window(float(lo[0]), float(lo[1]), int(hi[0] - lo[0]), int(hi[1] - lo[1]))
    others = np.ones(5, bool)
    others[finger] = False
    rest = render_masks(true_shape, pose, win, fingers=others, forearm=forearm)[0]
    one = np.zeros(5, bool)
    one[finger] = True
    clean = rest | render_masks(true_shape, pose, win, palm=False, fingers=one)[0]
    obs = observed[lo[1] : hi[1], lo[0] : hi[0]]
    count = np.zeros_like(obs)
    count[3:-3, 3:-3] = True  # the border rows are judged without their outer neighbours
    return _Frame(win, obs, rest, count, clean)


def _allowed(poses: NDArray[np.float64], finger: int) -> NDArray[np.bool_]:
    """(N,) the poses whose finger keeps the hand rules' DIP-PIP coupling (fingers 2-5)."""
    if finger == 0:
        return np.ones(len(poses), bool)
    c = 5 + 4 * finger
    return np.abs(poses[:, c + 3] - (2.0 / 3.0) * poses[:, c + 2]) <= _COUPLING + 1e-9


def _scores(
    shape: HandShape, poses: NDArray[np.float64], finger: int, fr: _Frame
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """(N,) the violations of ``poses`` and the search's objective (violations first, then
    the pixels that differ from the clean true mask; ``inf`` where the coupling breaks)."""
    one = np.zeros(5, bool)
    one[finger] = True
    masks = fr.rest[None] | render_masks(shape, poses, fr.window, palm=False, fingers=one)
    v = violations(fr.observed, masks, fr.count)
    off = (masks != fr.clean[None]).sum(axis=(1, 2))
    obj = np.where(_allowed(poses, finger), v * 1e6 + off, np.inf)
    return v, obj


def fit_finger(
    shape: HandShape,
    starts: NDArray[np.float64],
    finger: int,
    fr: _Frame,
) -> tuple[NDArray[np.float64], int]:
    """The pose (25,) of ``finger`` (0 thumb .. 4 little, its four angles only) that the
    search finds for hand ``shape`` in frame ``fr``, and its violations: from the best of
    ``starts`` (S, 25), a coordinate descent over the four angles with steps of
    8, 4, 2, 1 and 0.5 degrees, each searched 3 steps either way, within the joint ranges
    and the DIP-PIP coupling; it stops as soon as a pose with no violation is found."""
    cols = np.arange(5 + 4 * finger, 9 + 4 * finger)
    lim = pose_limits()[cols]
    starts = np.atleast_2d(np.asarray(starts, float)).copy()
    starts[:, cols] = np.clip(starts[:, cols], lim[:, 0], lim[:, 1])
    v, obj = _scores(shape, starts, finger, fr)
    i = int(np.argmin(obj))
    pose, best, best_v = starts[i].copy(), obj[i], int(v[i])
    ks = np.arange(-_REACH, _REACH + 1)
    for step in _STEPS_DEG:
        moved = True
        while moved and best_v > 0:
            moved = False
            for j, c in enumerate(cols):
                cand = np.repeat(pose[None], len(ks), axis=0)
                cand[:, c] = np.clip(pose[c] + ks * step * _DEG, lim[j, 0], lim[j, 1])
                v, obj = _scores(shape, cand, finger, fr)
                i = int(np.argmin(obj))
                if obj[i] < best:
                    pose, best, best_v, moved = cand[i].copy(), obj[i], int(v[i]), True
                if best_v == 0:
                    return pose, 0
    return pose, best_v


@dataclass(frozen=True)
class LengthConsistency:
    """One phalanx of one sequence: the lengths (px, ascending), whether each was found
    consistent with every frame, and the first frame that ruled each out (with several
    radius factors, the latest of their first frames). ``ruled_out_at`` is None where no
    frame did: a consistent length, one the hand rules ruled out (``rules_ok`` False), or
    one past the first ruled-out length on its side, which is not tried."""

    lengths: NDArray[np.float64]
    consistent: NDArray[np.bool_]
    ruled_out_at: tuple[int | None, ...]
    rules_ok: NDArray[np.bool_]

    def span(self) -> float:
        """px: the widest gap between two lengths found consistent (0 if only one)."""
        ok = self.lengths[self.consistent]
        return float(ok.max() - ok.min()) if len(ok) else 0.0


def _ratio_rules(finger: int) -> LinearConstraints:
    """The packaged ``hand.toml``'s length-ratio rules of ``finger``."""
    from .constraints import parse_rules
    from .skeletons import finger_rules

    names = ("theta1", "theta2", "theta3", "r1", "r2", "r3")
    texts = [t for t in finger_rules(None)[FINGERS[finger]] if "theta" not in t]
    return parse_rules(texts, names)


def length_consistency(
    true_shape: HandShape,
    poses: NDArray[np.float64],
    masks: NDArray[np.bool_],
    finger: int,
    phalanx: int,
    lengths: Sequence[float],
    forearm: float,
    radius_factors: Sequence[float] = (1.0,),
) -> LengthConsistency:
    """Which of ``lengths`` (px) of phalanx ``phalanx`` (0 proximal .. 2 distal) of
    ``finger`` are consistent with the observed ``masks`` (T, H, W) of the true poses
    ``poses`` (T, 25) of ``true_shape`` (module notes). Lengths are tried outwards from the
    true one on each side, and a side stops at its first length ruled out (the consistent
    set is taken to be an interval). ``radius_factors``: the finger's radii (all three
    phalanges together) are unknown too, and a length is consistent when the sequence is
    consistent at one of these multiples of the true radii (the same in every frame)."""
    true_r = float(true_shape.lengths[finger, phalanx])
    tried = np.asarray(sorted(set(float(x) for x in lengths) | {true_r}))
    rules = _ratio_rules(finger)
    ok = np.zeros(len(tried), bool)
    at: list[int | None] = [None] * len(tried)
    rules_ok = np.ones(len(tried), bool)
    reach = float(true_shape.lengths[finger].sum() - true_r + tried.max())
    reach += float(true_shape.radii[finger].max()) * max(radius_factors, default=1.0) + 6.0
    frames = [
        _frame(true_shape, p, finger, m, forearm, reach) for p, m in zip(poses, masks, strict=True)
    ]
    centre = int(np.flatnonzero(tried == true_r)[0])
    for side in (range(centre, len(tried)), range(centre, -1, -1)):
        for i in side:
            r = true_shape.lengths[finger].copy()
            r[phalanx] = tried[i]
            rules_ok[i] = bool(rules.satisfied(np.r_[np.zeros(3), r], tol=1e-9))
            if not rules_ok[i]:
                break
            latest = -1
            for s in radius_factors:
                shape = _with_length(true_shape, finger, phalanx, tried[i], s)
                k = _first_inconsistent(shape, poses, finger, frames)
                if k is None:
                    latest = None
                    break
                latest = max(latest, k)
            at[i] = latest
            ok[i] = latest is None
            if not ok[i]:
                break
    return LengthConsistency(tried, ok, tuple(at), rules_ok)


def _first_inconsistent(
    shape: HandShape, poses: NDArray[np.float64], finger: int, frames: Sequence[_Frame]
) -> int | None:
    """The first frame in which :func:`fit_finger` finds no pose of ``finger`` of hand
    ``shape`` consistent with the silhouette, each frame's search started from the last
    frame's answer moved by the truth's step and from the truth; None if every frame has
    one."""
    prev = None
    for k, fr in enumerate(frames):
        starts = [poses[k]] if prev is None else [prev + poses[k] - poses[k - 1], poses[k]]
        prev, v = fit_finger(shape, np.array(starts), finger, fr)
        if v > 0:
            return k
    return None


def _with_length(
    shape: HandShape, finger: int, phalanx: int, length: float, radius_factor: float = 1.0
) -> HandShape:
    """``shape`` with one phalanx ``length`` px long and ``finger``'s radii times
    ``radius_factor``."""
    factors = np.ones((5, 3))
    factors[finger, phalanx] = length / shape.lengths[finger, phalanx]
    radii = np.ones((5, 3))
    radii[finger] = radius_factor
    return shape.with_phalanges(factors, radii)


# ----------------------------------------------------------------------------- the command
FRACTIONS = (0.25, 0.5, 0.75, 1.0)
"""The lengths tried, as the true length ``±`` these fractions of the initial half-width."""


def uniform_radii_sequence(seq: Any) -> tuple[HandShape, NDArray[np.bool_]]:
    """The true hand of the simulated sequence ``seq`` with each finger's three radii set
    to their mean (no width step at the joints), and its silhouettes (T, H, W) drawn again
    with fresh boundary noise of the same model."""
    from dataclasses import replace

    from .handsim import noisy_silhouette, render_sequence

    radii = np.repeat(seq.shape.radii.mean(axis=1, keepdims=True), 3, axis=1)
    shape = replace(seq.shape, radii=radii)
    rng = np.random.default_rng([seq.seed, 99])
    clean = render_sequence(shape, seq.poses, seq.image_size)
    return shape, np.stack([noisy_silhouette(c, rng) for c in clean])


def _one(
    job: tuple[str, int, float, tuple[int, ...], tuple[float, ...], bool],
) -> dict[str, Any]:
    from .handsim import forearm_length, make_hand_sequence

    name, seed, spread, fingers, radius_factors, uniform = job
    seq = make_hand_sequence(name, seed)
    shape, masks = uniform_radii_sequence(seq) if uniform else (seq.shape, seq.masks)
    model = default_hand(seq.shape.palm_length, seq.shape.side)
    forearm = forearm_length(seq.image_size)
    rows = []
    for f in fingers:
        for j in range(3):
            half = spread * float(model.lengths[f, j])
            lo, hi = model.lengths[f, j] - half, model.lengths[f, j] + half
            true_r = float(shape.lengths[f, j])
            tried = [true_r + s * q * half for q in FRACTIONS for s in (-1.0, 1.0)]
            tried = [x for x in tried if lo - 1e-9 <= x <= hi + 1e-9] + [
                x for x in (lo, hi) if abs(x - true_r) <= FRACTIONS[-1] * half
            ]  # the prior's own ends, where they are among the offsets' reach
            res = length_consistency(shape, seq.poses, masks, f, j, tried, forearm, radius_factors)
            rows.append(
                {
                    "finger": FINGERS[f],
                    "phalanx": j,
                    "true_px": true_r,
                    "initial_px": [float(lo), float(hi)],
                    "tried_px": res.lengths.tolist(),
                    "consistent": res.consistent.tolist(),
                    "ruled_out_at_frame": list(res.ruled_out_at),
                    "rules_ok": res.rules_ok.tolist(),
                    "span_px": res.span(),
                    "span_ratio": res.span() / (hi - lo),
                }
            )
    return {"scenario": name, "seed": seed, "length_spread": spread,
            "radius_factors": list(radius_factors), "uniform_radii": uniform,
            "phalanges": rows}  # fmt: skip


def summary(runs: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The mean span ratio over every phalanx of ``runs``, per scenario and overall, and
    the share of phalanges whose span already exceeds half the initial width."""
    out: dict[str, Any] = {}
    groups: dict[str, list[float]] = {}
    for run in runs:
        for p in run["phalanges"]:
            groups.setdefault(run["scenario"], []).append(p["span_ratio"])
    for name, vals in groups.items():
        out[name] = {"mean_span_ratio": float(np.mean(vals)), "phalanges": len(vals)}
    every = [v for vals in groups.values() for v in vals]
    if every:
        out["all"] = {
            "mean_span_ratio": float(np.mean(every)),
            "phalanges": len(every),
            "share_over_half": float(np.mean(np.asarray(every) > 0.5)),
        }
    return out


def _plot(path: Path, runs: Sequence[dict[str, Any]]) -> None:
    from .output import atomic_path, figure

    names = sorted({r["scenario"] for r in runs})
    fig, ax = figure(figsize=(7.5, 3.8))
    width = 0.8 / max(len(names), 1)
    tried = np.zeros(15, dtype=bool)
    for p in (p for r in runs for p in r["phalanges"]):
        tried[3 * FINGERS.index(p["finger"]) + p["phalanx"]] = True
    for x in np.flatnonzero(~tried):  # an empty place is not a span of 0
        ax.text(x, 0.02, "not run", rotation=90, ha="center", va="bottom", fontsize=7, color="0.4")
    for i, name in enumerate(names):
        vals = np.zeros((5, 3))
        n = np.zeros((5, 3))
        for run in (r for r in runs if r["scenario"] == name):
            for p in run["phalanges"]:
                f = FINGERS.index(p["finger"])
                vals[f, p["phalanx"]] += p["span_ratio"]
                n[f, p["phalanx"]] += 1
        mean = np.divide(vals, n, out=np.full((5, 3), np.nan), where=n > 0).ravel()
        ax.bar(np.arange(15) + (i - (len(names) - 1) / 2) * width, mean, width, label=name)
    ax.axhline(0.5, color="k", lw=0.8, ls="--", label="half the initial width")
    ax.set_xticks(np.arange(15), [f"{f[:2]}{j + 1}" for f in FINGERS for j in range(3)])
    ax.set_ylabel("consistent span / initial width")
    ax.set_ylim(0, 1.05)
    ax.set_title("phalanx lengths the silhouettes cannot tell from the truth (a floor)")
    ax.legend(fontsize=7, ncol=3)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=120)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m artipose.observability``: the consistent length spans of the simulated
    scenarios."""
    import argparse

    from .evaluation import add_run_arguments, map_jobs
    from .handrefine import HandRefineConfig
    from .output import atomic_path, out_dir_problem, write_json

    ap = argparse.ArgumentParser(
        prog="python -m artipose.observability",
        description="How much of each phalanx length the simulated silhouettes leave open: "
        "the span of the lengths consistent with the sequence, against stage 2's initial "
        "width (a floor under any guaranteed bound's width).",
    )
    add_run_arguments(ap, [0])
    ap.add_argument(
        "--fingers", nargs="+", choices=FINGERS, default=list(FINGERS), help="default: all five"
    )
    ap.add_argument(
        "--radius-factors",
        nargs="+",
        type=float,
        default=[1.0],
        metavar="F",
        help="the finger's radii are unknown too: a length counts as consistent at any of "
        "these multiples of the true radii (default 1: the radii known)",
    )
    ap.add_argument(
        "--uniform-radii",
        action="store_true",
        help="simulate each finger with one radius for its three phalanges (no width step "
        "at the joints for the silhouette to show), with fresh noise",
    )
    ap.add_argument("--out", required=True, help="folder for the JSON, CSV and PNG")
    args = ap.parse_args(argv)
    if not all(f > 0 for f in args.radius_factors):
        ap.error("--radius-factors must be positive")
    radius_factors = tuple(sorted(args.radius_factors, key=lambda f: abs(f - 1.0)))
    out = Path(args.out)
    if problem := out_dir_problem(out):
        ap.error(f"--out {out}: {problem}")
    spread = HandRefineConfig().length_spread
    fingers = tuple(FINGERS.index(f) for f in args.fingers)
    work = [
        (s, seed, spread, fingers, radius_factors, args.uniform_radii)
        for s in args.scenarios
        for seed in args.seeds
    ]
    runs = map_jobs(_one, work, args.jobs, progress=True)
    out.mkdir(parents=True, exist_ok=True)
    summ = summary(runs)
    write_json(out / "observability.json", {"summary": summ, "runs": runs})
    with atomic_path(out / "observability.csv") as tmp, open(tmp, "w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(["scenario", "seed", "finger", "phalanx", "true_px", "initial_lo_px",
                     "initial_hi_px", "span_px", "span_ratio"])  # fmt: skip
        for run in runs:
            for p in run["phalanges"]:
                wr.writerow([run["scenario"], run["seed"], p["finger"], p["phalanx"] + 1,
                             f"{p['true_px']:.3f}", f"{p['initial_px'][0]:.3f}",
                             f"{p['initial_px'][1]:.3f}", f"{p['span_px']:.3f}",
                             f"{p['span_ratio']:.3f}"])  # fmt: skip
    _plot(out / "observability.png", runs)
    print(f"{'scenario':<18}{'phalanges':>10}{'mean span / initial width':>28}")
    for name, s in summ.items():
        print(f"{name:<18}{s['phalanges']:>10}{s['mean_span_ratio']:>28.3f}")
    if "all" in summ:
        print(f"phalanges whose consistent span exceeds half the initial width: "
              f"{100 * summ['all']['share_over_half']:.0f} %")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
