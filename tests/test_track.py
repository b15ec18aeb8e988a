"""Stage 1 end to end: ``artipose track`` (artipose.track, artipose.cli) on short simulated
sequences, the metrics of evaluate_track on known tracks, and bad inputs."""

from __future__ import annotations

import contextlib
import io
import json
import math
import shutil
from dataclasses import replace
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from artipose.cli import main
from artipose.frames import count_frames
from artipose.hand import ANGLE_NAMES, KEYPOINT_NAMES
from artipose.handsim import load_truth, make_hand_sequence, write_sequence
from artipose.rough import FrameResult, Hypothesis, Track
from artipose.track import (
    DIRECTION_MARGIN_DEG,
    LOST_THRESHOLD,
    evaluate_track,
    rotation_directions,
    run_track,
    untracked_reason,
)

OUTPUTS = (
    "poses.json",
    "overlay.mp4",
    "overlay.png",
    "beam_tree.png",
    "metrics.json",
    "metrics.csv",
    "errors.png",
    "fit.png",
)


def track(*argv: str) -> tuple[int, str, str]:
    """``artipose track ...``: exit code, stdout, stderr."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["track", *argv])
    return code, out.getvalue(), err.getvalue()


def error_line(err: str) -> str:
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("artipose: error: "), err
    return lines[0]


def poses(out: Path) -> dict:
    return json.loads((out / "poses.json").read_text())


def write_png(path: Path, mask: np.ndarray) -> None:
    iio.imwrite(path, np.where(mask, 255, 0).astype(np.uint8), extension=".png")


@pytest.fixture(scope="module")
def seq():
    return make_hand_sequence("finger-bend", 0, frames=6)


@pytest.fixture(scope="module")
def sim_dir(seq, tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("finger-bend")
    write_sequence(seq, d, progress=False)
    return d


@pytest.fixture(scope="module")
def main_run(sim_dir, tmp_path_factory) -> tuple[int, str, Path]:
    out = tmp_path_factory.mktemp("run") / "out"
    code, stdout, _ = track(str(sim_dir), "--out", str(out), "--beam", "2")
    return code, stdout, out


@pytest.fixture(scope="module")
def small_dir(seq, tmp_path_factory) -> Path:
    """The first 3 frames, without truth.json."""
    d = tmp_path_factory.mktemp("small")
    for i in range(3):
        write_png(d / f"{i:04d}.png", seq.masks[i])
    return d


# ------------------------------------------------------------------------------ the run


def test_a_frame_range_tracks_as_a_folder_of_those_frames(sim_dir, tmp_path):
    """--frame-range 1-4 gives the track, the metrics and the overlays of a folder that
    holds only frames 1-4 and their truth; the outputs name the input's frames."""
    part = tmp_path / "part"
    part.mkdir()
    for j, k in enumerate(range(1, 5)):
        shutil.copy(sim_dir / f"{k:04d}.png", part / f"{j:04d}.png")
    truth = json.loads((sim_dir / "truth.json").read_text())
    truth["frames"] = truth["frames"][1:5]
    for j, fr in enumerate(truth["frames"]):
        fr["index"] = j
    (part / "truth.json").write_text(json.dumps(truth))
    code, stdout, err = track(str(sim_dir), "--out", str(tmp_path / "a"), "--frame-range", "1-4")
    assert code == 0, err
    code, _, err = track(str(part), "--out", str(tmp_path / "b"))
    assert code == 0, err
    a, b = poses(tmp_path / "a"), poses(tmp_path / "b")
    assert a["first_frame"] == 1 and b["first_frame"] == 0
    assert [f["name"] for f in a["frames"]] == [f"{k:04d}.png" for k in range(1, 5)]
    assert any(f["hypotheses"] for f in a["frames"])
    for fa, fb in zip(a["frames"], b["frames"], strict=True):
        assert fa["status"] == fb["status"]
        assert [h["pose"] for h in fa["hypotheses"]] == [h["pose"] for h in fb["hypotheses"]]
    ma = json.loads((tmp_path / "a" / "metrics.json").read_text())
    mb = json.loads((tmp_path / "b" / "metrics.json").read_text())
    assert ma["smoothed"] == mb["smoothed"] and ma["per_frame"] == mb["per_frame"]
    assert "note:" not in stdout  # the truth's frames were cut to the range too
    assert count_frames(tmp_path / "a" / "overlay.mp4", exact=True) == 4
    code, _, err = track(str(sim_dir), "--out", str(tmp_path / "c"), "--frame-range", "9-")
    assert code == 2 and "no frames from frame 9" in error_line(err)
    assert not (tmp_path / "c").exists()
    for bad in ("4-1", "3", "a-b"):
        code, _, err = track(str(sim_dir), "--out", str(tmp_path / "c"), "--frame-range", bad)
        assert code == 2 and "--frame-range" in err


def test_track_writes_every_file(main_run, seq):
    code, stdout, out = main_run
    assert code == 0
    for name in OUTPUTS:
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    assert (out / "overlay.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert count_frames(out / "overlay.mp4", exact=True) == seq.frames
    assert "6 frames" in stdout and "smoothed path" in stdout and "per-frame best" in stdout
    assert "lost 0 of 6 frames" in stdout and "s per frame" in stdout
    assert "wrote poses.json" in stdout and "overlay.mp4" in stdout


def test_no_polish_reports_the_poses_the_search_found(main_run, small_dir, tmp_path):
    _, _, out = main_run
    polished = poses(out)
    assert polished["polished"] is True
    for f in polished["frames"]:
        marked = {j for j, h in enumerate(f["hypotheses"]) if "d_polished" in h["scores"]}
        assert marked == ({0, f["best"]} if f["hypotheses"] else set())
        for j, h in enumerate(f["hypotheses"]):
            assert ("found_pose" in h) == (j in marked)
        for j in marked:
            sc = f["hypotheses"][j]["scores"]
            assert sc["d_polished"] <= sc["d_rough"]
            assert len(f["hypotheses"][j]["found_pose"]) == 25
    code, _, _ = track(str(small_dir), "--out", str(tmp_path / "plain"), "--no-polish")
    assert code == 0
    plain = poses(tmp_path / "plain")
    assert plain["polished"] is False
    assert all("d_polished" not in h["scores"] for f in plain["frames"] for h in f["hypotheses"])


def test_no_path_smoothing_reports_the_path_hypotheses_own_poses(main_run, small_dir, tmp_path):
    _, _, out = main_run
    assert poses(out)["path_smoothing"] > 0
    code, _, _ = track(str(small_dir), "--out", str(tmp_path / "raw"), "--no-path-smoothing")
    assert code == 0
    raw = poses(tmp_path / "raw")
    assert raw["path_smoothing"] == 0
    for f, sp in zip(raw["frames"], raw["smoothed_path"], strict=True):
        assert sp["pose"] == f["hypotheses"][f["best"]]["pose"]
    # the defaults' path differs from its own hypotheses somewhere in the sequence
    smoothed = poses(out)
    assert any(
        sp["pose"] != f["hypotheses"][f["best"]]["pose"]
        for f, sp in zip(smoothed["frames"], smoothed["smoothed_path"], strict=True)
    )


def test_poses_json_is_consistent(main_run, seq):
    _, _, out = main_run
    data = poses(out)
    assert data["beam"] == 2 and data["side"] == "right"
    assert data["angle_names"] == list(ANGLE_NAMES)
    assert data["keypoint_names"] == list(KEYPOINT_NAMES)
    shape = data["shape"]
    assert np.array(shape["lengths"]).shape == (5, 3) and np.array(shape["radii"]).shape == (5, 3)
    assert shape["palm_length"] == pytest.approx(seq.shape.palm_length, rel=0.25)
    frames = data["frames"]
    assert [f["index"] for f in frames] == list(range(seq.frames))
    assert [f["name"] for f in frames] == [f"{i:04d}.png" for i in range(seq.frames)]
    assert frames[0]["status"] == "initialised"
    previous: list = []
    for k, fr in enumerate(frames):
        hyps = fr["hypotheses"]
        assert 1 <= len(hyps) <= 2
        assert sum(h["posterior"] for h in hyps) == pytest.approx(1.0, abs=1e-6)
        assert fr["candidates"] > 0 and fr["seconds"] > 0
        for h in hyps:
            pose = np.array(h["pose"])
            assert pose.shape == (25,)
            kp = np.array(h["keypoints"])
            assert kp.shape == (21, 2) and np.isfinite(kp).all()
            assert kp[0] == pytest.approx(pose[:2])  # keypoint 0 is the wrist
            assert list(h["angles_deg"]) == list(ANGLE_NAMES)
            assert list(h["angles_deg"].values()) == pytest.approx(np.degrees(pose[5:]))
            assert h["palm"]["wrist_u"] == pytest.approx(pose[0])
            assert h["palm"]["psi"] == pytest.approx(math.degrees(pose[3]))
            assert len(h["assignment"]) == 5
            if k == 0:
                assert h["parent"] is None
            else:
                assert h["parent_frame"] == k - 1  # no gap in this sequence
                assert 0 <= h["parent"] < len(previous)
        assert 0 <= fr["best"] < len(hyps)
        sp = data["smoothed_path"][k]
        assert sp["index"] == k and sp["hypothesis"] == fr["best"]
        # the path's pose: its hypotheses' poses averaged with weights (w, 1, w)
        w = data["path_smoothing"]
        near = [j for j in (k - 1, k, k + 1) if 0 <= j < len(frames)]
        weights = np.array([1.0 if j == k else w for j in near])
        path = np.array([frames[j]["hypotheses"][frames[j]["best"]]["pose"] for j in near])
        pose = np.array(sp["pose"])
        assert pose == pytest.approx(weights @ path / weights.sum())
        assert np.array(sp["keypoints"])[0] == pytest.approx(pose[:2])
        assert list(sp["angles_deg"].values()) == pytest.approx(np.degrees(pose[5:]))
        previous = hyps
    # the smoothed path follows parent pointers back from the last frame
    for k in range(len(frames) - 1, 0, -1):
        best = frames[k]["hypotheses"][frames[k]["best"]]
        assert best["parent"] == frames[k - 1]["best"]


def test_metrics_of_the_run(main_run, seq):
    _, _, out = main_run
    m = json.loads((out / "metrics.json").read_text())
    assert m["scenario"] == "finger-bend" and m["seed"] == 0 and m["beam"] == 2
    assert m["seconds_per_frame"] > 0 and m["candidates_per_frame"] > 0
    for key in ("smoothed", "per_frame"):
        r = m[key]
        assert r["frames"] == seq.frames
        # the opening frames of finger-bend are easy: the tracker must follow them
        assert r["lost_frames"] == 0 and r["lost_frame_indices"] == []
        assert 0 < r["mean_keypoint_error_rel"] < 0.15
        assert r["mean_keypoint_error_px"] == pytest.approx(
            r["mean_keypoint_error_rel"] * seq.shape.palm_length
        )
    rows = (out / "metrics.csv").read_text().splitlines()
    assert rows[0].split(",") == [
        "index",
        "status",
        "smoothed_error_px",
        "smoothed_error_rel",
        "per_frame_error_px",
        "per_frame_error_rel",
        "hypotheses",
    ]
    assert len(rows) == 1 + seq.frames
    cells = [r.split(",") for r in rows[1:]]
    assert [c[1] for c in cells] == [f["status"] for f in poses(out)["frames"]]
    mean_rel = np.mean([float(c[3]) for c in cells])
    assert mean_rel == pytest.approx(m["smoothed"]["mean_keypoint_error_rel"], rel=1e-4)


# ------------------------------------------------------------------------------ metrics


def _fake_track(shape, frames_hyps, best) -> Track:
    frames = tuple(
        FrameResult(k, "ok" if hyps else "no hand", tuple(hyps), 10 * k, 0.5)
        for k, hyps in enumerate(frames_hyps)
    )
    return Track(frames, shape, tuple(best))


def _hyp(pose, parent, posterior=1.0) -> Hypothesis:
    return Hypothesis(np.asarray(pose, float), posterior, parent, {}, (0, 1, 2, 3, 4))


def _chain(poses) -> list[list[Hypothesis]]:
    """One hypothesis per frame, each the child of the previous one."""
    return [[_hyp(p, None if k == 0 else 0)] for k, p in enumerate(poses)]


def test_evaluate_track_on_the_truth_and_shifted(seq, sim_dir):
    truth = load_truth(sim_dir / "truth.json")
    n, c = seq.frames, seq.shape.palm_length
    exact = _fake_track(seq.shape, _chain(seq.poses), [0] * n)
    m = evaluate_track(exact, truth, beam=1)
    assert m["beam"] == 1 and m["frames"] == n
    assert m["seconds_per_frame"] == pytest.approx(0.5)
    assert m["candidates_per_frame"] == pytest.approx(10 * (n - 1) / 2)
    for key in ("smoothed", "per_frame"):
        r = m[key]
        assert r["mean_keypoint_error_px"] == pytest.approx(0.0, abs=1e-9)
        assert r["mean_joint_angle_error_deg"] == pytest.approx(0.0, abs=1e-9)
        assert r["palm_orientation_error_deg"] == pytest.approx(0.0, abs=1e-5)
        assert r["lost_frames"] == 0 and r["frames"] == n

    shifted = seq.poses.copy()
    shifted[:, 0] += 0.3 * c
    m = evaluate_track(_fake_track(seq.shape, _chain(shifted), [0] * n), truth)
    for key in ("smoothed", "per_frame"):
        r = m[key]
        assert r["mean_keypoint_error_rel"] == pytest.approx(0.3)
        assert r["mean_keypoint_error_rel"] > LOST_THRESHOLD
        assert r["lost_frames"] == n and r["lost_frame_indices"] == list(range(n))
        assert r["mean_joint_angle_error_deg"] == pytest.approx(0.0, abs=1e-9)


def test_evaluate_track_tells_the_two_paths_apart(seq, sim_dir):
    """Hypothesis 0 is shifted off, hypothesis 1 is the truth and the smoothed path picks
    it; frame 4 has no hypothesis; frame 1's psi is off by 30 degrees."""
    truth = load_truth(sim_dir / "truth.json")
    n, c = seq.frames, seq.shape.palm_length
    hyps, best = [], []
    for k, pose in enumerate(seq.poses):
        if k == 4:
            hyps.append([])
            best.append(-1)
            continue
        off = pose.copy()
        off[1] -= 0.4 * c
        good = pose.copy()
        if k == 1:
            good[3] += math.radians(30.0)
        hyps.append([_hyp(off, 0, 0.6), _hyp(good, 1, 0.4)])
        best.append(1)
    m = evaluate_track(_fake_track(seq.shape, hyps, best), truth)
    assert m["per_frame"]["lost_frames"] == n
    assert m["per_frame"]["mean_keypoint_error_rel"] == pytest.approx(0.4)
    sm = m["smoothed"]
    assert sm["lost_frame_indices"] == [4]  # no estimate
    assert sm["estimated_frames"] == n - 1
    assert sm["palm_orientation_error_deg"] == pytest.approx(30.0 / (n - 1), rel=1e-6)
    assert 0 < sm["mean_keypoint_error_rel"] < LOST_THRESHOLD


def test_rotation_directions_counts_both_ways_and_the_drop(seq):
    """psi offsets (degrees) from the first frame, the true rotation negative: frame 1 and
    2 keep both ways, frame 3 has none, frame 4's +1 is inside the margin, and from frame 4
    on only the true way is kept."""
    m = DIRECTION_MARGIN_DEG  # offsets inside and outside the margin, whatever it is
    offsets = [[0.0], [2.5 * m, -2.5 * m], [-2.5 * m, 2.5 * m], [], [-4 * m, 0.5 * m], [-5 * m]]
    best = [0, 0, 1, -1, 1, 0]
    base = seq.poses[0]
    hyps = []
    for row in offsets:
        frame = []
        for d in row:
            pose = base.copy()
            pose[3] += math.radians(d)
            frame.append(_hyp(pose, 0))
        hyps.append(frame)
    track = _fake_track(seq.shape, hyps, best)
    d = rotation_directions(track, {"events": {"rotation_sign": -1}})
    assert d["right"] == [0, 1, 1, None, 1, 1]
    assert d["wrong"] == [0, 1, 1, None, 0, 0]
    assert d["first_both_frame"] == 1 and d["both_frames"] == 2
    assert d["last_wrong_frame"] == 2 and d["wrong_dropped"]
    assert d["smoothed_wrong_frames"] == [1, 2]
    assert d["per_frame_wrong_frames"] == [1]
    # the same beams under the other true sign: the ways swap
    flip = rotation_directions(track, {"events": {"rotation_sign": 1}})
    assert flip["right"] == d["wrong"] and flip["wrong"] == d["right"]
    assert flip["last_wrong_frame"] == 5 and not flip["wrong_dropped"]
    assert rotation_directions(track, {"events": {}}) is None
    assert rotation_directions(track, {}) is None


# ------------------------------------------------------------------------------ inputs


def test_missing_input_is_one_line(tmp_path):
    missing = tmp_path / "nowhere"
    code, _, err = track(str(missing), "--out", str(tmp_path / "out"))
    assert code == 2
    assert str(missing) in error_line(err)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("name", ["junk.png", "notes.txt", "clip.mp4"])
def test_not_an_image_or_video(tmp_path, name):
    bad = tmp_path / name
    bad.write_bytes(b"this is not an image\n" * 10)
    code, _, err = track(str(bad), "--out", str(tmp_path / "out"))
    assert code == 2
    assert name in error_line(err)
    assert not (tmp_path / "out").exists()


def test_usage_errors(tmp_path, small_dir):
    code, _, err = track(str(small_dir), "--out", str(tmp_path), "--beam", "0")
    assert code == 2 and "positive" in error_line(err)
    code, _, err = track(str(small_dir), "--out", str(tmp_path), "--hand", "both")
    assert code == 2 and error_line(err)
    (tmp_path / "file").write_text("x")
    code, _, err = track(str(small_dir), "--out", str(tmp_path / "file"))
    assert code == 2 and "not a directory" in error_line(err)
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        assert main([]) == 2
    assert "track" in error_line(err.getvalue())


@pytest.fixture(scope="module")
def damaged(seq, sim_dir, tmp_path_factory) -> Path:
    """The sequence with frame 2 a corrupt PNG and frame 3 all black, tracked at beam 1."""
    d = tmp_path_factory.mktemp("damaged")
    for i in range(seq.frames):
        shutil.copy(sim_dir / f"{i:04d}.png", d)
    shutil.copy(sim_dir / "truth.json", d)
    (d / "0002.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"\x00" * 40)
    write_png(d / "0003.png", np.zeros_like(seq.masks[3]))
    out = d.parent / "damaged-out"
    code, stdout, err = track(str(d), "--out", str(out), "--beam", "1")
    assert code == 0, err
    assert "  unreadable: 0002.png (not a readable image" in stdout  # named, with why
    return out


def test_corrupt_frame_is_unreadable_and_the_run_goes_on(damaged, seq):
    frames = poses(damaged)["frames"]
    assert len(frames) == seq.frames
    assert frames[2]["status"] == "unreadable" and frames[2]["hypotheses"] == []
    assert frames[2]["note"] and frames[2]["best"] == -1
    assert poses(damaged)["smoothed_path"][2]["hypothesis"] is None
    assert frames[5]["status"] == "ok" and frames[5]["hypotheses"]
    m = json.loads((damaged / "metrics.json").read_text())
    assert {2, 3} <= set(m["smoothed"]["lost_frame_indices"])
    assert m["smoothed"]["estimated_frames"] == seq.frames - 2
    assert (damaged / "beam_tree.png").is_file()  # drawn without the empty frames
    assert count_frames(damaged / "overlay.mp4", exact=True) == seq.frames


def test_black_frame_is_no_hand_and_the_run_goes_on(damaged):
    frames = poses(damaged)["frames"]
    assert frames[3]["status"] == "no hand" and "no hand" in frames[3]["note"]
    assert frames[3]["hypotheses"] == []
    # frame 4 is predicted from frame 1, the last frame with hypotheses
    assert frames[4]["status"] == "ok"
    assert all(h["parent_frame"] == 1 for h in frames[4]["hypotheses"])
    assert all(0 <= h["parent"] < len(frames[1]["hypotheses"]) for h in frames[4]["hypotheses"])


def test_mask_option_on_binary_frames(small_dir, tmp_path):
    plain, as_mask = tmp_path / "plain", tmp_path / "mask"
    as_mask.mkdir()
    (as_mask / "metrics.json").write_text("{}")  # stale, from an "earlier run"
    report = run_track(small_dir, plain, beam=1, progress=False)
    code, _, err = track(str(small_dir), "--out", str(as_mask), "--beam", "1", "--mask")
    assert code == 0, err
    assert report.metrics is None and report.frames == 3
    assert "metrics.json" not in report.written and not (as_mask / "metrics.json").exists()
    assert set(report.written) == {p.name for p in plain.iterdir()}
    a, b = poses(plain)["frames"], poses(as_mask)["frames"]
    assert [f["status"] for f in a] == [f["status"] for f in b] == ["initialised", "ok", "ok"]
    for fa, fb in zip(a, b, strict=True):
        assert [h["pose"] for h in fa["hypotheses"]] == [h["pose"] for h in fb["hypotheses"]]


def test_grey_images_taken_as_masks_say_why_nothing_was_tracked(seq, small_dir, tmp_path):
    """Grey photographs (a bright hand on a grey, not black, background) passed with
    ``--mask`` become white frames: ``track`` says so beside the counts, ``run`` in its
    one-line error; the same frames segmented by Otsu track, with no such line."""
    grey = tmp_path / "grey"
    grey.mkdir()
    for i in range(3):
        iio.imwrite(grey / f"{i:04d}.png", np.where(seq.masks[i], 220, 40).astype(np.uint8))
    code, out, err = track(str(grey), "--out", str(tmp_path / "m"), "--beam", "1", "--mask")
    assert code == 0, err
    line = [x for x in out.splitlines() if "no frame tracked" in x]
    assert len(line) == 1 and "3 of 3 frames: no hand" in line[0] and "--mask" in line[0]
    code, out, err = track(str(grey), "--out", str(tmp_path / "o"), "--beam", "1")
    assert code == 0, err
    assert "no frame tracked" not in out
    assert [f["status"] for f in poses(tmp_path / "o")["frames"]] == ["initialised", "ok", "ok"]
    rc = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(rc):
        code = main(["run", str(grey), "--out", str(tmp_path / "r"), "--mask"])
    assert code != 0
    errors = [x for x in rc.getvalue().splitlines() if x.startswith("artipose: error: ")]
    assert len(errors) == 1  # beside the progress bars
    assert "never found the open palm" in errors[0] and "3 of 3 frames: no hand" in errors[0]


def test_untracked_reason_is_none_once_a_frame_has_a_hypothesis(seq):
    hyp = Hypothesis(np.zeros(25), 1.0, None, {}, ())
    empty = FrameResult(0, "no hand", (), 0, 0.0, note="no silhouette")
    some = FrameResult(1, "ok", (hyp,), 1, 0.0)
    assert untracked_reason(Track((empty, some), seq.shape, (-1, 0))) is None
    both = Track((empty, replace(empty, index=1, note="")), None, (-1, -1))
    assert untracked_reason(both) == "1 of 2 frames: no hand, no silhouette"
    assert untracked_reason(Track((), None, ())) is None


def test_left_hand(seq, tmp_path):
    d = tmp_path / "left"
    d.mkdir()
    for i in range(3):
        write_png(d / f"{i:04d}.png", seq.masks[i][:, ::-1])  # a mirrored right hand
    code, _, err = track(str(d), "--out", str(tmp_path / "l"), "--beam", "1", "--hand", "left")
    assert code == 0, err
    left = poses(tmp_path / "l")
    assert left["side"] == "left" and left["shape"]["side"] == "left"
    assert [f["status"] for f in left["frames"]] == ["initialised", "ok", "ok"]
    wrist_u = left["frames"][0]["hypotheses"][0]["palm"]["wrist_u"]
    width = seq.image_size[0]
    assert wrist_u == pytest.approx(width - 1 - seq.poses[0, 0], abs=0.15 * 60)
    # the same frames as a right hand: the thumb is on the wrong side, nothing starts
    code, _, err = track(str(d), "--out", str(tmp_path / "r"), "--beam", "1")
    assert code == 0, err
    right = poses(tmp_path / "r")
    assert [f["status"] for f in right["frames"]] == ["waiting"] * 3
    assert "wrong side" in right["frames"][0]["note"]


def test_video_input(seq, sim_dir, tmp_path):
    from artipose.trackviz import write_overlay_video

    video = tmp_path / "hand.mp4"
    grey = np.where(seq.masks[:4], 255, 0).astype(np.uint8)
    rgb = [np.repeat(g[:, :, None], 3, axis=2) for g in grey]
    write_overlay_video(video, rgb, fps=10)
    shutil.copy(sim_dir / "truth.json", tmp_path)  # truth beside the video
    out = tmp_path / "out"
    code, stdout, err = track(str(video), "--out", str(out), "--beam", "1")
    assert code == 0, err
    data = poses(out)
    assert [f["name"] for f in data["frames"]] == [f"frame {i}" for i in range(4)]
    assert data["frames"][0]["status"] == "initialised"
    assert all(f["hypotheses"] for f in data["frames"])
    m = json.loads((out / "metrics.json").read_text())
    assert m["smoothed"]["frames"] == 4  # the frames of the video, not of truth.json
    assert m["smoothed"]["mean_keypoint_error_rel"] < 0.15
    assert "4 frames" in stdout
    note = f"truth.json has {seq.frames} frames and the input 4: only the first 4 are compared"
    assert note in stdout  # said, not silent
    (tmp_path / "truth.json").unlink()
    code, stdout, err = track(str(video), "--out", str(out), "--beam", "1")
    assert code == 0 and "note:" not in stdout and not (out / "metrics.json").exists()
    # a truth for another image size (the video was rescaled, say) is not compared at all
    truth = json.loads((sim_dir / "truth.json").read_text())
    w, h = truth["image_size"]
    truth["image_size"] = [2 * w, 2 * h]
    (tmp_path / "truth.json").write_text(json.dumps(truth))
    code, stdout, err = track(str(video), "--out", str(out), "--beam", "1")
    assert code == 0, err
    assert f"is for {2 * w}x{2 * h} images and the input's are {w}x{h}: not compared" in stdout
    assert not (out / "metrics.json").exists() and "keypoint error" not in stdout


def test_broken_truth_is_an_input_error_before_tracking(small_dir, tmp_path):
    d = tmp_path / "seq"
    shutil.copytree(small_dir, d)
    (d / "truth.json").write_text("{not json")
    code, _, err = track(str(d), "--out", str(tmp_path / "out"))
    assert code == 2 and "truth.json" in error_line(err)
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------------------------ bench


def test_bench_stage1_section(tmp_path):
    from artipose import bench

    path = tmp_path / "bench.json"
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        argv = ["--only", "track", "--track-frames", "1", "--track-beams", "1", "--no-pin"]
        assert bench.main([*argv, "--json", str(path)]) == 0
    text = out.getvalue()
    assert "stage-1" in text and "stage-2" not in text
    for name in ("wrist-rotation", "finger-bend", "sudden-occlusion", "random"):
        assert name in text
    data = json.loads(path.read_text())
    assert data["results"] == [] and len(data["track"]) == 4
    for t in data["track"]:
        assert t["frames"] == 1 and t["beam"] == 1 and sum(t["statuses"].values()) == 1
        assert t["wall_seconds"] >= t["seconds_per_frame_max"] > 0
        assert t["candidates_per_frame_mean"] > 0
    for argv in (["--track-frames", "-1"], ["--track-beams", "0"], ["--only", "track", "nope"]):
        with pytest.raises(SystemExit) as stop, contextlib.redirect_stderr(io.StringIO()):
            bench.main([*argv, "--no-pin"])
        assert stop.value.code == 2


def test_settings_can_be_changed_from_the_evaluation_command(capsys, tmp_path):
    """``python -m artipose.track --set NAME=VALUE``: literals and ``none`` reach the
    tracker; an unknown name, a bad literal or a bad value is a usage error."""
    from artipose.track import main, parse_overrides, simulate_and_track

    assert parse_overrides(["rest_abduction=0.1", "polish=none", "sigma_palm=(0.1, 0.2, 0.1)"]) == {
        "rest_abduction": 0.1,
        "polish": None,
        "sigma_palm": (0.1, 0.2, 0.1),
    }
    for bad in ("beam=1", "nonsense=1", "rest_abduction", "momentum=abc", "polish=1"):
        with pytest.raises(ValueError, match="--set"):
            parse_overrides([bad])
    _, plain = simulate_and_track(
        "finger-bend", 0, overrides={"polish": None, "search_polish": None}
    )
    _, default = simulate_and_track("finger-bend", 0)
    assert all(h.found is None for fr in plain.frames[:6] for h in fr.hypotheses)
    assert any(h.found is not None for fr in default.frames[:6] for h in fr.hypotheses)
    out = tmp_path / "m.json"
    code = main(
        [
            "--scenarios",
            "finger-bend",
            "--seeds",
            "0",
            "--set",
            "search_polish=none",
            "--json",
            str(out),
        ]
    )
    assert code == 0 and out.exists()
    assert "total finger-bend" in capsys.readouterr().out
    with pytest.raises(SystemExit) as err:
        main(["--set", "side=up"])
    assert err.value.code == 2


def test_the_interval_of_a_total_over_seeds_covers_the_true_total():
    """``total_interval``: the 95 % bootstrap interval of a total over seeds, checked by
    Monte Carlo against the true expected total. Poisson counts over 36 seeds: covered
    about 95 % of the time. Heavy-tailed counts (most seeds 0, a few large, as lost frames
    on ``random``): the bootstrap's known undercoverage at this size, about 90 %. The
    interval widens with the spread of the counts; equal counts give the total itself."""
    from artipose.evaluation import total_interval

    rng = np.random.default_rng(7)
    n, reps = 36, 300
    p, mean_lost = 0.4, 14.0  # a seed loses frames with probability p, then ~ geometric
    draws = {
        "poisson": (lambda: rng.poisson(5.0, n), n * 5.0, 0.91),
        "skewed": (
            lambda: (rng.random(n) < p) * rng.geometric(1.0 / mean_lost, n),
            n * p * mean_lost,
            0.85,
        ),
    }
    for draw, expected, least in draws.values():
        hits = 0
        for rep in range(reps):
            lo, hi = total_interval(draw(), seed=rep)
            assert lo <= hi
            hits += lo <= expected <= hi
        assert least <= hits / reps <= 0.99
    narrow = total_interval([5, 6, 5, 6, 5, 6] * 6)
    wide = total_interval([0, 0, 0, 0, 0, 33] * 6)
    assert wide[1] - wide[0] > 5 * (narrow[1] - narrow[0])
    assert total_interval([3] * 12) == (36.0, 36.0)
    assert total_interval([]) == (0.0, 0.0)


@pytest.mark.parametrize("module", ["track", "twoway", "pipeline", "ambiguity", "observability"])
@pytest.mark.parametrize(
    "bad, message",
    [
        (["--jobs", "0"], "--jobs: expected a positive integer, got '0'"),
        (["--seeds", "0", "-1"], "--seeds: expected a non-negative integer, got '-1'"),
        (["--seeds", "one"], "--seeds: expected a non-negative integer, got 'one'"),
        (["--seeds", "3-1"], "--seeds: the range '3-1' runs backwards"),
        (["--seeds", "0-x"], "--seeds: expected a non-negative integer or a range A-B"),
    ],
)
def test_the_evaluation_commands_refuse_bad_seeds_and_jobs_before_any_work(
    module, bad, message, tmp_path, capsys
):
    import importlib

    main = importlib.import_module(f"artipose.{module}").main
    extra = ["--out", str(tmp_path / "out")] if module in ("ambiguity", "observability") else []
    with pytest.raises(SystemExit) as exc:
        main([*extra, *bad])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()[-1]) < 200
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "module, option", [("track", "--beams"), ("twoway", "--beam"), ("pipeline", "--beam")]
)
def test_the_evaluation_commands_refuse_an_empty_beam(module, option, capsys):
    import importlib

    with pytest.raises(SystemExit) as exc:
        importlib.import_module(f"artipose.{module}").main([option, "0", "--seeds", "0"])
    assert exc.value.code == 2
    assert f"{option}: expected a positive integer, got '0'" in capsys.readouterr().err


def test_seeds_take_ranges_and_flatten_in_order():
    import argparse

    from artipose.cli import add_seeds_argument

    parser = argparse.ArgumentParser()
    add_seeds_argument(parser, [7])
    assert parser.parse_args([]).seeds == [7]
    assert parser.parse_args(["--seeds", "4", "0-2", "9-9"]).seeds == [4, 0, 1, 2, 9]
    assert parser.parse_args(["--seeds", "36-71"]).seeds == list(range(36, 72))


def test_quiet_writes_the_outputs_and_prints_nothing(small_dir, tmp_path):
    """--quiet on track and simulate: the same files, nothing on stdout or stderr (no
    progress bar, no summary)."""
    out = tmp_path / "quiet"
    code, stdout, err = track(str(small_dir), "--out", str(out), "--beam", "1", "--quiet")
    assert code == 0 and stdout == "" and err == ""
    assert (out / "poses.json").is_file() and (out / "overlay.png").is_file()
    buf_out, buf_err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(buf_out), contextlib.redirect_stderr(buf_err):
        code = main(
            ["simulate", "random", "--frames", "2", "--out", str(tmp_path / "s"), "--quiet"]
        )
    assert code == 0 and buf_out.getvalue() == "" and buf_err.getvalue() == ""
    assert sorted(p.name for p in (tmp_path / "s").iterdir()) == [
        "0000.png",
        "0001.png",
        "truth.json",
    ]


def test_disagreement_share_is_zero_for_the_pose_that_made_the_silhouette():
    """A silhouette rendered from a pose (with the forearm, which the hand's side leaves
    out) disagrees with that pose by little more than the 2 px grid's rounding, and more
    the further the pose is moved or a finger folded."""
    from artipose.hand import default_hand, open_pose
    from artipose.polish import disagreement_share
    from artipose.render import image_window, render_masks

    hand = default_hand(60.0)
    pose = open_pose((160.0, 200.0))
    mask = render_masks(hand, pose, image_window(320, 240), forearm=80.0)[0]
    own = disagreement_share(hand, pose, mask)
    assert 0.0 <= own < 0.03
    shares = []
    for du in (3.0, 6.0, 12.0):
        moved = pose.copy()
        moved[0] += du
        shares.append(disagreement_share(hand, moved, mask))
    assert own < shares[0] < shares[1] < shares[2]
    folded = pose.copy()
    folded[5 + 4 * 2 : 5 + 4 * 3] = [1.4, 0.0, 1.5, 1.0]  # the middle finger into a fist
    assert disagreement_share(hand, folded, mask) > own + 0.05


def test_poses_json_holds_the_fit_the_summary_counts(main_run):
    code, stdout, out = main_run
    assert code == 0
    doc = json.loads((out / "poses.json").read_text())
    fit = [p["disagreement"] for p in doc["smoothed_path"]]
    assert all(v is None or 0.0 <= v < 1.0 for v in fit)
    assert sum(v is not None for v in fit) >= len(fit) - 1
    assert "  fit      the model and the silhouette disagree by" in stdout
    assert (out / "fit.png").stat().st_size > 0


def test_a_dim_video_says_why_no_hand_and_a_dark_hand_is_named(tmp_path, seq):
    """Grey frames whose hand is only a little brighter than the background (under
    frames.MIN_CONTRAST): the summary says the levels differ too little, not only that no
    pixel is hand; a dark hand on a light background is named as such."""
    rng = np.random.default_rng(0)
    dim, dark = tmp_path / "dim", tmp_path / "dark"
    dim.mkdir()
    dark.mkdir()
    for k in range(3):
        m = seq.masks[k]
        grey = 8 + 18 * m + rng.normal(0, 2, m.shape)  # a 7 % step
        iio.imwrite(dim / f"{k:04d}.png", np.clip(grey, 0, 255).astype(np.uint8))
        inverted = 230 - 180 * m + rng.normal(0, 3, m.shape)
        iio.imwrite(dark / f"{k:04d}.png", np.clip(inverted, 0, 255).astype(np.uint8))
    code, stdout, err = track(str(dim), "--out", str(tmp_path / "o1"))
    assert code == 0, err
    line = next(s for s in stdout.splitlines() if s.startswith("  no frame tracked: "))
    assert line.startswith(
        "  no frame tracked: 3 of 3 frames: no hand, no hand: 0 pixels (frame 0: "
    )
    assert "the image's bright and dark levels differ by 0.07" in line
    assert "(or a dim video?)" in line
    code, stdout, err = track(str(dark), "--out", str(tmp_path / "o2"))
    assert code == 0, err
    line = next(s for s in stdout.splitlines() if s.startswith("  no frame tracked: "))
    assert "a dark hand on a light background? (--dark-hand)" in line
    # --dark-hand takes the darker part as hand: the same frames are tracked
    code, stdout, err = track(str(dark), "--out", str(tmp_path / "o3"), "--dark-hand")
    assert code == 0, err
    assert "no frame tracked" not in stdout
    poses = json.loads((tmp_path / "o3" / "poses.json").read_text())
    assert poses["segmentation"] == "otsu, dark hand"
    assert [f["status"] for f in poses["frames"]] == ["initialised", "ok", "ok"]
    code, _, err = track(str(dark), "--out", str(tmp_path / "o4"), "--dark-hand", "--mask")
    assert code == 2 and "give --mask or --dark-hand, not both" in err


def test_an_interrupted_track_leaves_the_earlier_run_whole(tmp_path, sim_dir, monkeypatch):
    """Interrupted while writing its figures, a run into a folder that holds an earlier
    run's results leaves them as they were (not a new poses.json beside old figures)."""
    from artipose import trackviz

    out = tmp_path / "out"
    code, _, err = track(str(sim_dir), "--out", str(out), "--beam", "1", "--quiet")
    assert code == 0, err
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(trackviz, "write_overlay_video", interrupted)
    code, _, err = track(str(sim_dir), "--out", str(out), "--beam", "2", "--quiet")
    assert code == 130 and "interrupted" in err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_the_overlay_video_keeps_the_input_video_rate(tmp_path, seq):
    from test_frames import write_mp4

    from artipose.frames import frame_rate

    video = tmp_path / "hand.mp4"
    write_mp4(video, [m.astype(np.uint8) * 255 for m in seq.masks[:4]], fps=25.0)
    code, _, err = track(str(video), "--out", str(tmp_path / "out"), "--beam", "1", "--quiet")
    assert code == 0, err
    assert frame_rate(tmp_path / "out" / "overlay.mp4") == pytest.approx(25.0)


def test_a_hand_wholly_out_of_the_image_with_no_estimate_is_not_lost():
    """No estimate where the whole true hand is outside the image is right, not a lost
    frame (``out_of_view_frames`` counts it); no estimate where some of it shows is lost."""
    from artipose.track import pose_errors, summarise_errors

    inside = np.column_stack([np.linspace(100, 200, 21), np.linspace(50, 200, 21)])
    outside = inside + [0.0, 300.0]  # below the 240-px image
    partly = inside + [0.0, 120.0]  # its lower half off the image
    truth = {
        "palm_length": 60.0,
        "image_size": [320, 240],
        "frames": [
            {"pose": [0.0] * 25, "keypoints_2d": kp.tolist()} for kp in (inside, outside, partly)
        ],
    }
    rows = pose_errors(None, [None, None, None], truth)
    assert [r["in_view"] for r in rows] == [True, False, True]
    m = summarise_errors(rows)
    assert m["lost_frame_indices"] == [0, 2] and m["out_of_view_frames"] == 1
    del truth["image_size"]  # a truth without the image's size: every frame counts
    assert summarise_errors(pose_errors(None, [None] * 3, truth))["lost_frames"] == 3
