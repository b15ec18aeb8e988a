"""The synthetic hand sequences (artipose.handsim) and ``artipose simulate``."""

from __future__ import annotations

import json
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest
from scipy import ndimage

from artipose import handsim
from artipose.cli import main
from artipose.hand import default_hand, keypoints, open_pose, palm_plate, pose_limits
from artipose.handsim import (
    SCENARIOS,
    load_truth,
    make_hand_sequence,
    mismatched_hand,
    noisy_silhouette,
    render_sequence,
    scenario_poses,
    truth_json,
    write_sequence,
)
from artipose.modelfile import InputError
from artipose.output import to_jsonable
from artipose.render import image_window, render_masks

DEG = np.pi / 180
SEEDS = range(8)
WRIST = np.array([160.0, 205.0])
SIZE = (320, 240)


def poses_of(name: str, seed: int) -> np.ndarray:
    return scenario_poses(name, np.random.default_rng(seed))


@pytest.fixture(scope="module")
def sequences() -> dict[str, handsim.HandSequence]:
    """The first 12 frames of every scenario (seed 1), images included."""
    return {name: make_hand_sequence(name, seed=1, frames=12) for name in SCENARIOS}


def free_steps(name: str, poses: np.ndarray) -> np.ndarray:
    """(T-1, 25) True where a step may exceed the caps: the sudden fold's two steps."""
    free = np.zeros((len(poses) - 1, 25), bool)
    if name == "sudden-occlusion":
        jumps = np.abs(np.diff(poses[:, 5:], axis=0)) > handsim.FINGER_STEP + 1e-9
        free[:, 5:] = jumps
    return free


# ----------------------------------------------------------------------------------------
# motion
# ----------------------------------------------------------------------------------------


def test_deterministic_per_seed():
    a = make_hand_sequence("sudden-occlusion", seed=5, frames=3)
    b = make_hand_sequence("sudden-occlusion", seed=5, frames=3)
    c = make_hand_sequence("sudden-occlusion", seed=6, frames=3)
    np.testing.assert_array_equal(a.poses, b.poses)
    np.testing.assert_array_equal(a.masks, b.masks)
    np.testing.assert_array_equal(a.length_factors, b.length_factors)
    np.testing.assert_array_equal(a.radius_factors, b.radius_factors)
    assert a.events == b.events
    assert not np.array_equal(a.length_factors, c.length_factors)
    assert not np.array_equal(a.masks, c.masks)
    for name in SCENARIOS:
        np.testing.assert_array_equal(poses_of(name, 3), poses_of(name, 3))
        assert not np.array_equal(poses_of(name, 3), poses_of(name, 4))


@pytest.mark.parametrize("name", SCENARIOS)
def test_first_frame_is_the_open_pose_and_lengths(name):
    for seed in SEEDS:
        p = poses_of(name, seed)
        assert len(p) == handsim.DEFAULT_FRAMES[name]
        np.testing.assert_array_equal(p[0], open_pose(WRIST))
    assert len(scenario_poses(name, np.random.default_rng(0), frames=7)) == 7
    longer = scenario_poses(name, np.random.default_rng(0), frames=90)
    assert len(longer) == 90 and np.all(np.isfinite(longer))


@pytest.mark.parametrize("name", SCENARIOS)
def test_poses_within_limits_and_steps_bounded(name):
    lim = pose_limits()
    caps = np.r_[[4.0, 4.0], [6 * DEG] * 3, [12 * DEG] * 20] + 1e-9
    for seed in SEEDS:
        p = poses_of(name, seed)
        assert np.all(p >= lim[:, 0]) and np.all(p <= lim[:, 1])
        steps = np.abs(np.diff(p, axis=0))
        free = free_steps(name, p)
        assert np.all(steps[~free] <= np.broadcast_to(caps, steps.shape)[~free])
        assert steps[:, 5:].max() > 1 * DEG  # and the fingers do move


def test_wrist_rotation_starts_slowly_in_either_direction():
    signs = set()
    for seed in SEEDS:
        p = poses_of("wrist-rotation", seed)
        psi = p[:, 3]
        assert np.all(np.abs(np.diff(psi[:5])) < 2 * DEG)  # the first 4 steps: ambiguous
        peak = psi[np.argmax(np.abs(psi))]
        assert 70 * DEG <= abs(peak) <= 85 * DEG
        signs.add(np.sign(peak))
        assert np.all(np.abs(p[:, 2]) < 6 * DEG) and np.all(np.abs(p[:, 4]) < 6 * DEG)
        flex = p[:, 5:].reshape(-1, 5, 4)[:, :, [0, 2, 3]]
        assert flex.min() >= 0 and flex.max() <= 15 * DEG  # slightly relaxed fingers
    assert signs == {-1.0, 1.0}


def test_finger_bend_closes_holds_and_opens():
    for seed in SEEDS:
        p = poses_of("finger-bend", seed)
        a = p[:, 5:].reshape(-1, 5, 4)
        i = int(np.argmax(a[:, 1:, [0, 2, 3]].sum(axis=(1, 2))))
        mcp, pip, dip = a[i, 1:, 0], a[i, 1:, 2], a[i, 1:, 3]
        assert np.all((mcp >= 79 * DEG) & (mcp <= 91 * DEG))
        assert np.all((pip >= 89 * DEG) & (pip <= 101 * DEG))
        assert np.all((dip >= 59 * DEG) & (dip <= 81 * DEG))
        assert np.all((dip / pip > 0.55) & (dip / pip < 0.9))  # about 2/3, not exactly
        assert a[i, 0, 0] > 30 * DEG and a[i, 0, 2] > 30 * DEG  # the thumb flexes too
        held = np.abs(a[:, 1:, 2] - a[i, 1:, 2]).max(axis=1) < 1 * DEG
        assert held.sum() >= 4
        assert a[-1, 1:, [0, 2]].max() < 10 * DEG  # open again


def test_sudden_occlusion_folds_within_two_frames():
    for seed in SEEDS:
        rng = np.random.default_rng(seed)
        p, ev = handsim._scenario("sudden-occlusion", rng, None, handsim.PALM_LENGTH, None)
        k, folded = ev["occlusion_frame"], ev["occluded_fingers"]
        assert 6 <= k <= 10 and len(folded) in (2, 3) and set(folded) <= {1, 2, 3, 4}
        a = p[:, 5:].reshape(-1, 5, 4)
        for f in folded:
            mcp, pip = a[:, f, 0], a[:, f, 2]
            assert mcp[k + 1] - mcp[k - 1] > 70 * DEG and pip[k + 1] - pip[k - 1] > 75 * DEG
            assert np.all(np.diff(mcp[k - 1 : k + 2]) > 30 * DEG)  # two large steps
            assert np.all(mcp[k + 1 : k + 9] > 80 * DEG)  # folded for 8 frames at least
            assert mcp[-1] < 20 * DEG and pip[-1] < 20 * DEG  # re-extended by the end
        others = [f for f in range(1, 5) if f not in folded]
        assert np.all(a[:, others][:, :, [0, 2]] < 20 * DEG)  # the others stay open
        # the only steps over the cap are the fold's, of the folded fingers
        jumps = np.argwhere(np.abs(np.diff(p[:, 5:], axis=0)) > 12 * DEG + 1e-9)
        assert set(jumps[:, 0]) <= {k - 1, k} and set(jumps[:, 1] // 4) == set(folded)


@pytest.mark.parametrize("name", SCENARIOS)
def test_hand_inside_the_frame_with_margin(name):
    for seed in SEEDS:
        rng = np.random.default_rng(seed)
        shape_rng, motion_rng, _ = rng.spawn(3)
        shape, _, _ = mismatched_hand(shape_rng, handsim.PALM_LENGTH)
        p = scenario_poses(name, motion_rng)
        kp = keypoints(shape, p)[..., :2]
        plate = palm_plate(shape, p)[..., :2].reshape(len(p), -1, 2)
        pts = np.concatenate([kp, plate], axis=1)
        pad = shape.radii.max()
        assert pts[..., 0].min() - pad >= 10 and pts[..., 0].max() + pad <= SIZE[0] - 10
        assert pts[..., 1].min() - pad >= 10


def test_masks_inside_the_frame_one_component_forearm_at_the_bottom(sequences):
    for seq in sequences.values():
        m = seq.masks
        assert m.shape == (12, 240, 320) and m.dtype == np.bool_
        assert not m[:, :10].any() and not m[:, :, :10].any() and not m[:, :, -10:].any()
        assert m[:, -1].any(axis=1).all()  # the arm leaves through the bottom border
        for frame in m:
            assert ndimage.label(frame)[1] == 1
        # the forearm is the only part there
        assert m[:, -1].sum(axis=1).max() < 2 * 0.3 * seq.shape.palm_length + 4


# ----------------------------------------------------------------------------------------
# shape and images
# ----------------------------------------------------------------------------------------


def test_mismatched_hand_factors():
    for seed in SEEDS:
        shape, lf, rf = mismatched_hand(np.random.default_rng(seed), 60.0)
        base = default_hand(60.0)
        for f in (lf, rf):
            assert f.shape == (5, 3) and f.min() >= 0.85 and f.max() <= 1.15
            assert f.std() > 0.03 and not np.allclose(f, 1.0)
        np.testing.assert_allclose(shape.lengths, base.lengths * lf)
        np.testing.assert_allclose(shape.radii, base.radii * rf)
        assert shape.palm_length == 60.0 and shape.side == "right"
        np.testing.assert_array_equal(shape.bases, base.bases)
        ratio = shape.palm_half_thickness / base.palm_half_thickness
        assert 0.85 <= ratio <= 1.15 and ratio != 1.0
    seq = make_hand_sequence("random", seed=2, frames=1)
    assert 0.85 <= seq.length_factors.min() and seq.length_factors.max() <= 1.15


def test_crop_rendering_equals_the_full_window():
    shape, _, _ = mismatched_hand(np.random.default_rng(0), 60.0)
    p = poses_of("random", 0)[[0, 20, 45]]
    full = render_masks(shape, p, image_window(*SIZE), forearm=handsim.forearm_length(SIZE))
    np.testing.assert_array_equal(render_sequence(shape, p, SIZE), full)


def test_noisy_boundary_moves_only_near_the_boundary():
    shape, _, _ = mismatched_hand(np.random.default_rng(1), 60.0)
    clean = render_sequence(shape, open_pose(WRIST), SIZE)[0]
    near_out = ndimage.distance_transform_edt(~clean)  # outside: distance to the hand
    near_in = ndimage.distance_transform_edt(clean)  # inside: distance to the background
    boundary = clean & ~ndimage.binary_erosion(clean)
    for seed in range(4):
        noisy = noisy_silhouette(clean, np.random.default_rng(seed))
        added, removed = noisy & ~clean, clean & ~noisy
        assert near_out[added].max() <= 2.0 and near_in[removed].max() <= 2.0
        assert added.sum() > 0.1 * boundary.sum() and removed.sum() > 0.1 * boundary.sum()
        assert ndimage.label(noisy)[1] == 1
        assert abs(int(noisy.sum()) - int(clean.sum())) < 0.1 * clean.sum()
    np.testing.assert_array_equal(noisy_silhouette(clean, np.random.default_rng(0), 0.0), clean)
    # a stray blob is dropped: only the largest component is kept
    stray = clean.copy()
    stray[5:15, 5:15] = True
    assert not noisy_silhouette(stray, np.random.default_rng(0))[5:15, 5:15].any()


def test_finger_bend_hides_the_fingers_in_the_palm():
    """At the most flexed frame little of the fingers lies outside the palm's projection
    (the knuckles), where in the open hand they stick out as protrusions."""
    rng = np.random.default_rng(4)
    shape_rng, motion_rng, _ = rng.spawn(3)
    shape, _, _ = mismatched_hand(shape_rng, 60.0)
    p = scenario_poses("finger-bend", motion_rng)
    i = int(np.argmax(p[:, 5:].reshape(-1, 5, 4)[:, 1:, [0, 2, 3]].sum(axis=(1, 2))))
    window = image_window(*SIZE)
    hand = render_masks(shape, p[[0, i]], window)
    palm = render_masks(shape, p[[0, i]], window, fingers=np.zeros(5, bool))
    outside = hand & ~palm
    assert outside[1].sum() < 0.15 * outside[0].sum()
    sticks_out = ndimage.distance_transform_edt(~palm[1])[outside[1]].max()
    assert sticks_out < 0.25 * shape.palm_length  # the knuckles, no finger
    assert ndimage.distance_transform_edt(~palm[0])[outside[0]].max() > 1.0 * shape.palm_length


def test_sudden_occlusion_fingers_vanish_from_the_silhouette():
    rng = np.random.default_rng(2)
    shape_rng, motion_rng, _ = rng.spawn(3)
    shape, _, _ = mismatched_hand(shape_rng, 60.0)
    p, ev = handsim._scenario("sudden-occlusion", motion_rng, None, 60.0, None)
    k = ev["occlusion_frame"]
    chosen = np.zeros(5, bool)
    chosen[ev["occluded_fingers"]] = True
    window = image_window(*SIZE)
    palm = render_masks(shape, p[[k - 1, k + 1]], window, fingers=np.zeros(5, bool))
    fingers = render_masks(shape, p[[k - 1, k + 1]], window, palm=False, fingers=chosen)
    visible = (fingers & ~palm).sum(axis=(1, 2))
    assert visible[1] < 0.15 * visible[0]


# ----------------------------------------------------------------------------------------
# files
# ----------------------------------------------------------------------------------------


def test_write_and_load_truth_round_trip(tmp_path):
    seq = make_hand_sequence("finger-bend", seed=3, frames=3)
    paths = write_sequence(seq, tmp_path / "seq", progress=False)
    names = sorted(p.name for p in (tmp_path / "seq").iterdir())
    assert names == ["0000.png", "0001.png", "0002.png", "truth.json"]
    assert [p.name for p in paths] == names
    for i in range(3):
        img = iio.imread(tmp_path / "seq" / f"{i:04d}.png")
        assert img.dtype == np.uint8 and img.shape == (240, 320)
        assert set(np.unique(img)) <= {0, 255}
        np.testing.assert_array_equal(img == 255, seq.masks[i])
    truth = load_truth(tmp_path / "seq" / "truth.json")
    expect = truth_json(seq)
    for key in ("scenario", "seed", "image_size", "fps", "side", "angle_names", "events"):
        assert truth[key] == json.loads(json.dumps(expect[key])), key
    assert truth["image_size"] == [320, 240] and truth["fps"] == 10 and truth["side"] == "right"
    assert truth["palm_length"] == pytest.approx(seq.shape.palm_length)
    np.testing.assert_allclose(truth["lengths"], seq.shape.lengths)
    np.testing.assert_allclose(truth["radii"], seq.shape.radii)
    np.testing.assert_allclose(truth["length_factors"], seq.length_factors)
    np.testing.assert_allclose(truth["radius_factors"], seq.radius_factors)
    assert len(truth["frames"]) == 3
    for i, frame in enumerate(truth["frames"]):
        assert frame["index"] == i and frame["file"] == f"{i:04d}.png"
        np.testing.assert_allclose(frame["pose"], seq.poses[i])
        kp = keypoints(seq.shape, seq.poses[i])
        np.testing.assert_allclose(frame["keypoints_3d"], kp)
        np.testing.assert_allclose(frame["keypoints_2d"], kp[:, :2])
    # a shorter sequence into the same folder leaves no stale frame behind
    write_sequence(make_hand_sequence("finger-bend", seed=3, frames=1), tmp_path / "seq", False)
    assert sorted(p.name for p in (tmp_path / "seq").iterdir()) == ["0000.png", "truth.json"]


def _bad(tmp_path: Path, good: dict, edit) -> Path:
    data = json.loads(json.dumps(good))
    edit(data)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    return path


def test_bad_truth_is_an_input_error(tmp_path):
    seq = make_hand_sequence("random", seed=0, frames=2)
    good = json.loads(json.dumps(to_jsonable(truth_json(seq))))
    edits = [
        lambda d: d.pop("frames"),
        lambda d: d.update(lengths=[[1, 2]]),
        lambda d: d.update(side="both"),
        lambda d: d.update(image_size=[320]),
        lambda d: d["frames"][1].update(index=5),
        lambda d: d["frames"][0].update(pose=[0.0] * 24),
        lambda d: d["frames"][0].update(keypoints_2d="x"),
        lambda d: d["frames"][0]["pose"].__setitem__(3, None),
        lambda d: d.update(frames=[]),
    ]
    for edit in edits:
        path = _bad(tmp_path, good, edit)
        with pytest.raises(InputError) as err:
            load_truth(path)
        text = str(err.value)
        assert text.startswith(str(path)) and "\n" not in text
    (tmp_path / "bad.json").write_text('{"scenario": ')
    with pytest.raises(InputError, match="not valid JSON"):
        load_truth(tmp_path / "bad.json")
    (tmp_path / "bad.json").write_text("[1, 2]")
    with pytest.raises(InputError, match="expected a JSON object"):
        load_truth(tmp_path / "bad.json")
    with pytest.raises(InputError, match="cannot read"):
        load_truth(tmp_path / "missing.json")


def test_bad_arguments():
    with pytest.raises(ValueError, match="known: wrist-rotation"):
        scenario_poses("nope", np.random.default_rng(0))
    with pytest.raises(ValueError, match="seed"):
        make_hand_sequence("random", seed=-1)
    with pytest.raises(ValueError, match="frames"):
        scenario_poses("random", np.random.default_rng(0), frames=0)


# ----------------------------------------------------------------------------------------
# the command line
# ----------------------------------------------------------------------------------------


def test_cli_simulate(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["simulate", "sudden-occlusion", "--out", str(out), "--seed", "2", "--frames", "3"])
    assert code == 0
    captured = capsys.readouterr()
    lines = captured.out.strip().splitlines()
    assert len(lines) == 1 and "3 frames" in lines[0] and str(out) in lines[0]
    assert sorted(p.name for p in out.iterdir()) == [
        "0000.png",
        "0001.png",
        "0002.png",
        "truth.json",
    ]
    truth = load_truth(out / "truth.json")
    assert truth["scenario"] == "sudden-occlusion" and truth["seed"] == 2
    expect = make_hand_sequence("sudden-occlusion", seed=2, frames=3)
    np.testing.assert_allclose([f["pose"] for f in truth["frames"]], expect.poses)
    np.testing.assert_array_equal(iio.imread(out / "0002.png") == 255, expect.masks[2])

    assert main(["simulate", "--list"]) == 0
    listed = capsys.readouterr().out.strip().splitlines()
    assert [s.split()[0] for s in listed] == list(SCENARIOS)

    assert main(["simulate", "fist", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and err.startswith("artipose: error:")
    assert all(name in err for name in SCENARIOS)
    assert not (tmp_path / "x").exists()

    assert main(["simulate", "random", "--out", str(tmp_path / "y"), "--frames", "0"]) == 2
    assert main(["simulate", "random"]) == 2  # no --out
    (tmp_path / "file").write_text("")
    assert main(["simulate", "random", "--out", str(tmp_path / "file")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all(s.startswith("artipose: error:") for s in err)


def test_a_shorter_sequence_cuts_its_events():
    """--frames T shorter than the scenario: an event past the end is None, a span ends
    at the last frame; the default length keeps every event."""
    full = make_hand_sequence("finger-bend", 2)
    first, last = full.events["closed_frames"]
    cut = make_hand_sequence("finger-bend", 2, frames=last - 2)
    assert cut.events["closed_frames"] == [first, last - 3]
    assert cut.events["open_again_frame"] is None
    short = make_hand_sequence("finger-bend", 2, frames=first)
    assert short.events["closed_frames"] is None
    occ = make_hand_sequence("sudden-occlusion", 1)
    assert all(v is not None for v in occ.events.values())


def test_what_a_cut_sequence_never_reaches_is_none():
    rot = make_hand_sequence("wrist-rotation", 0, frames=8).events
    assert rot["psi_peak_frame"] is None and rot["psi_peak_deg"] is None
    assert rot["psi_back_deg"] is None and rot["rotation_sign"] in (-1, 1)
    occ = make_hand_sequence("sudden-occlusion", 0, frames=5).events
    assert occ["occlusion_frame"] is None and occ["occluded_fingers"] is None
