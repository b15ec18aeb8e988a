"""The input of ``artipose track INPUT``: a folder of silhouette images or a video,
read frame by frame into binary hand masks.

INPUT is one of

* a folder of images (``.png .jpg .jpeg .bmp .tif .tiff .pgm .ppm``), read in natural
  order (``frame2`` before ``frame10``); other files (``truth.json``, notes) and hidden
  files (names starting with ``.``, such as the temporary files of an interrupted
  atomic write) are ignored. ``artipose simulate`` writes ``0000.png, 0001.png, ...``
  and ``truth.json``;
* a single image: a sequence of one frame;
* a video in any container imageio's ffmpeg plugin reads (``.mp4 .avi .mov .mkv .webm``
  and more), or an animated ``.gif`` (read with pillow). Videos are streamed, never
  held in memory whole.

Segmentation (:func:`segment`): the hand is bright on a dark background, as the thesis
filmed it (``dark_hand``: darker than the background). A binary image (two distinct
values) is taken as it is, the brighter value being the hand; any other image is
thresholded with Otsu's method on its grey levels (a split of less than
:data:`MIN_CONTRAST` is noise: no hand). With ``as_mask`` the images are masks: nonzero
is hand, or above half its brightest value for a mask stored lossily. Every image of a
folder must have one size.

Problems with INPUT as a whole are an :class:`~artipose.modelfile.InputError` whose
message is one line, ``PATH: what is wrong``. A single unreadable image inside a folder
is not: its :class:`Frame` carries the reason in ``error`` and the sequence goes on.
"""

from __future__ import annotations

import os
import re
import sys
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .modelfile import InputError

__all__ = [
    "Frame",
    "IMAGE_SUFFIXES",
    "VIDEO_SUFFIXES",
    "list_inputs",
    "read_frames",
    "segment",
    "truth_path",
    "count_frames",
    "MIN_CONTRAST",
]

IMAGE_SUFFIXES: tuple[str, ...] = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm")
"""File name endings (lower case) taken as images in a folder."""

VIDEO_SUFFIXES: tuple[str, ...] = (
    ".mp4",
    ".m4v",
    ".avi",
    ".mov",
    ".mkv",
    ".webm",
    ".mpg",
    ".mpeg",
    ".wmv",
    ".flv",
    ".gif",
)
"""File name endings (lower case) taken as videos; others are tried as image, then video."""

_TRUTH_NAME = "truth.json"

_LABEL_LEVELS = 16  # a mask or label image has at most this many values (segment)

MIN_CONTRAST = 0.1
"""Least difference of the mean grey levels of hand and background, over full scale, for
an Otsu split to be a hand (:func:`segment`): sensor noise on a dark frame splits at a
few levels, a hand lit as the thesis filmed it (bright on black) at most of the range."""


@dataclass(frozen=True)
class Frame:
    """One frame of the input sequence.

    ``index``: 0-based position in the sequence (of the frames read). ``name``: the file
    name for a folder, ``'frame 12'`` (the input's index) for a video. ``image``: (H, W)
    or (H, W, 3) uint8 as read (an alpha channel dropped, other bit depths scaled to
    0-255); None if unreadable.
    ``mask``: (H, W) bool, True = hand; None if the frame could not be read or
    segmented. ``error``: one line saying why, else None. ``note``: what segmenting it
    noticed that a reader would want to know (an image of too little contrast taken as
    background only), else None.
    """

    index: int
    name: str
    image: NDArray[np.uint8] | None
    mask: NDArray[np.bool_] | None
    error: str | None = None
    note: str | None = None

    @property
    def ok(self) -> bool:
        """True when the frame has a mask."""
        return self.error is None and self.mask is not None


# ----------------------------------------------------------------------------- helpers


def _natural_key(name: str) -> tuple[Any, ...]:
    """Sort key: digit runs compare as numbers, text case-insensitively (``a2 < a10``)."""
    parts = re.split(r"(\d+)", name.casefold())
    # Even positions are text, odd positions digit runs, so elements of two keys
    # always compare str with str and int with int.
    return (tuple(int(p) if i % 2 else p for i, p in enumerate(parts)), name)


def _one_line(err: BaseException, path: str | None = None, limit: int = 140) -> str:
    """A short one-line reason from an exception (first line, path removed, capped)."""
    text = str(err).strip()
    line = text.splitlines()[0].strip() if text else type(err).__name__
    if path:
        # the reader may name the file by its absolute path: the longest spelling first
        spellings = {path, os.path.abspath(path), str(Path(path).resolve())}
        for name in sorted(spellings, key=len, reverse=True):
            line = line.replace(name, "the file")
    line = line.split(". ")[0].strip()
    if len(line) > limit:
        line = line[: limit - 3].rstrip() + "..."
    return line or type(err).__name__


def _is_video_path(path: Path) -> bool:
    return path.suffix.lower() in VIDEO_SUFFIXES


def _is_gif(path: Path) -> bool:
    return path.suffix.lower() == ".gif"


class _QuietResourceWarnings(warnings.catch_warnings):
    """Silence the ResourceWarnings imageio's ffmpeg reader raises when it drops the
    pipes of an ffmpeg process that has already exited (imageio-ffmpeg 0.8 leaves them
    unclosed). Used only around the calls that finish such a process, never across a
    ``yield``, so the caller's warning filters are untouched while it holds a frame."""

    def __enter__(self) -> None:
        super().__enter__()
        warnings.simplefilter("ignore", ResourceWarning)


def _read_image_file(path: Path) -> tuple[NDArray | None, str | None]:
    """``(array, None)``: the first image in ``path`` (read with pillow, which knows all
    of :data:`IMAGE_SUFFIXES`); ``(None, one-line reason)`` when it cannot be read."""
    import imageio.v3 as iio

    with _QuietResourceWarnings():
        try:
            return np.asarray(iio.imread(path, index=0, plugin="pillow")), None
        except Exception as err:  # any reader failure means "cannot read"
            reason = _one_line(err, str(path))
    if "can not handle the given uri" in reason:  # imageio's wording for "not an image"
        reason = "pillow cannot decode it"
    return None, reason


def _probe_video(path: Path) -> str | None:
    """None when ``path`` opens as a video, else a one-line reason."""
    import imageio.v3 as iio

    reason: str | None = None
    with _QuietResourceWarnings():
        try:
            if _is_gif(path):
                props = iio.improps(path, plugin="pillow")
                if props.shape is None or len(props.shape) < 2:
                    reason = "no image data"
            else:
                with iio.imopen(path, "r", plugin="FFMPEG") as f:
                    meta = f.metadata()
                if not meta.get("size"):
                    reason = "no video stream"
        except Exception as err:  # any reader failure means "cannot read"
            reason = _one_line(err, str(path))
    return reason


def _to_uint8(arr: NDArray) -> NDArray[np.uint8]:
    """Scale any numeric image to uint8 for display (uint8 unchanged)."""
    if arr.dtype == np.uint8:
        return arr
    if arr.dtype == np.bool_:
        return arr.astype(np.uint8) * np.uint8(255)
    if np.issubdtype(arr.dtype, np.integer):
        lo, hi = (int(arr.min()), int(arr.max())) if arr.size else (0, 0)
        if lo >= 0 and hi <= 255:
            return arr.astype(np.uint8)
        if lo >= 0 and np.issubdtype(arr.dtype, np.unsignedinteger):
            scale = 255.0 / np.iinfo(arr.dtype).max
            return np.round(arr * scale).astype(np.uint8)
        work = arr.astype(np.float64)
    else:
        work = np.nan_to_num(arr.astype(np.float64), nan=0.0, posinf=0.0, neginf=0.0)
        lo_f, hi_f = (float(work.min()), float(work.max())) if work.size else (0.0, 0.0)
        if lo_f >= 0.0 and hi_f <= 1.0:
            return np.round(work * 255.0).astype(np.uint8)
    lo_f, hi_f = float(work.min()), float(work.max())
    if hi_f <= lo_f:
        return np.zeros(work.shape, dtype=np.uint8)
    return np.round((work - lo_f) * (255.0 / (hi_f - lo_f))).astype(np.uint8)


def _normalise_channels(arr: NDArray) -> NDArray:
    """(H, W), (H, W, 1), (H, W, 2: grey + alpha), (H, W, 3), (H, W, 4: RGBA) ->
    (H, W) or (H, W, 3); raises ValueError for anything else."""
    if arr.ndim == 2:
        return arr
    if arr.ndim == 3:
        c = arr.shape[2]
        if c == 1 or c == 2:
            return arr[:, :, 0]
        if c == 3:
            return arr
        if c == 4:
            return arr[:, :, :3]
    raise ValueError(f"unsupported image shape {arr.shape}, expected (H, W) or (H, W, 3)")


def _full_scale(dtype: np.dtype) -> float:
    """The value of 'white' for an image dtype (floats: 1)."""
    if dtype == np.bool_:
        return 1.0
    if np.issubdtype(dtype, np.integer):
        return 255.0 if np.dtype(dtype).itemsize == 1 else float(np.iinfo(dtype).max)
    return 1.0


# ----------------------------------------------------------------------------- public


def segment(image: NDArray, *, as_mask: bool = False, dark_hand: bool = False) -> NDArray[np.bool_]:
    """Hand mask of one image: True = hand, the hand bright on a dark background (with
    ``dark_hand`` dark on a light one: the darker level or Otsu class is the hand).

    ``image``: (H, W) or (H, W, 3|4) of any numeric dtype (an alpha channel is ignored).
    Returns (H, W) bool.

    * ``as_mask``: a mask or label image (``0/1``, ``0/255``, part labels): the nonzero
      pixels are hand; a mask stored with lossy compression (more than 16 values, under
      5 % of its nonzero pixels between a tenth and nine tenths of its brightest value:
      its levels crowd near 0 and near the top) is read at half its brightest value; in
      any colour channel.
    * binary image (exactly two distinct grey levels): the brighter level is hand.
    * uniform image (one grey level, where Otsu's threshold is undefined): all hand when
      the level is above half of full scale, else none.
    * otherwise: grey levels (ITU-R 709 luma for colour) thresholded with Otsu's method
      (``skimage.filters.threshold_otsu``), pixels above the threshold are hand, unless
      the two classes' mean levels differ by less than :data:`MIN_CONTRAST` of full
      scale (255 for uint8, 1.0 for floats, the sensor depth for wider integers): then
      the image is background only (sensor noise on a dark frame), no hand.
    """
    return _segment(image, as_mask, dark_hand)[0]


def _segment(
    image: NDArray, as_mask: bool, dark_hand: bool = False
) -> tuple[NDArray[np.bool_], str | None]:
    """:func:`segment`'s mask and a note on it (too little contrast), or None."""
    arr = _normalise_channels(np.asarray(image))
    if arr.dtype == np.bool_:
        arr = arr.astype(np.uint8)
    if not (np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)):
        raise ValueError(f"unsupported image dtype {arr.dtype}")
    if as_mask:
        nz = arr != 0
        top = float(arr.max()) if arr.size else 0.0
        dim = np.count_nonzero(nz & (arr <= 0.5 * top))  # where half the top reads otherwise
        if top > 0 and dim and len(np.unique(arr)) > _LABEL_LEVELS:
            # a mask stored lossily: its levels crowd near 0 and near its top, the edges'
            # ringing between; a label image's levels fill the range
            between = np.count_nonzero((arr > 0.1 * top) & (arr < 0.9 * top))
            if between < 0.05 * max(1, np.count_nonzero(nz)):
                nz = arr > 0.5 * top
        return (np.any(nz, axis=2) if nz.ndim == 3 else nz), None
    if arr.ndim == 3:
        rgb = arr.astype(np.float64)
        grey = rgb @ np.array([0.2125, 0.7154, 0.0721])
    elif np.issubdtype(arr.dtype, np.floating):
        grey = arr.astype(np.float64)
    else:
        grey = arr
    if np.issubdtype(grey.dtype, np.floating) and not np.all(np.isfinite(grey)):
        # a pixel without a value is background: the darkest level, or with dark_hand the
        # brightest finite one
        finite = grey[np.isfinite(grey)]
        fill = float(finite.max()) if dark_hand and finite.size else 0.0
        grey = np.nan_to_num(grey, nan=fill, posinf=fill, neginf=fill)
    if grey.size == 0:
        return np.zeros(grey.shape, dtype=bool), None
    lo, hi = grey.min(), grey.max()
    if lo == hi:
        bright = float(lo) > 0.5 * _full_scale(arr.dtype)
        return np.full(grey.shape, bright != dark_hand, dtype=bool), None
    is_hi = grey == hi
    if np.all(is_hi | (grey == lo)):
        hand = ~is_hi if dark_hand else is_hi
        return hand, _polarity_note(hand, dark_hand)
    from skimage.filters import threshold_otsu

    bright = grey > threshold_otsu(grey)
    contrast = (grey[bright].mean() - grey[~bright].mean()) / _contrast_scale(arr)
    if contrast < MIN_CONTRAST:
        note = (
            f"the image's bright and dark levels differ by {contrast:.2g} of full scale, "
            f"under the {MIN_CONTRAST:g} a hand needs: background only (or a dim video?)"
        )
        return np.zeros(grey.shape, dtype=bool), note
    hand = ~bright if dark_hand else bright
    return hand, _polarity_note(hand, dark_hand)


def _polarity_note(hand: NDArray[np.bool_], dark_hand: bool = False) -> str | None:
    """A note when the part taken as hand (the bright one, or the dark one with
    ``dark_hand``) covers most of the image's border, as the background does (an arm
    covers a short stretch of it), else None."""
    if hand.ndim != 2 or min(hand.shape) < 3:
        return None
    rim = np.concatenate([hand[0], hand[-1], hand[1:-1, 0], hand[1:-1, -1]])
    if rim.mean() <= 0.5:
        return None
    if dark_hand:
        return (
            f"the dark part, taken as hand (--dark-hand), covers {rim.mean():.0%} of the "
            "image's border: a bright hand on a dark background? (leave out --dark-hand)"
        )
    return (
        f"the bright part, taken as hand, covers {rim.mean():.0%} of the image's border: a "
        "dark hand on a light background? (--dark-hand)"
    )


def _contrast_scale(arr: NDArray) -> float:
    """Full scale for :data:`MIN_CONTRAST`: the dtype's for 8-bit and float images; for
    wider integers the smallest of the usual sensor depths (10, 12, 14, 16 bits) that
    holds the image's brightest value (a 12-bit camera's frames in uint16 reach 4095)."""
    full = _full_scale(arr.dtype)
    if not np.issubdtype(arr.dtype, np.integer) or np.dtype(arr.dtype).itemsize == 1:
        return full
    top = float(arr.max()) if arr.size else 0.0
    return next((float(2**b - 1) for b in (10, 12, 14, 16) if top <= 2**b - 1), full)


def list_inputs(path: str | os.PathLike[str]) -> tuple[str, list[Path] | Path]:
    """What INPUT is: ``('folder', image paths in natural order)`` or ``('video', path)``.

    A single image file is ``('folder', [path])``: a sequence of one frame. Raises
    :class:`InputError` (one line, ``PATH: what is wrong``) for a missing path, a folder
    without images, and a file that is neither a readable image nor a readable video.
    """
    p = Path(path)
    where = str(path)
    if not p.exists():
        raise InputError(f"{where}: no such file or folder")
    if p.is_dir():
        try:
            entries = list(p.iterdir())
        except OSError as err:
            raise InputError(f"{where}: cannot list the folder ({_one_line(err)})") from None
        images = [
            e
            for e in entries
            if e.suffix.lower() in IMAGE_SUFFIXES and not e.name.startswith(".") and e.is_file()
        ]
        if not images:
            raise InputError(
                f"{where}: no images in the folder (expected {' '.join(IMAGE_SUFFIXES)})"
            )
        images.sort(key=lambda e: _natural_key(e.name))
        return "folder", images
    if not p.is_file():
        raise InputError(f"{where}: not a file or a folder")
    suffix = p.suffix.lower()
    if suffix in IMAGE_SUFFIXES:
        _, reason = _read_image_file(p)
        if reason is not None:
            raise InputError(
                f"{where}: not an image or a video (cannot read it as an image: {reason})"
            )
        return "folder", [p]
    if suffix in VIDEO_SUFFIXES:
        reason = _probe_video(p)
        if reason is not None:
            raise InputError(
                f"{where}: not an image or a video (cannot open it as a video: {reason})"
            )
        return "video", p
    # Unknown ending: an image by its content, else whatever ffmpeg makes of it.
    if _read_image_file(p)[1] is None:
        return "folder", [p]
    if _probe_video(p) is None:
        return "video", p
    raise InputError(
        f"{where}: not an image or a video (expected a folder of images, an image "
        f"({' '.join(IMAGE_SUFFIXES)}) or a video ({' '.join(VIDEO_SUFFIXES)}))"
    )


def truth_path(path: str | os.PathLike[str]) -> Path | None:
    """``truth.json`` beside INPUT, if it exists: inside the folder for a folder, in the
    video's directory for a video. None otherwise, and for a single image (a
    ``truth.json`` beside it describes a whole sequence, not that one frame)."""
    p = Path(path)
    if p.is_dir():
        cand = p / _TRUTH_NAME
    elif p.is_file() and _is_video_path(p):
        cand = p.parent / _TRUTH_NAME
    else:
        return None
    return cand if cand.is_file() else None


def count_frames(
    path: str | os.PathLike[str], *, exact: bool = False, select: range | None = None
) -> int | None:
    """Number of frames of INPUT (of those in the range ``select`` of 0-based indices, as
    :func:`read_frames` reads them); None when it cannot be told.

    Exact for folders, single images and GIFs. For other videos it is the container's
    duration x frame rate (rounded), which needs no decoding but may be off by a frame
    or so for variable frame rates; ``exact=True`` decodes the video to count (slow for
    long videos). Raises :class:`InputError` like :func:`list_inputs`.
    """
    total = _count_frames(path, exact)
    if total is None or select is None:
        return total
    return len(range(total)[select.start : select.stop])


def _count_frames(path: str | os.PathLike[str], exact: bool) -> int | None:
    kind, src = list_inputs(path)
    if kind == "folder":
        assert isinstance(src, list)
        return len(src)
    assert isinstance(src, Path)
    import imageio.v3 as iio

    with _QuietResourceWarnings():
        try:
            if _is_gif(src):
                n = iio.improps(src, plugin="pillow").n_images
                return int(n) if n is not None else 1
            if exact:
                import imageio_ffmpeg

                return int(imageio_ffmpeg.count_frames_and_secs(str(src))[0])
            with iio.imopen(src, "r", plugin="FFMPEG") as f:
                return _announced_frames(_metadata(f))
        except Exception:  # unknown count, the reader will tell what is wrong
            return None


def frame_rate(path: str | os.PathLike[str]) -> float | None:
    """Frames per second of a video INPUT as its container gives it; None for a folder of
    images, a single image, or a video that does not say."""
    try:
        kind, src = list_inputs(path)
    except Exception:
        return None
    if kind != "video" or not isinstance(src, Path) or _is_gif(src):
        return None
    import imageio.v3 as iio

    with _QuietResourceWarnings():
        try:
            with iio.imopen(src, "r", plugin="FFMPEG") as f:
                return _positive(_metadata(f), "fps")
        except Exception:
            return None


def _frame_from_array(
    index: int, name: str, raw: NDArray, as_mask: bool, dark_hand: bool = False
) -> Frame:
    try:
        arr = _normalise_channels(np.asarray(raw))
    except ValueError as err:
        return Frame(index, name, None, None, str(err))
    image = _to_uint8(arr)
    try:
        mask, note = _segment(arr, as_mask, dark_hand)
    except Exception as err:
        return Frame(index, name, image, None, f"cannot segment: {_one_line(err)}")
    return Frame(index, name, image, mask, None, note)


def _check_sizes(folder: str, paths: list[Path]) -> None:
    """InputError naming the first image whose size is not the one most of the folder's
    images have (from the files' headers; a file pillow cannot open is left to be an
    unreadable frame)."""
    from collections import Counter

    from PIL import Image

    sizes: list[tuple[Path, tuple[int, int]]] = []
    for p in paths:
        try:
            with Image.open(p) as im:
                sizes.append((p, im.size))
        except Exception:
            continue
    if not sizes:
        return
    counts = Counter(size for _, size in sizes)
    (w0, h0), n = counts.most_common(1)[0]
    odd = next(((p, z) for p, z in sizes if z != (w0, h0)), None)
    if odd is not None:
        p, (w, h) = odd
        raise InputError(
            f"{p}: {w}x{h} px, unlike the {w0}x{h0} of {n} of the {len(sizes)} images; every "
            f"frame of {folder} must have one size"
        )


def _folder_frames(paths: list[Path], as_mask: bool, dark_hand: bool = False) -> Iterator[Frame]:
    for index, p in enumerate(paths):
        raw, reason = _read_image_file(p)
        if raw is None:  # one bad file must not end the sequence
            yield Frame(index, p.name, None, None, f"not a readable image ({reason})")
            continue
        yield _frame_from_array(index, p.name, raw, as_mask, dark_hand)


def _video_frames(
    path: Path, as_mask: bool, select: range | None = None, dark_hand: bool = False
) -> Iterator[Frame]:
    """The video's frames (``select``: those of a range of indices only, decoded but not
    segmented before it, and re-indexed from its start)."""
    import imageio.v3 as iio

    first = 0 if select is None else select.start
    stop = None if select is None else select.stop

    plugin = "pillow" if _is_gif(path) else "FFMPEG"
    with _QuietResourceWarnings():
        try:
            handle = iio.imopen(path, "r", plugin=plugin)
            frames = iter(handle.iter())
        except Exception as err:
            reason = _one_line(err, str(path))
            handle = None
    if handle is None:
        raise InputError(f"{path}: cannot open the video ({reason})")
    # the count the stream should reach; not with an audio track, whose length the
    # container's duration may be instead
    meta = {} if plugin == "pillow" else _metadata(handle)
    announced = None if meta.get("audio_codec") is not None else _announced_frames(meta)
    index = 0
    try:
        while True:
            error: str | None = None
            with _QuietResourceWarnings():
                try:
                    raw = next(frames)
                except StopIteration:
                    short = _truncation(index, announced)
                    if short is not None and first <= index and (stop is None or index < stop):
                        yield Frame(index - first, f"frame {index}", None, None, short)
                    break
                except Exception as err:  # a broken stream ends the sequence
                    error = f"cannot decode the video from here on ({_one_line(err, str(path))})"
            if error is not None:
                if first <= index and (stop is None or index < stop):
                    yield Frame(index - first, f"frame {index}", None, None, error)
                break
            if stop is not None and index >= stop:
                break
            if index >= first:
                yield _frame_from_array(index - first, f"frame {index}", raw, as_mask, dark_hand)
            index += 1
    finally:
        with _QuietResourceWarnings():
            frames.close()  # ends the reader and its ffmpeg process
            handle.close()


def _metadata(handle: Any) -> dict[str, Any]:
    """An open video's metadata as imageio's ffmpeg reader gives it (``fps``,
    ``duration``, ``audio_codec`` where there is sound, ...); {} when it cannot say."""
    try:
        with _QuietResourceWarnings():
            return dict(handle.metadata())
    except Exception:
        return {}


def _positive(meta: dict[str, Any], key: str) -> float | None:
    """``meta[key]`` as a finite number > 0, else None."""
    try:
        value = float(meta.get(key) or 0)
    except (TypeError, ValueError):
        return None
    return value if np.isfinite(value) and value > 0 else None


def _announced_frames(meta: dict[str, Any]) -> int | None:
    """The frame count a video's container announces (its duration x average frame rate,
    rounded), None when it does not say."""
    fps, duration = _positive(meta, "fps"), _positive(meta, "duration")
    return None if fps is None or duration is None else int(round(fps * duration))


def _truncation(decoded: int, announced: int | None) -> str | None:
    """The error of the frame after the last when the stream ended more than 2 frames and
    2 % short of the count its container announces (a file cut off in copying or
    recording decodes up to the cut and ends there, with no error from the decoder);
    the margin leaves the frame or so that duration x rate is off by for variable rates."""
    if announced is None or announced - decoded <= max(2, announced // 50):
        return None
    return (
        f"the video ends after {decoded} frames, where its container's duration gives "
        f"{announced} (a truncated file?)"
    )


def read_frames(
    path: str | os.PathLike[str],
    *,
    as_mask: bool = False,
    progress: bool = False,
    select: range | None = None,
    dark_hand: bool = False,
) -> Iterator[Frame]:
    """The frames of INPUT, one :class:`Frame` at a time, segmented with :func:`segment`.

    ``as_mask``: the images are masks already (nonzero = hand); ``dark_hand``: the hand
    is darker than the background (ignored with ``as_mask``). ``progress``: a tqdm
    progress bar on stderr. ``select``: only the frames of this range of 0-based indices
    (step 1), indexed from 0 at its start; their names stay the input's (a video's
    ``'frame 120'``). INPUT is checked at once (:class:`InputError` from
    :func:`list_inputs` is raised by this call, not by the first ``next``); frames are
    read lazily. An unreadable image in a folder gives a Frame with ``error`` set and
    the sequence goes on; a video whose stream breaks, or that ends more than 2 frames
    and 2 % short of the count its container announces (a truncated file), gives one
    such Frame and ends.
    """
    if select is not None and (select.step != 1 or select.start < 0):
        raise ValueError(f"select must be a range of step 1 from >= 0, got {select!r}")
    kind, src = list_inputs(path)
    if kind == "folder":
        assert isinstance(src, list)
        paths = src if select is None else src[select.start : select.stop]
        _check_sizes(os.fspath(path), paths)
        frames = _folder_frames(paths, as_mask, dark_hand)
        total: int | None = len(paths)
    else:
        assert isinstance(src, Path)
        frames = _video_frames(src, as_mask, select, dark_hand)
        total = count_frames(src, select=select) if progress else None
    if not progress:
        return frames
    return _with_progress(frames, total, Path(path).name)


def _with_progress(frames: Iterator[Frame], total: int | None, desc: str) -> Iterator[Frame]:
    from tqdm import tqdm

    try:
        with tqdm(total=total, desc=desc, unit="frame", file=sys.stderr) as bar:
            for frame in frames:
                bar.update(1)
                yield frame
    finally:
        close = getattr(frames, "close", None)
        if close is not None:  # a reader left early stops its ffmpeg process now
            close()
