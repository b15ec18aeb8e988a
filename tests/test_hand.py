"""The hand model: kinematics invariants, conventions and shape changes."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from artipose.hand import (
    ANGLE_NAMES,
    KEYPOINT_NAMES,
    POSE_SIZE,
    default_hand,
    finger_planes,
    hand_points,
    keypoints,
    open_pose,
    palm_rotation,
    pose_limits,
)


def random_poses(rng, n):
    lim = pose_limits()
    lo = np.where(np.isfinite(lim[:, 0]), lim[:, 0], -np.pi)
    hi = np.where(np.isfinite(lim[:, 1]), lim[:, 1], np.pi)
    poses = rng.uniform(lo, hi, size=(n, POSE_SIZE))
    poses[:, :2] = rng.uniform(50, 250, size=(n, 2))
    return poses


def test_names_and_sizes():
    assert len(ANGLE_NAMES) == 20 and len(set(ANGLE_NAMES)) == 20
    assert len(KEYPOINT_NAMES) == 21
    assert KEYPOINT_NAMES[0] == "wrist" and KEYPOINT_NAMES[4] == "thumb_tip"
    assert KEYPOINT_NAMES[8] == "index_tip" and KEYPOINT_NAMES[20] == "pinky_tip"


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_bone_lengths_do_not_depend_on_pose(seed):
    rng = np.random.default_rng(seed)
    shape = default_hand(70.0).with_phalanges(rng.uniform(0.85, 1.15, (5, 3)))
    pts = hand_points(shape, random_poses(rng, 8))
    bones = np.linalg.norm(np.diff(pts, axis=2), axis=-1)  # (N, 5, 3)
    np.testing.assert_allclose(bones, np.broadcast_to(shape.lengths, bones.shape), rtol=1e-12)
    # the finger bases are rigid with the palm: their distances to the wrist are fixed
    wrist = np.zeros((8, 1, 3))
    wrist[:, 0, :2] = 0
    kp = keypoints(shape, random_poses(np.random.default_rng(seed + 1), 8))
    d = np.linalg.norm(kp[:, [1, 5, 9, 13, 17]] - kp[:, [0]], axis=-1)
    np.testing.assert_allclose(d, np.broadcast_to(np.linalg.norm(shape.bases, axis=1), d.shape))


def test_rotations_are_proper():
    rng = np.random.default_rng(0)
    rot = palm_rotation(rng.uniform(-np.pi, np.pi, (50, 3)))
    np.testing.assert_allclose(
        rot @ np.swapaxes(rot, 1, 2), np.broadcast_to(np.eye(3), rot.shape), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(rot), 1.0)


def test_open_pose_conventions():
    shape = default_hand(60.0)
    pose = open_pose((160.0, 200.0))
    kp = keypoints(shape, pose)
    np.testing.assert_allclose(kp[0, :2], (160.0, 200.0))
    # fingers up (image v decreases toward the tips), thumb on the image right (right hand)
    for tip, mcp in ((8, 5), (12, 9), (16, 13), (20, 17)):
        assert kp[tip, 1] < kp[mcp, 1] - 0.8 * 60
    assert kp[4, 0] > kp[8, 0] > kp[20, 0]
    # middle MCP at one palm length above the wrist
    np.testing.assert_allclose(np.linalg.norm(kp[9, :2] - kp[0, :2]), 60.0)
    lim = pose_limits()
    assert np.all((pose >= lim[:, 0]) & (pose <= lim[:, 1]))


def test_flexion_turns_fingers_toward_the_camera_and_across_the_palm():
    shape = default_hand(60.0)
    pose = open_pose()
    bent = pose.copy()
    bent[5 + 4 :] = np.tile(np.deg2rad([90.0, 0.0, 90.0, 60.0]), 4)
    kp0, kp1 = keypoints(shape, pose), keypoints(shape, bent)
    # palm facing the camera: the palmar side is -z, a flexed finger's PIP comes forward
    assert kp1[6, 2] < kp0[6, 2] - 0.3 * 60
    # fully flexed fingertips fall back inside the palm's image height
    for tip in (8, 12, 16, 20):
        assert kp0[0, 1] > kp1[tip, 1] > kp0[9, 1] - 0.2 * 60


def test_left_hand_is_the_mirror_image():
    rng = np.random.default_rng(3)
    right = default_hand(60.0, "right")
    left = default_hand(60.0, "left")
    for pose in random_poses(rng, 5):
        pose[2:5] = 0.0  # mirror about the image's vertical through the wrist
        kr, kl = keypoints(right, pose), keypoints(left, pose)
        np.testing.assert_allclose(kl[:, 0], 2 * pose[0] - kr[:, 0], atol=1e-9)
        np.testing.assert_allclose(kl[:, 1:], kr[:, 1:], atol=1e-9)


def test_scaling_scales_about_the_wrist():
    shape = default_hand(50.0)
    pose = random_poses(np.random.default_rng(1), 1)[0]
    k1 = keypoints(shape, pose)
    k2 = keypoints(shape.scaled(1.3), pose)
    w = np.r_[pose[:2], 0.0]
    np.testing.assert_allclose(k2 - w, 1.3 * (k1 - w), atol=1e-9)


def test_bad_pose_size():
    with pytest.raises(ValueError, match="25"):
        keypoints(default_hand(), np.zeros(24))
    with pytest.raises(ValueError, match="side"):
        default_hand(50.0, "both")  # type: ignore[arg-type]


def test_finger_chain_matches_hand_points():
    from artipose.hand import finger_chain

    rng = np.random.default_rng(11)
    for side in ("right", "left"):
        shape = default_hand(40.0, side).with_phalanges(rng.uniform(0.9, 1.1, (5, 3)))
        poses = random_poses(rng, 7)
        pts = hand_points(shape, poses)
        rot = palm_rotation(poses[:, 2:5])
        for f in range(5):
            got = finger_chain(shape, rot, poses[:, :2], f, poses[:, 5 + 4 * f : 9 + 4 * f])
            np.testing.assert_allclose(got, pts[:, f], atol=1e-9)


@pytest.mark.parametrize("side", ["right", "left"])
def test_finger_planes_rebuild_every_finger_as_a_planar_chain(side):
    """Joints from the plane rotations and the cumulative flexion angles equal the model's
    joints (hand_points), and each plane rotation is a proper rotation."""
    rng = np.random.default_rng(3)
    shape = default_hand(70.0, side=side)
    lim = pose_limits()
    poses = np.column_stack(
        [
            rng.uniform(100, 200, (6, 2)),
            rng.uniform(-1, 1, (6, 3)),
            rng.uniform(lim[5:, 0], lim[5:, 1], (6, 20)),
        ]
    )
    planes = finger_planes(shape, poses)
    pts = hand_points(shape, poses)
    for n in range(6):
        for f in range(5):
            R = planes[n, f]
            assert np.allclose(R.T @ R, np.eye(3), atol=1e-12)
            assert np.linalg.det(R) == pytest.approx(1.0)
            a = poses[n, 5 + 4 * f : 9 + 4 * f]
            ts = np.cumsum([a[0], a[2], a[3]])
            steps = shape.lengths[f][:, None] * (
                np.cos(ts)[:, None] * R[:, 0] + np.sin(ts)[:, None] * R[:, 1]
            )
            rebuilt = pts[n, f, 0] + np.concatenate([[np.zeros(3)], np.cumsum(steps, axis=0)])
            assert np.allclose(rebuilt, pts[n, f], atol=1e-9)
