"""Lifting 2-D keypoints to 3-D chains (artipose.lift, artipose.skeletons, `artipose lift`).

Ground truth is a simulated 3-D chain: planar chains of known lengths built with
artipose.chain (a kinematics lift does not use), turning in space with bounded joint and
orientation changes, projected orthographically with bounded noise. A sound lifting keeps
the true lengths inside the bounds, the true angles inside each frame's bounds and the
true depth-sign pattern among each frame's hypotheses; a constraint that excludes a depth
flip must prune it, and nothing else may. The whole-skeleton runs use the project's hand
model (artipose.hand) and limbs on a rigid torso, written as MediaPipe and COCO JSON.
"""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from artipose import hand, sim
from artipose.chain import ChainModel
from artipose.cli import main
from artipose.constraints import parse_rules
from artipose.geometry import (
    matrix_from_rotation_vector,
    quaternion_from_rotation_vector,
    quaternion_multiply,
)
from artipose.keypoints import Keypoints, read_keypoints
from artipose.lift import LiftConfig, depth_patterns, lift, lift_chain
from artipose.skeletons import (
    FINGER_TABLES,
    SKELETONS,
    finger_rules,
    get_skeleton,
    load_constraints,
)

SEEDS = st.integers(0, 2**32 - 1)


def patterns_of(X: np.ndarray) -> list[str]:
    """True depth-sign pattern per frame of joints X (T, n+1, 3): '+' end farther."""
    dz = np.diff(X[..., 2], axis=1)
    return ["".join("+" if v > 0 else "-" for v in row) for row in dz]


def mirror(p: str) -> str:
    return p.translate(str.maketrans("+-", "-+"))


def chain_sequence(seed: int, n: int, frames: int, bound: float):
    """A planar n-link chain in space: lengths, rules that hold, motion, noisy image points.

    Returns ``points (T, n+1, 2), X (T, n+1, 3), theta (T, n), lengths (n,), rules``.
    """
    rng = np.random.default_rng(seed)
    model = ChainModel(n, "3d", "free")
    lay = model.layout(False)
    lengths = rng.uniform(30.0, 90.0, n)
    # each joint flexes one way, the other way or both (the flexion sign is relative to the
    # plane's orientation: lift must try both readings)
    ranges = [((0.0, 1.5), (-1.5, 0.0), (-1.5, 1.5))[rng.integers(3)] for _ in range(n - 1)]
    angle_rules = [f"{lo} <= theta{i + 2} <= {hi}" for i, (lo, hi) in enumerate(ranges)]
    theta = np.zeros((frames, n))
    if n > 1:
        ca = parse_rules(angle_rules, [f"theta{i}" for i in range(2, n + 1)])
        start = [rng.uniform(lo + 0.2, hi - 0.2) for lo, hi in ranges]
        theta[:, 1:] = sim.smooth_motion(start, frames, ca.phi, ca.b, max_step=0.08, rng=rng)
    ratio_rules = []
    for i in range(1, n):  # ratio rules around the true ratios, with random slack
        q = lengths[i] / lengths[i - 1]
        lo, hi = q * rng.uniform(0.7, 0.95), q * rng.uniform(1.05, 1.3)
        ratio_rules.append(f"{lo:.6f}*r{i} <= r{i + 1} <= {hi:.6f}*r{i}")
    q = quaternion_from_rotation_vector(rng.uniform(-np.pi, np.pi, 3))
    X = np.empty((frames, n + 1, 3))
    x = np.zeros(lay.size)
    x[lay.r] = lengths
    root = rng.uniform(100.0, 300.0, 2)
    for t in range(frames):
        x[lay.t] = root
        x[lay.theta] = theta[t]
        X[t] = model.joint_positions(x, lay, q)
        q = quaternion_multiply(q, quaternion_from_rotation_vector(rng.uniform(-0.06, 0.06, 3)))
        root = root + rng.uniform(-2.0, 2.0, 2)
    points = X[..., :2] + rng.uniform(-0.999 * bound, 0.999 * bound, (frames, n + 1, 2))
    return points, X, theta, lengths, angle_rules + ratio_rules


def assert_sound(res, X, theta, lengths, observed=None):
    assert res.contains_lengths(lengths), (res.lengths, lengths)
    inside = res.contains_angles(theta[:, 1:])
    assert inside.all(), f"angles lost in frames {np.flatnonzero(~inside).tolist()}"
    truth = patterns_of(X)
    for t, (p, hyps) in enumerate(zip(truth, res.hypotheses, strict=True)):
        assert p in hyps, (t, p, hyps)
        assert set(map(mirror, hyps)) == set(hyps)  # orthographic: mirrors come in pairs
    if observed is not None:
        np.testing.assert_array_equal(res.observed, observed)
    # the running bounds only tighten, and end at the final bounds
    run = res.running
    assert np.all(np.diff(run[..., 0], axis=0) >= -1e-9)
    assert np.all(np.diff(run[..., 1], axis=0) <= 1e-9)
    np.testing.assert_allclose(run[-1], res.lengths)


# ------------------------------------------------------------------------------ soundness


@settings(max_examples=12, deadline=None)
@given(seed=SEEDS, n=st.integers(1, 3), bound=st.sampled_from([0.5, 2.0]))
def test_bounds_contain_the_truth(seed, n, bound):
    points, X, theta, lengths, rules = chain_sequence(seed, n, 20, bound)
    config = LiftConfig(observation_bound=bound, max_boxes=600)
    res = lift_chain(points, rules, config=config, max_length=3 * lengths.max())
    assert_sound(res, X, theta, lengths)
    # the lower bounds come from the images: at least the longest projection, less the noise
    longest = np.max(np.linalg.norm(np.diff(points, axis=1), axis=-1), axis=0)
    assert np.all(res.lengths[:, 0] >= longest - 2 * math.sqrt(2) * bound - 1e-9)


@settings(max_examples=6, deadline=None)
@given(seed=SEEDS, n=st.integers(2, 3))
def test_missing_points_and_frames(seed, n):
    """NaN points are unobserved, frame gaps are output as unobserved frames; with a motion
    bound the gaps get bounds from their neighbours that still hold the truth."""
    rng = np.random.default_rng(seed)
    points, X, theta, lengths, rules = chain_sequence(seed, n, 24, 1.0)
    points[rng.random(points.shape[:2]) < 0.15] = np.nan
    keep = np.ones(24, dtype=bool)
    keep[[5, 6, 7, 15]] = False
    frames = np.flatnonzero(keep)
    base = dict(max_boxes=500, observation_bound=1.0)
    res = lift_chain(
        points[frames], rules, frames=frames, config=LiftConfig(**base), max_length=250.0
    )
    np.testing.assert_array_equal(res.frames, np.arange(24))
    seen = keep & np.any(np.all(np.isfinite(np.diff(points, axis=1)), axis=-1), axis=1)
    assert_sound(res, X, theta, lengths, observed=seen)
    for t in np.flatnonzero(~keep):  # no observation: every pattern
        assert len(res.hypotheses[t]) == 2**n
    moving = lift_chain(
        points[frames],
        rules,
        frames=frames,
        config=LiftConfig(**base, angle_change=0.081),  # smooth_motion's step is <= 0.08
        max_length=250.0,
    )
    assert_sound(moving, X, theta, lengths)
    width = moving.angles[..., 1] - moving.angles[..., 0]
    assert np.all(width <= res.angles[..., 1] - res.angles[..., 0] + 1e-9)
    # every frame is at most 2 delta |t - t'| wider than any other frame t'
    gap = np.abs(np.arange(24)[:, None] - np.arange(24)[None, :])
    limit = width[None, :, :] + 2 * 0.081 * gap[:, :, None]
    assert np.all(width[:, None, :] <= limit + 1e-9)


def test_outlier_frame_is_skipped(tmp_path):
    points, X, theta, lengths, rules = chain_sequence(11, 2, 16, 1.0)
    bad = points.copy()
    bad[8, 2] += [400.0, -300.0]  # far beyond any length: no box is consistent with it
    res = lift_chain(bad, rules, config=LiftConfig(observation_bound=1.0), max_length=200.0)
    assert res.outliers.tolist() == [t == 8 for t in range(16)]
    assert len(res.hypotheses[8]) == 4
    keep = np.arange(16) != 8
    assert res.contains_lengths(lengths)
    assert res.contains_angles(theta[:, 1:])[keep].all()


def test_a_frame_that_fits_each_box_alone_but_not_with_the_others_is_an_outlier(monkeypatch):
    """Seed 6 with points off by up to 6 px and a 0.5 px bound: at some frame every box
    passes the frame's own test, yet the bisection against all frames so far keeps no
    box. That frame is an outlier; the boxes before it are kept."""
    from artipose import lift as lift_module

    points, X, theta, lengths, rules = chain_sequence(6, 3, 30, 6.0)
    config = LiftConfig(observation_bound=0.5, max_boxes=300)
    emptied = []
    refine = lift_module._refine

    def spy(*args, **kwargs):
        lo, hi = refine(*args, **kwargs)
        emptied.append(lo.shape[0] == 0)
        return lo, hi

    monkeypatch.setattr(lift_module, "_refine", spy)
    res = lift_chain(points, rules, config=config, max_length=3 * lengths.max())
    assert any(emptied)  # the case this test is for happened
    assert res.outliers.sum() >= sum(emptied) and res.boxes > 0


@settings(max_examples=6, deadline=None)
@given(seed=SEEDS)
def test_an_observation_bound_far_too_small_leaves_outliers_not_an_empty_set(seed):
    """Points off by up to 6 px read with a 0.5 px bound: some frames fit every box alone
    but no part of any box together with the frames before (the bisection then keeps
    nothing). Such a frame is an outlier like one that fits no box; the boxes kept are
    never empty and only tighten."""
    points, X, theta, lengths, rules = chain_sequence(seed, 3, 30, 6.0)
    config = LiftConfig(observation_bound=0.5, max_boxes=300)
    res = lift_chain(points, rules, config=config, max_length=3 * lengths.max())
    assert res.boxes > 0
    assert np.all(res.lengths[:, 0] <= res.lengths[:, 1])
    run = res.running
    assert np.all(np.diff(run[..., 0], axis=0) >= -1e-9)
    assert np.all(np.diff(run[..., 1], axis=0) <= 1e-9)
    for t in np.flatnonzero(res.outliers):
        assert len(res.hypotheses[t]) == 2**3  # an outlier is reported as unobserved


# ------------------------------------------------------------------------------ depth flips


def tilting_arm(seed: int, frames: int = 30, bound: float = 0.5):
    """Two nearly collinear bones seen flat for five frames, then tilting into depth."""
    rng = np.random.default_rng(seed)
    model = ChainModel(2, "3d", "free")
    lay = model.layout(False)
    lengths = np.array([rng.uniform(50.0, 80.0), 0.0])
    lengths[1] = lengths[0] * rng.uniform(0.6, 0.9)
    tilt = np.clip((np.arange(frames) - 5) * 0.06, 0.0, 1.1)
    turn = rng.uniform(-np.pi, np.pi)  # the chain's direction in the image
    x = np.zeros(lay.size)
    x[lay.r] = lengths
    X = np.empty((frames, 3, 3))
    theta = np.zeros((frames, 2))
    theta[:, 1] = rng.uniform(0.2, 0.3) + 0.05 * np.sin(np.arange(frames) * 0.3)
    for t in range(frames):
        x[lay.t] = [200.0, 150.0]
        x[lay.theta] = theta[t]
        # tilt about the image axis perpendicular to the chain's image direction
        axis = np.array([-math.sin(turn), math.cos(turn), 0.0])
        rot = matrix_from_rotation_vector(axis * tilt[t]) @ matrix_from_rotation_vector(
            [0.0, 0.0, turn]
        )
        X[t] = (model.joint_positions(x, lay) - [200.0, 150.0, 0.0]) @ rot.T + [200, 150, 0]
    points = X[..., :2] + rng.uniform(-0.999 * bound, 0.999 * bound, (frames, 3, 2))
    return points, X, theta, lengths, tilt


@settings(max_examples=6, deadline=None)
@given(seed=SEEDS)
def test_a_constraint_that_excludes_a_flip_prunes_it(seed):
    """Bone 2 flipped in depth bends the arm by about the sum of the two tilts: allowed by
    ``theta2 <= pi``, excluded by ``theta2 <= 0.8`` once the tilt is large (cos of the
    flipped angle is cos²(theta2) cos(2 tilt) <= 0.92 cos(1.5) < cos(0.8) from tilt 0.75)."""
    bound = 0.5
    points, X, theta, lengths, tilt = tilting_arm(seed, bound=bound)
    truth = patterns_of(X)
    ratio = ["0.5*r1 <= r2 <= r1"]
    config = LiftConfig(observation_bound=bound, max_boxes=800)
    loose = lift_chain(points, ["0 <= theta2 <= pi", *ratio], config=config, max_length=250.0)
    tight = lift_chain(points, ["0 <= theta2 <= 0.8", *ratio], config=config, max_length=250.0)
    for res in (loose, tight):
        assert_sound(res, X, theta, lengths)
    for t, p in enumerate(truth):
        flipped = {p[0] + mirror(p[1]), mirror(p[0]) + p[1]}
        assert flipped <= set(loose.hypotheses[t])  # consistent without the rule: kept
        if tilt[t] >= 0.75:
            assert not flipped & set(tight.hypotheses[t]), (t, tight.hypotheses[t])
            assert set(tight.hypotheses[t]) == {p, mirror(p)}


def test_depth_patterns():
    for n in (1, 2, 3):
        pats = depth_patterns(n)
        assert pats.shape == (2 ** (n - 1), n) and np.all(pats[:, 0] == 1)
        every = {tuple(s) for s in pats} | {tuple(-s) for s in pats}
        assert len(every) == 2**n


# ------------------------------------------------------------------------------ constraints


def test_finger_rules_hold_for_the_hand_model():
    """The packaged rules admit the project's default hand: its phalanx lengths and every
    flexion within its joint limits (artipose.hand), the DIP following the PIP."""
    rules = finger_rules()
    assert tuple(rules) == FINGER_TABLES
    shape = hand.default_hand(100.0)
    limits = np.rad2deg(hand.pose_limits()[5:].reshape(5, 4, 2))
    names = ["theta1", "theta2", "theta3", "r1", "r2", "r3"]
    rng = np.random.default_rng(0)
    for f, finger in enumerate(FINGER_TABLES):
        cons = parse_rules(rules[finger], names)
        flex = limits[f][[0, 2, 3]]  # flexion joints: first, second, third
        th = np.deg2rad(rng.uniform(flex[:, 0], flex[:, 1], (500, 3)))
        if finger != "thumb":
            th[:, 2] = np.clip(2 / 3 * th[:, 1], *np.deg2rad(flex[2]))
        x = np.column_stack([th, np.tile(shape.lengths[f], (500, 1))])
        assert np.all(cons.satisfied(x, tol=1e-9)), finger
        # and a phalanx a third too long is refused
        longer = x.copy()
        longer[:, 4] *= 1.4
        assert not np.any(cons.satisfied(longer))


def test_skeleton_chains_use_the_formats_published_indices():
    """MediaPipe hand: 1-4 thumb, 5-8 index; MediaPipe pose: 11/13/15 left shoulder, elbow,
    wrist, 24/26/28 right hip, knee, ankle; COCO: 5/7/9 and 12/14/16."""
    hand_sk, body = SKELETONS["hand"], SKELETONS["body"]
    chains = {c.name: c for c in hand_sk.chains + body.chains}
    assert hand_sk.indices("hand21", chains["thumb"]) == (1, 2, 3, 4)
    assert hand_sk.indices("hand21", chains["index"]) == (5, 6, 7, 8)
    assert hand_sk.indices("hand21", chains["little"]) == (17, 18, 19, 20)
    assert body.indices("mediapipe_pose", chains["left_arm"]) == (11, 13, 15)
    assert body.indices("mediapipe_pose", chains["right_leg"]) == (24, 26, 28)
    assert body.indices("coco", chains["left_arm"]) == (5, 7, 9)
    assert body.indices("coco", chains["right_leg"]) == (12, 14, 16)
    assert body.layout_for(33) == "mediapipe_pose" and body.layout_for(17) == "coco"
    # OpenPose (output.md's BODY_25, COCO and MPI figures) and Halpe (AlphaPose's 26)
    assert body.indices("openpose_body25", chains["left_arm"]) == (5, 6, 7)
    assert body.indices("openpose_body25", chains["right_leg"]) == (9, 10, 11)
    assert body.indices("openpose_coco18", chains["right_arm"]) == (2, 3, 4)
    assert body.indices("openpose_coco18", chains["left_leg"]) == (11, 12, 13)
    assert body.indices("openpose_mpi15", chains["left_leg"]) == (11, 12, 13)
    assert body.indices("halpe26", chains["left_arm"]) == (5, 7, 9)
    assert [body.layout_for(n) for n in (25, 18, 15, 26)] == [
        "openpose_body25",
        "openpose_coco18",
        "openpose_mpi15",
        "halpe26",
    ]
    for sk in (hand_sk, body):  # every chain is cut from every layout, and has a table
        tables = load_constraints(sk)
        for layout in sk.layouts:
            for chain in sk.chains:
                assert len(set(sk.indices(layout, chain))) == chain.links + 1
                assert chain.table in tables


def test_load_constraints_bad_files(tmp_path):
    missing = tmp_path / "nope.toml"
    with pytest.raises(ValueError, match="no such file"):
        load_constraints("hand", missing)
    bad = tmp_path / "bad.toml"
    bad.write_text('[finger.index]\nrules = ["theta9 <= 1"]\n')
    with pytest.raises(ValueError) as err:
        finger_rules(bad)
    assert "\n" not in str(err.value) and "[finger.thumb]" in str(err.value)
    bad.write_text(
        "".join(f'[finger.{f}]\nrules = ["theta9 <= 1"]\n' for f in FINGER_TABLES) + "[palm]\n"
    )
    with pytest.raises(ValueError, match="theta9"):
        finger_rules(bad)
    with pytest.raises(ValueError, match="known: hand, body"):
        get_skeleton("foot")


# ------------------------------------------------------------------------------ whole skeletons


def hand_sequence(frames: int, seed: int):
    """The project's hand model turning and closing; keypoints (T, 21, 3) and the truth."""
    rng = np.random.default_rng(seed)
    shape = hand.default_hand(rng.uniform(100.0, 140.0))
    poses = np.tile(hand.open_pose((300.0, 260.0)), (frames, 1))
    s = np.linspace(0.0, 1.0, frames)
    poses[:, 2] = rng.uniform(-0.5, 0.5)
    poses[:, 3] = rng.uniform(0.5, 1.0) * np.sin(2 * np.pi * s + rng.uniform(0, 1))
    poses[:, 4] = rng.uniform(-0.4, 0.4) * s
    for f in range(5):
        a = 5 + 4 * f
        pip = np.deg2rad(rng.uniform(5, 20) + rng.uniform(30, 60) * s)
        poses[:, a] = np.deg2rad(rng.uniform(0, 30)) * s
        poses[:, a + 2] = pip
        poses[:, a + 3] = 2 / 3 * pip if f else np.deg2rad(20) * s
    return shape, poses, hand.keypoints(shape, poses)


def mediapipe_json(points, frames, visibility, size=(640, 480)) -> dict:
    out = []
    for t, f in enumerate(frames):
        marks = []
        for k, (u, v) in enumerate(points[t]):
            x = None if math.isnan(u) else u / size[0]
            y = None if math.isnan(v) else v / size[1]
            marks.append({"x": x, "y": y, "z": 0.0, "visibility": float(visibility[t, k])})
        out.append({"frame": int(f), "landmarks": marks})
    return {"image_width": size[0], "image_height": size[1], "frames": out}


def read_csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_lift_hand_from_mediapipe_json(tmp_path, capsys):
    T, bound = 14, 1.0
    rng = np.random.default_rng(21)
    shape, poses, kp3 = hand_sequence(T, 21)
    pts = kp3[..., :2] + rng.uniform(-0.999 * bound, 0.999 * bound, (T, 21, 2))
    vis = rng.uniform(0.6, 1.0, (T, 21))
    vis[3, 8] = 0.1  # a low-confidence index tip: unobserved with --min-confidence 0.5
    pts[9, 12] = np.nan  # a missing middle tip
    frames = [t for t in range(T) if t != 6]  # frame 6 missing
    doc = mediapipe_json(pts[frames], frames, vis[frames])
    path = tmp_path / "hand.json"
    path.write_text(json.dumps(doc))
    out = tmp_path / "out"
    code = main(
        ["lift", str(path), "--skeleton", "hand", "--out", str(out), "--noise", str(bound)]
        + ["--min-confidence", "0.5", "--max-boxes", "600", "--quiet"]
    )
    assert code == 0, capsys.readouterr().err
    assert capsys.readouterr().out == ""
    result = json.loads((out / "lift.json").read_text())
    assert result["skeleton"] == "hand" and result["layout"] == "hand21"
    assert result["frames"] == list(range(T))
    sk = SKELETONS["hand"]
    by_name = {c["name"]: c for c in result["chains"]}
    assert set(by_name) == {c.name for c in sk.chains}
    for chain in sk.chains:
        c = by_name[chain.name]
        idx = list(sk.indices("hand21", chain))
        true_len = np.linalg.norm(np.diff(kp3[0, idx], axis=0), axis=-1)
        for bone, r in zip(c["bones"], true_len, strict=True):
            assert bone["lower"] - 1e-6 <= r <= bone["upper"] + 1e-6, (chain.name, bone, r)
        truth = patterns_of(kp3[:, idx])
        for t, fr in enumerate(c["frames"]):
            assert truth[t] in fr["hypotheses"], (chain.name, t)
            assert fr["observed"] == (t != 6)
        if chain.links == 3:
            f = FINGER_TABLES.index(chain.name)
            theta = poses[:, 5 + 4 * f + 2 : 5 + 4 * f + 4]  # second and third flexion
            for t, fr in enumerate(c["frames"]):
                for k, name in enumerate(("theta2", "theta3")):
                    lo, hi = fr["angles"][name]
                    assert lo - 1e-9 <= theta[t, k] <= hi + 1e-9, (chain.name, t, name)
            assert len(c["frames"][6]["hypotheses"]) == 8
    # the low-confidence index tip of frame 3 is dropped: the DIP angle is then bounded
    # only by the rules and the neighbouring frames, wider than with the tip seen
    assert np.isnan(read_keypoints(path, min_confidence=0.5).points[3, 8]).all()
    kept = lift(
        read_keypoints(path), "hand", config=LiftConfig(observation_bound=bound, max_boxes=600)
    )
    kept_index = next(c for c in kept.chains if c.name == "index")
    seen_lo, seen_hi = kept_index.angles[3, 1]
    lo, hi = by_name["index"]["frames"][3]["angles"]["theta3"]
    assert by_name["index"]["frames"][3]["observed"]
    assert hi - lo > (seen_hi - seen_lo) + 0.05
    lengths = read_csv(out / "lengths.csv")
    assert len(lengths) == 5 * 3 + 5
    assert all(float(r["lower_px"]) <= float(r["upper_px"]) for r in lengths)
    angles = read_csv(out / "angles.csv")
    assert len(angles) == T * 5 * 2
    assert {r["angle"] for r in angles} == {"theta2", "theta3"}
    assert all(float(r["lower_rad"]) <= float(r["upper_rad"]) for r in angles)
    chain = by_name["index"]["frames"]
    for name, k in (("theta2", 0), ("theta3", 1)):  # an angle is seen with both its bones
        col = {
            int(r["frame"]): r["observed"]
            for r in angles
            if r["chain"] == "index" and r["angle"] == name
        }
        assert set(col) == {f["frame"] for f in chain}
        for f in chain:
            seen = f["bones_observed"][k] and f["bones_observed"][k + 1] and not f["outlier"]
            assert col[f["frame"]] == str(int(seen))
    hidden_tip = [f["frame"] for f in chain if not f["bones_observed"][2]]
    assert hidden_tip and all(
        r["observed"] == "0"
        for r in angles
        if r["chain"] == "index" and r["angle"] == "theta3" and int(r["frame"]) in hidden_tip
    )
    hyps = read_csv(out / "hypotheses.csv")
    assert len(hyps) == T * len(sk.chains)
    for name in ("lengths.png", "angles.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def body_sequence(frames: int, seed: int):
    """COCO-17 keypoints of a rigid torso with two arms and two legs (2-link planar chains
    of known lengths, each in its own turning plane)."""
    rng = np.random.default_rng(seed)
    model = ChainModel(2, "3d", "free")
    lay = model.layout(False)
    kp = np.zeros((frames, 17, 3))
    torso = {  # torso frame: x right, y down, z away (px)
        "left_shoulder": [-45.0, 0.0, 0.0],
        "right_shoulder": [45.0, 0.0, 0.0],
        "left_hip": [-30.0, 160.0, 5.0],
        "right_hip": [30.0, 160.0, 5.0],
    }
    index = {name: k for k, name in enumerate(SKELETONS["body"].layouts["coco"])}
    limbs = {
        "left_arm": ("left_shoulder", "left_elbow", "left_wrist", (60.0, 50.0)),
        "right_arm": ("right_shoulder", "right_elbow", "right_wrist", (60.0, 50.0)),
        "left_leg": ("left_hip", "left_knee", "left_ankle", (85.0, 80.0)),
        "right_leg": ("right_hip", "right_knee", "right_ankle", (85.0, 80.0)),
    }
    qs = {k: quaternion_from_rotation_vector(rng.uniform(-np.pi, np.pi, 3)) for k in limbs}
    bend = {k: rng.uniform(0.2, 1.2) for k in limbs}
    yaw = rng.uniform(-0.5, 0.5)
    for t in range(frames):
        rot = matrix_from_rotation_vector([0.0, yaw + 0.03 * t, 0.0])
        centre = np.array([320.0, 120.0, 0.0]) + [2.0 * t, 0.0, 0.0]
        for name, p in torso.items():
            kp[t, index[name]] = centre + rot @ np.asarray(p)
        for name, (a, b, c, r) in limbs.items():
            x = np.zeros(lay.size)
            x[lay.t] = kp[t, index[a], :2]
            x[lay.theta] = [0.0, bend[name] + 0.2 * math.sin(0.3 * t)]
            x[lay.r] = r
            X = model.joint_positions(x, lay, qs[name])
            X[:, 2] += kp[t, index[a], 2]
            kp[t, [index[a], index[b], index[c]]] = X
            qs[name] = quaternion_multiply(
                qs[name], quaternion_from_rotation_vector(rng.uniform(-0.05, 0.05, 3))
            )
    for k in range(5):  # face points, not used by the skeleton
        kp[:, k] = kp[:, index["left_shoulder"]] + [40.0 + 5 * k, -60.0, 0.0]
    return kp, limbs


def assert_chain_holds_truth(c: dict, X: np.ndarray) -> None:
    """A chain of lift.json holds its true bone lengths (from frame 0 of its joints' true
    3-D points ``X`` (T, joints, 3)) and every frame's true depth pattern."""
    true_len = np.linalg.norm(np.diff(X[0], axis=0), axis=-1)
    for bone, r in zip(c["bones"], true_len, strict=True):
        assert bone["lower"] - 1e-6 <= r <= bone["upper"] + 1e-6, (c["name"], bone, r)
    truth = patterns_of(X)
    for t, fr in enumerate(c["frames"]):
        assert truth[t] in fr["hypotheses"], (c["name"], t)


def test_lift_body_from_coco_json(tmp_path, capsys):
    T, bound = 12, 1.0
    rng = np.random.default_rng(5)
    kp3, limbs = body_sequence(T, 5)
    pts = kp3[..., :2] + rng.uniform(-0.999 * bound, 0.999 * bound, (T, 17, 2))
    images = [{"id": 500 + t, "file_name": f"{t:04d}.jpg"} for t in range(T)]
    anns = []
    for t in range(T):
        if t == 4:
            continue  # an image without a person: a missing frame
        flat = []
        for k, (u, v) in enumerate(pts[t]):
            hidden = t == 7 and k == 9  # left wrist not labelled in one frame
            flat += [0, 0, 0] if hidden else [float(u), float(v), 2]
        anns.append({"image_id": 500 + t, "keypoints": flat, "num_keypoints": 17})
    path = tmp_path / "coco.json"
    path.write_text(json.dumps({"images": images, "annotations": anns}))
    out = tmp_path / "out"
    code = main(["lift", str(path), "--skeleton", "body", "--out", str(out), "--noise", "1"])
    assert code == 0, capsys.readouterr().err
    printed = capsys.readouterr().out
    assert "left_arm" in printed and "wrote lift.json" in printed
    result = json.loads((out / "lift.json").read_text())
    assert result["format"] == "coco" and result["layout"] == "coco"
    sk = SKELETONS["body"]
    for c in result["chains"]:
        chain = next(ch for ch in sk.chains if ch.name == c["name"])
        idx = list(sk.indices("coco", chain))
        assert_chain_holds_truth(c, kp3[:, idx])
        for t, fr in enumerate(c["frames"]):
            assert fr["observed"] == (t != 4)
        if c["name"] in limbs:
            for t, fr in enumerate(c["frames"]):
                bones = np.diff(kp3[t, idx], axis=0)
                cos = bones[0] @ bones[1] / np.prod(np.linalg.norm(bones, axis=1))
                lo, hi = fr["angles"]["theta2"]
                assert lo - 1e-9 <= math.acos(np.clip(cos, -1, 1)) <= hi + 1e-9


def test_lift_person_and_angle_change_on_the_command_line(tmp_path, capsys):
    """--person 1 lifts the second person of each image (a body 1.5 times the first's)."""
    T, bound = 10, 1.0
    rng = np.random.default_rng(8)
    small, _ = body_sequence(T, 6)
    big, _ = body_sequence(T, 7)
    big = 1.5 * big
    images = [{"id": t, "file_name": f"{t:04d}.jpg"} for t in range(T)]
    anns = []
    for t in range(T):
        if t == 4:
            continue  # neither person in this image
        for kp in (small, big):
            pts = kp[t, :, :2] + rng.uniform(-0.999 * bound, 0.999 * bound, (17, 2))
            flat = [v for u, w in pts for v in (float(u), float(w), 2)]
            anns.append({"image_id": t, "keypoints": flat})
    path = tmp_path / "two.json"
    path.write_text(json.dumps({"images": images, "annotations": anns}))
    args = ["lift", str(path), "--skeleton", "body", "--noise", "1", "--person", "1", "--quiet"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 0, capsys.readouterr().err
    a = json.loads((tmp_path / "a" / "lift.json").read_text())
    sk = SKELETONS["body"]
    outside_small = 0
    for ca in a["chains"]:
        chain = next(ch for ch in sk.chains if ch.name == ca["name"])
        idx = list(sk.indices("coco", chain))
        for which, kp in (("big", big), ("small", small)):
            true_len = np.linalg.norm(np.diff(kp[0, idx], axis=0), axis=-1)
            for bone, r in zip(ca["bones"], true_len, strict=True):
                inside = bone["lower"] - 1e-6 <= r <= bone["upper"] + 1e-6
                if which == "big":
                    assert inside, (ca["name"], bone, r)  # the second person's lengths
                else:
                    outside_small += not inside
    assert outside_small >= 2  # not the first person's: its bones are 1.5 times shorter
    # without --quiet the summary says that --person chose by place in 9 crowded frames
    assert main([*args[:-1], "--out", str(tmp_path / "b")]) == 0
    out = capsys.readouterr().out
    assert "note: 9 frame(s) hold several detections; --person 1" in out
    assert "outlier" not in out


def test_lift_track_id_on_the_command_line(tmp_path, capsys):
    """--track-id follows one person of a tracker's output whose people change places in
    the file: the bounds hold that person's lengths (taken by place, image 3's other
    person, 1.5 times larger, would push the lower bounds past them); with --person too,
    a one-line error."""
    T, bound = 8, 1.0
    rng = np.random.default_rng(9)
    small, _ = body_sequence(T, 6)
    big, _ = body_sequence(T, 7)
    big = 1.5 * big
    anns = []
    for t in range(T):
        people = [(small, 1), (big, 2)]
        for kp, track in people[:: -1 if t == 3 else 1]:  # image 3 lists the other first
            pts = kp[t, :, :2] + rng.uniform(-0.999 * bound, 0.999 * bound, (17, 2))
            flat = [v for u, w in pts for v in (float(u), float(w), 2)]
            anns.append({"image_id": t, "track_id": track, "keypoints": flat})
    path = tmp_path / "tracked.json"
    path.write_text(json.dumps({"images": [{"id": t} for t in range(T)], "annotations": anns}))
    args = ["lift", str(path), "--skeleton", "body", "--noise", "1", "--quiet"]
    assert main([*args, "--track-id", "1", "--out", str(tmp_path / "a")]) == 0
    a = json.loads((tmp_path / "a" / "lift.json").read_text())
    sk = SKELETONS["body"]
    for ca in a["chains"]:
        idx = list(sk.indices("coco", next(ch for ch in sk.chains if ch.name == ca["name"])))
        true_len = np.linalg.norm(np.diff(small[0, idx], axis=0), axis=-1)
        for bone, r in zip(ca["bones"], true_len, strict=True):
            assert bone["lower"] - 1e-6 <= r <= bone["upper"] + 1e-6, (ca["name"], bone, r)
    capsys.readouterr()
    assert main([*args, "--track-id", "1", "--person", "1", "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "artipose: error: give --person or --track-id, not both"
    assert not (tmp_path / "b").exists()


def test_max_length_per_chain(tmp_path, capsys):
    """--max-length CHAIN=PX bounds one chain's bones, the plain value the others; the
    limbs' upper bounds come down to it and still hold the truth."""
    T, bound = 8, 1.0
    rng = np.random.default_rng(6)
    kp3, limbs = body_sequence(T, 6)
    pts = kp3[..., :2] + rng.uniform(-0.999 * bound, 0.999 * bound, (T, 17, 2))
    images = [{"id": t} for t in range(T)]
    anns = [
        {"image_id": t, "keypoints": [v for u, w in pts[t] for v in (float(u), float(w), 2)]}
        for t in range(T)
    ]
    path = tmp_path / "coco.json"
    path.write_text(json.dumps({"images": images, "annotations": anns}))
    args = ["lift", str(path), "--skeleton", "body", "--noise", "1", "--quiet"]
    limits = ["--max-length", "left_arm=70", "--max-length", "300"]
    assert main([*args, *limits, "--out", str(tmp_path / "o")]) == 0, capsys.readouterr().err
    result = json.loads((tmp_path / "o" / "lift.json").read_text())
    assert result["config"]["chain_max_length"] == {"left_arm": 70.0}
    sk = SKELETONS["body"]
    for c in result["chains"]:
        chain = next(ch for ch in sk.chains if ch.name == c["name"])
        true_len = np.linalg.norm(np.diff(kp3[0, list(sk.indices("coco", chain))], axis=0), axis=-1)
        limit = 70.0 if c["name"] == "left_arm" else 300.0
        for bone, r in zip(c["bones"], true_len, strict=True):
            assert bone["lower"] - 1e-6 <= r <= bone["upper"] + 1e-6 <= limit + 1e-6
    bad = ["--max-length", "left_elbow=70"]
    assert main([*args, *bad, "--out", str(tmp_path / "x")]) == 2
    assert "no chain 'left_elbow' in the body skeleton (its chains: " in one_line_error(capsys)
    assert not (tmp_path / "x").exists()


def test_lift_says_when_many_frames_are_outliers(tmp_path, capsys):
    """Points off by up to 6 px lifted with --noise 0.5: the summary names the outliers
    and what they say about the noise bound."""
    T = 40
    shape, poses, kp3 = hand_sequence(T, 0)
    rng = np.random.default_rng(0)
    pts = kp3[..., :2] + rng.uniform(-6.0, 6.0, (T, 21, 2))
    doc = mediapipe_json(pts, range(T), np.ones((T, 21)))
    path = tmp_path / "noisy.json"
    path.write_text(json.dumps(doc))
    args = ["lift", str(path), "--skeleton", "hand", "--noise", "0.5", "--out", str(tmp_path / "o")]
    assert main(args) == 0, capsys.readouterr().err
    out = capsys.readouterr().out
    assert "observed chain frames were outliers, left out" in out
    assert "--noise 0.5 px" in out


def test_lift_angle_change_bounds_a_missing_frame_by_its_neighbours(tmp_path, capsys):
    """--angle-change: a frame without a detection gets the angle bounds of its
    neighbours widened by the change, instead of the whole range, and still holds the
    truth (the fingers move by less than 0.2 rad a frame)."""
    T, bound = 10, 1.0
    rng = np.random.default_rng(21)
    _, poses, kp3 = hand_sequence(T, 21)
    assert np.abs(np.diff(poses[:, 5:], axis=0)).max() < 0.2
    pts = kp3[..., :2] + rng.uniform(-0.999 * bound, 0.999 * bound, (T, 21, 2))
    frames = [t for t in range(T) if t != 5]
    path = tmp_path / "hand.json"
    path.write_text(json.dumps(mediapipe_json(pts[frames], frames, np.ones((T, 21)))))
    args = ["lift", str(path), "--skeleton", "hand", "--noise", str(bound), "--quiet"]
    args += ["--max-boxes", "400"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 0, capsys.readouterr().err
    assert main([*args, "--out", str(tmp_path / "b"), "--angle-change", "0.2"]) == 0
    a = json.loads((tmp_path / "a" / "lift.json").read_text())
    b = json.loads((tmp_path / "b" / "lift.json").read_text())
    assert b["config"]["angle_change"] == 0.2 and a["config"]["angle_change"] is None
    narrower = 0
    for ca, cb in zip(a["chains"], b["chains"], strict=True):
        if ca["name"] not in FINGER_TABLES:
            continue
        f = FINGER_TABLES.index(ca["name"])
        true = poses[5, 5 + 4 * f + 2 : 5 + 4 * f + 4]  # theta2, theta3 at the gap
        for k, name in enumerate(("theta2", "theta3")):
            lo_a, hi_a = ca["frames"][5]["angles"][name]
            lo_b, hi_b = cb["frames"][5]["angles"][name]
            assert lo_b - 1e-9 <= true[k] <= hi_b + 1e-9
            assert lo_a - 1e-9 <= lo_b and hi_b <= hi_a + 1e-9
            narrower += (hi_b - lo_b) < (hi_a - lo_a) - 0.1
    assert narrower >= 5  # of the 10 angles


# ------------------------------------------------------------------------------ bad input


def one_line_error(capsys) -> str:
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("artipose: error: "), err
    return lines[0]


def write_mediapipe(path, count: int, frames: int = 3):
    rng = np.random.default_rng(0)
    pts = rng.uniform(50.0, 400.0, (frames, count, 2))
    path.write_text(json.dumps(mediapipe_json(pts, range(frames), np.ones((frames, count)))))


def test_wrong_number_of_landmarks(tmp_path, capsys):
    path = tmp_path / "kp.json"
    write_mediapipe(path, 20)
    out = tmp_path / "out"
    assert main(["lift", str(path), "--skeleton", "hand", "--out", str(out)]) == 2
    line = one_line_error(capsys)
    assert str(path) in line and "20 landmarks" in line and "21" in line
    assert not out.exists()  # nothing written
    assert main(["lift", str(path), "--skeleton", "body", "--out", str(out)]) == 2
    line = one_line_error(capsys)
    assert "33" in line and "17" in line


def test_unknown_skeleton(tmp_path, capsys):
    path = tmp_path / "kp.json"
    write_mediapipe(path, 21)
    assert main(["lift", str(path), "--skeleton", "foot", "--out", str(tmp_path / "o")]) == 2
    line = one_line_error(capsys)
    assert "'foot'" in line and "hand" in line and "body" in line


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["--constraints", "{tmp}/none.toml"], "no such file"),
        (["--noise", "-1"], "positive"),
        (["--max-length", "5"], "no lengths"),
        (["--format", "coco"], "annotations"),
    ],
)
def test_bad_arguments_are_one_line_errors(tmp_path, capsys, args, fragment):
    path = tmp_path / "kp.json"
    write_mediapipe(path, 21)
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    out = str(tmp_path / "o")
    code = main(["lift", str(path), "--skeleton", "hand", "--out", out, "--quiet", *args])
    assert code == 2
    assert fragment in one_line_error(capsys)


def test_frame_numbers_that_are_not_a_sequence(tmp_path, capsys):
    rng = np.random.default_rng(1)
    anns = [
        {
            "image_id": int(i),
            "keypoints": [v for u, w in rng.uniform(9, 99, (17, 2)) for v in (u, w, 2)],
        }
        for i in (397133, 37777, 252219)
    ]
    path = tmp_path / "results.json"
    path.write_text(json.dumps(anns))
    code = main(["lift", str(path), "--skeleton", "body", "--out", str(tmp_path / "o"), "--quiet"])
    assert code == 2
    assert "span" in one_line_error(capsys)


def test_missing_and_non_json_keypoints(tmp_path, capsys):
    out = str(tmp_path / "o")
    assert main(["lift", str(tmp_path / "none.json"), "--skeleton", "hand", "--out", out]) == 2
    assert "no such file" in one_line_error(capsys)
    bad = tmp_path / "bad.json"
    bad.write_text("landmarks: 21")
    assert main(["lift", str(bad), "--skeleton", "hand", "--out", out]) == 2
    assert "not JSON" in one_line_error(capsys)


def test_nothing_observed_is_refused_and_a_chain_never_seen_is_said(tmp_path, capsys):
    T = 6
    _, _, kp3 = hand_sequence(T, 3)
    pts = kp3[..., :2].copy()
    pts[:, 5:9] = np.nan  # the index finger (landmarks 5-8) never seen
    path = tmp_path / "kp.json"
    path.write_text(json.dumps(mediapipe_json(pts, range(T), np.full((T, 21), 0.9))))
    out = tmp_path / "o"
    args = ["lift", str(path), "--skeleton", "hand", "--max-boxes", "300"]
    assert main([*args, "--out", str(out / "x"), "--min-confidence", "2"]) == 2
    assert "every point's confidence is below 2" in one_line_error(capsys)
    assert not (out / "x").exists()
    assert main([*args, "--out", str(out / "y")]) == 0
    lines = capsys.readouterr().out.splitlines()
    index = next(line for line in lines if line.split()[0] == "index")
    assert "not seen in any frame (all 8 depth patterns open)" in index
    middle = next(line for line in lines if line.split()[0] == "middle")
    assert "depth patterns per frame" in middle and "not seen" not in middle


def test_lift_refuses_keypoints_with_no_observed_point():
    kp = Keypoints(
        "k.json", "mediapipe", np.full((3, 21, 2), np.nan), np.ones((3, 21)), np.arange(3)
    )
    with pytest.raises(ValueError, match="no keypoint is observed"):
        lift(kp, "hand")


def test_lift_body_from_openpose_folder_and_hand_from_mmpose(tmp_path, capsys):
    """OpenPose's --write_json folder (BODY_25, one file per frame, a frame's file
    missing) and MMPose's wholebody video predictions (the right hand cut from the 133
    points): the bounds hold the true lengths and every frame's true depth pattern."""
    T, bound = 10, 1.0
    rng = np.random.default_rng(8)
    kp3, _ = body_sequence(T, 8)
    sk = SKELETONS["body"]
    coco = {name: k for k, name in enumerate(sk.layouts["coco"])}
    body25 = sk.layouts["openpose_body25"]
    pts = np.zeros((T, 25, 2))
    for k, name in enumerate(body25):
        if name in coco:
            pts[:, k] = kp3[:, coco[name], :2]
        else:  # neck, mid hip, feet: not in the skeleton's chains
            pts[:, k] = kp3[:, coco["left_shoulder"], :2] + [10.0 + k, 30.0]
    pts += rng.uniform(-0.999 * bound, 0.999 * bound, pts.shape)
    folder = tmp_path / "openpose"
    folder.mkdir()
    for t in range(T):
        if t == 3:
            continue  # OpenPose wrote no file for this frame: a gap
        flat = [float(c) for u, v in pts[t] for c in (u, v, 0.8)]
        doc = {"version": 1.3, "people": [{"person_id": [-1], "pose_keypoints_2d": flat}]}
        (folder / f"walk_{t:012d}_keypoints.json").write_text(json.dumps(doc))
    out = tmp_path / "body"
    code = main(["lift", str(folder), "--skeleton", "body", "--out", str(out), "--noise", "1"])
    assert code == 0, capsys.readouterr().err
    assert "(openpose, openpose_body25)" in capsys.readouterr().out
    result = json.loads((out / "lift.json").read_text())
    assert result["format"] == "openpose" and result["layout"] == "openpose_body25"
    for c in result["chains"]:
        chain = next(ch for ch in sk.chains if ch.name == c["name"])
        assert_chain_holds_truth(c, kp3[:, [coco[j] for j in chain.joints]])
        for t, fr in enumerate(c["frames"]):
            assert fr["observed"] == (t != 3)

    shape, poses, hand3 = hand_sequence(T, 9)
    whole = rng.uniform(0.0, 600.0, (T, 133, 2))  # body, feet, face, left hand: elsewhere
    whole[:, 112:133] = hand3[..., :2] + rng.uniform(-0.999 * bound, 0.999 * bound, (T, 21, 2))
    video = [
        {
            "frame_id": t,
            "instances": [
                {
                    "keypoints": whole[t].tolist(),
                    "keypoint_scores": [0.9] * 133,
                    "bbox": [[0.0, 0.0, 640.0, 480.0]],
                    "bbox_score": 0.95,
                }
            ],
        }
        for t in range(T)
    ]
    path = tmp_path / "wholebody.json"
    path.write_text(json.dumps(video))
    out = tmp_path / "hand"
    code = main(
        ["lift", str(path), "--skeleton", "hand", "--out", str(out), "--noise", "1"]
        + ["--max-boxes", "600", "--quiet"]
    )
    assert code == 0, capsys.readouterr().err
    result = json.loads((out / "lift.json").read_text())
    assert result["format"] == "mmpose" and result["selection"]["part"] == "right_hand"
    hand_sk = SKELETONS["hand"]
    for c in result["chains"]:
        chain = next(ch for ch in hand_sk.chains if ch.name == c["name"])
        assert_chain_holds_truth(c, hand3[:, list(hand_sk.indices("hand21", chain))])
