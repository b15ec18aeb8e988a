"""Reading keypoint files (artipose.keypoints): MediaPipe JSON, COCO and COCO-WholeBody.

Points written in each format (normalised or px, every accepted shape) must come back as
the same px coordinates, with NaN exactly where a point was missing, null, NaN or below
the confidence threshold; frames keep their numbers (gaps stay gaps). Every bad file is a
one-line InputError naming it.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from artipose.keypoints import detect_format, read_keypoints
from artipose.modelfile import InputError

SEEDS = st.integers(0, 2**32 - 1)


def random_points(rng: np.random.Generator, frames: int, count: int) -> np.ndarray:
    return rng.uniform([10.0, 5.0], [630.0, 470.0], (frames, count, 2))


def mediapipe_doc(points, *, size=(640, 480), frames=None, visibility=None) -> dict:
    """The documented MediaPipe shape: normalised x, y when ``size`` is given, else px."""
    out = []
    for t, row in enumerate(points):
        marks = []
        for k, (u, v) in enumerate(row):
            x, y = (u / size[0], v / size[1]) if size else (u, v)
            mark = {"x": None if math.isnan(x) else float(x), "y": None if math.isnan(y) else y}
            mark["z"] = -0.01
            if visibility is not None:
                mark["visibility"] = float(visibility[t, k])
            marks.append(mark)
        out.append({"frame": int(frames[t]) if frames is not None else t, "landmarks": marks})
    doc: dict = {"frames": out}
    if size:
        doc["image_width"], doc["image_height"] = size
    return doc


def coco_doc(points, frames, visible) -> dict:
    """COCO: one image per frame number 0..max, annotations only for ``frames``."""
    images = [{"id": 1000 + f, "file_name": f"{f:04d}.png"} for f in range(int(max(frames)) + 1)]
    anns = []
    for row, f, vis in zip(points, frames, visible, strict=True):
        kp = []
        for (u, v), flag in zip(row, vis, strict=True):
            kp += [0.0, 0.0, 0] if flag == 0 else [float(u), float(v), int(flag)]
        anns.append({"image_id": 1000 + int(f), "keypoints": kp, "category_id": 1})
    return {"images": images, "annotations": anns}


def write(tmp_path, name, doc) -> str:
    path = tmp_path / name
    path.write_text(json.dumps(doc))
    return str(path)


# ------------------------------------------------------------------------------ MediaPipe


@settings(max_examples=25, deadline=None)
@given(seed=SEEDS, normalised=st.booleans())
def test_mediapipe_round_trip(tmp_path_factory, seed, normalised):
    rng = np.random.default_rng(seed)
    T, K = int(rng.integers(2, 8)), int(rng.choice([21, 33]))
    pts = random_points(rng, T, K)
    frames = np.sort(rng.choice(50, T, replace=False))
    hidden = rng.random((T, K)) < 0.15
    pts[hidden] = np.nan
    vis = rng.uniform(0.0, 1.0, (T, K))
    size = (640, 480) if normalised else None
    path = write(
        tmp_path_factory.mktemp("mp"),
        "kp.json",
        mediapipe_doc(pts, size=size, frames=frames, visibility=vis),
    )
    kp = read_keypoints(path)
    assert kp.format == "mediapipe"
    assert kp.points.shape == (T, K, 2) and kp.confidence.shape == (T, K)
    np.testing.assert_array_equal(kp.frames, frames)  # gaps stay gaps
    np.testing.assert_array_equal(np.isnan(kp.points[..., 0]), hidden)
    np.testing.assert_allclose(kp.points[~hidden], pts[~hidden], rtol=0, atol=1e-9)
    np.testing.assert_allclose(kp.confidence, vis)
    # a threshold turns exactly the points below it into unobserved ones
    c = 0.4
    low = read_keypoints(path, min_confidence=c)
    np.testing.assert_array_equal(np.isnan(low.points[..., 0]), hidden | (vis < c))


def test_mediapipe_other_shapes(tmp_path):
    """A bare list of frames, landmark lists as [x, y, z, visibility], MessageToDict's
    {"landmark": [...]} wrapping, the pose_landmarks key, NaN literals and empty frames."""
    rng = np.random.default_rng(1)
    pts = random_points(rng, 3, 33)
    frames = [
        {"pose_landmarks": {"landmark": [{"x": u, "y": v, "visibility": 0.8} for u, v in pts[0]]}},
        {"landmarks": [[u, v, 0.0, 0.7] for u, v in pts[1]]},
        {"landmarks": []},  # nothing detected: no row
        [{"x": u, "y": v} for u, v in pts[2]],
    ]
    frames[3][5]["x"] = float("nan")
    path = tmp_path / "kp.json"
    path.write_text(json.dumps(frames))  # json writes NaN; the reader accepts it
    kp = read_keypoints(path)
    np.testing.assert_array_equal(kp.frames, [0, 1, 3])
    np.testing.assert_allclose(kp.points[0], pts[0])
    np.testing.assert_allclose(kp.confidence[1], 0.7)
    assert np.isnan(kp.points[2, 5]).all() and np.isfinite(np.delete(kp.points[2], 5, axis=0)).all()


def test_mediapipe_several_hands_by_handedness_or_index(tmp_path):
    rng = np.random.default_rng(2)
    a, b = random_points(rng, 1, 21)[0], random_points(rng, 1, 21)[0]

    def hand(p):
        return {"landmark": [{"x": u / 640, "y": v / 480} for u, v in p]}

    doc = {
        "image_width": 640,
        "image_height": 480,
        "frames": [
            {
                "multi_hand_landmarks": [hand(a), hand(b)],
                "multi_handedness": [
                    {"classification": [{"label": "Left", "score": 0.9}]},
                    {"classification": [{"label": "Right", "score": 0.8}]},
                ],
            }
        ],
    }
    path = write(tmp_path, "hands.json", doc)
    np.testing.assert_allclose(read_keypoints(path, part="right_hand").points[0], b)
    np.testing.assert_allclose(read_keypoints(path, part="left_hand").points[0], a)
    # with labels, ``person`` counts among the hands of that label: one right hand here
    with pytest.raises(InputError, match="no frame has a detection 1 .at most 1 labelled"):
        read_keypoints(path, part="right_hand", person=1)
    doc["frames"][0]["multi_handedness"][0]["classification"][0]["label"] = "Right"
    path = write(tmp_path, "two_right.json", doc)
    np.testing.assert_allclose(read_keypoints(path, part="right_hand", person=1).points[0], b)
    np.testing.assert_allclose(read_keypoints(path, part="right_hand").points[0], a)
    with pytest.raises(InputError, match="no frame with keypoints; the right hand has"):
        read_keypoints(path, part="left_hand")
    del doc["frames"][0]["multi_handedness"]
    path = write(tmp_path, "hands2.json", doc)
    np.testing.assert_allclose(read_keypoints(path, part="right_hand", person=1).points[0], b)
    np.testing.assert_allclose(read_keypoints(path, part="right_hand").points[0], a)
    with pytest.raises(InputError, match="no frame has a detection 2 .at most 2 per frame"):
        read_keypoints(path, part="right_hand", person=2)


# ------------------------------------------------------------------------------ COCO


@settings(max_examples=25, deadline=None)
@given(seed=SEEDS)
def test_coco_round_trip(tmp_path_factory, seed):
    rng = np.random.default_rng(seed)
    T = int(rng.integers(2, 8))
    pts = random_points(rng, T, 17)
    frames = np.sort(rng.choice(20, T, replace=False))
    visible = rng.choice([0, 1, 2], (T, 17), p=[0.2, 0.3, 0.5])
    path = write(tmp_path_factory.mktemp("coco"), "kp.json", coco_doc(pts, frames, visible))
    kp = read_keypoints(path)
    assert kp.format == "coco"
    np.testing.assert_array_equal(kp.frames, frames)  # images without annotation: gaps
    np.testing.assert_array_equal(np.isnan(kp.points[..., 0]), visible == 0)
    np.testing.assert_allclose(kp.points[visible > 0], pts[visible > 0])
    vis_only = read_keypoints(path, min_confidence=1.5)  # keep v = 2 (visible) only
    np.testing.assert_array_equal(np.isnan(vis_only.points[..., 0]), visible < 2)


def test_coco_results_list_and_person(tmp_path):
    rng = np.random.default_rng(3)
    p = random_points(rng, 3, 17)
    anns = [
        {"image_id": 4, "keypoints": [v for u, w in p[0] for v in (u, w, 0.9)], "score": 0.9},
        {"image_id": 4, "keypoints": [v for u, w in p[1] for v in (u, w, 0.3)], "score": 0.5},
        {"image_id": 9, "keypoints": [v for u, w in p[2] for v in (u, w, 0.8)], "score": 0.8},
    ]
    path = write(tmp_path, "results.json", anns)
    kp = read_keypoints(path)
    np.testing.assert_array_equal(kp.frames, [4, 9])
    np.testing.assert_allclose(kp.points[0], p[0])
    second = read_keypoints(path, person=1)  # image 9 has one person only: a missing frame
    np.testing.assert_array_equal(second.frames, [4])
    np.testing.assert_allclose(second.points[0], p[1])
    with pytest.raises(InputError) as err:
        read_keypoints(path, person=2)
    assert "no frame has a detection 2 (at most 2 per frame" in one_line(err, path)
    assert kp.crowded == 1  # image 4 held two people to choose from


def test_coco_track_id_follows_one_person_whatever_the_file_order(tmp_path):
    """A tracker's output lists its people in any order per image: track_id picks the same
    person in every image, an image without that track is a missing frame, and a file or
    id with no such track is refused in one line."""
    rng = np.random.default_rng(5)
    a, b = random_points(rng, 3, 17), random_points(rng, 3, 17) + 100

    def ann(t, pts, track):
        return {
            "image_id": t,
            "track_id": track,
            "keypoints": [v for u, w in pts for v in (u, w, 2)],
        }

    anns = [ann(0, a[0], 7), ann(0, b[0], "8"), ann(1, b[1], 8), ann(1, a[1], 7), ann(2, b[2], 8)]
    path = write(
        tmp_path, "tracked.json", {"images": [{"id": t} for t in range(3)], "annotations": anns}
    )
    by_place = read_keypoints(path)  # the first of each image: a, then b, then b
    np.testing.assert_allclose(by_place.points[1], b[1])
    seven = read_keypoints(path, track_id=7)
    np.testing.assert_array_equal(seven.frames, [0, 1])
    np.testing.assert_allclose(seven.points, a[:2])
    assert seven.crowded == 0
    eight = read_keypoints(path, track_id="8")  # ids compared as text
    np.testing.assert_allclose(read_keypoints(path, track_id=8.0).points, b)  # 8.0 is 8
    np.testing.assert_allclose(eight.points, b)
    with pytest.raises(InputError) as err:
        read_keypoints(path, track_id=9)
    assert "no annotation has track_id 9 (the file has 7, 8)" in one_line(err, path)
    with pytest.raises(ValueError, match="not both"):
        read_keypoints(path, track_id=7, person=1)
    for x in anns:
        del x["track_id"]
    path = write(tmp_path, "untracked.json", anns)
    with pytest.raises(InputError) as err:
        read_keypoints(path, track_id=7)
    assert "no annotation has a 'track_id'" in one_line(err, path)
    anns[1]["image_id"] = 0
    anns[0]["track_id"] = anns[1]["track_id"] = 3
    path = write(tmp_path, "twice.json", anns)
    with pytest.raises(InputError) as err:
        read_keypoints(path, track_id=3)
    assert "image 0 has 2 annotations of track_id 3" in one_line(err, path)


def test_coco_people_without_keypoints_are_not_counted_and_ids_match_as_text(tmp_path):
    """An annotation with num_keypoints 0 (or a crowd) is no person for --person; image ids
    written as text match image_ids written as numbers."""
    rng = np.random.default_rng(4)
    p = random_points(rng, 2, 17)

    def ann(image_id, pts, **extra):
        return {"image_id": image_id, "keypoints": [v for u, w in pts for v in (u, w, 2)], **extra}

    empty = {"image_id": 1, "keypoints": [0] * 51, "num_keypoints": 0}
    crowd = ann(2, p[0] + 50, iscrowd=1)
    doc = {
        "images": [{"id": "1"}, {"id": "2"}],
        "annotations": [empty, ann(1, p[0], num_keypoints=17), crowd, ann(2, p[1])],
    }
    path = write(tmp_path, "coco.json", doc)
    kp = read_keypoints(path)
    np.testing.assert_array_equal(kp.frames, [0, 1])
    np.testing.assert_allclose(kp.points, p)
    assert kp.crowded == 0
    doc["images"] = [{"id": 1}, {"id": "2"}]  # one written as a number, one as text
    np.testing.assert_allclose(read_keypoints(write(tmp_path, "mixed.json", doc)).points, p)
    doc["images"] = [{"id": "a"}, {"id": "b"}]
    path = write(tmp_path, "ids.json", doc)
    with pytest.raises(InputError) as err:
        read_keypoints(path)
    assert "no annotation's image_id is the id of an image" in one_line(err, path)
    doc["images"] = []
    path = write(tmp_path, "no_images.json", doc)
    with pytest.raises(InputError) as err:
        read_keypoints(path)
    assert "no images" in one_line(err, path)


def test_coco_wholebody_hands_and_body(tmp_path):
    rng = np.random.default_rng(4)
    body, left, right = (random_points(rng, 1, k)[0] for k in (17, 21, 21))

    def flat(p):
        return [v for u, w in p for v in (float(u), float(w), 2)]

    doc = {
        "images": [{"id": 1}, {"id": 2}],
        "annotations": [
            {
                "image_id": 1,
                "keypoints": flat(body),
                "lefthand_kpts": flat(left),
                "righthand_kpts": flat(right),
                "lefthand_valid": True,
                "righthand_valid": False,
            },
            {
                "image_id": 2,
                "keypoints": flat(np.concatenate([body, rng.uniform(0, 9, (74, 2)), left, right])),
            },
        ],
    }
    path = write(tmp_path, "wb.json", doc)
    assert detect_format(json.loads((tmp_path / "wb.json").read_text())) == "coco-wholebody"
    np.testing.assert_allclose(read_keypoints(path, part="body").points, [body, body])
    lh = read_keypoints(path, part="left_hand")
    np.testing.assert_allclose(lh.points, [left, left])
    rh = read_keypoints(path, part="right_hand")
    assert np.isnan(rh.points[0]).all()  # righthand_valid: false
    np.testing.assert_allclose(rh.points[1], right)  # from the flat 133-point list
    del doc["annotations"][1]  # the right hand is now unobserved in every frame
    path = write(tmp_path, "left_only.json", doc)
    with pytest.raises(InputError) as err:
        read_keypoints(path, part="right_hand")
    text = one_line(err, path)
    assert "no keypoint is observed in any frame" in text and "--hand left" in text


def test_nothing_observed_is_an_error_naming_the_reason(tmp_path):
    rng = np.random.default_rng(5)
    pts = random_points(rng, 4, 21)
    vis = rng.uniform(0.2, 0.6, (4, 21))
    path = write(tmp_path, "low.json", mediapipe_doc(pts, visibility=vis))
    assert np.isfinite(read_keypoints(path, min_confidence=0.4).points).any()
    with pytest.raises(InputError) as err:
        read_keypoints(path, min_confidence=0.7)
    assert "every point's confidence is below 0.7" in one_line(err, path)
    path = write(tmp_path, "nan.json", mediapipe_doc(np.full((3, 21, 2), np.nan)))
    with pytest.raises(InputError) as err:
        read_keypoints(path)
    assert "every point is missing or NaN" in one_line(err, path)


# ------------------------------------------------------------------------------ bad files


def one_line(err: pytest.ExceptionInfo, path) -> str:
    text = str(err.value)
    assert "\n" not in text and text.startswith(str(path)), text
    return text


@pytest.mark.parametrize(
    ("content", "fragment"),
    [
        ("{not json", "not JSON"),
        ('{"frames": 3}', "frames"),
        ('{"frames": [{"frame": 0, "hands": []}]}', "no landmarks"),
        ('{"frames": [{"frame": -1, "landmarks": []}]}', "non-negative"),
        ('{"frames": [{"frame": "\u00b2", "landmarks": []}]}', "non-negative"),
        ('{"frames": []}', "no frame with keypoints"),
        ('{"annotations": [{"image_id": 1, "keypoints": [1, 2]}]}', "triples"),
    ],
)
def test_bad_files_are_one_line_errors(tmp_path, content, fragment):
    path = tmp_path / "bad.json"
    path.write_text(content)
    with pytest.raises(InputError) as err:
        read_keypoints(path)
    assert fragment in one_line(err, path)


def test_missing_file_and_folder(tmp_path):
    with pytest.raises(InputError) as err:
        read_keypoints(tmp_path / "nope.json")
    assert "no such file" in one_line(err, tmp_path / "nope.json")
    with pytest.raises(InputError) as err:
        read_keypoints(tmp_path)
    assert "directory" in one_line(err, tmp_path)


def test_normalised_coordinates_without_image_size(tmp_path):
    rng = np.random.default_rng(5)
    pts = rng.uniform(0.0, 1.0, (2, 21, 2))
    path = write(tmp_path, "kp.json", mediapipe_doc(pts, size=None))
    with pytest.raises(InputError) as err:
        read_keypoints(path)
    assert "image_width" in one_line(err, path)
    # one landmark off screen (MediaPipe's pose puts hidden feet below y = 1) is no px
    pts[1, 20] = (0.4, 1.62)
    path = write(tmp_path, "offscreen.json", mediapipe_doc(pts, size=None))
    with pytest.raises(InputError) as err:
        read_keypoints(path)
    assert "look normalised" in one_line(err, path)


def test_placeholder_points_do_not_make_px_look_normalised(tmp_path):
    """Undetected points written as (0, 0) with visibility 0 in a px file: the scale is
    judged on the points that are read."""
    rng = np.random.default_rng(11)
    pts = random_points(rng, 3, 21)
    vis = np.ones((3, 21))
    pts[:, 2:] = 0.0  # 19 of 21 points are placeholders
    vis[:, 2:] = 0.0
    path = write(tmp_path, "zeros.json", mediapipe_doc(pts, size=None, visibility=vis))
    kp = read_keypoints(path, min_confidence=0.5)
    np.testing.assert_allclose(kp.points[:, :2], pts[:, :2])
    assert np.isnan(kp.points[:, 2:]).all()


def test_an_image_size_on_some_frames_or_with_px_is_refused(tmp_path):
    rng = np.random.default_rng(7)
    px = random_points(rng, 3, 21)
    doc = mediapipe_doc(px, size=None)
    doc["frames"][0].update(image_width=640, image_height=480)  # frame 0 only
    path = write(tmp_path, "partial.json", doc)
    with pytest.raises(InputError) as err:
        read_keypoints(path)
    assert "frame 0 gives image_width and image_height and frame 1 does not" in one_line(err, path)
    doc = mediapipe_doc(px, size=None)
    doc.update(image_width=640, image_height=480)  # px written beside an image size
    path = write(tmp_path, "px.json", doc)
    with pytest.raises(InputError) as err:
        read_keypoints(path)
    assert "px already?" in one_line(err, path)
    # an image size on every frame is the top-level one
    doc = mediapipe_doc(px)
    for frame in doc["frames"]:
        frame.update(image_width=640, image_height=480)
    del doc["image_width"], doc["image_height"]
    np.testing.assert_allclose(read_keypoints(write(tmp_path, "each.json", doc)).points, px)


def test_mediapipe_holistic_keyed_frames_and_frame_numbers(tmp_path):
    """Holistic's left/right_hand_landmarks beside pose_landmarks; frames keyed by their
    number; frame numbers as digit strings or under frame_index."""
    rng = np.random.default_rng(8)
    right, left = random_points(rng, 2, 21), random_points(rng, 2, 21)
    pose = random_points(rng, 2, 33)

    def marks(p):
        return [{"x": u / 640, "y": v / 480} for u, v in p]

    frames = [
        {
            "frame": "0007" if t == 0 else None,
            "pose_landmarks": marks(pose[t]),
            "right_hand_landmarks": marks(right[t]),
            "left_hand_landmarks": marks(left[t]),
        }
        for t in range(2)
    ]
    del frames[1]["frame"]
    frames[1]["frame_index"] = 9
    doc = {"image_width": 640, "image_height": 480, "frames": frames}
    path = write(tmp_path, "holistic.json", doc)
    kp = read_keypoints(path, part="right_hand")
    np.testing.assert_array_equal(kp.frames, [7, 9])
    np.testing.assert_allclose(kp.points, right)
    np.testing.assert_allclose(read_keypoints(path, part="left_hand").points, left)
    np.testing.assert_allclose(read_keypoints(path, part="body").points, pose)
    # a Holistic exporter leaves out a hand it did not see: that frame has no such hand
    del frames[1]["right_hand_landmarks"]
    kp = read_keypoints(write(tmp_path, "holistic_gap.json", doc), part="right_hand")
    np.testing.assert_array_equal(kp.frames, [7])
    np.testing.assert_allclose(kp.points[0], right[0])
    keyed = {"image_width": 640, "image_height": 480}
    keyed.update({str(12 - 5 * t): {"landmarks": marks(right[t])} for t in range(2)})
    kp = read_keypoints(write(tmp_path, "keyed.json", keyed))
    np.testing.assert_array_equal(kp.frames, [7, 12])  # sorted by number
    np.testing.assert_allclose(kp.points, right[::-1])


def test_one_hand_beside_its_label_is_that_hand(tmp_path):
    """hand_landmarks[0] saved with handedness[0]: a left hand is not read as the right."""
    rng = np.random.default_rng(9)
    pts = random_points(rng, 2, 21)
    doc = mediapipe_doc(pts)
    for frame in doc["frames"]:
        frame["handedness"] = [{"category_name": "Left", "score": 0.97}]
    path = write(tmp_path, "left.json", doc)
    with pytest.raises(InputError) as err:
        read_keypoints(path, part="right_hand")
    assert "the left hand has keypoints (--hand left)" in one_line(err, path)
    np.testing.assert_allclose(read_keypoints(path, part="left_hand").points, pts)


def test_unset_visibility_is_named(tmp_path):
    rng = np.random.default_rng(10)
    path = write(
        tmp_path,
        "zero.json",
        mediapipe_doc(random_points(rng, 2, 21), visibility=np.zeros((2, 21))),
    )
    with pytest.raises(InputError) as err:
        read_keypoints(path, min_confidence=0.5)
    assert "--min-confidence 0 reads the points" in one_line(err, path)
    assert np.isfinite(read_keypoints(path).points).all()


def test_frames_with_different_counts_and_duplicates(tmp_path):
    rng = np.random.default_rng(6)
    doc = mediapipe_doc(random_points(rng, 2, 21))
    doc["frames"][1]["landmarks"].pop()
    path = write(tmp_path, "kp.json", doc)
    with pytest.raises(InputError) as err:
        read_keypoints(path)
    assert "different number" in one_line(err, path)
    doc = mediapipe_doc(random_points(rng, 2, 21), frames=[3, 3])
    path = write(tmp_path, "dup.json", doc)
    with pytest.raises(InputError) as err:
        read_keypoints(path)
    assert "appears twice" in one_line(err, path)


def test_coco_body_file_has_no_hands(tmp_path):
    rng = np.random.default_rng(7)
    path = write(tmp_path, "kp.json", coco_doc(random_points(rng, 1, 17), [0], np.full((1, 17), 2)))
    with pytest.raises(InputError) as err:
        read_keypoints(path, part="right_hand")
    assert "COCO-WholeBody" in one_line(err, path)
