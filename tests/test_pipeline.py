"""The combined system end to end: ``artipose run`` (artipose.pipeline, artipose.cli) on a
short simulated sequence, its outputs against the truth beside it, and bad inputs."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest
import test_report  # tests/ is on the path: the report's page helpers
from test_track import error_line

from artipose.cli import main
from artipose.hand import KEYPOINT_NAMES, default_hand
from artipose.handsim import load_truth, make_hand_sequence, write_sequence
from artipose.pipeline import default_sequence, run_pipeline

browser = test_report.browser  # the headless-Chromium fixture (skips without Chromium)

FRAMES = 8


def run(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["run", *argv])
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def sequence(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("seq") / "finger-bend"
    write_sequence(make_hand_sequence("finger-bend", 3, frames=FRAMES), folder, progress=False)
    return folder


@pytest.fixture(scope="module")
def result(sequence, tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    code, stdout, err = run(str(sequence), "--out", str(out), "--mask")
    assert code == 0, err
    return out, stdout


def test_run_writes_both_stages(result):
    out, stdout = result
    for name in ("refined.json", "keypoints.json", "keypoints.csv", "lengths.png", "angles.png"):
        assert (out / name).stat().st_size > 0, name
    for name in ("poses.json", "overlay.mp4", "beam_tree.png", "metrics.json"):
        assert (out / "stage1" / name).exists(), name
    assert "rough" in stdout and "refined" in stdout and "lengths" in stdout
    assert not [p for p in out.rglob(".*") if p.is_file()]  # no temporary file left


def test_refined_json_bounds_are_ordered_and_inside_the_initial_ones(result):
    out, _ = result
    doc = json.loads((out / "refined.json").read_text())
    assert [f["finger"] for f in doc["fingers"]] == ["thumb", "index", "middle", "ring", "little"]
    for f in doc["fingers"]:
        init = np.asarray(f["initial_lengths_px"])
        final = np.asarray(f["final_lengths_px"])
        assert np.all(final[:, 0] <= final[:, 1])
        assert np.all(final[:, 0] >= init[:, 0] - 1e-9) and np.all(final[:, 1] <= init[:, 1] + 1e-9)
        assert len(f["frames"]) == FRAMES
        for fr in f["frames"]:
            if fr["regions"]:
                for lo, hi in fr["angles"].values():
                    assert lo <= hi
        rejected = [fr["frame"] for fr in f["frames"] if fr["rejected"]]
        assert f["rejected_frames"] == rejected
        assert all(fr["observed"] is not None for fr in f["frames"] if fr["rejected"])


def test_refined_json_holds_the_refined_angles_of_keypoints_json(result):
    """The refined angles in refined.json are the pose keypoints.json draws: the refined
    hand's forward kinematics at them (with the path's palm) gives its 3-D keypoints; the
    flexions lie within their frame's bounds."""
    from dataclasses import replace

    from artipose.hand import ANGLE_NAMES, keypoints

    out, _ = result
    doc = json.loads((out / "refined.json").read_text())
    kp = json.loads((out / "keypoints.json").read_text())
    poses = json.loads((out / "stage1" / "poses.json").read_text())
    stage1 = poses["shape"]
    shape = replace(
        default_hand(stage1["palm_length"]),
        lengths=np.array([np.mean(f["final_lengths_px"], axis=1) for f in doc["fingers"]]),
        radii=np.asarray(stage1["radii"], float),
        bases=np.asarray(stage1["bases"], float),
        palm_half_thickness=stage1["palm_half_thickness"],
        side=stage1["side"],
    )
    compared = 0
    for k, row in enumerate(kp["frames"]):
        if row["keypoints"] is None:
            assert all("refined" not in f["frames"][k] for f in doc["fingers"])
            continue
        pose = np.asarray(poses["smoothed_path"][k]["pose"], float).copy()
        for f in doc["fingers"]:
            fr = f["frames"][k]
            for name, value in fr["refined"].items():
                pose[5 + ANGLE_NAMES.index(name)] = value
            if fr["regions"]:
                for name, (lo, hi) in fr["angles"].items():
                    assert lo - 1e-9 <= fr["refined"][name] <= hi + 1e-9
        xyz = keypoints(shape, pose)
        xyz[:, 2] -= xyz[0, 2]
        np.testing.assert_allclose(xyz, [p["xyz"] for p in row["keypoints"]], atol=1e-6)
        compared += 1
    assert compared >= FRAMES - 1


def test_metrics_compare_rough_and_refined_against_the_truth(result, sequence):
    out, _ = result
    m = json.loads((out / "metrics.json").read_text())
    truth = load_truth(sequence / "truth.json")
    keys = {"mean_keypoint_error_rel", "mean_joint_angle_error_deg", "lost_frames"}
    assert keys <= set(m["rough"]) and keys <= set(m["refined"])
    true = np.asarray(truth["lengths"])
    final = np.asarray(m["lengths"]["final_px"])
    inside = (final[..., 0] <= true) & (true <= final[..., 1])
    assert m["lengths"]["contained_fraction"] == pytest.approx(inside.mean())
    assert inside.all()  # guaranteed bounds hold every true length
    assert np.allclose(m["lengths"]["true_px"], true)
    # the refined angles are a fit from stage 1's (not stage 1's clipped), so a short
    # opening where stage 1 is already close may lose a little; it never loses much
    # (the improvement is measured over the scenarios by `python -m artipose.pipeline`)
    assert m["refined"]["mean_flexion_error_deg"] <= m["rough"]["mean_flexion_error_deg"] + 0.5
    assert (
        m["refined"]["mean_joint_angle_error_deg"] <= m["rough"]["mean_joint_angle_error_deg"] + 0.5
    )


def test_keypoints_csv_has_every_frame_and_keypoint(result):
    out, _ = result
    with (out / "keypoints.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == FRAMES * 21
    assert [r["keypoint"] for r in rows[:21]] == list(KEYPOINT_NAMES)
    doc = json.loads((out / "keypoints.json").read_text())
    # the description of the coordinates apart from the frames' own frame numbers
    assert sorted(doc) == ["coordinates", "frames", "keypoint_names"]
    assert [f["frame"] for f in doc["frames"]] == list(range(FRAMES))
    kp = doc["frames"][0]["keypoints"]
    assert kp[0]["xyz"][2] == pytest.approx(0.0)  # depth relative to the wrist
    for p in kp[2:5]:  # thumb joints beyond its base: the depth range sampled over the
        lo, hi = p["depth_range"]  # regions (a sample, not a bound, README), of some width
        assert lo <= hi and np.isfinite([lo, hi]).all()
    assert all(p["depth_range"] == [None, None] for p in kp[:2])  # wrist, thumb base: none


def test_default_sequence_is_bundled():
    folder = default_sequence()
    assert (folder / "truth.json").is_file()
    assert len(sorted(folder.glob("*.png"))) == len(load_truth(folder / "truth.json")["frames"])


def test_run_library_call_matches_the_command(sequence, result, tmp_path):
    out, stdout = result
    rep = run_pipeline(sequence, tmp_path, as_mask=True, progress=False)
    m = json.loads((out / "metrics.json").read_text())
    assert rep.metrics["lengths"]["contained_fraction"] == m["lengths"]["contained_fraction"]
    assert rep.metrics["refined"]["mean_joint_angle_error_deg"] == pytest.approx(
        m["refined"]["mean_joint_angle_error_deg"]
    )
    # the bound widths of the summary, against the regions themselves: a length bound
    # only narrows, and no flexion bound is wider than the constraints allow
    s, ref = rep.summary, rep.refinement
    assert 0 < s["length_width_px"] <= s["initial_length_width_px"] + 1e-9
    assert 0 < s["angle_width_deg"] <= s["joint_range_deg"] + 1e-9
    final = ref.final_lengths()
    assert s["length_width_px"] == pytest.approx(np.mean(final[..., 1] - final[..., 0]))
    widths = np.concatenate(
        [np.ravel(np.diff(np.stack(ft.bounds(), -1)[:, :3], axis=-1)) for ft in ref.fingers]
    )
    widths = widths[np.isfinite(widths)]
    assert s["angle_width_deg"] == pytest.approx(np.degrees(widths.mean()))
    assert 0 <= s["rejected_finger_frames"] <= s["observed_finger_frames"]
    assert s["rejected_finger_frames"] == sum(int(ft.rejected.sum()) for ft in ref.fingers)
    for ft in ref.fingers:  # only an observed finger-frame can be rejected
        seen = np.array([o is not None for o in ft.observations])
        assert not (ft.rejected & ~seen).any()
    # the finger itself seen: a protrusion's end matched or an axis line beyond the
    # base's two; the rest of the observed finger-frames saw its base only
    itself = sum(
        o is not None and (o.joint > 0 or len(o.lines) > 2)
        for ft in ref.fingers
        for o in ft.observations
    )
    assert s["seen_finger_frames"] == itself <= s["observed_finger_frames"]
    assert f"the finger itself seen in {itself} of them" in stdout
    # the regions line: per finger the share of frames holding the whole true state
    held = ", ".join(f"{f} {v:.0%}" for f, v in m["state_containment"].items() if v is not None)
    assert (
        f"  regions  hold the finger's whole true state (base, plane, angles, lengths) in {held}"
        in stdout
    )


def test_missing_input_is_one_line_error(tmp_path):
    code, _, err = run(str(tmp_path / "nothing"), "--out", str(tmp_path / "o"))
    assert code == 2
    assert "nothing" in error_line(err)


def test_bad_constraints_file_is_refused_before_tracking(sequence, tmp_path):
    bad = tmp_path / "hand.toml"
    bad.write_text("[finger.index]\nrules = ['theta9 <= 1']\n")
    code, _, err = run(str(sequence), "--out", str(tmp_path / "o"), "--constraints", str(bad))
    assert code == 2
    line = error_line(err)
    assert "hand.toml" in line
    assert not (tmp_path / "o" / "stage1").exists()


def test_run_report_holds_both_stages(result):
    """``report.html`` of a run: stage 1's frames with stage 2's bounds of the 15 phalanx
    lengths and 15 flexion angles (one band per region), the true lengths as lines, and
    each finger's regions in every frame's table."""
    out, _ = result
    data = test_report.Page((out / "report.html").read_text(encoding="utf-8")).data()
    groups = [r["group"] for r in data["ranges"]]
    assert groups.count("stage 2: phalanx lengths (px)") == 15
    assert groups.count("stage 2: flexion angles (deg)") == 15
    refined = json.loads((out / "refined.json").read_text())
    final = {
        f"{f['finger']} {name}": f["final_lengths_px"][j]
        for f in refined["fingers"]
        for j, name in enumerate(f["phalanges"])
    }
    for r in data["ranges"]:
        if r["group"] == "stage 2: phalanx lengths (px)":
            lo = np.asarray(r["lower"], dtype=float)[-1]
            hi = np.asarray(r["upper"], dtype=float)[-1]
            assert np.nanmin(lo) == pytest.approx(final[r["name"]][0])
            assert np.nanmax(hi) == pytest.approx(final[r["name"]][1])
            assert r["truth"] is not None
    assert len(data["frames"]) == FRAMES
    for rows in data["hypotheses"]:
        assert sum(str(row.get("#", "")).startswith("stage 2") for row in rows) == 5


def test_run_report_in_chromium(result, browser):
    """The run's page loads in headless Chromium without an error and the slider moves
    every chart's marker (skipped, saying why, where Chromium is not installed)."""
    out, _ = result
    test_report.load(browser, out / "report.html")
    s0 = test_report.state(browser)
    browser.execute_script(
        "var s = document.getElementById('frame'); s.value = '3';"
        "s.dispatchEvent(new Event('input', {bubbles: true}));"
    )
    s3 = test_report.state(browser)
    assert s3["number"] == "3" and s3["src"] != s0["src"]
    assert s0["charts"] >= 30
    assert all(b > a for a, b in zip(s0["markers"], s3["markers"], strict=True))
    assert browser.execute_script("return window.__errors") == []


def test_known_joints_command_reports_containment_and_width(tmp_path):
    """``python -m artipose.pipeline --known-joints NOISE`` prints and writes the length
    bounds that stage 2 reaches from the true joints, each run holding its true lengths."""
    from artipose.pipeline import main as pipeline_main

    path = tmp_path / "known.json"
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        code = pipeline_main(
            ["--known-joints", "1.5", "--scenarios", "finger-bend", "--seeds", "0"]
            + ["--joints", "base-tip", "--set", "length_spread=0.2", "--json", str(path)]
        )
    assert code == 0
    data = json.loads(path.read_text())
    (row,) = data["runs"]
    assert row["joints"] == "base-tip" and row["contained_fraction"] == 1.0
    assert path.with_suffix(".png").stat().st_size > 0
    # the stage-2 setting reached the estimator: initial bounds of ±20 % of the model
    # hand (the truth is within 15 %)
    model = default_hand(make_hand_sequence("finger-bend", 0, frames=1).shape.palm_length)
    assert row["initial_mean_width_px"] == pytest.approx(0.4 * model.lengths.mean())
    (summary,) = data["summary"]
    assert 0.0 < summary["width_ratio"] <= 1.0 + 1e-9
    assert "ratio" in out.getvalue().splitlines()[-1]


def test_known_joints_refuses_a_non_positive_noise():
    from artipose.pipeline import main as pipeline_main

    with contextlib.redirect_stderr(io.StringIO()) as err, pytest.raises(SystemExit) as exc:
        pipeline_main(["--known-joints", "0"])
    assert exc.value.code == 2 and "--known-joints must be positive" in err.getvalue()


def test_joints_without_known_joints_is_refused():
    from artipose.pipeline import main as pipeline_main

    with contextlib.redirect_stderr(io.StringIO()) as err, pytest.raises(SystemExit) as exc:
        pipeline_main(["--joints", "base-tip", "--seeds", "0"])
    assert exc.value.code == 2 and "--joints applies with --known-joints only" in err.getvalue()


@pytest.mark.parametrize("name", ["root_bound", "tip_bound", "line_bound", "orientation_bound"])
def test_known_joints_refuses_a_setting_it_does_not_read(name):
    from artipose.pipeline import main as pipeline_main

    with contextlib.redirect_stderr(io.StringIO()) as err, pytest.raises(SystemExit) as exc:
        pipeline_main(["--known-joints", "1", "--set", f"{name}=0.1"])
    text = err.getvalue()
    assert exc.value.code == 2 and f"--set {name} has no effect with --known-joints" in text
    assert "rotation_change" in text and len(text.strip().splitlines()[-1]) > 0


@pytest.mark.parametrize(
    "item, message",
    [
        ("speed=1", "NAME one of root_bound"),
        ("tip_bound", "expected NAME=VALUE"),
        ("tip_bound=wide", "'wide' is not a number"),
        ("angle_change=-1", "finite and non-negative"),
        ("angle_change=nan", "finite and non-negative"),
    ],
)
def test_stage_two_settings_are_checked(item, message):
    from artipose.pipeline import main as pipeline_main
    from artipose.pipeline import parse_refine_overrides

    with pytest.raises(ValueError, match=message):
        parse_refine_overrides([item])
    with contextlib.redirect_stderr(io.StringIO()) as err, pytest.raises(SystemExit) as exc:
        pipeline_main(["--set", item])
    assert exc.value.code == 2 and message in err.getvalue()


def test_library_callers_get_a_bad_setting_refused_before_any_work(monkeypatch):
    """``evaluate_scenarios`` and ``evaluate_known_joints`` refuse an unknown
    ``HandRefineConfig`` field before they simulate or track anything."""
    from artipose import pipeline, track

    def no_work(*args, **kwargs):
        raise AssertionError("work started")

    monkeypatch.setattr(track, "map_jobs", no_work)
    with pytest.raises(TypeError, match="speed"):
        pipeline.evaluate_scenarios(["random"], [0], overrides={"speed": 1.0})
    with pytest.raises(TypeError, match="speed"):
        pipeline.evaluate_known_joints(["random"], [0], 1.0, overrides={"speed": 1.0})


def test_summarise_over_runs():
    """The criteria over runs from per-run metrics made up here: containment over every
    phalanx, the width ratio of the means, and per scenario the means over seeds."""
    from artipose.pipeline import summarise

    def run(scenario, contained, width, rough, refined, kp_rough, kp_ref):
        errors = {
            which: {
                "mean_joint_angle_error_deg": a,
                "mean_flexion_error_deg": a + 1.0,
                "mean_keypoint_error_rel": k,
            }
            for which, a, k in (("rough", rough, kp_rough), ("refined", refined, kp_ref))
        }
        return {
            "scenario": scenario,
            "lengths": {
                "contained": {"index": dict(enumerate(contained))},
                "mean_width_px": width,
                "initial_mean_width_px": 10.0,
            },
            "stage2_seconds_per_frame": 0.1,
            "state_containment": {"index": contained.count(True) / 3, "thumb": None},
            **errors,
        }

    rows = [
        run("a", [True, True, False], 4.0, 8.0, 7.0, 0.10, 0.08),
        run("a", [True, True, True], 6.0, 6.0, 6.5, 0.20, 0.16),
        run("b", [True, False, True], 5.0, 9.0, 9.5, None, 0.30),
    ]
    s = summarise(rows)
    assert s["runs"] == 3 and s["length_containment"] == pytest.approx(7 / 9)
    assert s["width_ratio"] == pytest.approx(0.5)
    assert s["state_containment"] == pytest.approx(7 / 9)  # the fingers with regions
    a, b = s["scenarios"]["a"], s["scenarios"]["b"]
    assert a["rough_angle_error_deg"] == 7.0 and a["refined_angle_error_deg"] == 6.75
    assert a["refined_lower"] and not b["refined_lower"]
    assert a["rough_keypoint_error_rel"] == pytest.approx(0.15)
    assert a["refined_keypoint_error_rel"] == pytest.approx(0.12)
    assert math.isnan(b["rough_keypoint_error_rel"]) and b["refined_keypoint_error_rel"] == 0.3


def test_run_quiet_prints_nothing(sequence, tmp_path):
    code, stdout, err = run(str(sequence), "--out", str(tmp_path / "q"), "--mask", "--quiet")
    assert code == 0 and stdout == "" and err == ""
    assert (tmp_path / "q" / "refined.json").is_file() and (
        tmp_path / "q" / "report.html"
    ).is_file()


def test_run_names_an_unreadable_frame_and_a_restart(sequence, tmp_path):
    """`run` lists the frames it could not read and those where the track started again,
    as `track` does: frame 2 a corrupt file, frames 3-5 without a hand (the track ends),
    frame 6 the first frame's open palm again."""
    folder = tmp_path / "damaged"
    folder.mkdir()
    names = sorted(p.name for p in sequence.glob("*.png"))
    order = [names[0], names[1], None, "black", "black", "black", names[0], names[1]]
    for k, src in enumerate(order):
        target = folder / f"{k:04d}.png"
        if src is None:
            target.write_bytes(b"\x89PNG\r\n\x1a\n" + b"\x00" * 40)
        elif src == "black":
            iio.imwrite(target, np.zeros((240, 320), np.uint8))
        else:
            target.write_bytes((sequence / src).read_bytes())
    code, stdout, err = run(str(folder), "--out", str(tmp_path / "out"), "--mask")
    assert code == 0, err
    lines = stdout.splitlines()
    assert "  unreadable: 0002.png (not a readable image" in stdout
    (restart,) = [line for line in lines if line.startswith("  started again: ")]
    assert restart == "  started again: 0006.png (initialised)"  # named as the input names it
    summary = json.loads((tmp_path / "out" / "stage1" / "poses.json").read_text())
    assert [f["status"] for f in summary["frames"]][2:7] == [
        "unreadable",
        *["no hand"] * 3,
        "initialised",
    ]


def test_run_dark_hand_needs_an_input(tmp_path):
    """The bundled sequence's frames are masks: --dark-hand without INPUT is refused."""
    code, _, err = run("--out", str(tmp_path / "d"), "--dark-hand")
    assert code == 2 and "--dark-hand needs INPUT" in err
    assert not (tmp_path / "d").exists()
