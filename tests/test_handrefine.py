"""The hand's stage 2 (artipose.handrefine): observations from silhouettes, and bounds that
hold the truth.

Ground truth is the simulated hand (artipose.handsim): its true joints check the
observation model on rendered, noisy silhouettes, and a stage 1 that knows the true
poses checks that the refinement keeps every finger's true state in its regions.
"""

from __future__ import annotations

import numpy as np
import pytest

from artipose.hand import default_hand, finger_planes, hand_points
from artipose.handfit import FitConfig
from artipose.handrefine import (
    HandRefineConfig,
    contains_truth,
    finger_observations,
    finger_truth,
    refine_hand,
)
from artipose.handsim import SCENARIOS, make_hand_sequence
from artipose.rough import FrameResult, Hypothesis, Track
from artipose.silhouette import extract_features


def _assignment(features, tips: np.ndarray, palm: float) -> list[int]:
    """Each finger's protrusion: the one whose end is nearest its true tip (within 0.3 P)."""
    out = []
    for tip in tips:
        d = [float(np.hypot(*(p.tip - tip))) for p in features.protrusions]
        j = int(np.argmin(d)) if d else -1
        out.append(j if j >= 0 and d[j] < 0.3 * palm else -1)
    return out


def _known_track(seq, frames: range) -> Track:
    """A stage-1 track whose chosen hypothesis is the true pose, on the default hand."""
    shape = default_hand(seq.shape.palm_length)
    results = []
    for k in frames:
        feat = extract_features(seq.masks[k])
        tips = hand_points(seq.shape, seq.poses[k])[:, 3, :2]
        hyp = Hypothesis(
            seq.poses[k],
            1.0,
            None if k == frames.start else 0,
            {},
            tuple(_assignment(feat, tips, shape.palm_length)),
        )
        results.append(FrameResult(k, "ok", (hyp,), 0, 0.0, "", feat))
    return Track(tuple(results), shape, (0,) * len(results))


@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("seed", [0, 1])
def test_open_hand_observations_hold_the_true_joints(scenario, seed):
    """At the open palm that every sequence starts with, each finger's protrusion end lies
    within the tip bound of the finger's true tip and both ends of the distal phalanx
    within the line bound of the protrusion's axis line; the base joints are exact."""
    seq = make_hand_sequence(scenario, seed, frames=1)
    config = HandRefineConfig()
    pose = seq.poses[0]
    feat = extract_features(seq.masks[0])
    joints = hand_points(seq.shape, pose)[:, :, :2]
    palm = seq.shape.palm_length
    assign = _assignment(feat, joints[:, 3], palm)
    fr = FrameResult(0, "ok", (), 0, 0.0, "", feat)
    obs = finger_observations(seq.shape, pose, fr, assign, config)
    matched = 0
    for f, o in enumerate(obs):
        base = np.array([-o.lines[0].offset, -o.lines[1].offset])
        assert np.allclose(base, joints[f, 0])
        if not o.joint:
            continue
        matched += 1
        assert o.joint == 3
        err = np.abs(o.points[3] - joints[f, 3]).max()
        assert err <= config.tip_bound * palm, (f, err / palm)
        for line in o.lines[2:]:
            n = np.asarray(line.normal)
            for j in line.joints:
                assert abs(n @ joints[f, j] + line.offset) <= line.bound, (f, j)
    assert matched >= 4  # the open hand shows at least four separate fingers


@pytest.mark.parametrize("scenario", ["finger-bend", "sudden-occlusion"])
def test_refinement_keeps_the_truth_when_stage_one_is_right(scenario):
    """With the true poses as stage 1's choice (on the default hand, as stage 1 has it),
    every finger's true state — base point, plane rotation, angles and the true, not the
    default, lengths — stays in its regions in every frame, and the final length bounds
    hold the true lengths."""
    seq = make_hand_sequence(scenario, 0, frames=14)
    track = _known_track(seq, range(seq.frames))
    ref = refine_hand(track)
    for f, ft in enumerate(ref.fingers):
        held = [contains_truth(ft, k, seq.shape, seq.poses[k], f) for k in range(seq.frames)]
        assert all(held), (f, held)
    final = ref.final_lengths()
    true = seq.shape.lengths
    assert np.all((final[..., 0] <= true) & (true <= final[..., 1]))
    # the initial interval is stage 1's default hand ± 25 %
    assert np.allclose(ref.initial_lengths[..., 0], 0.75 * track.shape.lengths)
    assert np.allclose(ref.initial_lengths[..., 1], 1.25 * track.shape.lengths)


def test_clip_pose_moves_angles_only_into_their_bounds():
    """Clipping changes a pose only in the flexion angles, each now inside its bound, and
    never moves one farther from a truth that lies within the bound."""
    seq = make_hand_sequence("finger-bend", 1, frames=6)
    track = _known_track(seq, range(seq.frames))
    ref = refine_hand(track)
    rng = np.random.default_rng(0)
    for k in range(seq.frames):
        rough = seq.poses[k] + rng.uniform(-0.6, 0.6, 25) * (np.arange(25) >= 5)
        refined = ref.clip_pose(k, rough)
        changed = np.flatnonzero(refined != rough)
        flex = {5 + 4 * f + a for f in range(5) for a in (0, 2, 3)}
        assert set(changed) <= flex
        for f, ft in enumerate(ref.fingers):
            lo, hi = ft.bounds()
            truth = finger_truth(seq.shape.lengths, seq.poses[k], f)[0]
            for j, a in enumerate((0, 2, 3)):
                i = 5 + 4 * f + a
                assert lo[k, j] - 1e-12 <= refined[i] <= hi[k, j] + 1e-12
                if lo[k, j] <= truth[j] <= hi[k, j]:
                    assert abs(refined[i] - truth[j]) <= abs(rough[i] - truth[j]) + 1e-12


def test_refined_pose_is_the_clipped_point_estimate():
    """The refined pose is stage 1's palm with the point estimate's finger angles, clipped
    to the bounds; without the fit it is stage 1's pose clipped. Without smoothing, a
    finger with no matched protrusion keeps stage 1's angles exactly."""
    seq = make_hand_sequence("sudden-occlusion", 2, frames=12)
    track = _known_track(seq, range(seq.frames))
    ref = refine_hand(track, config=HandRefineConfig(fit=FitConfig(smoothing=0.0)))
    plain = refine_hand(track, config=HandRefineConfig(fit=None))
    assert plain.angles is None and ref.angles.shape == (seq.frames, 20)
    moved = 0
    for k in range(seq.frames):
        pose = track.frames[k].hypotheses[0].pose
        est = pose.copy()
        est[5:] = ref.angles[k]
        assert np.array_equal(ref.refined_pose(k, pose), ref.clip_pose(k, est))
        assert np.array_equal(ref.refined_pose(k, pose)[:5], pose[:5])
        assert np.array_equal(plain.refined_pose(k, pose), plain.clip_pose(k, pose))
        for f, ft in enumerate(ref.fingers):
            o = ft.observations[k]
            if o is None or not o.joint:
                assert np.array_equal(ref.angles[k, 4 * f : 4 * f + 4], pose[5 + 4 * f : 9 + 4 * f])
            else:
                moved += not np.allclose(
                    ref.angles[k, 4 * f : 4 * f + 4], pose[5 + 4 * f : 9 + 4 * f]
                )
    assert moved > 0


def test_finger_truth_and_planes_agree_with_the_model():
    """finger_truth's angles and lengths rebuild the model's joints through finger_planes."""
    seq = make_hand_sequence("random", 2, frames=3)
    for k in range(3):
        pts = hand_points(seq.shape, seq.poses[k])
        R = finger_planes(seq.shape, seq.poses[k])
        for f in range(5):
            x = finger_truth(seq.shape.lengths, seq.poses[k], f)[0]
            ts = np.cumsum(x[:3])
            steps = x[3:, None] * (
                np.cos(ts)[:, None] * R[f, :, 0] + np.sin(ts)[:, None] * R[f, :, 1]
            )
            assert np.allclose(pts[f, 0] + np.cumsum(steps, axis=0), pts[f, 1:], atol=1e-9)


def test_refine_hand_needs_an_initialised_track():
    with pytest.raises(ValueError, match="never initialised"):
        refine_hand(Track((), None, ()))


@pytest.mark.parametrize("scenario", ["finger-bend", "random"])
def test_known_joints_bounds_hold_the_true_lengths(scenario):
    """With every true joint observed within ±1 px (uniform noise, the bound itself), the
    final length bounds hold each true phalanx length and stay inside the initial ones."""
    from artipose.handrefine import refine_known_joints

    seq = make_hand_sequence(scenario, 3, frames=12)
    model = default_hand(seq.shape.palm_length)
    init = np.stack([0.75 * model.lengths, 1.25 * model.lengths], axis=-1)
    rng = np.random.default_rng(5)
    final = refine_known_joints(seq.shape, seq.poses, init, 1.0, rng)
    true = seq.shape.lengths
    assert np.all(final[..., 0] <= true + 1e-9) and np.all(true <= final[..., 1] + 1e-9)
    assert np.all(final[..., 0] >= init[..., 0] - 1e-9)
    assert np.all(final[..., 1] <= init[..., 1] + 1e-9)
    # and they learn: a proximal phalanx of fingers 2-5 whose image, between two joints
    # each seen within ±1 px, is longer than the initial lower bound plus 2√2 px in some
    # frame (an orthographic image is never longer than the bone) must have that lower
    # bound raised
    pts = hand_points(seq.shape, seq.poses)[..., :2]  # (T, 5, 4, 2) true image joints
    longest = np.linalg.norm(np.diff(pts, axis=2), axis=-1).max(axis=0)  # (5, 3) px
    implied = longest - 2 * np.sqrt(2) * 1.0
    proximal = np.zeros((5, 3), bool)
    proximal[1:, 0] = True
    must = proximal & (implied > init[..., 0] + 1.0)
    assert must.sum() >= 2  # the check has something to check
    assert np.all(final[..., 0][must] > init[..., 0][must] + 0.5)
    assert (final[..., 1] - final[..., 0]).sum() < (init[..., 1] - init[..., 0]).sum()


def test_known_joints_needs_a_positive_noise_and_real_joints():
    from artipose.handrefine import refine_known_joints

    seq = make_hand_sequence("finger-bend", 0, frames=2)
    init = np.stack([0.75 * seq.shape.lengths, 1.25 * seq.shape.lengths], axis=-1)
    with pytest.raises(ValueError, match="noise"):
        refine_known_joints(seq.shape, seq.poses, init, 0.0, np.random.default_rng(0))
    with pytest.raises(ValueError, match="joints must be among"):
        refine_known_joints(seq.shape, seq.poses, init, 1.0, np.random.default_rng(0), (0, 4))


def test_an_observation_no_region_fits_is_rejected_and_counted(monkeypatch):
    """A protrusion end moved five palm lengths away at one frame: no region of that
    finger fits it, so the frame's observations are left out (rule 3), counted in
    ``FingerTrack.rejected``, and the truth stays in the regions; the other fingers and
    frames are not rejected."""
    from dataclasses import replace as dc_replace

    from artipose import handrefine

    seq = make_hand_sequence("finger-bend", 0, frames=8)
    track = _known_track(seq, range(seq.frames))
    original = handrefine.finger_observations
    calls = []

    def moved(shape, pose, frame, assignment, config):
        obs = original(shape, pose, frame, assignment, config)
        calls.append(frame.index)
        if frame.index == 5 and obs[1].joint:
            pts = obs[1].points.copy()
            pts[obs[1].joint] += 5.0 * shape.palm_length
            obs[1] = dc_replace(obs[1], points=pts, lines=obs[1].lines[:2])
        return obs

    monkeypatch.setattr(handrefine, "finger_observations", moved)
    ref = refine_hand(track)
    assert 5 in calls and track.frames[5].hypotheses[0].assignment[1] >= 0
    rejected = np.array([ft.rejected for ft in ref.fingers])
    assert rejected[1, 5] and rejected.sum() == 1
    for k in range(seq.frames):
        assert contains_truth(ref.fingers[1], k, seq.shape, seq.poses[k], 1)
