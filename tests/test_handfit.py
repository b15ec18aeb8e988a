"""The point estimate of the fingers' angles (artipose.handfit): its model against the hand
model, its Jacobian against finite differences, recovery of known angles from exact
observations, and a better answer than stage 1's shared angle under bounded noise."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from artipose.hand import default_hand, hand_points, pose_limits
from artipose.handfit import (
    PARAMETERS,
    FitConfig,
    FitProblem,
    chain_joints,
    fit_cost,
    fit_fingers,
    fit_residuals,
    smooth_angles,
)
from artipose.handrefine import FingerObservation, fit_problem
from artipose.handsim import make_hand_sequence

PALM = 60.0


def _observed(shape, pose, joint: int = 3) -> FitProblem:
    """The fit problem of every finger of ``pose`` with stage 1 at ``pose`` (placeholder
    observations: tests fill in ``end`` and the line)."""
    obs = [FingerObservation(np.zeros((4, 2)), (), joint)] * 5
    return fit_problem(shape, pose, obs)[0]


def _poses(n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 25) random hand poses: the palm turned up to ±40° out of the image plane, the
    finger angles anywhere in their ranges with the DIP near 2/3 of the PIP."""
    lim = pose_limits()
    poses = np.zeros((n, 25))
    poses[:, :2] = (160.0, 200.0)
    poses[:, 2] = rng.uniform(-0.4, 0.4, n)
    poses[:, 3:5] = rng.uniform(-0.7, 0.7, (n, 2))
    poses[:, 5:] = rng.uniform(lim[5:, 0], lim[5:, 1], (n, 20))
    for f in range(1, 5):
        pip = poses[:, 5 + 4 * f + 2]
        poses[:, 5 + 4 * f + 3] = np.clip(
            2 / 3 * pip + rng.uniform(-0.1, 0.1, n), lim[8 + 4 * f, 0], lim[8 + 4 * f, 1]
        )
    return poses


def _with_truth(problem: FitProblem, joints: np.ndarray, noise=None) -> FitProblem:
    """``problem`` observing the tip ``joints[:, 3]`` and the distal link's line from the
    joints (R, 4, 2); ``noise(shape)`` (optional) is added to the tip and both ends of the
    link before the line is drawn through them."""
    tip, dip = joints[:, 3].copy(), joints[:, 2].copy()
    if noise is not None:
        tip_line = tip + noise(tip.shape)
        dip = dip + noise(dip.shape)
        tip = tip + noise(tip.shape)
    else:
        tip_line = tip
    d = tip_line - dip
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    normal = np.stack([-d[:, 1], d[:, 0]], axis=1)
    offset = -np.einsum("na,na->n", normal, dip)
    return replace(
        problem,
        joint=np.full(len(tip), 3),
        end=tip,
        normal=normal,
        offset=offset,
        has_line=np.ones(len(tip), bool),
    )


def test_chain_is_the_hand_models_finger():
    """At stage 1's own angles and no base shift the fit's chain is the hand model's finger
    (every finger, thumb included, both hands)."""
    rng = np.random.default_rng(1)
    for side in ("right", "left"):
        shape = default_hand(PALM, side)
        for pose in _poses(6, rng):
            p = _observed(shape, pose)
            x = np.concatenate([p.prior, np.zeros((len(p), 2))], axis=1)
            J, _ = chain_joints(x, p.base, p.frame, p.lengths)
            assert np.allclose(J, hand_points(shape, pose)[:, :, :2], atol=1e-9)


@pytest.mark.parametrize("joint", [1, 2, 3])
def test_jacobian_matches_finite_differences(joint):
    """The analytic Jacobian of the residuals (and of the joints) against central finite
    differences, at random parameters, with and without an axis line."""
    rng = np.random.default_rng(joint)
    shape = default_hand(PALM)
    config = FitConfig()
    for pose in _poses(4, rng):
        p = _observed(shape, pose, joint)
        n = len(p)
        normal = rng.normal(size=(n, 2))
        normal /= np.linalg.norm(normal, axis=1, keepdims=True)
        p = replace(
            p,
            end=p.base + rng.uniform(-40, 40, (n, 2)),
            normal=normal,
            offset=rng.uniform(-300, 300, n),
            has_line=rng.random(n) < 0.7,
        )
        x = np.concatenate([p.prior, rng.uniform(-3, 3, (n, 2))], axis=1)
        x[:, :4] += rng.uniform(-0.3, 0.3, (n, 4))
        res, jac = fit_residuals(x, p, config)
        _, dJ = chain_joints(x, p.base, p.frame, p.lengths)
        h = 1e-6
        for k in range(PARAMETERS):
            e = np.zeros(PARAMETERS)
            e[k] = h
            rp, _ = fit_residuals(x + e, p, config)
            rm, _ = fit_residuals(x - e, p, config)
            assert np.allclose(jac[:, :, k], (rp - rm) / (2 * h), atol=1e-5, rtol=1e-5)
            Jp, _ = chain_joints(x + e, p.base, p.frame, p.lengths)
            Jm, _ = chain_joints(x - e, p.base, p.frame, p.lengths)
            assert np.allclose(dJ[..., k], (Jp - Jm) / (2 * h), atol=1e-5)


@pytest.mark.parametrize("seed", [2, 20, 21])
def test_exact_observations_recover_the_angles(seed):
    """A finger seen obliquely, with its exact tip and distal axis line, its true plane,
    base and lengths, and the DIP exactly at 2/3 of the PIP: from a stage 1 that is off
    by up to 0.25 rad in every flexion, the fit returns the true flexions."""
    rng = np.random.default_rng(seed)
    shape = default_hand(PALM)
    config = FitConfig(prior_scale=50.0, abduction_scale=1e-6, base_scale=1e-8)
    config = replace(config, length_scale=0.0, robust=np.inf, iterations=200)
    poses = _poses(40, rng)
    poses[:, 3] = rng.uniform(0.4, 0.7, len(poses)) * rng.choice([-1, 1], len(poses))
    poses[:, 4] = rng.uniform(0.4, 0.7, len(poses)) * rng.choice([-1, 1], len(poses))
    flex = np.array([0, 2, 3])
    errors = []
    for pose in poses:
        true = pose.copy()
        for f in range(1, 5):  # a bent finger, well inside the ranges
            i = 5 + 4 * f
            true[i] = rng.uniform(0.2, 1.2)
            true[i + 2] = rng.uniform(0.3, 1.3)
            true[i + 3] = 2 / 3 * true[i + 2]
        stage1 = true.copy()
        for f in range(1, 5):
            stage1[5 + 4 * f + flex] += rng.uniform(-0.25, 0.25, 3)
        p = _observed(shape, stage1)
        exact = _observed(shape, true)
        p = _with_truth(replace(p, base=exact.base), hand_points(shape, true)[:, :, :2])
        x = fit_fingers(p, config)
        assert np.allclose(x[:, 3], exact.prior[:, 3])  # the abduction was held
        errors.append(np.abs(x[1:, :3] - exact.prior[1:, :3]))
    errors = np.concatenate(errors)
    assert np.median(errors) < 1e-3
    assert np.mean(errors < 0.01) > 0.9  # a few are near an edge-on view of their plane


def _shared_angle(shape, pose, tips, finger_rows) -> np.ndarray:
    """Stage 1's kind of answer: all three flexions of each finger at one angle, on a
    grid of 5°, the one whose tip is nearest the observed tip (R, 3)."""
    grid = np.deg2rad(np.arange(-10.0, 100.0, 5.0))
    out = np.empty((len(finger_rows), 3))
    for r, f in enumerate(finger_rows):
        cand = np.tile(pose, (len(grid), 1))
        cand[:, 5 + 4 * f + np.array([0, 2, 3])] = grid[:, None]
        d = np.linalg.norm(hand_points(shape, cand)[:, f, 3, :2] - tips[r], axis=1)
        out[r] = grid[np.argmin(d)]
    return out


@pytest.mark.parametrize("seed", [3, 30, 31, 32])
def test_bounded_noise_fit_beats_the_shared_angle(seed):
    """With the tip and both ends of the distal link observed with bounded noise (±0.03
    palm lengths) and a stage 1 that puts all three flexions of a finger at one angle on a
    5° grid (the best one for the noisy tip), the fit's mean flexion error is lower than
    stage 1's on fingers 2-5, and no fit raises its cost above stage 1's (within the joint
    ranges)."""
    rng = np.random.default_rng(seed)
    shape = default_hand(PALM)
    config = FitConfig()
    e_fit, e_shared = [], []
    for pose in _poses(60, rng):
        fingers = np.arange(1, 5)
        joints = hand_points(shape, pose)[:, :, :2]

        def noise(s):
            return rng.uniform(-0.03 * PALM, 0.03 * PALM, s)

        truth = _observed(shape, pose)
        obs = _with_truth(truth, joints, noise)
        stage1 = pose.copy()
        shared = _shared_angle(shape, pose, obs.end[fingers], fingers)
        for r, f in enumerate(fingers):
            stage1[5 + 4 * f + np.array([0, 2, 3])] = shared[r]
        p = _observed(shape, stage1)
        p = replace(
            p,
            joint=obs.joint,
            end=obs.end,
            normal=obs.normal,
            offset=obs.offset,
            has_line=obs.has_line,
        )
        x = fit_fingers(p, config)
        start = np.concatenate([np.clip(p.prior, p.lower, p.upper), np.zeros((len(p), 2))], 1)
        assert np.all(fit_cost(x, p, config) <= fit_cost(start, p, config) + 1e-12)
        assert np.all((x[:, :4] >= p.lower - 1e-12) & (x[:, :4] <= p.upper + 1e-12))
        e_fit.append(np.abs(x[fingers, :3] - truth.prior[fingers, :3]))
        e_shared.append(np.abs(p.prior[fingers, :3] - truth.prior[fingers, :3]))
    fit, shared = np.mean(e_fit), np.mean(e_shared)
    assert fit < 0.85 * shared, (np.degrees(fit), np.degrees(shared))


def test_smooth_angles_keeps_gaps_and_straight_lines():
    """The smoother leaves NaN rows alone and never mixes across them, keeps a constant
    and (inside a run) a linear series, and with weight 0 changes nothing."""
    t = np.arange(10.0)
    a = np.stack([np.full(10, 0.3), 0.1 * t], axis=1)
    a[4] = np.nan
    s = smooth_angles(a, 0.5)
    assert np.isnan(s[4]).all()
    assert np.allclose(s[[0, 1, 2, 3, 5, 6, 7, 8, 9], 0], 0.3)
    assert np.allclose(s[[1, 2, 6, 7, 8], 1], 0.1 * t[[1, 2, 6, 7, 8]])
    # the ends of a run see only their own side: frame 3's neighbours are 2 and itself
    assert np.isclose(s[3, 1], (0.5 * 0.2 + 0.3 + 0.5 * 0.3) / 2.0)
    assert np.array_equal(smooth_angles(a, 0.0), a, equal_nan=True)


def test_fit_on_a_rendered_sequence_is_closer_than_stage_one():
    """On silhouettes of the random scenario, with stage 1's palm and the default hand
    (not the true one) and all flexions of a finger at one shared angle near the truth,
    the fitted flexions of the observed fingers 2-5 are closer to the truth on average."""
    from artipose.handrefine import HandRefineConfig, finger_observations
    from artipose.rough import FrameResult
    from artipose.silhouette import extract_features

    seq = make_hand_sequence("random", 4, frames=12)
    shape = default_hand(seq.shape.palm_length)
    rng = np.random.default_rng(4)
    e_fit, e_s1 = [], []
    for k in range(seq.frames):
        pose = seq.poses[k]
        feat = extract_features(seq.masks[k])
        tips = hand_points(seq.shape, pose)[:, 3, :2]
        assign = []
        for tip in tips:
            d = [float(np.hypot(*(p.tip - tip))) for p in feat.protrusions]
            j = int(np.argmin(d)) if d else -1
            assign.append(j if j >= 0 and d[j] < 0.3 * shape.palm_length else -1)
        stage1 = pose.copy()
        for f in range(1, 5):
            i = 5 + 4 * f + np.array([0, 2, 3])
            stage1[i] = np.round(pose[i].mean() / 0.1) * 0.1 + rng.uniform(-0.05, 0.05)
        fr = FrameResult(k, "ok", (), 0, 0.0, "", feat)
        obs = finger_observations(shape, stage1, fr, assign, HandRefineConfig())
        p, fingers = fit_problem(shape, stage1, obs)
        x = fit_fingers(p, FitConfig())
        keep = fingers > 0
        true = pose[5 + 4 * fingers[keep, None] + np.array([0, 2, 3])]
        e_fit.append(np.abs(x[keep, :3] - true))
        e_s1.append(np.abs(p.prior[keep, :3] - true))
    assert np.mean(np.concatenate(e_fit)) < np.mean(np.concatenate(e_s1))
