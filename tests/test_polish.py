"""The pixel polish of stage 1's poses (artipose.polish) and its use in the tracker."""

from __future__ import annotations

import numpy as np
import pytest

from artipose.hand import default_hand, keypoints, open_pose, palm_rotation, pose_limits
from artipose.handsim import make_hand_sequence
from artipose.polish import PolishConfig, disagreement, polish_pose
from artipose.render import image_window, render_masks
from artipose.rough import RoughTracker, TrackConfig

SHAPE = default_hand(60.0)
LIMITS = pose_limits()


def _pose() -> np.ndarray:
    pose = open_pose((160.0, 200.0))
    pose[5:9] = [0.3, 0.2, 0.3, 0.3]  # thumb
    pose[9], pose[11], pose[12] = 0.4, 0.5, 0.33  # index
    return pose


def _brute_disagreement(pose, mask, reference, step):
    """Every grid point of the frame tested on its own: model pixels outside the
    silhouette, and silhouette pixels on the hand's side that the model misses."""
    h, w = mask.shape
    model = render_masks(SHAPE, pose, image_window(w, h, step))[0]
    rows = np.arange(0, h, step)
    cols = np.arange(0, w, step)
    sil = mask[np.ix_(rows, cols)]
    axis = palm_rotation(reference[2:5])[:2, 1]
    total = 0
    for i, v in enumerate(rows):
        for j, u in enumerate(cols):
            side = (u - reference[0]) * axis[0] + (v - reference[1]) * axis[1] >= 0
            if model[i, j] and not sil[i, j]:
                total += 1
            elif sil[i, j] and side and not model[i, j]:
                total += 1
    return total * step * step


@pytest.mark.parametrize("step", [1, 2])
def test_disagreement_counts_every_pixel_of_the_frame(step):
    truth = _pose()
    mask = render_masks(SHAPE, truth, image_window(320, 240))[0]
    mask[150:230, 150:170] = True  # an arm: below the wrist line, it does not count
    rng = np.random.default_rng(5)
    poses = np.repeat(truth[None], 3, 0)
    poses[1, :2] += (4.0, -3.0)
    poses[2, 5:] += rng.uniform(-0.3, 0.3, 20)
    got = disagreement(SHAPE, poses, mask, truth, float(step))
    want = [_brute_disagreement(p, mask, truth, step) for p in poses]
    np.testing.assert_allclose(got, want, atol=2 * step * step)  # a rim pixel in float32
    assert got[0] < got[1] and got[0] < got[2]


@pytest.mark.parametrize("seed", range(6))
def test_polish_never_worsens_the_fit_and_moves_towards_the_pose_that_made_the_image(seed):
    truth = _pose()
    mask = render_masks(SHAPE, truth, image_window(320, 240))[0]
    rng = np.random.default_rng(seed)
    start = truth.copy()
    start[:2] += rng.uniform(-3, 3, 2)
    start[2:5] += np.deg2rad(rng.uniform(-4, 4, 3))
    for f in range(1, 5):
        start[5 + 4 * f + np.array([0, 2, 3])] += np.deg2rad(rng.uniform(-8, 8))
    start[5:] = np.clip(start[5:], LIMITS[5:, 0], LIMITS[5:, 1])
    pose, before, after = polish_pose(SHAPE, start, mask)
    assert after <= before
    assert after == pytest.approx(disagreement(SHAPE, pose[None], mask, start)[0])
    assert before == pytest.approx(disagreement(SHAPE, start[None], mask, start)[0])
    assert np.all(pose[5:] >= LIMITS[5:, 0] - 1e-12) and np.all(pose[5:] <= LIMITS[5:, 1] + 1e-12)
    kp = keypoints(SHAPE, truth)[:, :2]
    err0 = np.linalg.norm(keypoints(SHAPE, start)[:, :2] - kp, axis=1).mean()
    err1 = np.linalg.norm(keypoints(SHAPE, pose)[:, :2] - kp, axis=1).mean()
    assert err1 < 0.75 * err0
    np.testing.assert_array_equal(pose[[10, 14, 18, 22]], start[[10, 14, 18, 22]])  # abductions


def test_zero_passes_leave_the_pose_and_bad_settings_fail():
    truth = _pose()
    mask = render_masks(SHAPE, truth, image_window(320, 240))[0]
    start = truth.copy()
    start[0] += 3.0
    pose, before, after = polish_pose(SHAPE, start, mask, PolishConfig(passes=0))
    np.testing.assert_array_equal(pose, start)
    assert before == after
    with pytest.raises(ValueError):
        PolishConfig(step_px=0.0)
    with pytest.raises(ValueError):
        PolishConfig(finger_reach=-1)


def test_equal_flexion_mode_keeps_fingers_two_to_five_on_their_equal_flexion():
    truth = _pose()
    truth[13] = truth[15] = truth[16] = 0.6
    mask = render_masks(SHAPE, truth, image_window(320, 240))[0]
    start = truth.copy()
    start[13] = start[15] = start[16] = 0.3
    start[9] = start[11] = start[12] = 0.4
    pose, _, _ = polish_pose(SHAPE, start, mask, PolishConfig(finger_split=False))
    for f in range(1, 5):
        b = 5 + 4 * f
        assert pose[b] == pose[b + 2] == pose[b + 3]
    assert abs(pose[13] - 0.6) < abs(start[13] - 0.6)


def test_the_output_polish_changes_what_is_reported_not_how_it_tracks():
    seq = make_hand_sequence("finger-bend", 1)
    plain = RoughTracker(TrackConfig(polish=None, search_polish=None))
    polished = RoughTracker(TrackConfig(search_polish=None))
    for mask in seq.masks[:6]:
        plain.step(mask)
        polished.step(mask)
    a, b = plain.result(), polished.result()
    assert a.best == b.best
    moved = 0
    for k, (fa, fb) in enumerate(zip(a.frames, b.frames, strict=True)):
        assert len(fa.hypotheses) == len(fb.hypotheses)
        touched = {0, a.best[k]}
        for j, (ha, hb) in enumerate(zip(fa.hypotheses, fb.hypotheses, strict=True)):
            assert ha.posterior == hb.posterior and ha.parent == hb.parent
            if j in touched:
                assert hb.scores["d_polished"] <= hb.scores["d_rough"]
                np.testing.assert_array_equal(hb.found, ha.pose)
                np.testing.assert_array_equal(hb.searched_pose, ha.pose)
                moved += int(not np.array_equal(ha.pose, hb.pose))
            else:
                np.testing.assert_array_equal(ha.pose, hb.pose)
                assert "d_polished" not in hb.scores and hb.found is None
    assert moved > 0
    # the polish is computed once: a second result() gives the same poses
    again = polished.result()
    for fb, fc in zip(b.frames, again.frames, strict=True):
        for hb, hc in zip(fb.hypotheses, fc.hypotheses, strict=True):
            np.testing.assert_array_equal(hb.pose, hc.pose)


@pytest.mark.parametrize("beam", [1, 5])
def test_the_best_hypothesis_polished_in_the_search_joins_the_beam(beam):
    """TrackConfig.search_polish: at every searched frame the beam's first hypothesis is
    the polish of the best one found, and (beam > 1, where the two differ) the found one
    follows with the same posterior; the beam keeps at most ``beam`` hypotheses, its
    posteriors sum to 1, and the output polish leaves these hypotheses as they are."""
    seq = make_hand_sequence("random", 2)
    tracker = RoughTracker(TrackConfig(beam=beam))
    twins = 0
    for k, mask in enumerate(seq.masks[:8]):
        fr = tracker.step(mask)
        hyps = fr.hypotheses
        assert 1 <= len(hyps) <= beam
        assert abs(sum(h.posterior for h in hyps) - 1.0) < 1e-9
        if fr.status != "ok":
            assert k == 0 and all(h.found is None for h in hyps)
            continue
        first = hyps[0]
        assert first.found is not None
        again, before, after = polish_pose(tracker.shape, first.found, mask)
        np.testing.assert_array_equal(first.pose, again)
        assert first.scores["d_rough"] == before and first.scores["d_polished"] == after
        assert after <= before
        assert all(h.found is None for h in hyps[1:])
        if len(hyps) > 1 and np.array_equal(hyps[1].pose, first.found):
            twins += 1
            assert hyps[1].posterior == pytest.approx(first.posterior, rel=1e-12)
            assert hyps[1].parent == first.parent
    if beam > 1:  # (with one hypothesis only the polished pose is kept: len(hyps) <= beam)
        assert twins > 0
    out = tracker.result()
    for fr_step, fr_out in zip(tracker.frames, out.frames, strict=True):
        if fr_step.status == "ok":
            np.testing.assert_array_equal(fr_out.hypotheses[0].pose, fr_step.hypotheses[0].pose)
