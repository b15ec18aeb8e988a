"""The compiled kernels (artipose.kernels) against the NumPy reference path.

Each kernel does the arithmetic of a NumPy function in another summation order, so the
two agree to rounding, not to the bit: random ellipsoids, slabs and constraint boxes are
compared one call at a time, and whole estimator runs are compared frame by frame. The
outward rounding of the fusion (``z *= 1 + 4 n eps (1 + λ)``) covers such differences.
"""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from artipose import kernels
from artipose.chain import ChainModel
from artipose.constraints import parse_rules
from artipose.ellipsoid import fuse_slab
from artipose.experiments import TABLE_51_RULES
from artipose.intervals import propagate
from artipose.refine import run_setmember
from artipose.setmember import ChainProblem, SetMemberConfig, region_contains_point
from artipose.sim import keyframe_motion, make_sequence

needs_numba = pytest.mark.skipif(not kernels.AVAILABLE, reason="Numba is not installed")

SEEDS = st.integers(0, 2**32 - 1)


def _spd(rng: np.random.Generator, n: int) -> np.ndarray:
    a = rng.normal(size=(n, n)) * rng.uniform(0.1, 10.0, n)
    return a @ a.T + 1e-3 * np.eye(n)


def _close(a, b, rtol=1e-9, atol=1e-12) -> bool:
    return bool(np.allclose(a, b, rtol=rtol, atol=atol))


@needs_numba
@settings(max_examples=300, deadline=None)
@given(seed=SEEDS, n=st.integers(1, 9), criterion=st.sampled_from(["trace", "det"]),
       clip=st.booleans(), scaled=st.booleans())  # fmt: skip
def test_fuse_slab_matches_numpy(seed, n, criterion, clip, scaled):
    rng = np.random.default_rng(seed)
    center = rng.normal(size=n) * 5
    shape = _spd(rng, n)
    m = rng.normal(size=n)
    s = math.sqrt(m @ shape @ m)
    # slabs that miss, cut, hold the ellipsoid, or are vanishingly thin
    rho = float(m @ center + rng.uniform(-2.5, 2.5) * s)
    c = float(rng.choice([0.0, 1e-9, rng.uniform(0.01, 3.0)]) * s)
    sc = rng.uniform(0.1, 10.0, n) if scaled else np.ones(n)
    ref = fuse_slab(center / sc, shape / np.outer(sc, sc), m * sc, rho, c,
                    criterion=criterion, clip=clip)  # fmt: skip
    code, nc, ns = kernels.fuse_slab_scaled(
        center, shape, m, rho, c, sc, criterion == "trace", clip
    )
    if ref.empty:
        assert code == kernels.EMPTY
        return
    if ref.lam == 0.0 and np.array_equal(ref.center, center / sc):
        assert code in (kernels.UNCHANGED, kernels.FUSED)
    assert code != kernels.EMPTY
    if code == kernels.UNCHANGED:
        nc, ns = center, shape
    # the rank-one downdate keeps about n eps (1 + λ) of relative accuracy (λ for G = 1)
    lam = 0.0 if np.isnan(ref.lam) else ref.lam * float(m @ shape @ m)
    rel = 1e-12 + 64 * n * np.finfo(float).eps * (1.0 + lam)
    assert _close(nc, ref.center * sc, atol=rel * max(1.0, np.abs(center).max()))
    assert _close(ns, ref.shape * np.outer(sc, sc), atol=rel * np.abs(shape).max())
    np.testing.assert_array_equal(ns, ns.T)


@needs_numba
def test_fuse_slab_bad_normal():
    code, _, _ = kernels.fuse_slab_scaled(
        np.zeros(2), np.eye(2), np.zeros(2), 0.0, 1.0, np.ones(2), True, True
    )
    assert code == kernels.BAD_NORMAL
    with pytest.raises(ValueError):
        fuse_slab(np.zeros(2), np.eye(2), np.zeros(2), 0.0, 1.0)


@needs_numba
@settings(max_examples=300, deadline=None)
@given(seed=SEEDS, k=st.integers(1, 9), rows=st.integers(0, 12))
def test_propagate_matches_numpy(seed, k, rows):
    rng = np.random.default_rng(seed)
    lo = rng.uniform(-5, 0, k)
    hi = lo + rng.uniform(0, 5, k)
    a = rng.normal(size=(rows, k)) * (rng.uniform(size=(rows, k)) < 0.6)
    x = rng.uniform(lo, hi)  # a point of the box: the rows hold there, or a little below
    b = a @ x + rng.uniform(-0.5, 1.0, rows)
    ref = propagate(lo, hi, a, b)
    given_inputs = [v.copy() for v in (lo, hi, a, b)]
    out_lo, out_hi = kernels.propagate_box(lo, hi, a, b, 30, 1e-9)
    np.testing.assert_allclose(out_lo, ref.lower, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(out_hi, ref.upper, rtol=1e-12, atol=1e-12)
    assert bool((out_lo > out_hi).any()) == ref.empty
    for before, after in zip(given_inputs, (lo, hi, a, b), strict=True):
        np.testing.assert_array_equal(before, after)  # the inputs are not changed


def _random_region(seed: int):
    """A problem of Table 5.1 and a region of it: an ellipsoid around a box of states with
    its guides cut to a random part of the box (so that they cut the ellipsoid), and a
    random slab form."""
    from dataclasses import replace

    from artipose.setmember import initial_region

    problem, lo, hi, _ = _problem_and_sequence(seed % 7, 2)
    rng = np.random.default_rng(seed)
    region = initial_region(problem, lo, hi, config=SetMemberConfig(kernel="numpy"))
    width = region.upper - region.lower
    g_lo = region.lower + rng.uniform(0.0, 0.4, width.size) * width
    g_hi = region.upper - rng.uniform(0.0, 0.4, width.size) * width
    center = region.center + rng.normal(size=region.center.size) * 0.05 * (hi - lo)
    region = replace(region, center=center, lower=g_lo, upper=g_hi)
    m = rng.normal(size=region.center.size) * (rng.uniform(size=region.center.size) < 0.6)
    m[rng.integers(m.size)] += 1.0
    return problem, region, m, rng


def _same_region(a, b) -> None:
    assert (a is None) == (b is None)
    if a is not None:
        for x, y in ((a.center, b.center), (a.shape, b.shape)):
            np.testing.assert_allclose(x, y, rtol=1e-7, atol=1e-9)
        for x, y in ((a.lower, b.lower), (a.upper, b.upper)):
            np.testing.assert_allclose(x, y, rtol=1e-9, atol=1e-9)


@needs_numba
@settings(max_examples=150, deadline=None)
@given(seed=SEEDS, criterion=st.sampled_from(["trace", "det"]), scaled=st.booleans())
def test_guide_kernels_match_numpy_one_call_at_a_time(seed, criterion, scaled):
    """fuse_interval, fuse_guides and tighten_guides, called through setmember with the
    compiled and the NumPy path on the same random region."""
    from artipose import setmember

    problem, region, m, rng = _random_region(seed)
    st_ = setmember._static(problem)
    cfg = {
        k: SetMemberConfig(kernel=k, criterion=criterion, scaled=scaled) for k in ("numpy", "numba")
    }
    mc = float(m @ region.center)
    s = math.sqrt(float(m @ region.shape @ m))
    lo, hi = sorted(mc + rng.uniform(-1.5, 1.5, 2) * s)
    if rng.random() < 0.3:
        lo = -math.inf
    got = {k: setmember._fuse_interval(region, m, lo, hi, c) for k, c in cfg.items()}
    _same_region(got["numpy"], got["numba"])
    got = {k: setmember._fuse_guides(st_, region, c) for k, c in cfg.items()}
    _same_region(got["numpy"], got["numba"])
    got = {k: setmember._tighten_guides(st_, region, c) for k, c in cfg.items()}
    _same_region(got["numpy"], got["numba"])


def _problem_and_sequence(seed: int, frames: int):
    rng = np.random.default_rng(seed)
    model = ChainModel(3, "2d", "fixed")
    lay = model.layout(False)
    cons = parse_rules(TABLE_51_RULES, lay.names)
    problem = ChainProblem(model, cons.phi, cons.b, 3.0, 0.1)
    angle = parse_rules([r for r in TABLE_51_RULES if "r" not in r.replace("theta", "")],
                        ("theta1", "theta2", "theta3"))  # fmt: skip
    theta = keyframe_motion(frames, [[-1.6, 2.6], [0.0, 1.5], [0.0, 1.5]], angle.phi, angle.b,
                            max_step=0.099, limit_prob=0.95, hold=(3, 15),
                            start=[0.05, 0.03, 0.03], rng=rng)  # fmt: skip
    seq = make_sequence(model, theta, (70.0, 60.0, 50.0), bound=2.997, rng=rng)
    x0 = seq.state(0)
    hw = np.zeros(lay.size)
    hw[lay.theta], hw[lay.r] = 0.1, 20.0
    return problem, x0 - hw, x0 + hw, seq


@needs_numba
@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("overrides", [{}, {"criterion": "det"}, {"scaled": True}])
def test_estimator_runs_agree(seed, overrides):
    """Whole runs through parallel-to-image poses (regions split and merge). A rounding
    difference can flip a discrete choice (a fusion skipped under ``min_cut``, a sample on
    the feasibility edge) and the runs then differ by more than rounding from that frame
    on; so: both hold the truth in every frame, most frames agree to rounding, and the
    final bounds are the same to 1 %."""
    problem, lo, hi, seq = _problem_and_sequence(seed, 120)
    tracks = {
        kernel: run_setmember(
            problem, lo, hi, seq.points, config=SetMemberConfig(kernel=kernel, **overrides)
        )  # fmt: skip
        for kernel in ("numpy", "numba")
    }
    a, b = tracks["numpy"], tracks["numba"]
    assert max(a.counts()) >= 2  # the run does exercise several regions
    for track in (a, b):
        for t, regions in enumerate(track.regions):
            assert any(region_contains_point(problem, r, seq.state(t)) for r in regions), t
    (alo, ahi), (blo, bhi) = a.bounds(), b.bounds()
    frame_diff = np.maximum(np.abs(alo - blo), np.abs(ahi - bhi)).max(axis=1)
    assert np.median(frame_diff) <= 1e-7
    np.testing.assert_allclose(bhi[-1] - blo[-1], ahi[-1] - alo[-1], rtol=0.01)


@needs_numba
def test_kernel_setting():
    assert SetMemberConfig(kernel="numpy").compiled is False
    assert SetMemberConfig(kernel="numba").compiled is True
    assert SetMemberConfig().compiled is True  # auto, with Numba installed
    with pytest.raises(ValueError, match="kernel must be one of"):
        SetMemberConfig(kernel="fortran")


def test_without_numba_everything_runs_in_numpy():
    """Where Numba is missing (here: its import blocked), "auto" falls back to the NumPy
    path, "numba" is refused with a message, and the estimators still run."""
    code = """
import sys
sys.modules["numba"] = None  # import numba now raises ImportError
import numpy as np
from artipose import kernels
from artipose.rough import TrackConfig
from artipose.setmember import SetMemberConfig
assert not kernels.AVAILABLE
assert not SetMemberConfig().compiled
try:
    SetMemberConfig(kernel="numba")
except ValueError as err:
    assert "needs Numba" in str(err)
else:
    raise AssertionError("kernel='numba' accepted without Numba")
from artipose import bench
counts = bench._ellipsoid_workload(30, bench._varied_motion, np.random.default_rng(0))(30)
assert len(counts) == 30 and min(counts) >= 1
from artipose.handsim import make_hand_sequence
from artipose.rough import RoughTracker
seq = make_hand_sequence("finger-bend", 0, frames=2)
tracker = RoughTracker(TrackConfig())
for mask in seq.masks:
    tracker.step(mask)
assert [f.status for f in tracker.result().frames] == ["initialised", "ok"]
print("ok")
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"
