"""Reading 2-D keypoints that another detector produced: MediaPipe JSON, COCO,
COCO-WholeBody, OpenPose and MMPose.

Every reader returns a :class:`Keypoints`: image points ``(T, K, 2)`` in px (``u`` to
the right, ``v`` down, as in the image), NaN where a point is not observed, a confidence
``(T, K)`` and the frame number of each row ``(T,)``, strictly increasing. Frames that
the file skips (a gap in the numbers, a frame with no detection) have no row: the lifting
predicts through them. A point with a NaN or null coordinate, or with a confidence below
``min_confidence``, becomes NaN (unobserved).

Formats
-------
``mediapipe``
    A JSON object ``{"image_width": W, "image_height": H, "frames": [...]}``, a bare list
    of frames, or frames keyed by their number (``{"0": {...}, ...}``, also under
    ``frames``). A frame is an object ``{"frame": N, "landmarks": [...]}`` (``frame``, or
    ``frame_index``, ``frame_id``, ``frame_number``: an integer or a string of digits;
    optional: the position in the list) whose landmarks are objects
    ``{"x": .., "y": .., "z": .., "visibility": ..}`` or lists ``[x, y, z, visibility]``.
    With ``image_width``/``image_height`` (top level, or on every frame) ``x`` and ``y``
    are MediaPipe's normalised coordinates and are multiplied by them; without, they are
    px. A size on some frames only, values beyond ``[-0.5, 1.5]`` for most points beside
    a size, or at least 90 % of the values within it without one, are refused: the scale
    would be a guess. ``z`` is ignored (MediaPipe's depth is relative and unbounded). The
    confidence is ``visibility``, else ``presence``, else ``score``, else 1. The landmark
    list may also be under ``landmark``, ``pose_landmarks``, ``hand_landmarks`` or
    ``multi_hand_landmarks`` (for a hand ``part``, Holistic's ``right_hand_landmarks`` /
    ``left_hand_landmarks`` first), and may be wrapped as ``{"landmark": [...]}`` (a
    ``NormalizedLandmarkList`` passed through ``MessageToDict``). The landmark lists
    (several hands or people, or one) are resolved by ``part`` against the frame's
    ``handedness`` / ``multi_handedness`` labels when both are given (``person`` then
    counts among the hands with that label), else by ``person`` (an index). The camelCase
    keys of MediaPipe's JavaScript solutions are read too (``multiHandLandmarks``,
    ``multiHandedness``, ``poseLandmarks``, ``leftHandLandmarks``, ...). A frame without
    a landmark key has no detection; values that are mostly negative (world landmarks,
    metres around the hand) are refused. A folder of files, one frame each (numbered by
    the last number in the name), is read as frames keyed by those numbers.
``coco``
    The COCO keypoint format: ``{"images": [...], "annotations": [...]}`` with
    ``annotations[i].keypoints = [x1, y1, v1, x2, ...]`` in px and ``image_id``. Frames are
    the images in the order of ``images`` (or of their ``frame_id`` when every image has
    one), numbered from 0 (or by ``frame_id``); an image with no annotation is a missing
    frame. ``v = 0`` (not labelled) is unobserved; otherwise the confidence is ``v`` (or
    the detector's score in the third place). A bare list of annotations (the COCO
    results format) is read too: frames are the ``image_id`` values, integers or file
    names with one number in them (AlphaPose's ``"12.jpg"``). Several
    annotations on one image: the ``person``-th in file order, crowd annotations
    (``iscrowd``) and people with ``num_keypoints`` 0 not counted; or, in a tracker's
    output (PoseTrack and the like), the annotation whose ``track_id`` is ``track_id``
    (an image without it is a missing frame), which follows one person. Image ids and
    ``image_id`` values that differ only as text and number (``"7"`` and ``7``) match.
``coco-wholebody``
    COCO with ``lefthand_kpts`` / ``righthand_kpts`` (21 points each) beside the 17 body
    ``keypoints``, or a flat ``keypoints`` of 133 points (body 17, feet 6, face 68, left
    hand 21, right hand 21). ``part`` picks the body or one hand; a person whose hand is
    marked ``lefthand_valid: false`` / ``righthand_valid: false`` or is all zeros is not
    counted for that hand (as a body with ``num_keypoints`` 0 is not for the body).
``openpose``
    OpenPose's ``--write_json`` output: a folder of files ``NAME_000000000012_keypoints.json``
    (the frame number is the last number of the name), one file, or a list of its frame
    objects. A frame is ``{"version": .., "people": [{"pose_keypoints_2d": [x, y, c, ...],
    "hand_left_keypoints_2d": [...], "hand_right_keypoints_2d": [...], ...}]}`` in px;
    ``part`` picks the body (BODY_25, COCO's 18 or MPI's 15 points, as the model gave) or
    a hand (21 points, MediaPipe's order), the person's own left or right. A point with
    confidence 0 (written ``0, 0, 0``) is unobserved; a person whose part is empty or all
    zeros is not counted for ``person``. ``track_id`` is the ``person_id`` that OpenPose's
    ``--tracking`` writes. Coordinates written normalised (``--keypoint_scale`` 3 or 4)
    are refused.
``mmpose``
    MMPose's predictions: the inferencer's file for a video ``[{"frame_id": N,
    "instances": [...]}, ...]``, its demos' ``{"meta_info": .., "instance_info": [...]}``,
    or its per-image files (a list of instances; a folder of them is numbered by their
    names). An instance holds ``keypoints`` ``[[x, y], ...]`` in px and
    ``keypoint_scores``; the model is known by the count: 133 a wholebody model (cut as
    COCO-WholeBody by ``part``), 21 a hand model (which hand it is is not written: the
    ``person``-th instance is taken, and ``part`` becomes ``"hand"``), 17 (COCO) or 26
    (Halpe) a body model; other counts and 3-D keypoints are refused, and so is a layout
    other than the one read where ``meta_info`` names the keypoints. ``track_id`` is the
    instances' ``track_id`` where a tracker wrote one.

Every problem with the file is an :class:`~artipose.modelfile.InputError` whose message
is one line, ``PATH: what is wrong``.
"""

from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .modelfile import InputError

__all__ = ["FORMATS", "PARTS", "Keypoints", "read_keypoints", "detect_format"]

#: The accepted file formats (``auto`` detects one of the others).
FORMATS = ("auto", "mediapipe", "coco", "coco-wholebody", "openpose", "mmpose")
#: What to read from a file holding several parts.
PARTS = ("body", "left_hand", "right_hand")

_LANDMARK_KEYS = (
    "landmarks",
    "landmark",
    "pose_landmarks",
    "hand_landmarks",
    "multi_hand_landmarks",
    "poseLandmarks",  # MediaPipe's JavaScript solutions
    "handLandmarks",
    "multiHandLandmarks",
)
_HANDEDNESS_KEYS = ("handedness", "multi_handedness", "multiHandedness", "handednesses")
_FRAME_KEYS = ("frame", "frame_index", "frame_id", "frame_number")
_DIGITS = re.compile(r"[0-9]+")
_HOLISTIC_HANDS = {  # per hand, Python's and JavaScript's key
    "left_hand": ("left_hand_landmarks", "leftHandLandmarks"),
    "right_hand": ("right_hand_landmarks", "rightHandLandmarks"),
}
# 3-D metric points (MediaPipe's world landmarks), not image points
_WORLD_KEYS = (
    "world_landmarks",
    "hand_world_landmarks",
    "pose_world_landmarks",
    "multi_hand_world_landmarks",
    "worldLandmarks",
    "poseWorldLandmarks",
    "multiHandWorldLandmarks",
)
_WHOLEBODY_SLICES = {
    "body": slice(0, 17),
    "left_hand": slice(91, 112),
    "right_hand": slice(112, 133),
}


@dataclass(frozen=True)
class Keypoints:
    """2-D keypoints of one detected object over a sequence.

    Attributes
    ----------
    path : str
        The file they were read from (for messages).
    format : str
        ``"mediapipe"``, ``"coco"``, ``"coco-wholebody"``, ``"openpose"`` or ``"mmpose"``.
    points : (T, K, 2) float array
        Image points ``(u, v)`` in px; NaN where unobserved.
    confidence : (T, K) float array
        The detector's confidence of each point (NaN where the point was missing).
    frames : (T,) int array
        Frame number of each row, strictly increasing (gaps: frames without a detection).
    crowded : int
        Frames that held several detections to choose from (``person`` picked one by
        its place in the frame, which need not be the same object in every frame).
    normalised : bool
        Whether the file's ``x, y`` were MediaPipe's normalised coordinates, multiplied by
        the image size to give px.
    image_size : (float, float) or None
        That image size ``(width, height)`` px, when every frame had the same one.
    part, person, track_id, min_confidence
        What :func:`read_keypoints` was asked to take from the file (``part`` is ``"hand"``
        for an MMPose hand model's points, of a hand whose side the file does not say).
    """

    path: str
    format: str
    points: NDArray[np.float64]
    confidence: NDArray[np.float64]
    frames: NDArray[np.int64]
    crowded: int = 0
    normalised: bool = False
    image_size: tuple[float, float] | None = None
    part: str = "body"
    person: int = 0
    track_id: int | str | None = None
    min_confidence: float = 0.0

    def selection(self) -> dict[str, Any]:
        """What was read and how, JSON-ready: the part, person or track, the confidence
        threshold, and whether normalised coordinates were scaled by an image size."""
        return {
            "part": self.part,
            "person": self.person,
            "track_id": self.track_id,
            "min_confidence": self.min_confidence,
            "normalised": self.normalised,
            "image_size": None if self.image_size is None else list(self.image_size),
        }

    @property
    def count(self) -> int:
        """Keypoints per frame ``K``."""
        return int(self.points.shape[1])


# ------------------------------------------------------------------------------ helpers


def _load_json(path: str) -> Any:
    try:
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a directory, expected a JSON file") from None
    except UnicodeDecodeError:
        raise InputError(f"{path}: not JSON (not UTF-8 text)") from None
    except OSError as err:
        raise InputError(f"{path}: cannot read ({err.strerror or err})") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as err:
        raise InputError(
            f"{path}: not JSON (line {err.lineno} column {err.colno}: {err.msg})"
        ) from None


def _number(value: Any) -> float:
    """A coordinate or confidence: a finite or NaN float; None and non-numbers are NaN."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return math.nan
    return float(value)


def detect_format(data: Any) -> str:
    """The format of parsed JSON ``data``: ``mediapipe``, ``coco``, ``coco-wholebody``,
    ``openpose`` or ``mmpose``."""
    if isinstance(data, _Folder):
        return _folder_format(data)
    first = data[0] if isinstance(data, list) and data else None
    if isinstance(data, dict) and "people" in data or isinstance(first, dict) and "people" in first:
        return "openpose"
    if isinstance(data, dict) and ("instance_info" in data or "instances" in data):
        return "mmpose"
    if isinstance(first, dict) and (
        "instances" in first or ("keypoint_scores" in first and "image_id" not in first)
    ):
        return "mmpose"
    anns: Any = None
    if isinstance(data, dict) and "annotations" in data:
        anns = data["annotations"]
    elif isinstance(data, list) and data and isinstance(data[0], dict) and "image_id" in data[0]:
        anns = data
    if anns is None:
        return "mediapipe"
    if isinstance(anns, list):
        for a in anns:
            if isinstance(a, dict) and (
                "lefthand_kpts" in a
                or "righthand_kpts" in a
                or (isinstance(a.get("keypoints"), list) and len(a["keypoints"]) == 133 * 3)
            ):
                return "coco-wholebody"
    return "coco"


def _stack(
    path: str,
    fmt: str,
    rows: list[tuple[int, list[tuple[float, float, float]]]],
    min_conf: float,
    crowded: int = 0,
) -> Keypoints:
    """Rows ``(frame, [(u, v, confidence), ...])`` to a :class:`Keypoints`."""
    if not rows:
        raise _NothingObserved(f"{path}: no frame with keypoints")
    rows = sorted(rows, key=lambda r: r[0])
    if rows[-1][0] >= 2**53:  # no sequence has such a frame (nor does int64 hold 2**63)
        raise InputError(f"{path}: frame number {rows[-1][0]} is too large for a frame")
    frames = np.array([f for f, _ in rows], dtype=np.int64)
    dup = np.flatnonzero(np.diff(frames) == 0)
    if dup.size:
        raise InputError(f"{path}: frame {int(frames[dup[0]])} appears twice")
    counts = {len(p) for _, p in rows}
    if len(counts) > 1:
        first = len(rows[0][1])
        bad = next(f for f, p in rows if len(p) != first)
        raise InputError(
            f"{path}: frame {bad} has a different number of keypoints than frame "
            f"{rows[0][0]} ({first}); every frame needs the same"
        )
    arr = np.array([p for _, p in rows], dtype=float).reshape(len(rows), -1, 3)
    pts = arr[..., :2].copy()
    conf = arr[..., 2].copy()
    # a NaN confidence is unknown: kept unless a threshold is asked for
    low = (conf < min_conf) | (np.isnan(conf) & (min_conf > 0))
    bad = ~np.all(np.isfinite(pts), axis=-1) | low
    pts[bad] = np.nan
    if bad.all():
        why = (
            f"every point's confidence is below {min_conf:g}"
            if np.isfinite(arr[..., :2]).all(axis=-1).any()
            else "every point is missing or NaN"
        )
        if np.nan_to_num(conf).max() == 0 and min_conf > 0:
            why += (
                " (all are 0 or null: the file's visibility may be unset, as MediaPipe's "
                "hand landmarker leaves it; --min-confidence 0 reads the points)"
            )
        raise _NothingObserved(f"{path}: no keypoint is observed in any frame: {why}")
    return Keypoints(path, fmt, pts, conf, frames, crowded)


class _NothingObserved(InputError):
    """A file with no frame, or no observed point, of the part asked for."""


def _no_detection(path: str, person: int, most: int, what: str = "") -> InputError:
    """The error for a ``person`` index that no frame has (``most``: the most detections of
    any frame, ``what`` they are)."""
    return InputError(
        f"{path}: no frame has a detection {person} (at most {most}{what} per frame; "
        "the index counts from 0)"
    )


# ------------------------------------------------------------------------------ MediaPipe


def _landmark(path: str, where: str, item: Any) -> tuple[float, float, float]:
    """``(x, y, confidence)`` of one landmark as written (normalised or px)."""
    if isinstance(item, dict):
        xy = (item.get("x"), item.get("y"))
        key = next((k for k in ("visibility", "presence", "score") if k in item), None)
        conf = 1.0 if key is None else _number(item[key])
    elif isinstance(item, list) and len(item) >= 2:
        xy = (item[0], item[1])
        conf = _number(item[3]) if len(item) >= 4 else 1.0
    else:
        raise InputError(f"{path}: {where}: a landmark must be an object with x and y or a list")
    text = next((v for v in xy if isinstance(v, str)), None)
    if text is not None:
        raise InputError(f"{path}: {where}: x and y must be numbers, not text ({text!r})")
    return _number(xy[0]), _number(xy[1]), conf


def _is_landmark_list(value: Any) -> bool:
    """One detection: ``[{x, y, ..}, ..]``, ``[[x, y, ..], ..]`` or ``{"landmark": [..]}``."""
    if isinstance(value, dict) and isinstance(value.get("landmark"), list):
        return True
    if not isinstance(value, list):
        return False
    if not value:
        return True
    first = value[0]
    if isinstance(first, dict):
        return "x" in first or "y" in first
    return isinstance(first, list) and all(
        v is None or isinstance(v, int | float) and not isinstance(v, bool) for v in first
    )


def _unwrap(value: Any) -> Any:
    return value["landmark"] if isinstance(value, dict) and "landmark" in value else value


def _handedness_label(item: Any) -> str | None:
    """``"left"``/``"right"`` from a MediaPipe handedness entry (several shapes exist: the
    label itself, ``{"label": ..}``, ``{"classification": [{"label": ..}]}``, ``[[{
    "category_name": ..}]]``, ...); None for anything else."""
    node = item
    for _ in range(3):
        if isinstance(node, str):
            return _side(node)
        if isinstance(node, dict):
            for key in ("label", "category_name", "categoryName", "displayName"):
                if isinstance(node.get(key), str):
                    return _side(node[key])
            node = node.get("classification") or node.get("categories")
        elif isinstance(node, list) and node:
            node = node[0]
        else:
            return None
    return None


def _side(label: str) -> str | None:
    """``"left"``/``"right"`` for a handedness label that names one (any case), else None."""
    side = label.strip().lower()
    return side if side in ("left", "right") else None


def _detections(path: str, where: str, frame: dict, value: list, part: str) -> list:
    """The detections of a frame's landmark lists that ``person`` indexes: those whose
    handedness label is ``part``'s hand where the frame labels them, else all of them.
    A label that names no hand is an error (it would drop the hand unseen)."""
    if part in ("left_hand", "right_hand"):
        for key in _HANDEDNESS_KEYS:
            labels = frame.get(key)
            if len(value) == 1 and isinstance(labels, dict | str):
                labels = [labels]  # one hand's landmarks beside its one label
            if isinstance(labels, list) and len(labels) == len(value):
                read = [_handedness_label(lab) for lab in labels]
                if None in read:
                    bad = labels[read.index(None)]
                    raise InputError(
                        f"{path}: {where}: '{key}' entry {json.dumps(bad)[:60]} names no "
                        "hand (expected 'Left' or 'Right', as a label or MediaPipe's "
                        "classification)"
                    )
                want = part.split("_")[0]
                return [det for det, lab in zip(value, read, strict=True) if lab == want]
    return value


def _frame_list(path: str, data: Any) -> tuple[list[tuple[Any, Any]], Any]:
    """``[(default number, frame), ...]`` and the top-level object (or None) of a
    MediaPipe file: a list of frames, ``{"frames": [...]}``, or frames keyed by their
    number (``{"0": {...}, ...}``, also under ``frames``)."""
    top = data if isinstance(data, dict) else None
    frames = data.get("frames", data) if isinstance(data, dict) else data
    if isinstance(frames, dict):
        keyed = {k: v for k, v in frames.items() if k not in ("image_width", "image_height")}
        if keyed and all(isinstance(k, str) and _DIGITS.fullmatch(k.strip()) for k in keyed):
            return sorted(((int(k), v) for k, v in keyed.items()), key=lambda kv: kv[0]), top
        raise InputError(
            f"{path}: expected MediaPipe JSON: an object with a 'frames' list, a list of "
            "frames, or frames keyed by their number (or COCO: 'annotations')" + _other_tool(frames)
        )
    if not isinstance(frames, list):
        raise InputError(f"{path}: expected MediaPipe JSON: a list of frames")
    return list(enumerate(frames)), top


def _frame_number(path: str, where: str, frame: dict, default: Any) -> int:
    """The frame's own number (``frame``, ``frame_index``, ``frame_id`` or
    ``frame_number``: an integer or a string of digits), else ``default``."""
    key = next((k for k in _FRAME_KEYS if k in frame), None)
    number = default if key is None else frame[key]
    if isinstance(number, str) and _DIGITS.fullmatch(number.strip()):
        number = int(number)
    if isinstance(number, bool) or not isinstance(number, int) or number < 0:
        raise InputError(f"{path}: {where}: '{key or 'frame'}' must be a non-negative integer")
    return number


def _read_mediapipe(path: str, data: Any, part: str, person: int, min_conf: float) -> Keypoints:
    entries, top = _frame_list(path, data)
    top_size = None if top is None else _image_size(path, None, top)
    keys = _LANDMARK_KEYS
    holistic = False  # a Holistic file: a frame without its hand key has no such hand
    if part in _HOLISTIC_HANDS:  # Holistic: left/right_hand_landmarks
        keys = (*_HOLISTIC_HANDS[part], *keys)
        every_hand = (*_HOLISTIC_HANDS["left_hand"], *_HOLISTIC_HANDS["right_hand"])
        holistic = any(
            isinstance(fr, dict) and any(k in fr for k in every_hand) for _, fr in entries
        )
    rows = []
    sizes: list[tuple[float, float] | None] = []
    most = 0  # the most detections in one frame (of the hand asked for, where labelled)
    labelled = False
    crowded = 0
    keyless: str | None = None  # the first frame without any landmark key
    keyed = False  # some frame has a landmark key
    for pos, frame in entries:
        where = f"frame {pos}"
        if isinstance(frame, list):  # a bare landmark list per frame
            frame = {"landmarks": frame}
        if not isinstance(frame, dict):
            raise InputError(f"{path}: {where}: expected an object with 'landmarks'")
        number = _frame_number(path, where, frame, pos)
        where = f"frame {number}"
        size = _image_size(path, where, frame) or top_size
        key = next((k for k in keys if k in frame), None)
        if holistic and key not in _HOLISTIC_HANDS[part]:
            continue  # Holistic leaves out a hand it did not see
        if key is None:  # no detection written (as `if results.pose_landmarks:` leaves it)
            keyless = keyless or where
            continue
        keyed = True
        value = frame[key]
        if value is None or value == []:
            continue  # nothing detected in this frame
        if _is_landmark_list(value):
            value = [value]  # one detection (beside its handedness label, if any)
        elif not (isinstance(value, list) and all(_is_landmark_list(v) for v in value)):
            raise InputError(f"{path}: {where}: '{key}' is not a list of landmarks")
        found = _detections(path, where, frame, value, part)
        labelled |= found is not value
        most = max(most, len(found))
        crowded += len(found) > 1
        if person >= len(found):
            continue
        rows.append((number, [_landmark(path, where, m) for m in _unwrap(found[person])]))
        sizes.append(size)
    if not keyed and keyless is not None:  # not one frame names its landmarks
        first = next(fr for _, fr in entries if isinstance(fr, dict))
        world = next((k for k in _WORLD_KEYS if k in first), None)
        hint = (
            f"; '{world}' holds 3-D points in metres, not image points"
            if world is not None
            else _other_tool(first)
        )
        raise InputError(
            f"{path}: {keyless}: no landmarks (expected one of {', '.join(keys)}){hint}"
        )
    if not rows and person > 0 and most > 0:
        what = f" labelled {part.split('_')[0]!r}" if labelled else ""
        raise _no_detection(path, person, most, what)
    _check_scale(path, rows, sizes, min_conf)
    rows = [
        (n, p if z is None else [(x * z[0], y * z[1], c) for x, y, c in p])
        for (n, p), z in zip(rows, sizes, strict=True)
    ]
    scaled = sorted({z for z in sizes if z is not None})
    kp = _stack(path, "mediapipe", rows, min_conf, crowded)
    return replace(kp, image_size=scaled[0] if len(scaled) == 1 else None, normalised=bool(scaled))


def _other_tool(obj: dict) -> str:
    """A hint naming the tool whose output ``obj`` (a frame or the file) looks like, or ''."""
    if "people" in obj or "pose_keypoints_2d" in obj:
        return "; this looks like OpenPose output: --format openpose (or auto)"
    if "instances" in obj or "instance_info" in obj:
        return "; this looks like MMPose's predictions: --format mmpose (or auto)"
    return ""


def _check_scale(
    path: str,
    rows: list[tuple[int, list]],
    sizes: list[tuple[float, float] | None],
    min_conf: float = 0.0,
) -> None:
    """Refuse coordinates whose scale the file leaves unclear: an image size on some
    frames only, normalised-looking coordinates without one, px with one."""
    given = [z is not None for z in sizes]
    if any(given) and not all(given):
        with_size = next(n for (n, _), g in zip(rows, given, strict=True) if g)
        without = next(n for (n, _), g in zip(rows, given, strict=True) if not g)
        raise InputError(
            f"{path}: frame {with_size} gives image_width and image_height and frame "
            f"{without} does not; give them on every frame or once at the top level"
        )
    # the points that will be read: not under min_conf, not a (0, 0) placeholder
    raw = np.array(
        [
            c
            for _, p in rows
            for x, y, conf in p
            if not (conf < min_conf or (x == 0 and y == 0))
            for c in (x, y)
        ],
        dtype=float,
    )
    raw = raw[np.isfinite(raw)]
    if raw.size < 6:
        return
    negative = float(np.mean(raw < 0))
    if negative > 0.45:
        # world landmarks: centred on the hand or the hips, with the fingers or the body
        # above (y < 0), 60-70 % of their values negative; image points are negative only
        # off the image, and a hand with a third of its values off the corner reads
        raise InputError(
            f"{path}: {negative:.0%} of the x and y values are negative, which image "
            "points are not: MediaPipe's world landmarks (3-D, metres around the hand's or "
            "hips' centre)? lift needs the image landmarks"
        )
    unit = float(np.mean((raw >= -0.5) & (raw <= 1.5)))  # share that looks normalised
    if not any(given) and unit >= 0.9:
        raise InputError(
            f"{path}: the coordinates look normalised ({unit:.0%} within [0, 1]) but the "
            "file has no image_width and image_height to turn them into px"
        )
    if any(given) and unit < 0.5:
        raise InputError(
            f"{path}: image_width and image_height are given, so x and y should be "
            f"MediaPipe's normalised coordinates, but they reach {float(np.abs(raw).max()):g}: "
            "px already? (then leave the image size out)"
        )


def _image_size(path: str, where: str | None, obj: dict) -> tuple[float, float] | None:
    """``(image_width, image_height)`` of ``obj`` (a frame, or the file: ``where`` None),
    None when it gives neither."""
    w, h = obj.get("image_width"), obj.get("image_height")
    if w is None and h is None:
        return None
    at = f"{path}: {where}: " if where else f"{path}: "
    if w is None or h is None:
        given, missing = (
            ("image_width", "image_height") if h is None else ("image_height", "image_width")
        )
        raise InputError(f"{at}{given} is given but not {missing}")
    ok = all(isinstance(v, int | float) and not isinstance(v, bool) and v > 0 for v in (w, h))
    if not ok:
        raise InputError(f"{at}image_width and image_height must be positive numbers")
    return float(w), float(h)


# ------------------------------------------------------------------------------ COCO


def _triples(path: str, where: str, values: Any, key: str) -> list[tuple[float, float, float]]:
    if not isinstance(values, list) or len(values) % 3:
        raise InputError(f"{path}: {where}: '{key}' must be a list of x, y, v triples")
    text = next((v for v in values if isinstance(v, str)), None)
    if text is not None:
        raise InputError(f"{path}: {where}: '{key}' must hold numbers, not text ({text!r})")
    out = []
    for k in range(0, len(values), 3):
        x, y, v = (_number(values[k + j]) for j in range(3))
        if v == 0:  # COCO: not labelled (x = y = 0)
            x = y = math.nan
        out.append((x, y, v))
    return out


def _annotation_points(
    path: str, where: str, ann: dict, fmt: str, part: str
) -> list[tuple[float, float, float]]:
    if fmt == "coco":
        return _triples(path, where, ann.get("keypoints"), "keypoints")
    flat = ann.get("keypoints")
    if part == "body":
        pts = _triples(path, where, flat, "keypoints")
        return pts[:17] if len(pts) == 133 else pts
    side = part.split("_")[0]
    key = f"{side}hand_kpts"
    if key in ann:
        return _triples(path, where, ann[key], key)
    pts = _triples(path, where, flat, "keypoints")
    if len(pts) != 133:
        raise InputError(
            f"{path}: {where}: no '{key}' and 'keypoints' has {len(pts)} points, not the 133 "
            "of COCO-WholeBody"
        )
    return pts[_WHOLEBODY_SLICES[part]]


def _unlabelled(ann: dict, fmt: str, part: str) -> bool:
    """Whether annotation ``ann`` labels nothing of ``part``: COCO's people with
    ``num_keypoints`` 0 (kept in the ground truth for their boxes), and in COCO-WholeBody
    a hand marked ``*hand_valid: false`` or with every value 0 (as mmpose skips them)."""
    if part == "body" or fmt == "coco":
        return ann.get("num_keypoints") == 0
    side = part.split("_")[0]
    if ann.get(f"{side}hand_valid") is False:
        return True
    values = ann.get(f"{side}hand_kpts")
    flat = ann.get("keypoints")
    if values is None and isinstance(flat, list) and len(flat) == 3 * 133:  # 133 triples
        cut = _WHOLEBODY_SLICES[part]
        values = flat[3 * cut.start : 3 * cut.stop]
    return isinstance(values, list) and bool(values) and all(v == 0 for v in values)


def _read_coco(
    path: str,
    data: Any,
    fmt: str,
    part: str,
    person: int,
    min_conf: float,
    track_id: int | str | None = None,
) -> Keypoints:
    if isinstance(data, dict):
        anns, images = data.get("annotations"), data.get("images")
    else:
        anns, images = data, None
    if isinstance(data, dict) and "annotations" not in data:
        raise InputError(
            f"{path}: no 'annotations': not a COCO file (--format auto tells the formats apart)"
        )
    if not isinstance(anns, list):
        raise InputError(f"{path}: 'annotations' must be a list")
    if fmt == "coco" and part != "body":
        raise InputError(
            f"{path}: a COCO keypoint file holds the 17 body points only; hands need "
            "COCO-WholeBody (lefthand_kpts / righthand_kpts; --format coco-wholebody or auto)"
        )
    by_image: dict[Any, list[dict]] = {}
    for k, ann in enumerate(anns):
        if not isinstance(ann, dict) or "image_id" not in ann:
            raise InputError(f"{path}: annotation {k}: expected an object with 'image_id'")
        if ann.get("iscrowd") or _unlabelled(ann, fmt, part):
            continue  # a crowd region, or a person with nothing of ``part`` labelled
        by_image.setdefault(ann["image_id"], []).append(ann)
    if track_id is not None:
        by_image = _one_track(path, by_image, track_id)
    if images is not None:
        if not isinstance(images, list) or not all(
            isinstance(im, dict) and "id" in im for im in images
        ):
            raise InputError(f"{path}: 'images' must be a list of objects with 'id'")
        ids = [im["id"] for im in images]
        if all(isinstance(im.get("frame_id"), int) for im in images):
            numbers = [int(im["frame_id"]) for im in images]
        else:
            numbers = list(range(len(images)))
        order = list(zip(numbers, ids, strict=True))
        by_text: dict[str, list[dict]] = {}  # '7' and 7 are one image
        for i, found in by_image.items():
            by_text.setdefault(str(i), []).extend(found)
        if by_text and not any(str(i) in by_text for i in ids):
            example = f"ids like {ids[0]!r}, " if ids else "no images, "
            raise InputError(
                f"{path}: no annotation's image_id is the id of an image ({example}image_ids "
                f"like {next(iter(by_image))!r})"
            )
        by_image = {i: by_text.get(str(i), []) for i in ids}
    else:
        order = sorted(((_image_number(path, i), i) for i in by_image), key=lambda o: o[0])
        numbers = [n for n, _ in order]
        if len(set(numbers)) < len(numbers):
            n = next(a for a, b in zip(numbers, numbers[1:], strict=False) if a == b)
            ids = [i for m, i in order if m == n]
            raise InputError(
                f"{path}: image_ids {ids[0]!r} and {ids[1]!r} are both frame {n}; without "
                "'images' each image_id must give its own frame number"
            )
    rows = []
    crowded = 0
    for number, image_id in order:
        found = by_image.get(image_id, [])
        crowded += len(found) > 1
        if person >= len(found):
            continue
        where = f"image {image_id!r}"
        rows.append((number, _annotation_points(path, where, found[person], fmt, part)))
    if not rows and person > 0 and by_image:
        raise _no_detection(path, person, max(len(v) for v in by_image.values()))
    return _stack(path, fmt, rows, min_conf, crowded)


def _image_number(path: str, image_id: Any) -> int:
    """The frame number of a results file's ``image_id``: the integer, or the one run of
    digits in a file name (AlphaPose writes ``"12.jpg"``, others ``"frame_0012.png"``)."""
    if isinstance(image_id, int) and not isinstance(image_id, bool):
        return image_id
    runs = _DIGITS.findall(image_id) if isinstance(image_id, str) else []
    if len(runs) != 1:
        raise InputError(
            f"{path}: without 'images' the image_id values must be frame numbers or file "
            f"names with one number in them, got {image_id!r}"
        )
    return int(runs[0])


def _id(value: Any) -> str:
    """A track id as text: ``7``, ``7.0`` and ``"7"`` are one track."""
    if isinstance(value, float) and value.is_integer():
        return str(int(value))
    return str(value).strip()


def _listed(ids: set[str]) -> str:
    """Track ids for a message: in numeric order where they are numbers, the first ten."""
    known = sorted(ids, key=lambda t: (len(t), t))
    return ", ".join(known[:10]) + (", ..." if len(known) > 10 else "")


def _one_track(
    path: str, by_image: dict[Any, list[dict]], track_id: int | str
) -> dict[Any, list[dict]]:
    """Per image the annotations of track ``track_id`` (at most one; ids compared as
    text, so that ``3`` and ``"3"`` are one track)."""
    tracks = {_id(a["track_id"]) for found in by_image.values() for a in found if "track_id" in a}
    if not tracks:
        raise InputError(
            f"{path}: no annotation has a 'track_id' (a tracker's output, such as PoseTrack's, "
            "has one); use --person instead"
        )
    want = _id(track_id)
    if want not in tracks:
        raise InputError(
            f"{path}: no annotation has track_id {want} (the file has {_listed(tracks)})"
        )
    picked: dict[Any, list[dict]] = {}
    for image_id, found in by_image.items():
        mine = [a for a in found if "track_id" in a and _id(a["track_id"]) == want]
        if len(mine) > 1:
            raise InputError(
                f"{path}: image {image_id!r} has {len(mine)} annotations of track_id {want}"
            )
        picked[image_id] = mine
    return picked


# ------------------------------------------------------------------------------ folders


@dataclass(frozen=True)
class _Folder:
    """The JSON files of a folder, one frame each (OpenPose's ``--write_json``, MMPose's
    per-image predictions): ``(frame number, file name, content)`` by number."""

    path: str
    files: tuple[tuple[int, str, Any], ...]


def _file_number(name: str) -> int | None:
    """The frame number in a file name: its last run of digits (OpenPose writes
    ``NAME_000000000012_keypoints.json``, MMPose the image's name), or None."""
    stem = os.path.splitext(name)[0]
    stem = stem[: -len("_keypoints")] if stem.endswith("_keypoints") else stem
    runs = _DIGITS.findall(stem)
    return int(runs[-1]) if runs else None


def _load_folder(path: str) -> _Folder:
    try:
        names = sorted(
            n for n in os.listdir(path) if n.lower().endswith(".json") and not n.startswith(".")
        )
    except OSError as err:
        raise InputError(f"{path}: cannot read the folder ({err.strerror or err})") from None
    if not names:
        raise InputError(
            f"{path}: no .json files in the folder (a folder is read as one file per frame, "
            "as OpenPose's --write_json and MMPose's per-image predictions write them)"
        )
    numbered = []
    for name in names:
        number = _file_number(name)
        if number is None:
            raise InputError(
                f"{os.path.join(path, name)}: no frame number in the file name (a folder "
                "holds one file per frame, numbered in their names as OpenPose and MMPose's "
                "per-image predictions write them; MMPose's file for a video is passed itself)"
            )
        numbered.append((number, name))
    numbered.sort()
    for (a, first), (b, second) in zip(numbered, numbered[1:], strict=False):
        if a == b:
            raise InputError(f"{path}: {first} and {second} are both frame {a}")
    files = tuple((n, name, _load_json(os.path.join(path, name))) for n, name in numbered)
    return _Folder(path, files)


def _folder_format(folder: _Folder) -> str:
    """``openpose``, ``mmpose`` or ``mediapipe``, from the first file that is not empty."""
    mediapipe_keys = (*_LANDMARK_KEYS, *(k for v in _HOLISTIC_HANDS.values() for k in v))
    for _, name, data in folder.files:
        if isinstance(data, dict) and "people" in data:
            return "openpose"
        if not data:
            continue  # an image with no detection: MMPose's [], or {}
        if isinstance(data, dict) and any(k in data for k in (*mediapipe_keys, *_WORLD_KEYS)):
            return "mediapipe"  # one MediaPipe frame per file
        if isinstance(data, list) and (
            _is_landmark_list(data) or all(_is_landmark_list(d) for d in data)
        ):
            return "mediapipe"  # one detection's landmarks, or several detections
        if isinstance(data, list) and all(isinstance(d, dict) and "instances" in d for d in data):
            raise InputError(
                f"{os.path.join(folder.path, name)}: MMPose's predictions for a whole video: "
                "pass this file itself, not its folder"
            )
        if isinstance(data, list) and all(isinstance(d, dict) and "keypoints" in d for d in data):
            return "mmpose"
        raise InputError(
            f"{os.path.join(folder.path, name)}: neither OpenPose's frame (an object with "
            "'people'), MMPose's predictions for one image (a list of instances with "
            "'keypoints') nor a MediaPipe frame (its landmarks): a folder is read as one of "
            "those per frame"
        )
    # every file empty: no detection anywhere, said by the reader of what they look like
    return "mediapipe" if any(isinstance(d, dict) for _, _, d in folder.files) else "mmpose"


def _check_px(path: str, rows: list[tuple[int, list]], hint: str) -> None:
    """Refuse coordinates that look normalised (90 % of them within ``[-1.5, 1.5]``):
    OpenPose and MMPose give no image size to scale them by."""
    raw = np.array([c for _, p in rows for x, y, _ in p for c in (x, y)], dtype=float)
    raw = raw[np.isfinite(raw)]
    if raw.size < 6:
        return
    unit = float(np.mean(np.abs(raw) <= 1.5))
    if unit >= 0.9:
        raise InputError(
            f"{path}: the coordinates look normalised ({unit:.0%} within [-1.5, 1.5]){hint}; "
            "lift needs px"
        )


@dataclass
class _Tally:
    """Picks the ``person``-th detection of each frame (among those with ``track_id``
    where one is asked for) and keeps what the frames held: the most detections of one
    frame, the frames with several, and the ids seen."""

    person: int
    track_id: int | str | None
    most: int = 0
    crowded: int = 0
    seen: set[str] = field(default_factory=set)

    def take(self, path: str, where: str, found: list[Any], ids: list[str | None]) -> Any:
        """The detection of a frame's ``found`` (their ids ``ids``, None for none) that
        ``person`` indexes, or None; two with ``track_id`` are an error."""
        self.seen.update(i for i in ids if i is not None)
        if self.track_id is not None:
            want = _id(self.track_id)
            found = [d for d, i in zip(found, ids, strict=True) if i == want]
            if len(found) > 1:
                at = where.rstrip(": ") or "the file"
                raise InputError(f"{path}: {at}: {len(found)} detections have the id {want}")
        self.most = max(self.most, len(found))
        self.crowded += len(found) > 1
        return found[self.person] if self.person < len(found) else None


def _check_track(
    path: str, seen: set[str], track_id: int | str | None, key: str, untracked: str = ""
) -> None:
    """After reading with ``track_id``: an error when no detection had an id (``untracked``
    says why, else the key was missing), or none had this one."""
    if track_id is None:
        return
    if not seen:
        why = untracked or f"no detection has a '{key}' (a tracker's output has one)"
        raise InputError(f"{path}: {why}; use --person instead")
    want = _id(track_id)
    if want not in seen:
        raise InputError(f"{path}: no detection has {key} {want} (the file has {_listed(seen)})")


# ------------------------------------------------------------------------------ OpenPose

_OPENPOSE_KEYS = {  # per part: the key since OpenPose 1.2, and before it
    "body": ("pose_keypoints_2d", "pose_keypoints"),
    "left_hand": ("hand_left_keypoints_2d", "hand_left_keypoints"),
    "right_hand": ("hand_right_keypoints_2d", "hand_right_keypoints"),
}


def _openpose_frames(path: str, data: Any) -> list[tuple[int, str, str, Any]]:
    """``[(frame number, file, where, frame object), ...]`` of a folder of OpenPose files,
    one file (one frame, numbered by its name) or a list of frames."""
    if isinstance(data, _Folder):
        return [(n, os.path.join(data.path, name), "", fr) for n, name, fr in data.files]
    if isinstance(data, dict):
        return [(_file_number(os.path.basename(path)) or 0, path, "", data)]
    if not isinstance(data, list):
        raise InputError(f"{path}: expected OpenPose's object with a 'people' list")
    out = []
    for pos, frame in enumerate(data):
        where = f"frame {pos}: "
        if not isinstance(frame, dict):
            raise InputError(f"{path}: {where}expected an object with a 'people' list")
        number = _frame_number(path, where[:-2], frame, pos)
        out.append((number, path, f"frame {number}: ", frame))
    return out


def _person_id(person: dict) -> str | None:
    """OpenPose's ``person_id`` (``[-1]`` unless ``--tracking`` set one) as text, or None."""
    value = person.get("person_id")
    if isinstance(value, list) and len(value) == 1:
        value = value[0]
    if value is None or isinstance(value, bool) or value == -1:
        return None
    return _id(value)


def _read_openpose(
    path: str,
    data: Any,
    part: str,
    person: int,
    min_conf: float,
    track_id: int | str | None,
) -> Keypoints:
    keys = _OPENPOSE_KEYS[part]
    rows = []
    tally = _Tally(person, track_id)
    written = False  # some person has the part's key with values
    anyone = False  # some frame has a person
    for number, file, where, frame in _openpose_frames(path, data):
        people = frame.get("people") if isinstance(frame, dict) else None
        if not isinstance(people, list):
            hint = " (a folder holds one OpenPose file per frame)" if file != path else ""
            raise InputError(f"{file}: {where}expected OpenPose's 'people' list{hint}")
        found, ids = [], []
        anyone |= bool(people)
        for k, p in enumerate(people):
            if not isinstance(p, dict):
                raise InputError(f"{file}: {where}person {k} is not an object")
            key = next((key for key in keys if key in p), None)
            values = p.get(key) if key else None
            if not values or (isinstance(values, list) and all(v == 0 for v in values)):
                continue  # the part not detected for this person (or not asked of OpenPose)
            written = True
            found.append((k, key))
            ids.append(_person_id(p))
        taken = tally.take(file, where, found, ids)
        if taken is None:
            continue
        k, key = taken
        rows.append((number, _triples(file, f"{where}person {k}".strip(), people[k][key], key)))
    untracked = "every person_id is -1 (OpenPose writes ids with --tracking)"
    _check_track(path, tally.seen, track_id, "person_id", untracked)
    if not anyone:
        raise _NothingObserved(f"{path}: no frame has a person ('people' is empty in every one)")
    if not written:
        what = part.replace("_", " ")
        need = "with --hand" if part != "body" else "with the body (not --body 0)"
        raise _NothingObserved(
            f"{path}: no person has {what} keypoints ('{keys[0]}' is empty or missing "
            f"everywhere; OpenPose writes them when run {need})"
        )
    if not rows and person > 0 and tally.most > 0:
        raise _no_detection(path, person, tally.most, " people")
    _check_px(path, rows, " (OpenPose's --keypoint_scale 3 or 4: keep its default 0, px)")
    return _stack(path, "openpose", rows, min_conf, tally.crowded)


# ------------------------------------------------------------------------------ MMPose


def _mmpose_frames(path: str, data: Any) -> list[tuple[int, str, str, Any]]:
    """``[(frame number, file, where, instances), ...]`` of MMPose's predictions: the
    inferencer's video file ``[{"frame_id", "instances"}, ...]``, its demo's ``{"meta_info",
    "instance_info": [...]}``, one image's list of instances, or a folder of those."""
    if isinstance(data, _Folder):
        return [(n, os.path.join(data.path, name), "", d) for n, name, d in data.files]
    if isinstance(data, dict) and "instance_info" in data:
        data = data["instance_info"]
    elif isinstance(data, dict) and "instances" in data:
        data = [data]
    if not isinstance(data, list):
        raise InputError(
            f"{path}: expected MMPose's predictions: a list of frames with 'instances', or "
            "one image's list of instances"
        )
    if data and all(isinstance(d, dict) and "keypoints" in d for d in data):
        return [(_file_number(os.path.basename(path)) or 0, path, "", data)]  # one image
    out = []
    for pos, frame in enumerate(data):
        if not isinstance(frame, dict) or "instances" not in frame:
            raise InputError(f"{path}: frame {pos}: expected an object with 'instances'")
        number = _frame_number(path, f"frame {pos}", frame, pos)
        out.append((number, path, f"frame {number}: ", frame["instances"]))
    return out


# The keypoint counts of the MMPose models read, by what they are (a count alone tells
# the layout; a file's meta_info names are checked against it where the file has them)
_MMPOSE_COUNTS = {17: "COCO body", 26: "Halpe body", 133: "COCO-WholeBody", 21: "hand"}
_FINGER_WORDS = (("thumb",), ("forefinger", "index"), ("middle",), ("ring",), ("pinky", "little"))


def _instance_points(
    file: str, where: str, inst: dict, part: str
) -> list[tuple[float, float, float]]:
    """``(x, y, score)`` of the part of one MMPose instance (``keypoints`` ``[[x, y],
    ...]``, ``keypoint_scores``), by the keypoint count (:data:`_MMPOSE_COUNTS`): 133 a
    wholebody model (cut as COCO-WholeBody), 21 a hand model, 17 or 26 a body model."""
    kps, scores = inst.get("keypoints"), inst.get("keypoint_scores")
    ok = isinstance(kps, list) and all(
        isinstance(k, list)
        and len(k) in (2, 3)
        and all(isinstance(v, int | float) and not isinstance(v, bool) or v is None for v in k)
        for k in kps
    )
    if not ok:
        raise InputError(f"{file}: {where}: 'keypoints' must be a list of [x, y] pairs")
    if any(len(k) == 3 for k in kps):
        raise InputError(
            f"{file}: {where}: 'keypoints' has three numbers per point: 3-D keypoints (MMPose's "
            "pose lifter)? lift needs the 2-D predictions, [x, y] in px"
        )
    if len(kps) not in _MMPOSE_COUNTS:
        known = ", ".join(f"{n} ({what})" for n, what in _MMPOSE_COUNTS.items())
        raise InputError(
            f"{file}: {where}: {len(kps)} keypoints; MMPose models of {known} points are read"
        )
    if scores is None:
        scores = [1.0] * len(kps)
    if not isinstance(scores, list) or len(scores) != len(kps):
        raise InputError(
            f"{file}: {where}: 'keypoint_scores' must be a list of one number per keypoint"
        )
    pts = [(_number(k[0]), _number(k[1]), _number(c)) for k, c in zip(kps, scores, strict=True)]
    if len(pts) == 133:
        return pts[_WHOLEBODY_SLICES[part]]
    if part != "body" and len(pts) != 21:
        raise InputError(
            f"{file}: {where}: {len(pts)} keypoints, a body model's: hands need a hand model's "
            "21 or a wholebody model's 133"
        )
    return pts


def _meta_names(meta: Any) -> list[str] | None:
    """The keypoint names of an MMPose demo file's ``meta_info`` (its ``keypoint_id2name``,
    ``{"0": "nose", ...}``), in order, or None where it has none."""
    names = meta.get("keypoint_id2name") if isinstance(meta, dict) else None
    if not isinstance(names, dict) or not names:
        return None
    try:
        order = sorted((int(k), str(v)) for k, v in names.items())
    except (TypeError, ValueError):
        return None
    return [v for _, v in order]


def _check_meta_names(path: str, meta: Any, count: int) -> None:
    """Refuse a file whose ``meta_info`` names its keypoints in another order than the
    one ``count`` points are read in (a 17-point model of Human3.6M or AP-10K read as
    COCO would put its joints on the wrong chains)."""
    names = _meta_names(meta)
    if names is None:
        return
    dataset = meta.get("dataset_name")
    what = f"the {dataset} keypoints" if isinstance(dataset, str) else "its keypoints"
    if len(names) != count:
        raise InputError(
            f"{path}: meta_info names {len(names)} keypoints and the instances have {count}"
        )
    from .skeletons import COCO_BODY  # the order lift reads 17, 26 and 133 points in

    if count in (17, 26, 133):
        wrong = next((k for k, n in enumerate(COCO_BODY) if names[k].lower() != n), None)
        if wrong is not None:
            raise InputError(
                f"{path}: meta_info names {what} ({', '.join(names[:3])}, ...): keypoint "
                f"{wrong} is {names[wrong]!r} where {count} points are read in COCO's order "
                f"({COCO_BODY[wrong]!r}); this model's layout is not read"
            )
    hands = {21: [("", slice(0, 21))], 133: [("left", slice(91, 112)), ("right", slice(112, 133))]}
    for side, cut in hands.get(count, []):
        hand = [n.lower() for n in names[cut]]
        for f, words in enumerate(_FINGER_WORDS):
            for n in hand[1 + 4 * f : 5 + 4 * f]:
                if not any(w in n for w in words) or not n.startswith(side):
                    where = f"the {side} hand's" if side else "the hand's"
                    raise InputError(
                        f"{path}: meta_info names {what}: {n!r} is where {where} {words[0]} "
                        "is read (MediaPipe's order of the 21 hand points); this model's "
                        "layout is not read"
                    )


def _read_mmpose(
    path: str,
    data: Any,
    part: str,
    person: int,
    min_conf: float,
    track_id: int | str | None,
) -> Keypoints:
    rows = []
    tally = _Tally(person, track_id)
    hand_model = False  # the points are a hand model's 21 (not cut from a wholebody's 133)
    for number, file, where, instances in _mmpose_frames(path, data):
        if not isinstance(instances, list) or not all(isinstance(i, dict) for i in instances):
            raise InputError(f"{file}: {where}expected a list of instances (objects)")
        ids = [None if "track_id" not in i else _id(i["track_id"]) for i in instances]
        inst = tally.take(file, where, instances, ids)
        if inst is None:
            continue
        at = f"{where}instance {instances.index(inst)}".strip()
        rows.append((number, _instance_points(file, at, inst, part)))
        hand_model = len(inst["keypoints"]) == 21
        if len(rows) == 1 and isinstance(data, dict):  # the demos' file: names in meta_info
            _check_meta_names(path, data.get("meta_info"), len(inst["keypoints"]))
    _check_track(path, tally.seen, track_id, "track_id")
    if not rows and person > 0 and tally.most > 0:
        raise _no_detection(path, person, tally.most, " instances")
    _check_px(path, rows, "")
    kp = _stack(path, "mmpose", rows, min_conf, tally.crowded)
    return replace(kp, part="hand") if hand_model else kp


# ------------------------------------------------------------------------------ entry point


def read_keypoints(
    path: str | os.PathLike[str],
    *,
    format: str = "auto",
    part: str = "body",
    person: int = 0,
    min_confidence: float = 0.0,
    track_id: int | str | None = None,
) -> Keypoints:
    """Read a keypoint file (see the module docstring for the formats).

    Parameters
    ----------
    path : path of a JSON file, or of a folder of JSON files, one per frame (OpenPose's
        ``--write_json`` output, MMPose's per-image predictions).
    format : one of :data:`FORMATS`; ``auto`` looks at the content.
    part : one of :data:`PARTS`: what to take from a COCO-WholeBody file, and which hand
        to pick by its handedness label from a MediaPipe file with several hands.
    person : which detection to take where a frame has several (0: the first; among the
        hands labelled ``part`` where a MediaPipe frame labels them).
    min_confidence : points with a lower confidence become unobserved (NaN).
    track_id : COCO formats, OpenPose (its ``person_id``) and MMPose: take the detection
        with this id in every frame instead of the ``person``-th (a tracker's output; a
        frame without the track has no detection). ``None``: by ``person``.

    Raises
    ------
    InputError
        One line, ``PATH: what is wrong``.
    """
    where = os.fspath(path)
    if format not in FORMATS:
        raise ValueError(f"unknown format {format!r}; known: {', '.join(FORMATS)}")
    if part not in PARTS:
        raise ValueError(f"unknown part {part!r}; known: {', '.join(PARTS)}")
    if isinstance(person, bool) or not isinstance(person, int) or person < 0:
        raise ValueError(f"person must be a non-negative integer, got {person!r}")
    if track_id is not None and person:
        raise ValueError("give person or track_id, not both")
    data: Any = _load_folder(where) if os.path.isdir(where) else _load_json(where)
    fmt = detect_format(data) if format == "auto" else format
    if isinstance(data, _Folder) and fmt == "mediapipe":  # one frame per file, by its name
        data = {
            str(n): {k: v for k, v in fr.items() if k not in _FRAME_KEYS}
            if isinstance(fr, dict)
            else fr
            for n, _, fr in data.files
        }
    elif isinstance(data, _Folder) and fmt not in ("openpose", "mmpose"):
        raise InputError(
            f"{where}: a folder is read as OpenPose's, MMPose's or MediaPipe's files, one "
            f"per frame (--format openpose, mmpose, mediapipe or auto), not as {fmt}"
        )
    if track_id is not None and fmt == "mediapipe":
        raise InputError(f"{where}: a MediaPipe file has no track ids; use --person instead")

    def read(part: str) -> Keypoints:
        conf = float(min_confidence)
        if fmt == "mediapipe":
            return _read_mediapipe(where, data, part, person, conf)
        if fmt == "openpose":
            return _read_openpose(where, data, part, person, conf, track_id)
        if fmt == "mmpose":
            return _read_mmpose(where, data, part, person, conf, track_id)
        return _read_coco(where, data, fmt, part, person, conf, track_id)

    asked = {
        "part": part,
        "person": person,
        "track_id": track_id,
        "min_confidence": float(min_confidence),
    }
    try:
        kp = read(part)
        if kp.part == "hand":
            asked["part"] = "hand"  # a hand model's points: the file does not say which hand
        return replace(kp, **asked)
    except _NothingObserved as err:
        if part not in ("left_hand", "right_hand"):
            raise
        other = "left_hand" if part == "right_hand" else "right_hand"
        try:
            read(other)
        except InputError:
            raise err from None
        side = other.split("_")[0]
        raise InputError(f"{err}; the {side} hand has keypoints (--hand {side})") from None
