"""The per-finger silhouette ambiguity diagnostic (artipose.ambiguity)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from artipose.ambiguity import DISTAL_KEYPOINTS, finger_ambiguity, finger_shares, main
from artipose.hand import default_hand, keypoints, open_pose, pose_limits

SHAPE = default_hand(60.0)


def test_shares_are_each_fingers_part_of_the_mean_keypoint_error():
    rng = np.random.default_rng(3)
    kp_true = rng.uniform(0, 200, (21, 2))
    kp = kp_true + rng.normal(0, 4, (21, 2))
    shares = finger_shares(kp, kp_true, 60.0)
    mean_rel = np.linalg.norm(kp - kp_true, axis=1).mean() / 60.0
    rest = [0, *[4 * f + 1 for f in range(5)]]  # wrist and the five bases
    base_part = np.linalg.norm(kp - kp_true, axis=1)[rest].sum() / 21 / 60.0
    assert shares.shape == (5,)
    assert shares.sum() + base_part == pytest.approx(mean_rel)
    # one tip moved by d px: only that finger's share, by d / 21 / P
    moved = kp_true.copy()
    moved[DISTAL_KEYPOINTS[2, 2]] += (3.0, 4.0)
    np.testing.assert_allclose(finger_shares(moved, kp_true, 60.0), [0, 0, 5 / 21 / 60, 0, 0])


def test_the_truth_is_always_consistent_and_a_huge_tolerance_keeps_every_draw():
    pose = open_pose((160.0, 200.0))
    rng = np.random.default_rng(0)
    tight = finger_ambiguity(SHAPE, pose, 2, rng, samples=60, tolerance_px=0)
    assert 1 <= tight.consistent <= 60
    loose = finger_ambiguity(SHAPE, pose, 2, np.random.default_rng(0), samples=60,
                             tolerance_px=10**9)  # fmt: skip
    assert loose.consistent == 60
    # every draw kept: the uniform error is the mean share of all the draws
    lim = pose_limits()[13:17]
    draws = np.repeat(pose[None], 60, 0)
    draws[1:, 13:17] = np.random.default_rng(0).uniform(lim[:, 0], lim[:, 1], (59, 4))
    kp = keypoints(SHAPE, draws)[..., :2]
    expect = finger_shares(kp, kp[0], SHAPE.palm_length)[:, 2].mean()
    assert loose.uniform == pytest.approx(expect)
    assert 0.0 <= loose.medoid <= finger_shares(kp, kp[0], SHAPE.palm_length)[:, 2].max()


def test_a_finger_folded_over_the_palm_is_more_ambiguous_than_an_extended_one():
    pose = open_pose((160.0, 200.0))
    folded = pose.copy()
    folded[13], folded[15], folded[16] = np.deg2rad([90.0, 100.0, 70.0])  # middle finger
    ext = [finger_ambiguity(SHAPE, pose, 2, np.random.default_rng(s), samples=400) for s in (1, 2)]
    fold = [
        finger_ambiguity(SHAPE, folded, 2, np.random.default_rng(s), samples=400) for s in (1, 2)
    ]
    for e, f in zip(ext, fold, strict=True):
        assert f.consistent > e.consistent
        assert f.uniform > e.uniform


def test_bad_arguments():
    pose = open_pose((160.0, 200.0))
    with pytest.raises(ValueError, match="finger"):
        finger_ambiguity(SHAPE, pose, 5, np.random.default_rng(0))
    with pytest.raises(ValueError, match="samples"):
        finger_ambiguity(SHAPE, pose, 1, np.random.default_rng(0), samples=1)


def test_the_command_refuses_a_file_as_its_folder_before_any_work(tmp_path, capsys):
    afile = tmp_path / "a-file"
    afile.write_text("x")
    with pytest.raises(SystemExit) as exc:
        main(["--out", str(afile)])
    assert exc.value.code == 2 and "exists and is not a directory" in capsys.readouterr().err
    assert afile.read_text() == "x"


def test_the_command_writes_its_files(tmp_path, capsys):
    out = tmp_path / "amb"
    assert main(["--scenario", "finger-bend", "--seeds", "0", "--samples", "20",
                 "--out", str(out)]) == 0  # fmt: skip
    data = json.loads((out / "ambiguity.json").read_text())
    (run,) = data["runs"]
    assert run["scenario"] == "finger-bend" and len(run["frames"]) > 0
    first = run["frames"][0]
    assert all(1 <= c <= 20 for c in first["consistent"])
    assert len(first["tracker"]) == 5
    (summary,) = data["summary"]
    assert summary["frames"] > 0 and len(summary["medoid"]) == 5
    rows = (out / "ambiguity.csv").read_text().splitlines()
    assert len(rows) == 1 + 5 * len(run["frames"])
    assert (out / "ambiguity.png").stat().st_size > 0
    assert "medoid / uniform / stage 1" in capsys.readouterr().out
