"""Figure helpers of artipose.viz: the ticks of a logarithmic axis, the panel layout."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from matplotlib.image import imread

from artipose.viz import _log_ticks, plot_ranges

NICE = {1, 1.5, 2, 3, 4, 5, 6, 7, 8, 9}


@settings(max_examples=200, deadline=None)
@given(
    low=st.floats(1e-4, 1e5),
    ratio=st.floats(1.0, 1e4),
    most=st.integers(3, 10),
)
def test_log_ticks_lie_in_the_range_and_are_readable(low, ratio, most):
    high = low * ratio
    ticks = _log_ticks(low, high, most)
    assert ticks == sorted(ticks) and len(set(ticks)) == len(ticks)
    assert 1 <= len(ticks) <= max(most, 2)
    if ratio >= 1.5:  # wide enough for three values of 1..9 per decade
        assert len(ticks) >= 2
    for t in ticks:
        mantissa = t / 10.0 ** math.floor(math.log10(t) + 1e-12)
        if len(ticks) >= 3:
            assert low * (1 - 1e-9) <= t <= high * (1 + 1e-9)
            assert any(abs(mantissa - m) < 1e-9 for m in NICE), t
        else:  # the two ends, rounded to two significant digits
            assert low * 0.95 <= t <= high * 1.05


def test_log_ticks_refuse_a_bad_range():
    for low, high in ((0.0, 1.0), (2.0, 1.0), (1.0, math.inf)):
        with pytest.raises(ValueError, match="0 < low <= high"):
            _log_ticks(low, high)


def test_columns_put_a_chain_on_one_row(tmp_path):
    """With columns=3 the panels fill rows: six quantities make two rows of three (a
    figure more than twice as wide as tall), not three rows of two."""
    T = 5
    lower = np.ones((T, 6))
    upper = np.full((T, 6), 3.0)
    names = [f"{c} r{i}" for c in ("a", "b") for i in (1, 2, 3)]
    plot_ranges(tmp_path / "rows.png", np.arange(T), names, lower, upper, columns=3)
    plot_ranges(tmp_path / "cols.png", np.arange(T), names, lower, upper)
    h3, w3 = imread(tmp_path / "rows.png").shape[:2]
    h2, w2 = imread(tmp_path / "cols.png").shape[:2]
    assert w3 / h3 > 2.0 and w2 / h2 < 2.0


def test_writing_figures_leaves_pyplot_and_its_backend_alone(tmp_path):
    """A notebook's backend and pyplot's figures stay as they were: the figures are
    written from figures of their own (run in a fresh interpreter, since the test
    session's backend is already chosen)."""
    import subprocess
    import sys

    script = f"""
import matplotlib
matplotlib.use("svg")
import matplotlib.pyplot as plt
import numpy as np
import artipose.trackviz, artipose.viz
assert matplotlib.get_backend() == "svg", matplotlib.get_backend()
lo, hi = np.zeros((3, 1)), np.ones((3, 1))
artipose.viz.plot_ranges({str(tmp_path / "r.png")!r}, np.arange(3), ["a"], lo, hi)
tree = [[(1.0, None)], [(0.5, 0), (0.5, 0)]]
artipose.trackviz.plot_beam_tree({str(tmp_path / "t.png")!r}, tree, [0, 1])
assert matplotlib.get_backend() == "svg", matplotlib.get_backend()
assert plt.get_fignums() == [], plt.get_fignums()
"""
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "r.png").stat().st_size > 0 and (tmp_path / "t.png").stat().st_size > 0
