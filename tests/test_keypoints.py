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
    assert rh.frames.tolist() == [1]  # righthand_valid: false, a frame without that hand
    np.testing.assert_allclose(rh.points[0], right)  # from the flat 133-point list
    del doc["annotations"][1]  # the right hand is now unobserved in every frame
    path = write(tmp_path, "left_only.json", doc)
    with pytest.raises(InputError) as err:
        read_keypoints(path, part="right_hand")
    text = one_line(err, path)
    assert "no frame with keypoints" in text and "--hand left" in text


def test_coco_wholebody_people_without_the_part_are_not_counted(tmp_path):
    """COCO-WholeBody's ground truth keeps COCO's people with nothing labelled; like a
    hand marked invalid or all zeros they are skipped before --person counts, so the
    first person is the first with the part labelled (body: num_keypoints > 0)."""
    rng = np.random.default_rng(8)

    def flat(p):
        return [v for u, w in p for v in (float(u), float(w), 2)]

    empty = {
        "num_keypoints": 0,
        "keypoints": [0] * 51,
        "lefthand_kpts": [0] * 63,
        "righthand_kpts": [0] * 63,
        "lefthand_valid": False,
        "righthand_valid": False,
    }
    zeros = {**empty, "num_keypoints": 17, "lefthand_valid": True, "righthand_valid": True}
    images, anns, want_body, want_right = [], [], [], []
    for k in range(3):
        body, right = random_points(rng, 1, 17)[0], random_points(rng, 1, 21)[0]
        zeros_body = random_points(rng, 1, 17)[0]
        images.append({"id": 10 + k})
        anns += [
            {**empty, "image_id": 10 + k},  # nothing labelled
            {**zeros, "image_id": 10 + k, "keypoints": flat(zeros_body)},  # hands all 0
            {
                **zeros,
                "image_id": 10 + k,
                "keypoints": flat(body),
                "righthand_kpts": flat(right),
            },
        ]
        want_body.append(zeros_body)
        want_right.append(right)
    path = write(tmp_path, "wb_gt.json", {"images": images, "annotations": anns})
    kp = read_keypoints(path, part="right_hand")
    np.testing.assert_allclose(kp.points, want_right)
    assert kp.crowded == 0  # one person per image has the right hand
    np.testing.assert_allclose(read_keypoints(path, part="body").points, want_body)
    with pytest.raises(InputError) as err:
        read_keypoints(path, part="left_hand")
    assert "no frame with keypoints" in one_line(err, path)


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


def refusal(path, **kwargs) -> str:
    """The one-line InputError that reading ``path`` raises."""
    with pytest.raises(InputError) as err:
        read_keypoints(path, **kwargs)
    return one_line(err, path)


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
        read_keypoints(tmp_path)  # a folder is OpenPose's or MMPose's files, one per frame
    assert "no .json files in the folder" in one_line(err, tmp_path)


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


def test_handedness_as_a_plain_label(tmp_path):
    """`"handedness": "Left"` (the label itself, as people dump
    `classification[0].label`) picks hands like MediaPipe's own shapes; a label that
    names no hand is an error, not a silently dropped hand."""
    rng = np.random.default_rng(11)
    a, b = random_points(rng, 2, 21), random_points(rng, 2, 21)
    one = mediapipe_doc(a)
    for frame in one["frames"]:
        frame["handedness"] = "Left"
    path = write(tmp_path, "one.json", one)
    np.testing.assert_allclose(read_keypoints(path, part="left_hand").points, a)
    assert "the left hand has keypoints (--hand left)" in refusal(path, part="right_hand")
    two = mediapipe_doc(a)
    for t, frame in enumerate(two["frames"]):
        frame["hand_landmarks"] = [
            frame.pop("landmarks"),
            mediapipe_doc(b)["frames"][t]["landmarks"],
        ]
        frame["handedness"] = ["Left", " right "]
    path = write(tmp_path, "two.json", two)
    np.testing.assert_allclose(read_keypoints(path, part="right_hand").points, b)
    np.testing.assert_allclose(read_keypoints(path, part="left_hand").points, a)
    two["frames"][1]["handedness"] = ["Left", "Unknown"]
    path = write(tmp_path, "odd.json", two)
    assert "frame 1: 'handedness' entry \"Unknown\" names no hand" in refusal(
        path, part="right_hand"
    )


def test_mediapipe_javascript_keys(tmp_path):
    """MediaPipe's JavaScript solutions write camelCase: multiHandLandmarks beside
    multiHandedness, poseLandmarks, Holistic's leftHandLandmarks/rightHandLandmarks."""
    rng = np.random.default_rng(12)
    a, b, pose = random_points(rng, 2, 21), random_points(rng, 2, 21), random_points(rng, 2, 33)

    def marks(p):
        return [{"x": u / 640, "y": v / 480, "z": 0.0} for u, v in p]

    frames = [
        {
            "multiHandLandmarks": [marks(a[t]), marks(b[t])],
            "multiHandedness": [{"label": "Right", "score": 0.9}, {"label": "Left"}],
        }
        for t in range(2)
    ]
    path = write(
        tmp_path, "hands.json", {"image_width": 640, "image_height": 480, "frames": frames}
    )
    np.testing.assert_allclose(read_keypoints(path, part="right_hand").points, a)
    np.testing.assert_allclose(read_keypoints(path, part="left_hand").points, b)
    holistic = [
        {"poseLandmarks": marks(pose[t]), "leftHandLandmarks": marks(b[t])} for t in range(2)
    ]
    del holistic[1]["leftHandLandmarks"]  # not seen in frame 1
    doc = {"image_width": 640, "image_height": 480, "frames": holistic}
    path = write(tmp_path, "holistic.json", doc)
    np.testing.assert_allclose(read_keypoints(path, part="body").points, pose)
    kp = read_keypoints(path, part="left_hand")
    assert kp.frames.tolist() == [0]
    np.testing.assert_allclose(kp.points[0], b[0])


def test_a_frame_without_its_landmark_key_has_no_detection(tmp_path):
    """A frame written without the key (`if results.pose_landmarks:` leaves it out) is a
    frame with no detection, as null or [] is; a file in which no frame names its
    landmarks is still an error, with a hint where it holds world landmarks."""
    rng = np.random.default_rng(13)
    pts = random_points(rng, 3, 33)
    doc = mediapipe_doc(pts)
    del doc["frames"][1]["landmarks"]
    kp = read_keypoints(write(tmp_path, "gap.json", doc))
    assert kp.frames.tolist() == [0, 2]
    np.testing.assert_allclose(kp.points, pts[[0, 2]])
    world = {"frames": [{"frame": 0, "hand_world_landmarks": [[{"x": 0.01, "y": -0.02}] * 21]}]}
    path = write(tmp_path, "world.json", world)
    assert "'hand_world_landmarks' holds 3-D points in metres, not image points" in refusal(
        path, part="right_hand"
    )


def test_world_landmarks_read_as_image_points_are_refused(tmp_path):
    """World landmarks (metres around the hand's centre, most of them negative) under
    `landmarks`, with or without an image size, are not image points."""
    rng = np.random.default_rng(14)
    # metres around the hand's centre, the fingers above it (y < 0), as MediaPipe gives them
    world = np.stack([rng.uniform(-0.05, 0.05, (2, 21)), rng.uniform(-0.1, 0.02, (2, 21))], -1)
    for size in ((640, 480), None):
        doc = mediapipe_doc(world * (size or (1, 1)) if size else world, size=size)
        path = write(tmp_path, f"world_{size is None}.json", doc)
        with pytest.raises(InputError) as err:
            read_keypoints(path)
        assert "of the x and y values are negative" in one_line(err, path)
    # a hand partly out of the image: a few negative points are fine
    pts = random_points(rng, 2, 21)
    pts[:, :3, 0] = -5.0
    assert np.isfinite(
        read_keypoints(write(tmp_path, "edge.json", mediapipe_doc(pts))).points
    ).all()


@pytest.mark.parametrize(
    ("doc", "fragment"),
    [
        (
            {"version": 1.3, "people": [{"pose_keypoints_2d": [1.0, 2.0, 0.9] * 25}]},
            "looks like OpenPose output: --format openpose",
        ),
        (
            [{"frame_id": 0, "instances": [{"keypoints": [[1, 2]] * 17}]}],
            "looks like MMPose's predictions: --format mmpose",
        ),
    ],
)
def test_other_tools_files_read_as_mediapipe_are_named(tmp_path, doc, fragment):
    path = write(tmp_path, "other.json", doc)
    assert fragment in refusal(path, format="mediapipe")


def test_coco_results_with_file_names_as_image_ids(tmp_path):
    """AlphaPose writes image_id as the image's file name ("12.jpg"): the one number in
    it is the frame; names that give one number twice, or none, are refused."""
    rng = np.random.default_rng(15)
    p = random_points(rng, 2, 17)
    anns = [
        {"image_id": name, "keypoints": [v for u, w in row for v in (u, w, 0.9)], "score": 1.0}
        for name, row in zip(["frame_0012.jpg", "3.jpg"], p, strict=True)
    ]
    kp = read_keypoints(write(tmp_path, "alpha.json", anns))
    assert kp.frames.tolist() == [3, 12]
    np.testing.assert_allclose(kp.points, p[::-1])
    anns[1]["image_id"] = "12.png"
    path = write(tmp_path, "twice.json", anns)
    assert "are both frame 12" in refusal(path)
    anns[1]["image_id"] = "cam2_07.jpg"
    path = write(tmp_path, "two_numbers.json", anns)
    assert "file names with one number in them, got 'cam2_07.jpg'" in refusal(path)


@pytest.mark.parametrize(
    ("doc", "fragment"),
    [
        (
            {"image_width": 640, "frames": [{"landmarks": [{"x": 0.5, "y": 0.5}] * 21}]},
            "bad.json: image_width is given but not image_height",
        ),
        (
            {"frames": [{"landmarks": [{"x": "12.5", "y": 3}] * 21}]},
            "frame 0: x and y must be numbers, not text ('12.5')",
        ),
        (
            {"annotations": [{"image_id": 1, "keypoints": ["1", 2, 2] * 17}]},
            "'keypoints' must hold numbers, not text ('1')",
        ),
        ({"frames": [{"landmarks": [[1, 2]] * 21}]}, "no 'annotations': not a COCO file"),
    ],
)
def test_wording_of_size_text_and_format_errors(tmp_path, doc, fragment):
    path = write(tmp_path, "bad.json", doc)
    fmt = "coco" if "COCO" in fragment else "auto"
    assert fragment in refusal(path, format=fmt)


def test_a_hand_partly_off_the_corner_is_read(tmp_path):
    """MediaPipe extrapolates the points of a hand partly off the image: a hand moving
    around the top-left corner with a third of its values negative is image points (world
    landmarks have 60-70 % of theirs negative)."""
    rng = np.random.default_rng(16)
    hand = rng.uniform(0.0, 120.0, (21, 2))
    pts = np.stack([hand - 50.0 + 4.0 * t for t in range(4)])  # a third outside, moving
    path = write(tmp_path, "corner.json", mediapipe_doc(pts))
    assert 0.3 < np.mean(pts < 0) < 0.45
    np.testing.assert_allclose(read_keypoints(path).points, pts)


def test_results_with_an_image_id_as_number_and_as_file_name(tmp_path):
    """12 and "12.jpg" are both frame 12: a one-line error, not a comparison of a number
    with a text."""
    rng = np.random.default_rng(17)
    p = random_points(rng, 2, 17)
    anns = [
        {"image_id": name, "keypoints": [v for u, w in row for v in (u, w, 0.9)]}
        for name, row in zip([12, "12.jpg"], p, strict=True)
    ]
    path = write(tmp_path, "mixed.json", anns)
    assert "are both frame 12" in refusal(path)


def test_a_handedness_object_that_names_no_hand_is_an_error(tmp_path):
    rng = np.random.default_rng(18)
    doc = mediapipe_doc(random_points(rng, 2, 21))
    for frame in doc["frames"]:
        frame["handedness"] = [{"category_name": "hand", "score": 0.9}]
    path = write(tmp_path, "odd.json", doc)
    assert "names no hand (expected 'Left' or 'Right'" in refusal(path, part="right_hand")


# ------------------------------------------------------------------------------ OpenPose


def flat_triples(row, conf) -> list[float]:
    """``[x, y, c] * K`` as OpenPose writes them: ``0, 0, 0`` for a point it missed."""
    out: list[float] = []
    for (u, v), c in zip(row, conf, strict=True):
        out += [0.0, 0.0, 0.0] if c == 0 else [float(u), float(v), float(c)]
    return out


def openpose_frame(people: list[dict]) -> dict:
    """One ``--write_json`` file: every key OpenPose writes, the unused ones empty."""
    full = []
    for p in people:
        person = {
            "person_id": [-1],
            "pose_keypoints_2d": [],
            "face_keypoints_2d": [],
            "hand_left_keypoints_2d": [],
            "hand_right_keypoints_2d": [],
            "pose_keypoints_3d": [],
            "face_keypoints_3d": [],
            "hand_left_keypoints_3d": [],
            "hand_right_keypoints_3d": [],
        }
        person.update(p)
        full.append(person)
    return {"version": 1.3, "people": full}


def write_openpose(folder, frames: dict[int, list[dict]], name: str = "clip2") -> str:
    folder.mkdir(exist_ok=True)
    for n, people in frames.items():
        (folder / f"{name}_{n:012d}_keypoints.json").write_text(json.dumps(openpose_frame(people)))
    return str(folder)


def test_openpose_folder_reads_each_part_by_frame_number(tmp_path):
    """A --write_json folder: frames from the files' numbers (a missing file is a gap, the
    name's own digits are not the frame), the body's 25 points, either hand's 21, points
    at confidence 0 unobserved, the first person by default and another by --person."""
    rng = np.random.default_rng(40)
    numbers = [0, 1, 2, 4, 5]
    body = random_points(rng, 5, 25)
    left, right = random_points(rng, 5, 21), random_points(rng, 5, 21)
    other = random_points(rng, 5, 25)
    conf = rng.uniform(0.2, 1.0, (5, 25))
    conf[2, 7] = 0.0  # the left wrist missed in one frame
    hand_conf = rng.uniform(0.2, 1.0, (5, 21))
    frames = {}
    for t, n in enumerate(numbers):
        people = [
            {
                "pose_keypoints_2d": flat_triples(body[t], conf[t]),
                "hand_left_keypoints_2d": flat_triples(left[t], hand_conf[t]),
                "hand_right_keypoints_2d": flat_triples(right[t], hand_conf[t]),
            }
        ]
        if t % 2:  # a second person in some frames
            people.append({"pose_keypoints_2d": flat_triples(other[t], np.ones(25))})
        frames[n] = people
    folder = write_openpose(tmp_path / "json", frames)
    (tmp_path / "json" / "frame.png").write_bytes(b"not json")  # other files are ignored
    kp = read_keypoints(folder)
    assert kp.format == "openpose" and kp.count == 25
    np.testing.assert_array_equal(kp.frames, numbers)
    want = body.copy()
    want[2, 7] = np.nan
    np.testing.assert_allclose(kp.points, want)
    np.testing.assert_allclose(kp.confidence[conf > 0], conf[conf > 0])
    assert kp.crowded == 2
    for part, truth in (("left_hand", left), ("right_hand", right)):
        hand_kp = read_keypoints(folder, part=part)
        assert hand_kp.count == 21
        np.testing.assert_allclose(hand_kp.points, truth)
    second = read_keypoints(folder, person=1)
    np.testing.assert_array_equal(second.frames, [1, 4])
    np.testing.assert_allclose(second.points, other[[1, 3]])
    low = read_keypoints(folder, min_confidence=0.5)
    assert np.array_equal(np.isnan(low.points[..., 0]), (conf < 0.5) | (conf == 0))


def test_openpose_single_file_list_of_frames_and_old_keys(tmp_path):
    """One file is one frame, numbered by its name; a list of frame objects is read in
    order (or by their frame key); OpenPose before 1.2 wrote ``pose_keypoints``."""
    rng = np.random.default_rng(41)
    pts = random_points(rng, 3, 18)
    one = write(
        tmp_path,
        "clip_000000000007_keypoints.json",
        openpose_frame([{"pose_keypoints_2d": flat_triples(pts[0], np.ones(18))}]),
    )
    kp = read_keypoints(one)
    assert kp.format == "openpose" and list(kp.frames) == [7] and kp.count == 18
    np.testing.assert_allclose(kp.points[0], pts[0])
    frames = [
        {"frame": 3 * t, "people": [{"pose_keypoints": flat_triples(p, np.ones(18))}]}
        for t, p in enumerate(pts)
    ]
    listed = read_keypoints(write(tmp_path, "all.json", frames))
    assert list(listed.frames) == [0, 3, 6]
    np.testing.assert_allclose(listed.points, pts)


def test_openpose_people_without_the_part_and_tracking_ids(tmp_path):
    """A person OpenPose found no hand for (empty or all zeros) is not counted for that
    hand; --track-id follows the person_id of --tracking."""
    rng = np.random.default_rng(42)
    a, b = random_points(rng, 3, 21), random_points(rng, 3, 21)
    body = random_points(rng, 1, 25)[0]
    frames = {}
    for t in range(3):
        first = {"person_id": [5], "pose_keypoints_2d": flat_triples(body, np.ones(25))}
        if t != 1:
            first["hand_right_keypoints_2d"] = flat_triples(a[t], np.ones(21))
        elif t == 1:
            first["hand_right_keypoints_2d"] = [0.0] * 63  # found no hand
        second = {"person_id": [9], "hand_right_keypoints_2d": flat_triples(b[t], np.ones(21))}
        frames[t] = [first, second] if t != 2 else [second, first]  # order changes
    folder = write_openpose(tmp_path / "json", frames)
    by_place = read_keypoints(folder, part="right_hand")
    np.testing.assert_allclose(by_place.points, [a[0], b[1], b[2]])
    nine = read_keypoints(folder, part="right_hand", track_id=9)
    np.testing.assert_allclose(nine.points, b)
    five = read_keypoints(folder, part="right_hand", track_id="5")
    np.testing.assert_array_equal(five.frames, [0, 2])
    np.testing.assert_allclose(five.points, a[[0, 2]])
    assert "no detection has person_id 3 (the file has 5, 9)" in refusal(
        folder, part="right_hand", track_id=3
    )


@pytest.mark.parametrize(
    ("make", "fragment"),
    [
        (  # OpenPose run without --hand: the hand keys are empty
            lambda pts: {0: [{"pose_keypoints_2d": flat_triples(pts[0], np.ones(25))}]},
            "no person has right hand keypoints",
        ),
        (  # --keypoint_scale 3: coordinates in [0, 1]
            lambda pts: {
                0: [{"hand_right_keypoints_2d": flat_triples(pts[0, :21] / 640, np.ones(21))}]
            },
            "look normalised",
        ),
    ],
)
def test_openpose_files_it_cannot_read(tmp_path, make, fragment):
    rng = np.random.default_rng(43)
    folder = write_openpose(tmp_path / "json", make(random_points(rng, 1, 25)))
    assert fragment in refusal(folder, part="right_hand")


def test_folder_of_files_that_are_not_per_frame_outputs(tmp_path):
    """Two files of one frame, a file with no number, or a MediaPipe file in a folder."""
    frame = openpose_frame([{"pose_keypoints_2d": [1.0, 2.0, 1.0] * 25}])
    twice = tmp_path / "twice"
    twice.mkdir()
    for name in ("a_000000000001_keypoints.json", "b_1_keypoints.json"):
        (twice / name).write_text(json.dumps(frame))
    assert "are both frame 1" in refusal(twice)
    unnumbered = tmp_path / "unnumbered"
    unnumbered.mkdir()
    (unnumbered / "pose.json").write_text(json.dumps(frame))
    with pytest.raises(InputError, match="no frame number in the file name"):
        read_keypoints(unnumbered)
    other = tmp_path / "other"
    other.mkdir()
    (other / "0001.json").write_text(json.dumps(mediapipe_doc(np.ones((1, 21, 2)), size=None)))
    with pytest.raises(InputError, match="neither OpenPose's frame"):
        read_keypoints(other)
    (twice / "b_1_keypoints.json").unlink()
    assert "a folder is read as OpenPose's, MMPose's or MediaPipe's" in refusal(
        twice, format="coco"
    )


# ------------------------------------------------------------------------------ MMPose


def mmpose_instances(points, scores) -> list[dict]:
    return [
        {
            "keypoints": [[float(u), float(v)] for u, v in p],
            "keypoint_scores": [float(c) for c in s],
            "bbox": [[0.0, 0.0, 100.0, 100.0]],
            "bbox_score": 0.9,
        }
        for p, s in zip(points, scores, strict=True)
    ]


def test_mmpose_video_file_and_demo_file(tmp_path):
    """The inferencer's video file (frame_id from 0) and the demo's instance_info; a
    frame with no instance is a gap; scores are the confidence."""
    rng = np.random.default_rng(44)
    pts = random_points(rng, 4, 17)
    scores = rng.uniform(0.1, 1.0, (4, 17))
    video = [
        {
            "frame_id": t,
            "instances": [] if t == 2 else mmpose_instances(pts[t : t + 1], scores[t : t + 1]),
        }
        for t in range(4)
    ]
    kp = read_keypoints(write(tmp_path, "clip.json", video))
    assert kp.format == "mmpose" and list(kp.frames) == [0, 1, 3]
    np.testing.assert_allclose(kp.points, pts[[0, 1, 3]])
    np.testing.assert_allclose(kp.confidence, scores[[0, 1, 3]])
    demo = {"meta_info": {"dataset_name": "coco"}, "instance_info": video}
    low = read_keypoints(write(tmp_path, "demo.json", demo), min_confidence=0.5)
    assert np.array_equal(np.isnan(low.points[..., 0]), scores[[0, 1, 3]] < 0.5)


def test_mmpose_wholebody_hands_hand_models_and_per_image_folders(tmp_path):
    """133 points are cut as COCO-WholeBody (body 0-16, left hand 91-111, right hand
    112-132); a hand model's 21 are the hand; per-image files in a folder are numbered
    by their names; a body model has no hands."""
    rng = np.random.default_rng(45)
    whole = random_points(rng, 3, 133)
    ones = np.ones((1, 133))
    folder = tmp_path / "preds"
    folder.mkdir()
    for t in range(3):
        (folder / f"frame_{10 + t:04d}.json").write_text(
            json.dumps(mmpose_instances(whole[t : t + 1], ones))
        )
    for part, cut in (
        ("body", slice(0, 17)),
        ("left_hand", slice(91, 112)),
        ("right_hand", slice(112, 133)),
    ):
        kp = read_keypoints(folder, part=part)
        assert kp.format == "mmpose" and list(kp.frames) == [10, 11, 12]
        np.testing.assert_allclose(kp.points, whole[:, cut])
    hands = random_points(rng, 2, 21)
    video = [
        {"frame_id": t, "instances": mmpose_instances(hands[t : t + 1], np.ones((1, 21)))}
        for t in range(2)
    ]
    path = write(tmp_path, "hand.json", video)
    np.testing.assert_allclose(read_keypoints(path, part="left_hand").points, hands)
    body = [
        {"frame_id": 0, "instances": mmpose_instances(random_points(rng, 1, 17), np.ones((1, 17)))}
    ]
    assert "17 keypoints, a body model's" in refusal(
        write(tmp_path, "b.json", body), part="right_hand"
    )


def test_mmpose_instances_by_place_and_by_track_id(tmp_path):
    rng = np.random.default_rng(46)
    a, b = random_points(rng, 3, 17), random_points(rng, 3, 17)
    video = []
    for t in range(3):
        pair = mmpose_instances(np.stack([a[t], b[t]]), np.ones((2, 17)))
        pair[0]["track_id"], pair[1]["track_id"] = 1, 2
        video.append({"frame_id": t, "instances": pair[::-1] if t == 1 else pair})
    path = write(tmp_path, "tracked.json", video)
    kp = read_keypoints(path)
    assert kp.crowded == 3
    np.testing.assert_allclose(kp.points, [a[0], b[1], a[2]])
    np.testing.assert_allclose(read_keypoints(path, track_id=2).points, b)
    assert "no detection has track_id 7" in refusal(path, track_id=7)
    bad = [{"frame_id": 0, "instances": [{"keypoints": [[1.0, "2"]] * 17}]}]
    assert "'keypoints' must be a list of [x, y] pairs" in refusal(write(tmp_path, "bad.json", bad))


def test_mmpose_files_in_another_layout_or_in_3d_are_refused(tmp_path):
    """A demo file whose meta_info names another dataset's 17 points (Human3.6M), a
    wholebody model whose hands are named otherwise, 3-D keypoints, and a count that no
    read model has; MMPose's video file inside a folder says to pass the file."""
    rng = np.random.default_rng(47)
    pts = random_points(rng, 1, 17)
    h36m = ["root", "right_hip", "right_knee", "right_foot", "left_hip", "left_knee"]
    h36m += ["left_foot", "spine", "thorax", "neck_base", "head", "left_shoulder"]
    h36m += ["left_elbow", "left_wrist", "right_shoulder", "right_elbow", "right_wrist"]
    frames = [{"frame_id": 1, "instances": mmpose_instances(pts, np.ones((1, 17)))}]

    def demo(names, dataset):
        meta = {"dataset_name": dataset, "keypoint_id2name": dict(enumerate(names))}
        return {"meta_info": meta, "instance_info": frames}

    assert "keypoint 0 is 'root'" in refusal(write(tmp_path, "h36m.json", demo(h36m, "h36m")))
    from artipose.skeletons import COCO_BODY

    ok = read_keypoints(write(tmp_path, "coco.json", demo(COCO_BODY, "coco")))
    np.testing.assert_allclose(ok.points[0], pts[0])
    whole = random_points(rng, 1, 133)
    names = list(COCO_BODY) + [f"p{k}" for k in range(17, 91)]
    for side in ("left", "right"):
        names += [f"{side}_hand_root"] + [
            f"{side}_{finger}{j}"
            for finger in ("thumb", "forefinger", "middle_finger", "ring_finger", "pinky_finger")
            for j in range(1, 5)
        ]
    frames[0]["instances"] = mmpose_instances(whole, np.ones((1, 133)))
    good = read_keypoints(
        write(tmp_path, "w.json", demo(names, "coco_wholebody")), part="left_hand"
    )
    np.testing.assert_allclose(good.points[0], whole[0, 91:112])
    swapped = names[:91] + names[112:] + names[91:112]  # the hands the other way round
    path = write(tmp_path, "swapped.json", demo(swapped, "other"))
    assert "where the left hand's thumb is read" in refusal(path, part="left_hand")
    lifted = [{"frame_id": 0, "instances": [{"keypoints": [[1.0, 2.0, 3.0]] * 17}]}]
    assert "3-D keypoints" in refusal(write(tmp_path, "3d.json", lifted))
    mpii = [
        {"frame_id": 0, "instances": mmpose_instances(random_points(rng, 1, 16), np.ones((1, 16)))}
    ]
    assert "16 keypoints; MMPose models of 17" in refusal(write(tmp_path, "mpii.json", mpii))
    folder = tmp_path / "preds"
    folder.mkdir()
    (folder / "clip01.json").write_text(json.dumps(frames))
    assert "pass this file itself" in refusal(folder)


def test_mmpose_hand_model_records_no_side(tmp_path):
    hands = random_points(np.random.default_rng(48), 1, 21)
    video = [{"frame_id": 0, "instances": mmpose_instances(hands, np.ones((1, 21)))}]
    kp = read_keypoints(write(tmp_path, "hand.json", video), part="left_hand")
    assert kp.part == "hand" and kp.selection()["part"] == "hand"


def test_frame_numbers_too_large_and_untracked_openpose(tmp_path):
    frame = openpose_frame([{"pose_keypoints_2d": [1.0, 2.0, 1.0] * 25}])
    folder = tmp_path / "json"
    folder.mkdir()
    for name in ("v_000000000000_keypoints.json", "v_99999999999999999999999_keypoints.json"):
        (folder / name).write_text(json.dumps(frame))
    assert "is too large for a frame" in refusal(folder)
    (folder / "v_99999999999999999999999_keypoints.json").unlink()
    assert "every person_id is -1" in refusal(folder, track_id=2)
    doc = mediapipe_doc(random_points(np.random.default_rng(49), 1, 21), size=None)
    doc["frames"][0]["frame"] = 10**20
    assert "is too large for a frame" in refusal(write(tmp_path, "big.json", doc))


def test_mediapipe_one_file_per_frame_in_a_folder(tmp_path):
    """MediaPipe's landmarks saved one image at a time: the files' numbers are the frames
    (a missing file or an empty object is a frame without detection), each file's
    normalised coordinates scaled by its own image size."""
    rng = np.random.default_rng(50)
    pts = random_points(rng, 4, 21)
    folder = tmp_path / "landmarks"
    folder.mkdir()
    numbers = [2, 3, 5, 6]
    for t, n in enumerate(numbers):
        frame = mediapipe_doc(pts[t : t + 1], size=(640, 480))
        one = frame["frames"][0]
        one["frame"] = 0  # a frame key of its own: the file's name numbers it
        one.update(image_width=640, image_height=480)
        (folder / f"img_{n:04d}.json").write_text(json.dumps(one if t != 2 else {}))
    kp = read_keypoints(folder)
    assert kp.format == "mediapipe" and kp.normalised
    np.testing.assert_array_equal(kp.frames, [2, 3, 6])
    np.testing.assert_allclose(kp.points, pts[[0, 1, 3]], atol=1e-9)
    bare = tmp_path / "bare"
    bare.mkdir()
    for n in (0, 1):  # a bare landmark list per file, in px
        marks = [{"x": float(u), "y": float(v)} for u, v in pts[n]]
        (bare / f"{n}.json").write_text(json.dumps(marks))
    np.testing.assert_allclose(read_keypoints(bare).points, pts[:2])


def test_folders_with_nothing_detected_or_several_hands_per_file(tmp_path):
    """OpenPose files with no people say so; MediaPipe files that are all empty objects
    have no landmarks; a MediaPipe file holding several hands' landmark lists is read
    as the same data in one file is."""
    empty = tmp_path / "empty"
    empty.mkdir()
    for n in range(2):
        (empty / f"v_{n:012d}_keypoints.json").write_text(json.dumps(openpose_frame([])))
    assert "no frame has a person" in refusal(empty)
    blank = tmp_path / "blank"
    blank.mkdir()
    for n in range(2):
        (blank / f"{n}.json").write_text("{}")
    assert "no landmarks" in refusal(blank)
    rng = np.random.default_rng(51)
    hands = random_points(rng, 2, 21)
    two = tmp_path / "two"
    two.mkdir()
    lists = [[{"x": float(u), "y": float(v)} for u, v in h] for h in hands]
    (two / "0.json").write_text(json.dumps(lists))
    (two / "1.json").write_text(json.dumps(lists[::-1]))
    kp = read_keypoints(two, person=1)
    np.testing.assert_allclose(kp.points, hands[[1, 0]])
    assert kp.crowded == 2
