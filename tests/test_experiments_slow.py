"""Every thesis experiment on ten seeds other than the default one (slow: ``pytest -m slow``).

The experiments generate their motions, noise and initial estimates from the seed; the
criteria below are the events the thesis describes (ch. 4-5), and they must hold on every
seed, not on a tuned one. Each (experiment, seed) pair is its own test, so that every
failure is reported separately.
"""

from __future__ import annotations

import math

import pytest

from artipose.experiments import EXPERIMENTS, run_experiment

pytestmark = pytest.mark.slow

SEEDS = range(2, 12)


def check_ekf_truncation(m: dict) -> None:
    # fig. 4.4-4.5: the single EKF with truncation follows the wrong depth branch of link 3
    assert m["lost_frame"] is not None, m


def check_ekf_multi(m: dict) -> None:
    # fig. 4.10-4.14: mirrored hypotheses are generated and the track is kept
    assert m["lost_frame"] is None, m
    assert m["max_hypotheses"] >= 2, m


def check_static(m: dict) -> None:
    # fig. 4.15: the EKF's σ(r3) shrinks although nothing is learned, around a wrong value
    assert m["ekf_std_ratio"] < 0.5, m
    assert m["ekf_bias_sigmas"] > 2, m
    # fig. 5.7: the ellipsoid keeps the length range
    assert m["ellipsoid_width_ratio"] >= 0.9, m


def check_ellipsoid(m: dict) -> None:
    # table 5.1, fig. 5.12-5.17: the ranges contain the truth and shrink to about ±5 px
    assert m["containment"] == 1.0, m["uncontained_frames"]
    for name in ("r1", "r2", "r3"):
        assert m["final_halfwidth"][name] <= 5.0, (name, m["final_halfwidth"])


def check_multi_candidate(m: dict) -> None:
    # fig. 5.18: the depth flip splits the region, |θ2 - θ3| <= π/6 prunes it back to one
    assert m["max_regions"] >= 2, m["regions_per_frame"]
    assert m["final_regions"] == 1, m["regions_per_frame"]
    assert m["containment"] == 1.0, m["uncontained_frames"]


def check_sizes(m: dict) -> None:
    # tables 5.2-5.3, fig. 5.19-5.22: two sizes, same constraints, each its own lengths
    for name in ("object1", "object2"):
        obj = m["objects"][name]
        assert obj["containment"] == 1.0, (name, obj["uncontained_frames"])
        assert obj["final_bounds_contain_truth"], (name, obj["final_bounds"], obj["truth"])
    assert m["r1_intervals_overlap"] is False, {
        k: v["final_bounds"]["r1"] for k, v in m["objects"].items()
    }


def check_ekf_vs_ellipsoid(m: dict) -> None:
    # fig. 5.23-5.26: the EKF is lost after the vibration (frame > 90), the ellipsoid is not
    assert m["ekf_lost_frame"] is not None, m
    assert m["ekf_lost_frame"] > 90, m
    assert m["ellipsoid_containment"] == 1.0, m


CRITERIA = {
    "ekf-truncation": check_ekf_truncation,
    "ekf-multi": check_ekf_multi,
    "static": check_static,
    "ellipsoid": check_ellipsoid,
    "multi-candidate": check_multi_candidate,
    "sizes": check_sizes,
    "ekf-vs-ellipsoid": check_ekf_vs_ellipsoid,
}


def test_every_experiment_has_criteria():
    assert set(CRITERIA) == set(EXPERIMENTS)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("name", list(CRITERIA))
def test_experiment_on_seed(name: str, seed: int) -> None:
    assert EXPERIMENTS[name].default_seed not in SEEDS
    metrics = run_experiment(name, seed)
    assert metrics["experiment"] == name and metrics["seed"] == seed
    finite = [v for v in metrics.values() if isinstance(v, float)]
    assert all(math.isfinite(v) for v in finite), metrics
    CRITERIA[name](metrics)
