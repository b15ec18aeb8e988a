"""The benchmark script (artipose.bench) runs, prints its table and writes its JSON."""

from __future__ import annotations

import json

import pytest

from artipose import bench, kernels


def test_bench_writes_table_and_json(tmp_path, capsys):
    path = tmp_path / "sub" / "bench.json"
    code = bench.main(["--frames", "12", "--repeat", "2", "--json", str(path), "--no-pin"])
    assert code == 0
    out = capsys.readouterr().out
    for name in ("ellipsoid-one-region", "ellipsoid-multi-region", "ekf-beam1", "ekf-beam4-mirror"):
        assert name in out
    assert "OMP_NUM_THREADS" in out and ">= 300" in out and ">= 5,000" in out
    data = json.loads(path.read_text())
    assert data["frames"] == 12 and data["repeat"] == 2
    assert [r["name"] for r in data["results"]] == [
        "ellipsoid-one-region",
        "ellipsoid-multi-region",
        "ellipsoid-cut-one-region",
        "ellipsoid-cut-multi-region",
        "ekf-beam1",
        "ekf-beam4-mirror",
    ]
    for r in data["results"]:
        assert len(r["seconds"]) == 2
        assert r["best_seconds"] == min(r["seconds"]) > 0
        assert r["frames_per_second"] == pytest.approx(12 / r["best_seconds"])
        assert r["counts"]["max"] >= 1
    assert data["results"][4]["counts"]["max"] == 1  # beam 1: a single hypothesis


def test_bench_one_region_motion_keeps_one_region():
    (result,) = bench.run_benchmarks(150, 1, only=["ellipsoid-one-region"])
    assert result.counts["max"] == 1


@pytest.mark.parametrize("kernel", ["numpy", "auto"])
def test_bench_kernel_setting_is_reported(kernel, tmp_path, capsys):
    """Both fusion paths run the same workload: the same region counts, and the header and
    the JSON say which path ran."""
    path = tmp_path / "bench.json"
    argv = ["--frames", "40", "--repeat", "1", "--only", "ellipsoid-multi-region"]
    assert bench.main([*argv, "--kernel", kernel, "--json", str(path), "--no-pin"]) == 0
    out = capsys.readouterr().out
    data = json.loads(path.read_text())
    expected = "numba" if kernel == "auto" and kernels.AVAILABLE else "numpy"
    assert data["kernel"].startswith(expected)
    assert f"ellipsoid kernels: {data['kernel']}" in out
    (reference,) = bench.run_benchmarks(40, 1, only=["ellipsoid-multi-region"], kernel="numpy")
    assert data["results"][0]["counts"] == reference.counts


@pytest.mark.parametrize(
    "argv", [["--frames", "1"], ["--repeat", "0"], ["--only", "nope"], ["--kernel", "c"]]
)
def test_bench_rejects_bad_arguments(argv, capsys):
    with pytest.raises(SystemExit) as err:
        bench.main([*argv, "--no-pin"])
    assert err.value.code == 2
    assert "error" in capsys.readouterr().err


def test_bench_run_section_times_both_stages(tmp_path, capsys):
    """``--only run``: one row per scenario with stage 1, stage 2 and their sum per frame."""
    path = tmp_path / "run.json"
    code = bench.main(["--only", "run", "--track-frames", "2", "--json", str(path), "--no-pin"])
    assert code == 0
    out = capsys.readouterr().out
    assert "stage 1 + stage 2" in out and "<= 0.3 s" in out
    rows = json.loads(path.read_text())["run"]
    assert [r["scenario"] for r in rows] == [
        "wrist-rotation",
        "finger-bend",
        "sudden-occlusion",
        "random",
    ]
    for r in rows:
        assert r["frames"] == 2
        assert r["seconds_per_frame"] == pytest.approx(
            r["stage1_seconds_per_frame"] + r["stage2_seconds_per_frame"]
        )
        assert r["stage1_seconds_per_frame"] > 0 and r["stage2_seconds_per_frame"] > 0


def test_bench_unknown_workload_lists_every_name_before_any_work(capsys):
    with pytest.raises(SystemExit) as err:
        bench.main(["--only", "track", "nope", "--no-pin"])
    assert err.value.code == 2
    line = capsys.readouterr().err.strip().splitlines()[-1]
    assert "unknown workload(s) nope" in line
    assert line.endswith("ekf-beam4-mirror, track, run")
