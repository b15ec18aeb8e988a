"""Bad inputs from Python: the public functions and settings refuse them with a
ValueError that names what is wrong, instead of a NumPy error deep inside or a quiet
wrong answer (all-NaN bounds, a never-ending loop)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from artipose.chain import ChainModel
from artipose.ekf import EKFConfig, EKFProblem
from artipose.hand import HandShape, default_hand, keypoints, open_pose
from artipose.handsim import make_hand_sequence
from artipose.lift import lift_chain
from artipose.refine import run_ekf, run_setmember
from artipose.render import Window, batch_window, image_window, render_masks
from artipose.rough import RoughTracker
from artipose.setmember import ChainProblem, SetMemberConfig

MODEL = ChainModel(2)
TRUE = np.array([0.3, 0.4, 50.0, 40.0])
LOWER = TRUE - [0.1, 0.1, 5.0, 5.0]
UPPER = TRUE + [0.1, 0.1, 5.0, 5.0]


def problem() -> ChainProblem:
    return ChainProblem(MODEL, np.zeros((0, 4)), np.zeros(0), 2.0, 0.05)


def points(frames: int = 3) -> np.ndarray:
    return np.repeat(MODEL.observe_points(TRUE, MODEL.layout())[None], frames, axis=0)


def test_the_set_membership_estimator_checks_its_initial_bounds():
    for bad, message in (
        (np.r_[np.nan, LOWER[1:]], "initial lower bound of theta1 is nan"),
        (np.r_[LOWER[:2], -np.inf, LOWER[3]], "initial lower bound of r1 is -inf"),
    ):
        with pytest.raises(ValueError, match=message):
            run_setmember(problem(), bad, UPPER, points())
    with pytest.raises(ValueError, match=r"above upper bound \(r2\)"):
        run_setmember(problem(), LOWER, np.r_[UPPER[:3], 30.0], points())
    negative = np.r_[LOWER[:2], -70.0, -60.0], np.r_[UPPER[:2], -50.0, -40.0]
    with pytest.raises(ValueError, match="upper bound of the length r1 is not positive"):
        run_setmember(problem(), *negative, points())
    # a negative lower bound is only loose: the truth stays in the bounds
    track = run_setmember(problem(), np.r_[LOWER[:2], -5.0, -5.0], UPPER, points())
    assert track.contains(np.repeat(TRUE[None], 3, axis=0)).all()


@pytest.mark.parametrize(
    ("setting", "message"),
    [
        ({"criterion": "Trace"}, "criterion must be 'trace' or 'det'"),
        ({"samples": 0}, "samples must be an integer >= 2"),
        ({"samples": 2.5}, "samples must be an integer"),
        ({"max_regions": 0}, "max_regions must be an integer >= 1"),
        ({"passes": 0}, "passes must be an integer >= 1"),
        ({"min_cut": 1.0}, r"min_cut must be in \[0, 1\)"),
        ({"merge_ratio": 0.5}, "merge_ratio must be >= 1"),
        ({"cut_step": 0.0}, "cut_step must be > 0"),
        ({"cut_step": math.nan}, "cut_step must be a finite number"),
    ],
)
def test_set_membership_settings_are_checked(setting, message):
    with pytest.raises(ValueError, match=message):
        SetMemberConfig(**setting)


def test_set_membership_settings_take_numpy_numbers():
    config = SetMemberConfig(
        samples=np.int64(20), merge_ratio=np.int64(2), cut_step=np.float32(0.1)
    )
    assert config.samples == 20


def test_a_frame_span_that_no_sequence_has_is_refused_before_it_runs_for_hours():
    with pytest.raises(ValueError, match="span 20001 frames for 3 observation rows"):
        run_setmember(problem(), LOWER, UPPER, points(), frames=[0, 1, 20000])
    with pytest.raises(ValueError, match="whole frame numbers"):
        run_setmember(problem(), LOWER, UPPER, points(), frames=[0, 1.5, 3])
    with pytest.raises(ValueError, match="whole frame numbers"):
        run_setmember(problem(), LOWER, UPPER, points(), frames=["0", "1", "2"])
    sparse = run_setmember(problem(), LOWER, UPPER, points(), frames=[0, 600, 1200])
    assert sparse.frames.tolist() == [0, 600, 1200]  # sparse rows from Python run
    pts = np.zeros((4, 3, 2))
    with pytest.raises(ValueError, match="span 20001 frames for 4 rows of points"):
        lift_chain(pts, frames=[0, 1, 2, 20000])


def test_lift_chain_with_no_bone_observed_needs_a_max_length():
    with pytest.raises(ValueError, match="no bone observed .* and no max_length"):
        lift_chain(np.full((5, 4, 2), np.nan))
    root_only = np.full((5, 4, 2), np.nan)
    root_only[:, 0] = [10.0, 20.0]  # one point a frame bounds no length
    with pytest.raises(ValueError, match="no bone observed"):
        lift_chain(root_only)
    out = lift_chain(np.full((5, 4, 2), np.nan), max_length=100.0)
    assert np.all(out.lengths[:, 1] == 100.0)  # the given bound, nothing more


def test_the_ekf_checks_its_problem_settings_and_start():
    cons_plain = np.zeros((1, 4)), np.zeros(1)  # over the state without velocities
    with pytest.raises(ValueError, match=r"phi must be \(K, 6\).*LinearConstraints.embed"):
        EKFProblem(MODEL, *cons_plain, 1.7, 0.05)
    for name, value in (("observation_std", 0.0), ("observation_std", -1.0)):
        with pytest.raises(ValueError, match=f"{name} must be > 0"):
            EKFProblem(MODEL, np.zeros((0, 6)), np.zeros(0), value, 0.05)
    with pytest.raises(ValueError, match="acceleration_std must be >= 0"):
        EKFProblem(MODEL, np.zeros((0, 6)), np.zeros(0), 1.7, -0.1)
    with pytest.raises(ValueError, match="beam must be an integer >= 1"):
        EKFConfig(beam=0)
    EKFConfig(beam=np.int64(2), reject_sigma=math.inf)  # numpy integers; inf: never reject
    empty = EKFProblem(MODEL, [], [], 1.7, 0.05)  # no constraints, as a plain empty list
    assert empty.phi.shape == (0, 6) and empty.b.shape == (0,)
    ekf_problem = EKFProblem(MODEL, np.zeros((0, 6)), np.zeros(0), 1.7, 0.05)
    mean = np.r_[TRUE[:2], 0.0, 0.0, TRUE[2:]]
    std = np.r_[0.1, 0.1, 0.05, 0.05, 5.0, 5.0]
    with pytest.raises(ValueError, match=r"mean must be \(6,\) over the state with velocities"):
        run_ekf(ekf_problem, TRUE, std, points())
    with pytest.raises(ValueError, match="std of r1 is not finite"):
        run_ekf(ekf_problem, mean, np.r_[std[:4], np.nan, 5.0], points())
    track = run_ekf(ekf_problem, mean, std, points())  # the good start runs
    assert np.isfinite(track.hypotheses[-1][0].gaussian.mean).all()


def test_hand_shapes_and_pose_batches_are_checked():
    for bad in (0.0, -100.0, math.nan):
        with pytest.raises(ValueError, match="palm_length must be a finite number > 0"):
            default_hand(bad)
    hand = default_hand(60.0)
    with pytest.raises(ValueError, match="side must be 'right' or 'left'"):
        HandShape(**{**hand.__dict__, "side": "up"})
    with pytest.raises(ValueError, match="factor must be a finite number > 0"):
        hand.scaled(-2.0)
    with pytest.raises(ValueError, match="length_factors must be finite and > 0"):
        hand.with_phalanges(-1.0)
    scalar = HandShape(**{**hand.__dict__, "palm_length": np.array(80.0)})  # a 0-d array
    assert scalar.palm_length == 80.0 and isinstance(scalar.palm_length, float)
    with pytest.raises(ValueError, match="palm_length must be a finite number"):
        HandShape(**{**hand.__dict__, "palm_length": 1 + 2j})
    with pytest.raises(ValueError, match=r"length_factors must broadcast to \(5, 3\)"):
        hand.with_phalanges([1, 2, 3, 4])
    mirrored = hand.mirrored()
    mirrored.lengths[0, 0] = 1.0  # its own arrays: the original is unchanged
    assert hand.lengths[0, 0] != 1.0
    assert keypoints(hand, np.zeros((0, 25))).shape == (0, 21, 3)
    with pytest.raises(ValueError, match=r"poses must be \(25,\) or \(N, 25\)"):
        keypoints(hand, np.zeros((2, 3, 25)))


def test_the_renderer_refuses_poses_no_grid_can_hold():
    hand = default_hand(60.0)
    window = image_window(320, 240)
    pose = open_pose()
    assert render_masks(hand, np.zeros((0, 25)), window).shape == (0, 240, 320)
    with pytest.raises(ValueError, match="pose 1 has NaN or inf"):
        render_masks(hand, np.stack([pose, np.full(25, np.nan)]), window)
    with pytest.raises(ValueError, match="pose 0 has NaN or inf"):
        batch_window(hand, np.full(25, np.inf))
    with pytest.raises(ValueError, match="fingers must be 5 bools"):
        render_masks(hand, pose, window, fingers=[True] * 3)
    with pytest.raises(ValueError, match="forearm must be a length >= 0"):
        render_masks(hand, pose, window, forearm=-5.0)
    with pytest.raises(ValueError, match="width must be a whole number >= 1"):
        image_window(320.5, 240)
    with pytest.raises(ValueError, match="step must be > 0"):
        Window(0.0, 0.0, 10, 10, 0.0)


def test_the_tracker_takes_masks_of_any_dtype_that_holds_0_and_1():
    mask = make_hand_sequence("finger-bend", 0, frames=1).masks[0]
    results = [RoughTracker().step(m) for m in (mask, mask.astype(float), mask * 255)]
    assert [r.status for r in results] == ["initialised"] * 3
    for r in results[1:]:
        np.testing.assert_array_equal(r.hypotheses[0].pose, results[0].hypotheses[0].pose)
    with pytest.raises(ValueError, match="a float mask must hold 0 and 1 only"):
        RoughTracker().step(mask * 0.5)
    with pytest.raises(ValueError, match=r"mask must be a 2-D \(H, W\) array"):
        RoughTracker().step(mask[None])
