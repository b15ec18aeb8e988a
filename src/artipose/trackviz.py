"""Figures for the tracker: per-frame overlays (drawn with scikit-image, fast enough for
every frame of a video), the overlay video and a contact strip, and the beam-search
tree (like thesis fig. 2.30; Matplotlib figures of their own, pyplot left alone). Every
file is written atomically (:class:`artipose.output.atomic_path`). The core modules never
import this one."""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Sequence

import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator
from numpy.typing import NDArray

from .output import atomic_path, figure

__all__ = [
    "MEDIAPIPE_CONNECTIONS",
    "MODEL_COLOUR",
    "KEYPOINT_COLOUR",
    "TRUTH_COLOUR",
    "overlay_image",
    "write_overlay_video",
    "write_overlay_strip",
    "plot_beam_tree",
    "TREE_ROW",
]

MEDIAPIPE_CONNECTIONS: tuple[tuple[int, int], ...] = (
    # palm
    (0, 1),
    (0, 5),
    (5, 9),
    (9, 13),
    (13, 17),
    (0, 17),
    # thumb: CMC, MCP, IP, tip
    (1, 2),
    (2, 3),
    (3, 4),
    # index: MCP, PIP, DIP, tip
    (5, 6),
    (6, 7),
    (7, 8),
    # middle
    (9, 10),
    (10, 11),
    (11, 12),
    # ring
    (13, 14),
    (14, 15),
    (15, 16),
    # pinky
    (17, 18),
    (18, 19),
    (19, 20),
)
"""The 21 edges of MediaPipe's ``HAND_CONNECTIONS`` (0 wrist, 1-4 thumb, 5-8 index,
9-12 middle, 13-16 ring, 17-20 pinky), as (keypoint, keypoint) index pairs."""

MODEL_COLOUR: tuple[int, int, int] = (0, 190, 255)
"""RGB of the model silhouette's outline in :func:`overlay_image`."""
KEYPOINT_COLOUR: tuple[int, int, int] = (255, 60, 30)
"""RGB of the estimated keypoints and skeleton."""
TRUTH_COLOUR: tuple[int, int, int] = (40, 220, 60)
"""RGB of the true keypoints and skeleton."""


# ----------------------------------------------------------------------------- overlays


def _grey_uint8(image: NDArray) -> NDArray[np.uint8]:
    """(H, W) uint8 grey of an (H, W) or (H, W, 3|4) image of any numeric dtype: uint8
    as is, floats in [0, 1] times 255, other values in [0, 255] as is, anything else
    stretched from its minimum to its maximum."""
    arr = np.asarray(image)
    if arr.ndim == 3 and arr.shape[2] in (3, 4):
        grey = arr[:, :, :3].astype(np.float64) @ np.array([0.2125, 0.7154, 0.0721])
    elif arr.ndim == 2:
        if arr.dtype == np.uint8:
            return arr
        grey = arr.astype(np.float64)
    else:
        raise ValueError(f"image: expected (H, W) or (H, W, 3), got shape {arr.shape}")
    grey = np.nan_to_num(grey, nan=0.0, posinf=0.0, neginf=0.0)
    lo, hi = (float(grey.min()), float(grey.max())) if grey.size else (0.0, 0.0)
    if arr.dtype == np.bool_ or (np.issubdtype(arr.dtype, np.floating) and lo >= 0 and hi <= 1):
        grey = grey * 255.0
    elif not (lo >= 0.0 and hi <= 255.0):
        grey = (grey - lo) * (255.0 / max(hi - lo, 1e-300))
    return np.clip(np.round(grey), 0, 255).astype(np.uint8)


def _draw_skeleton(
    out: NDArray[np.uint8],
    keypoints: NDArray,
    colour: tuple[int, int, int],
    radius: float,
    thickness: int,
) -> None:
    """Dots at ``keypoints`` (K, 2) (u, v) joined by :data:`MEDIAPIPE_CONNECTIONS` when
    K = 21, in place; points with a NaN coordinate and edges touching them are skipped,
    anything outside the image is clipped."""
    from skimage.draw import disk, line

    h, w = out.shape[:2]
    kp = np.asarray(keypoints, dtype=np.float64)
    if kp.ndim != 2 or kp.shape[1] != 2:
        raise ValueError(f"keypoints: expected shape (K, 2) as (u, v), got {kp.shape}")
    ok = np.all(np.isfinite(kp), axis=1)
    # Far-away points would make huge rasterised lines: clamp to a margin around the image.
    margin = 2.0 * max(h, w)
    kp = np.clip(np.where(np.isfinite(kp), kp, 0.0), -margin, margin + max(h, w))
    col = np.array(colour, dtype=np.uint8)
    if len(kp) == 21:
        offsets = [(0, 0)] if thickness <= 1 else [(0, 0), (0, 1), (1, 0), (1, 1)]
        for a, b in MEDIAPIPE_CONNECTIONS:
            if not (ok[a] and ok[b]):
                continue
            r0, c0 = int(round(kp[a, 1])), int(round(kp[a, 0]))
            r1, c1 = int(round(kp[b, 1])), int(round(kp[b, 0]))
            for dr, dc in offsets:
                rr, cc = line(r0 + dr, c0 + dc, r1 + dr, c1 + dc)
                inside = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
                out[rr[inside], cc[inside]] = col
    for (u, v), good in zip(kp, ok, strict=True):
        if good:
            rr, cc = disk((v, u), radius, shape=(h, w))
            out[rr, cc] = col


def overlay_image(
    image: NDArray,
    model_mask: NDArray[np.bool_] | None,
    keypoints: NDArray | None,
    *,
    truth_keypoints: NDArray | None = None,
) -> NDArray[np.uint8]:
    """One frame of the overlay: (H, W, 3) uint8 RGB.

    ``image`` (H, W) or (H, W, 3), any numeric dtype: the input, drawn in grey.
    ``model_mask`` (H, W) bool: the model's silhouette, drawn as its outline
    (``skimage.segmentation.find_boundaries``, mode ``'thick'``) in :data:`MODEL_COLOUR`.
    ``keypoints`` (21, 2) px as (u, v) = (column, row): dots joined by
    :data:`MEDIAPIPE_CONNECTIONS` in :data:`KEYPOINT_COLOUR`; ``truth_keypoints`` the
    same in :data:`TRUTH_COLOUR`, drawn underneath. Other K than 21 gives dots only;
    NaN keypoints are left out. Dot radius and line width grow with the image size.
    """
    grey = _grey_uint8(image)
    h, w = grey.shape
    out = np.repeat(grey[:, :, None], 3, axis=2)
    if model_mask is not None:
        from skimage.segmentation import find_boundaries

        m = np.asarray(model_mask, dtype=bool)
        if m.shape != (h, w):
            raise ValueError(f"model_mask: shape {m.shape} differs from the image's {(h, w)}")
        out[find_boundaries(m, mode="thick")] = np.array(MODEL_COLOUR, dtype=np.uint8)
    size = min(h, w)
    radius = max(1.5, size / 110.0)
    thickness = 1 if size < 360 else 2
    if truth_keypoints is not None:
        _draw_skeleton(out, truth_keypoints, TRUTH_COLOUR, radius, thickness)
    if keypoints is not None:
        _draw_skeleton(out, keypoints, KEYPOINT_COLOUR, radius, thickness)
    return out


def _as_rgb(frame: NDArray) -> NDArray[np.uint8]:
    """(H, W, 3) uint8 of an overlay frame: (H, W, 3|4) uint8 (alpha dropped) or an
    (H, W) grey image of any numeric dtype."""
    arr = np.asarray(frame)
    if arr.ndim == 2:
        return np.repeat(_grey_uint8(arr)[:, :, None], 3, axis=2)
    if arr.ndim == 3 and arr.shape[2] in (3, 4) and arr.dtype == np.uint8:
        return np.ascontiguousarray(arr[:, :, :3])
    raise ValueError(f"frame: expected (H, W, 3) uint8, got {arr.dtype} of shape {arr.shape}")


def _video_output_params(path: os.PathLike[str] | str) -> list[str]:
    suffix = os.path.splitext(os.fspath(path))[1].lower()
    # Without a known container ending ffmpeg cannot tell the format: mp4 then.
    return [] if suffix in (".mp4", ".m4v", ".mov", ".mkv", ".avi") else ["-f", "mp4"]


def write_overlay_video(
    path: str | os.PathLike[str], frames: Iterable[NDArray[np.uint8]], fps: float = 10.0
) -> None:
    """Encode ``frames`` ((H, W, 3) uint8 RGB, all the same size; (H, W) grey accepted)
    as an H.264 video (libx264, yuv420p) at ``fps`` frames per second, streamed
    through imageio-ffmpeg and written atomically. Odd widths or heights are padded to
    even with black (yuv420p needs even sizes). The container follows the ending of
    ``path`` for .mp4 .m4v .mov .mkv .avi and is MP4 for any other. Raises ValueError
    for no frames or frames of differing sizes, leaving no file behind."""
    import imageio_ffmpeg

    if not fps > 0:
        raise ValueError(f"fps must be > 0, got {fps}")
    it = iter(frames)
    try:
        first = _as_rgb(next(it))
    except StopIteration:
        raise ValueError("write_overlay_video: no frames") from None
    h, w = first.shape[:2]
    ph, pw = h + (h % 2), w + (w % 2)
    pad = ((0, ph - h), (0, pw - w), (0, 0))
    with atomic_path(path) as tmp:
        writer = imageio_ffmpeg.write_frames(
            str(tmp),
            (pw, ph),
            fps=float(fps),
            codec="libx264",
            pix_fmt_in="rgb24",
            pix_fmt_out="yuv420p",
            macro_block_size=1,
            quality=7,
            ffmpeg_log_level="error",
            output_params=_video_output_params(path),
        )
        writer.send(None)
        try:
            frame = first
            while True:
                if frame.shape[:2] != (h, w):
                    raise ValueError(
                        f"write_overlay_video: frame of size {frame.shape[:2]}, expected {(h, w)}"
                    )
                if pad[0][1] or pad[1][1]:
                    frame = np.pad(frame, pad)
                writer.send(np.ascontiguousarray(frame))
                try:
                    frame = _as_rgb(next(it))
                except StopIteration:
                    break
        finally:
            writer.close()


def _fit_tile(frame: NDArray[np.uint8], shape: tuple[int, int]) -> NDArray[np.uint8]:
    """``frame`` (H, W, 3) resized to ``shape`` (h, w) (area-averaged when shrinking)."""
    if frame.shape[:2] == shape:
        return frame
    from skimage.transform import resize

    out = resize(frame, (*shape, 3), order=1, anti_aliasing=True, preserve_range=True)
    return np.clip(np.round(out), 0, 255).astype(np.uint8)


def write_overlay_strip(
    path: str | os.PathLike[str],
    frames: Sequence[NDArray[np.uint8]],
    *,
    every: int | None = None,
    columns: int = 8,
    labels: Sequence[str] | None = None,
    legend: Sequence[tuple[str, tuple[int, int, int]]] = (),
) -> None:
    """A PNG grid of every ``every``-th overlay (frames 0, every, 2*every, ...), each
    labelled ``labels[k]`` (default ``'frame k'``), ``columns`` tiles a row, atomic;
    ``legend``: (text, RGB colour) pairs written in a line under the grid.

    ``frames``: (H, W, 3) uint8 (or (H, W) grey); tiles take the first frame's size,
    shrunk to at most 320 px wide, others are resized to it. ``every=None`` picks the
    smallest step giving at most 4 rows. ``labels``, if given, has one entry per frame.
    """
    n = len(frames)
    if n == 0:
        raise ValueError("write_overlay_strip: no frames")
    if columns < 1:
        raise ValueError(f"columns must be >= 1, got {columns}")
    if labels is not None and len(labels) != n:
        raise ValueError(f"labels: {len(labels)} given for {n} frames")
    if every is None:
        every = max(1, math.ceil(n / (4 * columns)))
    if every < 1:
        raise ValueError(f"every must be >= 1, got {every}")
    chosen = list(range(0, n, every))
    first = _as_rgb(frames[chosen[0]])
    h0, w0 = first.shape[:2]
    scale = min(1.0, 320.0 / w0)
    th, tw = max(1, round(h0 * scale)), max(1, round(w0 * scale))
    cols = min(columns, len(chosen))
    rows = math.ceil(len(chosen) / cols)
    gap, band = 4, 16  # px between tiles, px of label above each tile
    width = cols * (tw + gap) + gap
    # the legend under the grid: as many entries a line as fit (about 5.5 px a character
    # at 7.5 pt), each line 16 px high
    entry = [8.0 + 5.5 * (len(text) + 2) for text, _ in legend]
    lines: list[list[int]] = []
    for i, w in enumerate(entry):
        if lines and sum(entry[j] for j in lines[-1]) + w <= width - 2 * gap:
            lines[-1].append(i)
        else:
            lines.append([i])
    foot = 16 * len(lines) + (4 if lines else 0)
    height = rows * (th + band + gap) + gap + foot
    mosaic = np.full((height, width, 3), 255, dtype=np.uint8)
    positions: list[tuple[int, int, str]] = []
    for j, k in enumerate(chosen):
        r, c = divmod(j, cols)
        top = gap + r * (th + band + gap) + band
        left = gap + c * (tw + gap)
        mosaic[top : top + th, left : left + tw] = _fit_tile(_as_rgb(frames[k]), (th, tw))
        positions.append((top - band // 2, left, labels[k] if labels is not None else f"frame {k}"))
    dpi = 100
    fig, _ = figure(0, 0, figsize=(width / dpi, height / dpi), dpi=dpi)
    ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
    ax.imshow(mosaic, interpolation="nearest")
    ax.set_axis_off()
    for y, x, text in positions:
        ax.text(x + 1, y, text, fontsize=7.5, va="center", ha="left", clip_on=True)
    for n, line in enumerate(lines):
        x = float(gap)
        y = height - foot + 2 + 16 * n + 8  # px from the top: the line's middle
        for i in line:
            text, colour = legend[i]
            ax.text(
                x / width,
                1.0 - y / height,
                "\u25a0 " + text,
                transform=ax.transAxes,
                fontsize=7.5,
                va="center",
                ha="left",
                color=tuple(c / 255 for c in colour),
            )
            x += entry[i]
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")


# ----------------------------------------------------------------------------- beam tree


def _check_tree(
    tree: Sequence[Sequence[tuple[float, int | None]]], best_path: Sequence[int]
) -> None:
    if len(tree) == 0:
        raise ValueError("tree: no frames")
    if len(best_path) != len(tree):
        raise ValueError(f"best_path: {len(best_path)} entries for {len(tree)} frames")
    for k, hyps in enumerate(tree):
        if len(hyps) == 0:
            raise ValueError(f"tree[{k}]: no hypotheses")
        if not 0 <= best_path[k] < len(hyps):
            raise ValueError(f"best_path[{k}] = {best_path[k]}: tree[{k}] has {len(hyps)}")
        for i, (post, parent) in enumerate(hyps):
            if not (math.isfinite(post) and post >= 0.0):
                raise ValueError(f"tree[{k}][{i}]: posterior {post} is not finite and >= 0")
            if parent is None:
                continue
            if k == 0:
                raise ValueError(f"tree[0][{i}]: parent {parent} at the first frame")
            if not 0 <= parent < len(tree[k - 1]):
                raise ValueError(
                    f"tree[{k}][{i}]: parent {parent}, tree[{k - 1}] has {len(tree[k - 1])}"
                )


TREE_ROW = 120
"""The beam tree draws at most this many frames a row; a longer sequence takes rows."""
TREE_ROWS = 8
"""At most this many rows: a longer sequence puts more frames in each."""


def plot_beam_tree(
    path: str | os.PathLike[str],
    tree: Sequence[Sequence[tuple[float, int | None]]],
    best_path: Sequence[int],
    *,
    frame_numbers: Sequence[int] | None = None,
    title: str = "",
) -> None:
    """The beam-search tree (like thesis fig. 2.30), written atomically as PNG.

    ``tree[k]``: the hypotheses kept at frame k as (posterior, parent), parent an index
    into ``tree[k-1]`` or None (first frame, re-initialisation); posteriors >= 0, shown
    normalised within each frame. ``best_path[k]``: index into ``tree[k]`` of the
    smoothed best path. ``frame_numbers`` (len(tree)): the x values (default 0, 1, ...).

    x = frame, y = the hypothesis' place in its frame's beam, as listed (0 at the top:
    the tracker's best, which ``poses.json``, the report and the per-frame metrics take;
    the beam is not sorted by posterior where the search polished its best, whose
    polished and found poses share its posterior, or kept another lineage alive); marker
    size and colour by normalised posterior; a thin grey edge from each hypothesis to
    its parent; the best path thick in red; the per-frame best ringed in black; frames
    with a re-initialised hypothesis (parent None after the first frame) marked by a
    dotted vertical line. More than :data:`TREE_ROW` frames are drawn in rows of equal
    length, one under the other (at most :data:`TREE_ROWS`: beyond, the rows hold more).
    Raises ValueError for an inconsistent tree.
    """
    _check_tree(tree, best_path)
    n = len(tree)
    if frame_numbers is None:
        xs = np.arange(n, dtype=np.float64)
    else:
        if len(frame_numbers) != n:
            raise ValueError(f"frame_numbers: {len(frame_numbers)} for {n} frames")
        xs = np.asarray(frame_numbers, dtype=np.float64)
    # hypothesis i of a frame is drawn in row i (its place in the beam)
    probs: list[NDArray[np.float64]] = []
    for hyps in tree:
        post = np.array([float(p) for p, _ in hyps], dtype=np.float64)
        total = post.sum()
        probs.append(post / total if total > 0 else np.full(len(post), 1.0 / len(post)))
    beam = max(len(h) for h in tree)

    # every edge, segment and marker with the index of the frame it ends at, so that each
    # row draws its own frames only
    edges: list[tuple[tuple[float, float], tuple[float, float]]] = []
    edge_k: list[int] = []
    reinit: list[int] = []
    for k in range(1, n):
        fresh = False
        for i, (_, parent) in enumerate(tree[k]):
            if parent is None:
                fresh = True
                continue
            edges.append(((xs[k - 1], parent), (xs[k], i)))
            edge_k.append(k)
        if fresh:
            reinit.append(k)
    best_y = np.asarray(best_path, dtype=np.float64)
    segment_k = [k for k in range(1, n) if tree[k][best_path[k]][1] is not None]
    best_segments = [((xs[k - 1], best_y[k - 1]), (xs[k], best_y[k])) for k in segment_k]

    # a long sequence in rows of at most TREE_ROW frames, each row readable on its own (at
    # most TREE_ROWS rows: beyond, the rows hold more frames)
    rows = min(TREE_ROWS, max(1, math.ceil(n / TREE_ROW)))
    per_row = math.ceil(n / rows)
    width = float(np.clip(2.5 + 0.09 * per_row, 6.0, 30.0))
    height = float(np.clip(1.6 + 0.35 * beam, 2.6, 6.0))
    fig, axes = figure(rows, 1, figsize=(width, height * rows), squeeze=False)
    shrink = min(1.0, math.sqrt(60.0 / per_row))  # smaller markers for long rows
    pk = np.concatenate([np.full(len(h), k) for k, h in enumerate(tree)])
    px = xs[pk]
    py = np.concatenate([np.arange(len(h)) for h in tree]).astype(np.float64)
    pp = np.concatenate(probs)
    edge_k_arr = np.asarray(edge_k, dtype=np.intp)
    segment_k_arr = np.asarray(segment_k, dtype=np.intp)
    best0 = np.array([p[0] for p in probs])
    for row, ax in enumerate(axes[:, 0]):
        first, last = row * per_row, min(n, (row + 1) * per_row) - 1
        for k in reinit:
            if first <= k <= last:
                ax.axvline(xs[k], color="0.35", lw=0.8, ls=":", zorder=0)
        # the row's own frames, and the edges into them (from the row before's last frame)
        mine = [edges[j] for j in np.flatnonzero((edge_k_arr >= first) & (edge_k_arr <= last))]
        if mine:
            ax.add_collection(LineCollection(mine, colors="0.6", linewidths=0.5, zorder=1))
        picked = np.flatnonzero((segment_k_arr >= first) & (segment_k_arr <= last))
        if picked.size:
            ax.add_collection(
                LineCollection(
                    [best_segments[j] for j in picked], colors="tab:red", linewidths=2.0, zorder=3
                )
            )
        sel = (pk >= first) & (pk <= last)
        own = slice(first, last + 1)
        sc = ax.scatter(
            px[sel],
            py[sel],
            s=(4.0 + 36.0 * pp[sel]) * shrink,
            c=pp[sel],
            cmap="viridis",
            vmin=0.0,
            vmax=1.0,
            linewidths=0,
            zorder=2,
        )
        ax.scatter(
            xs[own], best_y[own], s=14.0 * shrink, color="tab:red", marker="o", linewidths=0,
            zorder=4,
        )  # fmt: skip
        ax.scatter(
            xs[own],
            np.zeros(last + 1 - first),
            s=(22.0 + 36.0 * best0[own]) * shrink,
            facecolors="none",
            edgecolors="k",
            linewidths=0.6,
            zorder=5,
        )
        cbar = fig.colorbar(sc, ax=ax, pad=0.01, fraction=0.03)
        cbar.set_label("posterior (per frame)")
        ax.set_xlim(xs[first] - 0.5, xs[last] + 0.5)
        ax.set_ylim(beam - 0.5, -0.5)
        ax.set_yticks(range(beam) if beam <= 12 else range(0, beam, max(1, beam // 10)))
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_xlabel("frame")
        ax.set_ylabel("hypothesis (0: frame's best)")
        ax.grid(alpha=0.2, lw=0.5)
    ax = axes[0, 0]
    handles = [
        Line2D([], [], color="tab:red", lw=2.0, marker="o", ms=3, label="best path (smoothed)"),
        Line2D(
            [],
            [],
            color="none",
            marker="o",
            mec="k",
            mfc="none",
            ms=5,
            label="frame's best (ring: its posterior)",
        ),  # fmt: skip
        Line2D([], [], color="0.6", lw=0.5, label="parent"),
    ]
    if reinit:
        handles.append(Line2D([], [], color="0.35", lw=0.8, ls=":", label="re-initialised"))
    ax.legend(
        handles=handles,
        loc="lower left",
        bbox_to_anchor=(0.0, 1.0),
        ncol=len(handles),
        fontsize=7,
        frameon=False,
        borderaxespad=0.0,
    )
    if title:
        ax.set_title(title, fontsize=9, pad=16)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
