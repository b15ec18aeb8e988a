"""End-to-end tests of the command line (artipose.cli.main) on the chain3 example."""

from __future__ import annotations

import csv
import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import artipose
from artipose import kernels
from artipose.cli import main
from artipose.experiments import EXPERIMENTS

ROOT = Path(__file__).resolve().parents[1]
CHAIN3 = ROOT / "examples" / "chain3"
PNG = b"\x89PNG\r\n\x1a\n"
FRAMES = 30  # the first frames of the example, to keep the runs short


@pytest.fixture(scope="module")
def short(tmp_path_factory) -> tuple[Path, Path]:
    """The chain3 model and its first FRAMES frames of observations."""
    d = tmp_path_factory.mktemp("chain3")
    lines = (CHAIN3 / "observations.csv").read_text().splitlines()
    kept = [s for s in lines if not s[:1].isdigit() or int(s.split(",")[0]) < FRAMES]
    (d / "observations.csv").write_text("\n".join(kept) + "\n")
    return CHAIN3 / "model.toml", d / "observations.csv"


def truth(frame: int) -> dict[str, float]:
    with open(CHAIN3 / "truth.csv", newline="") as fh:
        for row in csv.DictReader(fh):
            if int(row["frame"]) == frame:
                return {k: float(v) for k, v in row.items() if k != "frame"}
    raise KeyError(frame)


def refine(model, observations, out, *extra) -> int:
    return main(["refine", str(model), str(observations), "--out", str(out), *extra])


def one_line_error(capsys) -> str:
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("artipose: error: "), err
    return lines[0]


# ------------------------------------------------------------------------------ refine


def test_refine_ellipsoid(short, tmp_path, capsys):
    model, obs = short
    out = tmp_path / "out" / "ellipsoid"  # parents are created
    assert refine(model, obs, out, "--method", "ellipsoid", "--quiet") == 0
    assert capsys.readouterr().out == ""  # --quiet: no summary

    est = json.loads((out / "estimate.json").read_text())
    assert est["method"] == "ellipsoid"
    assert est["model"] == str(model) and est["observations"] == str(obs)
    names = est["names"]
    expected = {"theta1", "theta2", "theta3", "r1", "r2", "r3", "theta_star2", "theta_star3"}
    assert set(names) == expected
    frames = [f["frame"] for f in est["frames"]]
    assert frames == list(range(FRAMES))  # the example hides joints, not whole early frames
    for frame in est["frames"]:
        assert frame["regions"]
        for region in frame["regions"]:
            assert set(region) >= {"center", "lower", "upper"}
            for key in ("center", "lower", "upper"):
                assert set(region[key]) == set(names)
            for s in names:
                assert region["lower"][s] <= region["center"][s] + 1e-9
                assert region["center"][s] <= region["upper"][s] + 1e-9

    # the final ranges contain the true lengths (and some region holds all of them)
    true = truth(frames[-1])
    final = est["frames"][-1]["regions"]
    for s in ("r1", "r2", "r3"):
        assert min(r["lower"][s] for r in final) <= true[s] <= max(r["upper"][s] for r in final)
    assert any(
        all(r["lower"][s] - 1e-9 <= true[s] <= r["upper"][s] + 1e-9 for s in ("r1", "r2", "r3"))
        for r in final
    )

    summary = json.loads((out / "summary.json").read_text())
    assert summary["method"] == "ellipsoid"
    assert summary["frames"] == FRAMES
    assert summary["seconds_per_frame"] > 0
    assert set(summary["final_bounds"]) == set(names)
    for s in ("r1", "r2", "r3"):
        lo, hi = summary["final_bounds"][s]
        assert lo <= true[s] <= hi

    assert (out / "ranges.png").read_bytes()[:8] == PNG
    assert (out / "regions.png").exists() == (summary["max_regions"] > 1)
    if summary["max_regions"] > 1:
        assert (out / "regions.png").read_bytes()[:8] == PNG


def test_refine_ekf(short, tmp_path, capsys):
    model, obs = short
    out = tmp_path / "ekf"
    assert refine(model, obs, out, "--method", "ekf", "--beam", "3") == 0
    captured = capsys.readouterr()
    assert "wrote" in captured.out and "ekf.png" in captured.out
    assert "ekf" in captured.err  # the progress bar goes to stderr

    est = json.loads((out / "estimate.json").read_text())
    assert est["method"] == "ekf"
    names = est["names"]
    assert names == [
        "theta1",
        "theta2",
        "theta3",
        "dtheta1",
        "dtheta2",
        "dtheta3",
        "r1",
        "r2",
        "r3",
    ]
    assert len(est["frames"]) == FRAMES
    for frame in est["frames"]:
        assert 1 <= len(frame["hypotheses"]) <= 3
        for hyp in frame["hypotheses"]:
            assert set(hyp["mean"]) == set(names) and set(hyp["std"]) == set(names)
            assert all(v >= 0 for v in hyp["std"].values())

    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] == FRAMES and summary["seconds_per_frame"] > 0
    assert set(summary["final_mean"]) >= set(names) | {"theta_star2", "theta_star3"}
    assert set(summary["final_std"]) == set(summary["final_mean"])
    assert (out / "ekf.png").read_bytes()[:8] == PNG
    assert (out / "hypotheses.png").exists() == (summary["max_hypotheses"] > 1)


def test_refine_gaps_and_criterion(tmp_path, capsys):
    """A frame with no row at all is predicted through; --criterion det is accepted."""
    lines = (CHAIN3 / "observations.csv").read_text().splitlines()
    kept = [s for s in lines if not s[:1].isdigit() or int(s.split(",")[0]) in (0, 1, 2, 5, 6)]
    obs = tmp_path / "gaps.csv"
    obs.write_text("\n".join(kept) + "\n")
    out = tmp_path / "out"
    assert (
        refine(
            CHAIN3 / "model.toml",
            obs,
            out,
            "--method",
            "ellipsoid",
            "--criterion",
            "det",
            "--quiet",
        )
        == 0
    )
    est = json.loads((out / "estimate.json").read_text())
    assert [f["frame"] for f in est["frames"]] == [0, 1, 2, 5, 6]
    assert est["config"]["criterion"] == "det"
    assert est["config"]["kernel"] == ("numba" if kernels.AVAILABLE else "numpy")


def test_refine_names_the_frames_it_rejected(short, tmp_path, capsys):
    """Observations that no region is consistent with (here: a joint moved far out of
    reach in two frames) are left out (rule 3) and named in summary.json and the
    summary; when every observed frame is rejected the run is refused."""
    model, obs = short
    rows = obs.read_text().splitlines()
    moved = []
    for row in rows:
        cells = row.split(",")
        if cells[0] in ("7", "19") and cells[1] == "3":
            cells[2] = "900"  # the end of the chain 900 px out: longer than any lengths
        moved.append(",".join(cells))
    bad = tmp_path / "moved.csv"
    bad.write_text("\n".join(moved) + "\n")
    out = tmp_path / "out"
    assert refine(model, bad, out, "--method", "ellipsoid") == 0, capsys.readouterr().err
    printed = capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["rejected_frames"] == [7, 19]
    assert summary["observed_frames"] == FRAMES
    assert "note: 2 of 30 observed frames were rejected as outliers" in printed
    assert "frames 7, 19;" in printed
    true = truth(FRAMES - 1)
    for s in ("r1", "r2", "r3"):  # the other frames still hold the truth
        lo, hi = summary["final_bounds"][s]
        assert lo <= true[s] <= hi
    clean = tmp_path / "clean"
    assert refine(model, obs, clean, "--method", "ellipsoid", "--quiet") == 0
    assert json.loads((clean / "summary.json").read_text())["rejected_frames"] == []
    far = [row.rsplit(",", 1)[0] + ",900" if row[:1].isdigit() else row for row in rows]
    hopeless = tmp_path / "far.csv"
    hopeless.write_text("\n".join(far) + "\n")
    assert refine(model, hopeless, tmp_path / "x", "--method", "ellipsoid", "--quiet") == 2
    line = one_line_error(capsys)
    assert "far.csv: no frame is consistent with the model" in line
    assert not (tmp_path / "x").exists()


def test_refine_with_only_the_fixed_roots_rows_says_it_learnt_nothing(short, tmp_path, capsys):
    """Rows of the fixed root only are no observation: the summary says so, and an
    angle bound a turn wide is called unbounded."""
    model, obs = short
    rows = obs.read_text().splitlines()
    root_only = tmp_path / "root.csv"
    root_only.write_text(
        "\n".join(r for r in rows if not r[:1].isdigit() or r.split(",")[1] == "0") + "\n"
    )
    assert refine(model, root_only, tmp_path / "out", "--method", "ellipsoid") == 0
    printed = capsys.readouterr().out
    assert "note: no frame observes a joint other than the fixed root" in printed
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["observed_frames"] == 0 and summary["rejected_frames"] == []
    for name, (lo, hi) in summary["final_bounds"].items():
        line = next(s for s in printed.splitlines() if s.split()[:1] == [name])
        wide = name.startswith("theta") and hi - lo >= 2 * math.pi
        assert ("unbounded" in line) == wide, line
    assert "unbounded" in printed  # theta1 has no rule: with nothing seen the predictions open it


@pytest.mark.parametrize("example", ["chain3", "arm3d"])
def test_refine_truth_is_checked_and_drawn(tmp_path, capsys, example):
    """--truth: the summary counts the frames whose regions hold the true state (every one
    on the examples, whose bounds hold), and a truth moved out of the bounds is caught."""
    d = ROOT / "examples" / example
    args = ["refine", str(d / "model.toml"), str(d / "observations.csv"), "--method"]
    out = tmp_path / "ok"
    assert main([*args, "ellipsoid", "--truth", str(d / "truth.csv"), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    t = summary["truth"]
    assert t["frames"] == summary["frames"] and t["contained"] == t["frames"]
    assert f"truth: the regions hold it in {t['frames']} of {t['frames']} frames" in printed
    rows = (d / "truth.csv").read_text().splitlines()
    header = rows[0].split(",")
    r1 = header.index("r1")
    moved = [rows[0]]
    for row in rows[1:]:
        cells = row.split(",")
        if cells[0] in ("3", "4"):
            cells[r1] = str(float(cells[r1]) + 500.0)  # far outside every length bound
        moved.append(",".join(cells))
    bad = tmp_path / "moved.csv"
    bad.write_text("\n".join(moved) + "\n")
    out = tmp_path / "moved"
    assert main([*args, "ellipsoid", "--truth", str(bad), "--out", str(out), "--quiet"]) == 0
    t = json.loads((out / "summary.json").read_text())["truth"]
    assert t["not_contained_frames"] == [3, 4] and t["contained"] == t["frames"] - 2
    out = tmp_path / "ekf"  # the EKF draws it
    assert main([*args, "ekf", "--truth", str(d / "truth.csv"), "--out", str(out), "--quiet"]) == 0
    assert (out / "ekf.png").read_bytes()[:8] == PNG
    wrong = tmp_path / "wrong.csv"
    wrong.write_text("frame,theta9\n0,1\n")
    assert main([*args, "ellipsoid", "--truth", str(wrong), "--out", str(tmp_path / "x")]) == 2
    assert "wrong.csv:1: unexpected column(s) 'theta9'" in one_line_error(capsys)
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("example", ["chain3", "arm3d"])
def test_refine_ekf_truth_summary_from_its_own_estimate(tmp_path, capsys, example):
    """--truth with the EKF: the frames where some hypothesis holds every true parameter
    within 2 std, and the best hypothesis' mean error, recomputed here from estimate.json
    (3d: the true rotation taken relative to each hypothesis' orientation with SciPy's
    rotations)."""
    from scipy.spatial.transform import Rotation

    d = ROOT / "examples" / example
    out = tmp_path / "ekf"
    argv = ["refine", str(d / "model.toml"), str(d / "observations.csv"), "--method", "ekf"]
    assert main([*argv, "--truth", str(d / "truth.csv"), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    t = json.loads((out / "summary.json").read_text())["truth"]
    est = json.loads((out / "estimate.json").read_text())
    rows = (d / "truth.csv").read_text().split()
    header = rows[0].split(",")
    truth = {
        int(r.split(",")[0]): dict(zip(header, map(float, r.split(",")), strict=True))
        for r in rows[1:]
    }
    names = [n for n in header if n != "frame"]
    omega = ["omega_x", "omega_y", "omega_z"]

    def relative(item, x):
        x = dict(x)
        if omega[0] in x:
            w, *v = item["orientation"]
            q = Rotation.from_quat([*v, w])  # SciPy: scalar last
            rel = (q.inv() * Rotation.from_rotvec([x[n] for n in omega])).as_rotvec()
            x.update(zip(omega, rel, strict=True))
        return x

    held, errors = [], []
    for frame in est["frames"]:
        x = truth[frame["frame"]]
        ok = False
        for item in frame["hypotheses"]:
            rel = relative(item, x)
            if all(abs(item["mean"][n] - rel[n]) <= 2 * item["std"][n] for n in names):
                ok = True
                break
        held.append(ok)
        best = frame["hypotheses"][0]
        rel = relative(best, x)
        errors.append([abs(best["mean"][n] - rel[n]) for n in names])
    assert t["frames"] == len(est["frames"])
    assert t["within_2sigma"] == sum(held)
    missed = [f["frame"] for f, ok in zip(est["frames"], held, strict=True) if not ok]
    assert t["not_within_2sigma_frames"] == missed
    mean = np.mean(errors, axis=0)
    for n, v in zip(names, mean, strict=True):
        assert t["best_mean_abs_error"][n] == pytest.approx(v, rel=1e-9, abs=1e-12)
    assert f"in {sum(held)} of {len(held)} frames" in printed


def test_refine_chain_cut_keeps_the_truth_and_is_recorded(tmp_path, capsys):
    """--chain-cut: the final length bounds still hold the truth, the setting is in
    estimate.json, and it is refused with the EKF."""
    model, obs = CHAIN3 / "model.toml", CHAIN3 / "observations.csv"
    out = tmp_path / "cut"
    assert refine(model, obs, out, "--method", "ellipsoid", "--chain-cut", "--quiet") == 0
    est = json.loads((out / "estimate.json").read_text())
    assert est["config"]["chain_cut"] is True
    true = truth(est["frames"][-1]["frame"])
    final = est["frames"][-1]["regions"]
    for s in ("r1", "r2", "r3"):
        assert min(r["lower"][s] for r in final) <= true[s] <= max(r["upper"][s] for r in final)
    capsys.readouterr()
    assert refine(model, obs, tmp_path / "ekf", "--method", "ekf", "--chain-cut") == 2
    assert "--chain-cut applies to --method ellipsoid only" in one_line_error(capsys)
    assert not (tmp_path / "ekf").exists()


def test_refine_chain_cut_is_refused_for_a_3d_chain(tmp_path, capsys):
    arm3d = ROOT / "examples" / "arm3d"
    out = tmp_path / "cut3d"
    code = refine(
        arm3d / "model.toml",
        arm3d / "observations.csv",
        out,
        "--method",
        "ellipsoid",
        "--chain-cut",
    )
    assert code == 2
    assert "--chain-cut applies to 2d chains only" in one_line_error(capsys)
    assert not out.exists()


@pytest.mark.parametrize("method", ["ellipsoid", "ekf"])
def test_refine_arm3d(tmp_path, method):
    """The 3d example (free root, orientation estimated), its first frames, both methods."""
    arm3d = ROOT / "examples" / "arm3d"
    lines = (arm3d / "observations.csv").read_text().splitlines()
    kept = [s for s in lines if not s[:1].isdigit() or int(s.split(",")[0]) < 8]
    obs = tmp_path / "observations.csv"
    obs.write_text("\n".join(kept) + "\n")
    out = tmp_path / "out"
    assert refine(arm3d / "model.toml", obs, out, "--method", method, "--quiet") == 0
    est = json.loads((out / "estimate.json").read_text())
    assert {"u0", "v0", "omega_x", "omega_y", "omega_z", "r1", "r2"} <= set(est["names"])
    key = "regions" if method == "ellipsoid" else "hypotheses"
    last = est["frames"][-1]
    assert len(est["frames"]) == 8
    for item in last[key]:
        assert len(item["orientation"]) == 4
    if method == "ellipsoid":
        with open(arm3d / "truth.csv", newline="") as fh:
            true = {k: float(v) for k, v in list(csv.DictReader(fh))[7].items()}
        assert any(
            all(
                r["lower"][s] - 1e-9 <= true[s] <= r["upper"][s] + 1e-9
                for s in ("u0", "v0", "r1", "r2")
            )
            for r in last["regions"]
        )
    assert (out / ("ranges.png" if method == "ellipsoid" else "ekf.png")).exists()


# ------------------------------------------------------------------------------ bad input

MODEL_TEXT = (CHAIN3 / "model.toml").read_text()


def bad_model(tmp_path, old: str, new: str) -> Path:
    assert old in MODEL_TEXT
    path = tmp_path / "model.toml"
    path.write_text(MODEL_TEXT.replace(old, new, 1))
    return path


def bad_csv(tmp_path, row: str) -> tuple[Path, int]:
    """The example's observations with ``row`` inserted after the header; its line number."""
    lines = (CHAIN3 / "observations.csv").read_text().splitlines()
    at = lines.index("frame,joint,u") + 1
    lines.insert(at, row)
    path = tmp_path / "observations.csv"
    path.write_text("\n".join(lines) + "\n")
    return path, at + 1


def check_refused(capsys, argv_paths, out: Path, must: list[str]) -> str:
    model, obs = argv_paths
    code = refine(model, obs, out, "--method", "ellipsoid", "--quiet")
    assert code == 2
    line = one_line_error(capsys)
    for text in must:
        assert text in line, line
    assert not out.exists()
    return line


def test_missing_model(tmp_path, capsys):
    missing = tmp_path / "nope.toml"
    check_refused(
        capsys,
        (missing, CHAIN3 / "observations.csv"),
        tmp_path / "out",
        [str(missing), "no such file"],
    )


def test_missing_observations(tmp_path, capsys):
    missing = tmp_path / "nope.csv"
    check_refused(
        capsys, (CHAIN3 / "model.toml", missing), tmp_path / "out", [str(missing), "no such file"]
    )


def test_malformed_toml(tmp_path, capsys):
    model = bad_model(tmp_path, "[chain]\n", "[chain\n")
    line = check_refused(
        capsys, (model, CHAIN3 / "observations.csv"), tmp_path / "out", [str(model), "invalid TOML"]
    )
    assert re.search(re.escape(str(model)) + r":\d+:", line)


def test_unknown_parameter_in_rule(tmp_path, capsys):
    model = bad_model(tmp_path, '"60 <= r1 <= 80"', '"60 <= r9 <= 80"')
    check_refused(
        capsys, (model, CHAIN3 / "observations.csv"), tmp_path / "out", [str(model), "r9"]
    )


def test_empty_initial_region(tmp_path, capsys):
    model = bad_model(tmp_path, '"60 <= r1 <= 80"', '"85 <= r1 <= 90"')
    check_refused(
        capsys,
        (model, CHAIN3 / "observations.csv"),
        tmp_path / "out",
        [str(model), "empty initial region"],
    )


@pytest.mark.parametrize(
    ("old", "new", "text"),
    [
        ("theta1 = [0.31, 0.52]", "theta1 = [18, 30]", 'degrees? write ["18*deg", "30*deg"]'),
        ("theta1 = [0.31, 0.52]", "theta1 = [-6.3, 0]", "rad, within [-2*pi, 2*pi]"),
        ("angle_change = 0.10", "angle_change = 5", 'degrees? write "5*deg"'),
    ],
)
def test_angles_that_look_like_degrees_are_refused(tmp_path, capsys, old, new, text):
    """An angle beyond 2 pi, or a change of half a turn a frame, is a unit slip."""
    model = bad_model(tmp_path, old, new)
    check_refused(capsys, (model, CHAIN3 / "observations.csv"), tmp_path / "out", [text])


def test_model_checked_before_observations(tmp_path, capsys):
    """A bad model is reported even when the observations are missing too."""
    model = bad_model(tmp_path, '"60 <= r1 <= 80"', '"85 <= r1 <= 90"')
    line = check_refused(capsys, (model, tmp_path / "nope.csv"), tmp_path / "out", [str(model)])
    assert "nope.csv" not in line


@pytest.mark.parametrize(
    ("row", "text"),
    [
        ("0,7,12.5", "joint 7 out of range 0..3"),
        ("0,-1,12.5", "out of range"),
        ("0,1,abc", "u is not a number"),
        ("0,1,12,5", "got 4 (a decimal comma? write 12.5, not 12,5)"),
    ],
)
def test_bad_csv_row(tmp_path, capsys, row, text):
    obs, line_number = bad_csv(tmp_path, row)
    check_refused(
        capsys, (CHAIN3 / "model.toml", obs), tmp_path / "out", [f"{obs}:{line_number}:", text]
    )


def test_a_csv_with_another_separator_is_named(tmp_path, capsys):
    text = (CHAIN3 / "observations.csv").read_text().replace(",", ";")
    obs = tmp_path / "semicolons.csv"
    obs.write_text(text)
    line = check_refused(capsys, (CHAIN3 / "model.toml", obs), tmp_path / "out", [str(obs)])
    assert "the separator must be ',', not ';'" in line


def test_out_is_a_file(short, tmp_path, capsys):
    model, obs = short
    out = tmp_path / "file"
    out.write_text("x")
    assert refine(model, obs, out, "--method", "ekf", "--quiet") == 2
    assert "not a directory" in one_line_error(capsys)
    assert out.read_text() == "x"


@pytest.mark.parametrize(
    "extra",
    [
        ["--method", "kalman"],
        [],
        ["--method", "ellipsoid", "--beam", "2"],
        ["--method", "ekf", "--criterion", "det"],
        ["--method", "ekf", "--beam", "0"],
    ],
)
def test_bad_arguments(short, tmp_path, capsys, extra):
    model, obs = short
    out = tmp_path / "out"
    assert refine(model, obs, out, *extra) == 2
    one_line_error(capsys)
    assert not out.exists()


# ------------------------------------------------------------------------------ experiment


def test_experiment_list(capsys):
    assert main(["experiment", "--list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [s.split()[0] for s in lines] == list(EXPERIMENTS)
    for s, exp in zip(lines, EXPERIMENTS.values(), strict=True):
        assert exp.summary in s


def test_experiment_unknown(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["experiment", "no-such-thing", "--out", str(out)]) == 2
    line = one_line_error(capsys)
    assert "no-such-thing" in line
    for name in EXPERIMENTS:
        assert name in line
    assert not out.exists()


def test_experiment_needs_name_or_out(tmp_path, capsys):
    assert main(["experiment"]) == 2
    one_line_error(capsys)
    assert main(["experiment", "static"]) == 2
    assert "--out" in one_line_error(capsys)


def test_experiment_static(tmp_path, capsys):
    out = tmp_path / "static"
    assert main(["experiment", "static", "--out", str(out), "--seed", "3"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["experiment"] == "static" and metrics["seed"] == 3
    text = capsys.readouterr().out
    assert "static" in text and "metrics.json" in text
    assert "ellipsoid_containment" in text
    assert list(out.glob("*.png"))


# ------------------------------------------------------------------------------ the program


def test_version(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"artipose {artipose.__version__}"


def test_no_command(capsys):
    assert main([]) == 2
    one_line_error(capsys)


def test_python_m_artipose():
    env = dict(os.environ)
    src = str(ROOT / "src")
    env["PYTHONPATH"] = src + os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else src
    res = subprocess.run(
        [sys.executable, "-m", "artipose", "--version"],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
    )
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == f"artipose {artipose.__version__}"


def test_refine_into_a_folder_of_the_other_method_keeps_no_figure_of_it(tmp_path):
    """The EKF after the ellipsoid into one folder: the ellipsoid's ranges.png and
    regions.png go (they would describe another run), a file of the user's stays."""
    d = ROOT / "examples" / "chain3"
    argv = ["refine", str(d / "model.toml"), str(d / "observations.csv"), "--quiet"]
    out = tmp_path / "out"
    assert main([*argv, "--method", "ellipsoid", "--out", str(out)]) == 0
    assert (out / "ranges.png").is_file()
    (out / "notes.txt").write_text("mine")
    assert main([*argv, "--method", "ekf", "--out", str(out)]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert "ranges.png" not in names and "regions.png" not in names
    assert {"ekf.png", "estimate.json", "summary.json", "notes.txt"} <= set(names)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
