"""The silhouette consistency test and the length floor of artipose.observability."""

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from artipose import observability as ob
from artipose.handsim import forearm_length, make_hand_sequence, noisy_silhouette


def _violations_brute(observed, model, reach=2.0):
    """Pixel by pixel, from the distances themselves: an observed pixel off the model
    needs a model pixel closer than ``reach``; a model pixel not observed needs a pixel
    off the model within ``reach``."""
    on = np.argwhere(model)
    off = np.argwhere(~model)
    bad = 0
    for p in np.argwhere(observed & ~model):
        bad += np.sqrt(((on - p) ** 2).sum(axis=1)).min() >= reach if len(on) else 1
    for p in np.argwhere(model & ~observed):
        bad += np.sqrt(((off - p) ** 2).sum(axis=1)).min() > reach
    return int(bad)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_violations_match_the_distances_pixel_by_pixel(seed):
    rng = np.random.default_rng(seed)
    model = np.zeros((24, 24), bool)
    model[4:20, 4:20] = ndimage.gaussian_filter(rng.standard_normal((16, 16)), 2.0) > -0.05
    observed = np.zeros_like(model)
    observed[3:21, 3:21] = rng.random((18, 18)) < 0.5
    observed |= model & (rng.random(model.shape) < 0.7)
    assert ob.violations(observed, model)[0] == _violations_brute(observed, model)


def _blob():
    yy, xx = np.mgrid[:80, :90]
    mask = (xx - 40) ** 2 + (yy - 38) ** 2 < 22**2
    mask |= (abs(xx - 62) < 7) & (yy > 10) & (yy < 60)
    return mask


def test_every_noisy_silhouette_of_a_mask_is_consistent_with_it_and_a_shift_is_not():
    clean = _blob()
    for seed in range(40):
        noisy = noisy_silhouette(clean, np.random.default_rng(seed))
        assert ob.violations(noisy, clean)[0] == 0
    shifted = np.roll(clean, 3, axis=1)
    noisy = noisy_silhouette(clean, np.random.default_rng(0))
    assert ob.violations(noisy, shifted)[0] > 0
    # a whole batch at once gives each mask's count
    both = ob.violations(noisy, np.stack([clean, shifted]))
    assert both[0] == 0 and both[1] == ob.violations(noisy, shifted)[0]


@pytest.fixture(scope="module")
def short_sequence():
    return make_hand_sequence("wrist-rotation", 0, frames=6)


def test_the_true_hand_explains_every_frame_of_every_finger(short_sequence):
    seq = short_sequence
    fa = forearm_length(seq.image_size)
    for f in range(5):
        reach = seq.shape.lengths[f].sum() + seq.shape.radii[f].max() + 6.0
        for k in range(seq.frames):
            fr = ob._frame(seq.shape, seq.poses[k], f, seq.masks[k], fa, reach)
            assert ob.violations(fr.observed, fr.clean, fr.count)[0] == 0


def test_the_search_finds_a_consistent_pose_from_a_bent_start(short_sequence):
    seq = short_sequence
    f = 2
    reach = seq.shape.lengths[f].sum() + seq.shape.radii[f].max() + 6.0
    fr = ob._frame(seq.shape, seq.poses[0], f, seq.masks[0], forearm_length(seq.image_size), reach)
    start = seq.poses[0].copy()
    start[5 + 4 * f] += np.deg2rad(14.0)  # MCP
    start[5 + 4 * f + 2] += np.deg2rad(10.0)  # PIP
    v0, _ = ob._scores(seq.shape, start[None], f, fr)
    assert v0[0] > 0
    pose, v = ob.fit_finger(seq.shape, start[None], f, fr)
    assert v == 0
    c = 5 + 4 * f
    assert abs(pose[c + 3] - 2 / 3 * pose[c + 2]) <= np.deg2rad(30.0) + 1e-9


def test_a_much_longer_distal_phalanx_is_ruled_out_by_the_silhouettes(short_sequence):
    seq = short_sequence
    f, j = 1, 2
    true_r = seq.shape.lengths[f, j]
    res = ob.length_consistency(
        seq.shape, seq.poses, seq.masks, f, j, [true_r * 1.25], forearm_length(seq.image_size)
    )
    i_true = int(np.flatnonzero(res.lengths == true_r)[0])
    i_long = 1 - i_true
    assert res.consistent[i_true] and res.rules_ok[i_long]
    assert not res.consistent[i_long] and res.ruled_out_at[i_long] is not None
    assert res.span() == 0.0


def test_the_command_writes_json_csv_and_png(tmp_path, capsys):
    out = tmp_path / "obs"
    rc = ob.main(
        ["--scenarios", "finger-bend", "--fingers", "little", "--out", str(out)]  # fmt: skip
    )
    assert rc == 0
    doc = json.loads((out / "observability.json").read_text())
    rows = doc["runs"][0]["phalanges"]
    assert len(rows) == 3 and all(0.0 <= r["span_ratio"] <= 1.0 for r in rows)
    for r in rows:  # the true length is always among the consistent ones
        assert r["consistent"][r["tried_px"].index(r["true_px"])]
    assert (out / "observability.png").stat().st_size > 0
    assert len((out / "observability.csv").read_text().splitlines()) == 4
    assert "mean span / initial width" in capsys.readouterr().out
    for bad in (["--jobs", "0"], ["--seeds", "-1"], ["--radius-factors", "0"]):
        with pytest.raises(SystemExit) as exc:
            ob.main(["--out", str(out), *bad])
        assert exc.value.code == 2
    afile = tmp_path / "a-file"
    afile.write_text("x")
    with pytest.raises(SystemExit) as exc:  # a usage error, before any work
        ob.main(["--out", str(afile), "--fingers", "little"])
    assert exc.value.code == 2
    assert "exists and is not a directory" in capsys.readouterr().err
    assert afile.read_text() == "x"


def test_uniform_radii_have_no_width_step_and_their_truth_is_consistent(short_sequence):
    shape, masks = ob.uniform_radii_sequence(short_sequence)
    assert np.allclose(shape.radii, shape.radii[:, :1])
    assert np.allclose(shape.radii.mean(axis=1), short_sequence.shape.radii.mean(axis=1))
    assert masks.shape == short_sequence.masks.shape
    fa = forearm_length(short_sequence.image_size)
    for k in (0, 5):
        fr = ob._frame(shape, short_sequence.poses[k], 3, masks[k], fa, 60.0)
        assert ob.violations(fr.observed, fr.clean, fr.count)[0] == 0
