"""The fast thesis experiments at their default seed, their figures, and the registry.

The criteria are those of the slow suite (tests/test_experiments_slow.py), which runs
every experiment on ten further seeds.
"""

from __future__ import annotations

import json

import pytest

from artipose.experiments import EXPERIMENTS, run_experiment

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _assert_png(path) -> None:
    assert path.is_file(), path
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE, path
    assert len(data) > 1000, path


def test_multi_candidate(tmp_path):
    """Fig. 5.18: the depth flip splits the region; |θ2 - θ3| <= π/6 prunes it to one."""
    m = run_experiment("multi-candidate", out=tmp_path)
    assert m["experiment"] == "multi-candidate"
    assert m["seed"] == EXPERIMENTS["multi-candidate"].default_seed
    assert m["max_regions"] >= 2, m["regions_per_frame"]
    assert m["final_regions"] == 1, m["regions_per_frame"]
    assert m["containment"] == 1.0, m["uncontained_frames"]
    assert len(m["regions_per_frame"]) == m["frames"]
    json.dumps(m)  # metrics.json must be writable
    _assert_png(tmp_path / "multi_candidate.png")
    _assert_png(tmp_path / "multi_candidate_regions.png")  # drawn when regions split


def test_static(tmp_path):
    """Fig. 4.15 vs 5.7: the EKF's σ(r3) shrinks around a wrong value; the ellipsoid's
    range of r3 is kept."""
    m = run_experiment("static", out=tmp_path)
    assert m["seed"] == EXPERIMENTS["static"].default_seed
    assert m["ekf_std_ratio"] < 0.5, m
    assert m["ekf_bias_sigmas"] > 2, m
    assert m["ellipsoid_width_ratio"] >= 0.9, m
    assert m["ellipsoid_containment"] == 1.0, m
    json.dumps(m)
    _assert_png(tmp_path / "static_ekf.png")
    _assert_png(tmp_path / "static_ellipsoid.png")


def test_no_figures_without_out(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    run_experiment("multi-candidate")
    assert list(tmp_path.iterdir()) == []


def test_out_directory_is_created(tmp_path):
    out = tmp_path / "a" / "b"
    run_experiment("multi-candidate", out=out)
    _assert_png(out / "multi_candidate.png")


def test_unknown_experiment_lists_known_names():
    with pytest.raises(ValueError, match="unknown experiment 'no-such'") as err:
        run_experiment("no-such")
    for name in EXPERIMENTS:
        assert name in str(err.value)


def test_registry():
    assert set(EXPERIMENTS) == {
        "ekf-truncation",
        "ekf-multi",
        "static",
        "ellipsoid",
        "multi-candidate",
        "sizes",
        "ekf-vs-ellipsoid",
    }
    for name, exp in EXPERIMENTS.items():
        assert exp.name == name
        assert exp.summary
        assert callable(exp.run)
