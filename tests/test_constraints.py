"""Tests of artipose.constraints: rule parsing, constraint sets, boxes and feasibility."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from artipose.constraints import (
    LinearConstraints,
    evaluate_constant,
    interval_rows,
    is_feasible,
    parse_rule,
    parse_rules,
)

NAMES = ("theta1", "theta2", "theta3", "r1", "r2", "r3")
PI = math.pi
FAST = settings(max_examples=60, deadline=None)

coords = st.floats(min_value=-200.0, max_value=200.0, allow_nan=False, allow_infinity=False)
points = st.lists(coords, min_size=len(NAMES), max_size=len(NAMES)).map(np.array)


def unpack(x):
    t1, t2, t3, r1, r2, r3 = (float(v) for v in x)
    return t1, t2, t3, r1, r2, r3


# Each rule with its meaning as comparisons (lhs, rhs) meaning lhs <= rhs, written by hand.
RULES = {
    "|theta2 - theta3| <= pi/6": lambda t1, t2, t3, r1, r2, r3: [(abs(t2 - t3), PI / 6)],
    "abs(theta2 - theta3) <= pi/6": lambda t1, t2, t3, r1, r2, r3: [(abs(t2 - t3), PI / 6)],
    "pi/6 >= |theta2 - theta3|": lambda t1, t2, t3, r1, r2, r3: [(abs(t2 - t3), PI / 6)],
    "60 <= r1 <= 80": lambda t1, t2, t3, r1, r2, r3: [(60, r1), (r1, 80)],
    "0 <= theta2": lambda t1, t2, t3, r1, r2, r3: [(0, t2)],
    "r1 - r2 >= -15": lambda t1, t2, t3, r1, r2, r3: [(-15, r1 - r2)],
    "2*r1 <= 3*r2 + 5": lambda t1, t2, t3, r1, r2, r3: [(2 * r1, 3 * r2 + 5)],
    "theta1 + theta2 <= 3*pi/4": lambda t1, t2, t3, r1, r2, r3: [(t1 + t2, 3 * PI / 4)],
    "theta1 + theta2 ≤ 3*π/4": lambda t1, t2, t3, r1, r2, r3: [(t1 + t2, 3 * PI / 4)],
    "|theta1| < 30*deg": lambda t1, t2, t3, r1, r2, r3: [(abs(t1), PI / 6)],
    "r3 ≥ -(r1 - 2*(r2 + 1)) / 4": lambda t1, t2, t3, r1, r2, r3: [(-(r1 - 2 * (r2 + 1)) / 4, r3)],
    "|theta1 - theta2| <= r3/100": lambda t1, t2, t3, r1, r2, r3: [(abs(t1 - t2), r3 / 100)],
    "r1 > r2 > r3 - 10": lambda t1, t2, t3, r1, r2, r3: [(r2, r1), (r3 - 10, r2)],
    "+theta1 - -theta2 <= 1 - 0.5": lambda t1, t2, t3, r1, r2, r3: [(t1 + t2, 0.5)],
    "|theta3| <= 1 <= r1/60": lambda t1, t2, t3, r1, r2, r3: [(abs(t3), 1), (1, r1 / 60)],
}


@FAST
@given(x=points)
def test_satisfied_agrees_with_the_meaning_of_each_rule(x):
    for text, meaning in RULES.items():
        pairs = meaning(*unpack(x))
        c = parse_rule(text, NAMES)
        assert c.labels == (text,) * len(c)
        # Stay away from the boundary, where rounding may differ.
        if any(abs(lhs - rhs) <= 1e-9 * (1 + abs(lhs) + abs(rhs)) for lhs, rhs in pairs):
            continue
        expected = all(lhs <= rhs for lhs, rhs in pairs)
        assert c.satisfied(x) is expected, text


def test_row_counts_of_the_examples():
    assert len(parse_rule("|theta2 - theta3| <= pi/6", NAMES)) == 2
    assert len(parse_rule("60 <= r1 <= 80", NAMES)) == 2
    assert len(parse_rule("0 <= theta2", NAMES)) == 1
    assert len(parse_rule("r1 > r2 > r3 - 10", NAMES)) == 2
    c = parse_rule("|theta1 - theta2| <= r3/100", NAMES)
    assert c.phi.dtype == np.float64 and c.b.dtype == np.float64
    assert c.phi.shape == (2, len(NAMES)) and c.b.shape == (2,)


# --- random linear rules --------------------------------------------------------------------

small_ints = st.integers(min_value=-5, max_value=5)


def term_text(coef: int, name: str) -> str:
    return f"{coef}*{name}" if coef >= 0 else f"-{-coef}*{name}"


@st.composite
def linear_rules(draw):
    """A random rule 'L op R' with L, R linear; returns (text, lhs(x), rhs(x), op)."""
    left = draw(st.lists(small_ints, min_size=len(NAMES), max_size=len(NAMES)))
    right = draw(st.lists(small_ints, min_size=len(NAMES), max_size=len(NAMES)))
    if left == right:  # make sure some parameter remains
        i = draw(st.integers(0, len(NAMES) - 1))
        left[i] = right[i] + 1
    c_left = draw(st.integers(-50, 50))
    c_right = draw(st.integers(-50, 50))
    op = draw(st.sampled_from(["<=", "<", "≤", ">=", ">", "≥"]))

    def side(coefs, const):
        parts = [term_text(a, n) for a, n in zip(coefs, NAMES, strict=True) if a != 0]
        parts.append(f"({const})")
        return " + ".join(parts)

    text = f"{side(left, c_left)} {op} {side(right, c_right)}"

    def lhs(x):
        return sum(a * float(v) for a, v in zip(left, x, strict=True)) + c_left

    def rhs(x):
        return sum(a * float(v) for a, v in zip(right, x, strict=True)) + c_right

    return text, lhs, rhs, op


@FAST
@given(rule=linear_rules(), x=points)
def test_random_linear_rules_agree_with_direct_evaluation(rule, x):
    text, lhs, rhs, op = rule
    c = parse_rule(text, NAMES)
    assert len(c) == 1
    lo, hi = (lhs(x), rhs(x)) if op in ("<=", "<", "≤") else (rhs(x), lhs(x))
    # The residual of 'lo <= hi' is lo - hi, whatever side the terms were written on.
    assert c.residual(x)[0] == pytest.approx(lo - hi, rel=1e-9, abs=1e-9)
    if abs(lo - hi) > 1e-6:  # away from the boundary, where rounding may differ
        assert c.satisfied(x) is (lo <= hi)


@FAST
@given(rule=linear_rules(), bound=st.integers(0, 100), x=points)
def test_random_absolute_value_rules(rule, bound, x):
    _, lhs, rhs, _ = rule
    text = rule[0]
    left, right = re.split(r"\s(?:<=|<|≤|>=|>|≥)\s", text)
    e = f"({left}) - ({right})"
    value = lhs(x) - rhs(x)
    if abs(abs(value) - bound) <= 1e-6:  # on the boundary, rounding may differ
        return
    for form in (f"|{e}| <= {bound}", f"abs({e}) < {bound}", f"{bound} >= |{e}|"):
        c = parse_rule(form, NAMES)
        assert len(c) == 2
        assert c.satisfied(x) is (abs(value) <= bound), form


# --- errors ---------------------------------------------------------------------------------

ERRORS = [
    ("theta2*theta3 <= 1", r"not linear \(product of two parameters\)"),
    ("|theta9| <= 1", r"unknown parameter 'theta9' \(known: theta1, theta2, theta3, r1"),
    ("r1 = 3", r"expected a comparison with <=, >=, < or >"),
    ("r1 == 3", r"expected a comparison with <=, >=, < or >"),
    ("r1 != 3", r"expected a comparison with <=, >=, < or >"),
    ("r1 + 3", r"expected a comparison with <=, >=, < or >"),
    ("|theta1| >= 1", r"not convex"),
    ("1 <= |theta1 - theta2|", r"not convex"),
    ("0 <= |theta1| <= 1", r"not convex"),
    ("|theta1| + 1 <= 2", r"absolute value"),
    ("1 <= 2", r"no parameter"),
    ("0 <= 1 <= r1", r"no parameter"),
    ("theta1 - theta1 <= 2", r"cancel"),
    ("theta1 / r1 <= 2", r"not linear"),
    ("theta1 / (pi - pi) <= 2", r"division by zero"),
    ("theta1**2 <= 1", r"unsupported operator '\*\*'"),
    ("sin(theta1) <= 1", r"unsupported function 'sin'"),
    ("|theta1 <= 1", r"unbalanced"),
    ("theta1 <= 'a'", r"unsupported constant"),
    ("theta1 <= True", r"unsupported constant"),
    ("theta1 +", r"invalid syntax at its end"),
    ("0 <= theta2 ** <= 3", r"invalid syntax at character 16"),
    ("theta1 <= 90*degree", r"constants: pi, π, deg\); did you mean 'deg'\?"),
    ("", r"empty"),
    ("theta1 <= 1e999", r"not finite"),
    ("theta1 <= x[0]", r"unsupported expression"),
    ("__import__('os') <= 1", r"unsupported function"),
]


@pytest.mark.parametrize(("text", "pattern"), ERRORS)
def test_bad_rules_are_value_errors_naming_the_rule(text, pattern):
    with pytest.raises(ValueError, match=pattern) as info:
        parse_rule(text, NAMES)
    message = str(info.value)
    assert message.startswith(f'constraint "{text}": ')
    assert "\n" not in message


def test_multiline_rule_message_stays_on_one_line():
    with pytest.raises(ValueError) as info:
        parse_rule("theta1 *\n theta2 <= 1", NAMES)
    assert "\n" not in str(info.value)


def test_parse_rules_stacks_rows_and_reports_the_first_bad_rule():
    texts = ["|theta2 - theta3| <= pi/6", "60 <= r1 <= 80", "0 <= theta2"]
    c = parse_rules(texts, NAMES)
    assert len(c) == 5
    assert c.labels == (texts[0],) * 2 + (texts[1],) * 2 + (texts[2],)
    assert len(parse_rules([], NAMES)) == 0
    with pytest.raises(ValueError, match='constraint "r9 <= 1": unknown parameter'):
        parse_rules(["0 <= theta2", "r9 <= 1"], NAMES)
    with pytest.raises(TypeError):
        parse_rules("0 <= theta2", NAMES)


def test_strict_and_unicode_comparisons_are_non_strict_synonyms():
    ref = parse_rule("theta1 <= 2*theta2 + 1", NAMES)
    for text in ("theta1 < 2*theta2 + 1", "theta1 ≤ 2*theta2 + 1", "2*theta2 + 1 >= theta1"):
        c = parse_rule(text, NAMES)
        x = np.array([1.0, 0.0, 0, 0, 0, 0])  # on the boundary: non-strict holds
        assert c.satisfied(x) and ref.satisfied(x)
        np.testing.assert_allclose(c.residual(x), ref.residual(x))


# --- constants ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "value"),
    [
        ("pi/4", math.pi / 4),
        ("-30*deg", -math.pi / 6),
        ("π", math.pi),
        ("2*(1 + 0.5)/3", 1.0),
        ("|-2|", 2.0),
        ("abs(-pi)", math.pi),
        ("180*deg", math.pi),
    ],
)
def test_evaluate_constant(text, value):
    assert evaluate_constant(text) == pytest.approx(value, rel=1e-15)


@pytest.mark.parametrize("text", ["pi/x", "1/0", "", "2**3", "1e999", "theta1", "1 <= 2"])
def test_evaluate_constant_errors(text):
    with pytest.raises(ValueError, match=re.escape(f'constant "{text}": ')):
        evaluate_constant(text)


# --- the LinearConstraints container --------------------------------------------------------


def test_residual_and_satisfied_shapes():
    c = parse_rules(["|theta2 - theta3| <= pi/6", "60 <= r1 <= 80"], NAMES)
    x = np.zeros(len(NAMES))
    assert c.residual(x).shape == (4,)
    assert isinstance(c.satisfied(x), bool)
    batch = np.zeros((3, 5, len(NAMES)))
    batch[1, 2, 3] = 70.0
    assert c.residual(batch).shape == (3, 5, 4)
    ok = c.satisfied(batch)
    assert ok.shape == (3, 5) and ok.dtype == bool
    assert ok.sum() == 1 and ok[1, 2]
    assert c.satisfied(batch, tol=60.0).all()
    with pytest.raises(ValueError, match=r"shape \(n,\) or \(\.\.\., n\) with n = 6"):
        c.residual(np.zeros(5))
    assert not c.satisfied(np.full(len(NAMES), np.nan))


@FAST
@given(x=points)
def test_satisfied_is_the_conjunction_of_the_rows(x):
    texts = list(RULES)[:6]
    whole = parse_rules(texts, NAMES)
    assert whole.satisfied(x) == all(parse_rule(t, NAMES).satisfied(x) for t in texts)


def test_concat_and_embed():
    a = parse_rule("theta1 <= 1", ("theta1", "r1"))
    b = parse_rule("r1 >= 2", ("r1", "theta1"))
    c = a.concat(b)
    assert c.names == ("theta1", "r1") and len(c) == 2
    assert c.satisfied([0.5, 3.0]) and not c.satisfied([0.5, 1.0])
    with pytest.raises(ValueError, match="different parameters"):
        a.concat(parse_rule("x <= 1", ("x",)))
    wide = ("u0", "r1", "omega_x", "theta1")
    e = a.embed(wide)
    assert e.names == wide and e.phi.shape == (1, 4)
    np.testing.assert_array_equal(e.phi[:, [0, 1, 2]], 0.0)
    with pytest.raises(ValueError, match="theta1 missing"):
        a.embed(("r1", "u0"))
    with pytest.raises(ValueError, match="unique"):
        a.embed(("theta1", "r1", "r1"))


@FAST
@given(x=st.lists(coords, min_size=9, max_size=9).map(np.array), perm=st.permutations(range(9)))
def test_embed_preserves_residuals(x, perm):
    c = parse_rules(["|theta2 - theta3| <= pi/6", "2*r1 <= 3*r2 + 5"], NAMES)
    wide = tuple(np.array([*NAMES, "u0", "v0", "omega_z"])[list(perm)])
    e = c.embed(wide)
    values = dict(zip(wide, x, strict=True))
    narrow = np.array([values[s] for s in NAMES])
    np.testing.assert_allclose(e.residual(x), c.residual(narrow), rtol=1e-12, atol=1e-9)


def test_empty_and_validation():
    e = LinearConstraints.empty(NAMES)
    assert len(e) == 0 and e.phi.shape == (0, 6) and e.b.shape == (0,)
    assert e.satisfied(np.zeros(6)) is True
    assert e.residual(np.zeros((2, 6))).shape == (2, 0)
    with pytest.raises(ValueError, match=r"phi must have shape \(K, 2\)"):
        LinearConstraints(np.zeros((1, 3)), np.zeros(1), ("a", "b"), ("x",))
    with pytest.raises(ValueError, match=r"b must have shape \(1,\)"):
        LinearConstraints(np.zeros((1, 2)), np.zeros(2), ("a", "b"), ("x",))
    with pytest.raises(ValueError, match="labels"):
        LinearConstraints(np.zeros((1, 2)), np.zeros(1), ("a", "b"), ())
    with pytest.raises(ValueError, match="duplicate"):
        LinearConstraints.empty(("a", "a"))
    with pytest.raises(ValueError, match="finite"):
        LinearConstraints(np.zeros((1, 2)), [np.inf], ("a", "b"), ("x",))


def test_arrays_are_read_only_copies():
    phi = np.array([[1.0, 0.0]])
    c = LinearConstraints(phi, np.array([1.0]), ("a", "b"), ("a <= 1",))
    phi[0, 0] = 5.0
    assert c.phi[0, 0] == 1.0
    with pytest.raises(ValueError):
        c.phi[0, 0] = 2.0
    with pytest.raises(ValueError):
        c.b[0] = 2.0


# --- boxes ----------------------------------------------------------------------------------

bounds = st.floats(min_value=-100, max_value=100, allow_nan=False)


@FAST
@given(
    lo=st.lists(bounds, min_size=3, max_size=3),
    width=st.lists(st.floats(0, 50), min_size=3, max_size=3),
    x=st.lists(coords, min_size=3, max_size=3),
    open_ends=st.lists(st.sampled_from(["none", "lo", "hi", "both"]), min_size=3, max_size=3),
)
def test_interval_rows_are_the_box(lo, width, x, open_ends):
    lower = np.array(lo)
    upper = lower + np.array(width)
    for i, kind in enumerate(open_ends):
        if kind in ("lo", "both"):
            lower[i] = -np.inf
        if kind in ("hi", "both"):
            upper[i] = np.inf
    names = ("a", "b", "c")
    c = interval_rows(names, lower, upper)
    assert len(c) == int(np.isfinite(lower).sum() + np.isfinite(upper).sum())
    xa = np.array(x)
    assert c.satisfied(xa) == bool(np.all((lower <= xa) & (xa <= upper)))


def test_interval_labels_and_errors():
    c = interval_rows(("r1", "theta1", "u0"), [60, -np.inf, 0.5], [80, 0.25, np.inf])
    assert c.labels == ("60 <= r1 <= 80", "60 <= r1 <= 80", "theta1 <= 0.25", "0.5 <= u0")
    # A label is itself a rule with the same meaning.
    for label in set(c.labels):
        rows = parse_rule(label, c.names)
        x = np.array([70.0, 0.0, 1.0])
        assert rows.satisfied(x)
    with pytest.raises(ValueError, match=r"interval of b: expected lower <= upper"):
        interval_rows(("a", "b"), [0, 2], [1, 1])
    with pytest.raises(ValueError, match="NaN"):
        interval_rows(("a",), [np.nan], [1])
    with pytest.raises(ValueError, match=r"shape \(2,\)"):
        interval_rows(("a", "b"), [0, 0, 0], [1, 1, 1])


# --- feasibility ----------------------------------------------------------------------------


@st.composite
def small_problems(draw):
    k = draw(st.integers(1, 4))
    phi = np.array(
        draw(st.lists(st.lists(small_ints, min_size=2, max_size=2), min_size=k, max_size=k)),
        dtype=float,
    )
    b = np.array(draw(st.lists(st.integers(-6, 6), min_size=k, max_size=k)), dtype=float)
    lo = np.array(draw(st.lists(st.integers(-3, 1), min_size=2, max_size=2)), dtype=float)
    hi = lo + np.array(draw(st.lists(st.integers(0, 3), min_size=2, max_size=2)), dtype=float)
    return LinearConstraints(phi, b, ("x", "y"), ("row",) * k), lo, hi


@settings(max_examples=150, deadline=None)
@given(problem=small_problems())
def test_is_feasible_agrees_with_a_grid(problem):
    c, lo, hi = problem
    m = 121
    gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], m), np.linspace(lo[1], hi[1], m))
    grid = np.stack([gx.ravel(), gy.ravel()], axis=-1)
    res = c.residual(grid)
    feasible = is_feasible(c, lo, hi)
    if np.any(np.all(res <= 0.0, axis=-1)):
        assert feasible
    if feasible:
        # Any feasible point has a grid point within h/2 per coordinate, where each row
        # exceeds its bound by at most |phi_k|_1 * h / 2.
        h = np.max(hi - lo) / (m - 1)
        slack = np.abs(c.phi).sum(axis=1) * h / 2 + 1e-6
        assert np.any(np.all(res <= slack, axis=-1))


def test_is_feasible_with_infinite_and_empty_boxes():
    c = parse_rules(["x + y <= -100", "y >= -1"], ("x", "y"))
    inf = np.inf
    assert is_feasible(c, [-inf, -inf], [inf, inf])
    assert is_feasible(c, -inf, inf)
    assert not is_feasible(c, [0, -inf], [inf, inf])
    assert not is_feasible(c, [0, 0], [-1, 1])  # lower > upper: empty box
    assert is_feasible(LinearConstraints.empty(("x", "y")), [0, 0], [1, 1])
    assert not is_feasible(parse_rule("x <= 0.5", ("x", "y")), [1, -inf], [2, inf])
    with pytest.raises(ValueError, match=r"shape \(2,\)"):
        is_feasible(c, [0, 0, 0], [1, 1, 1])
    with pytest.raises(ValueError, match="NaN"):
        is_feasible(c, [np.nan, 0], [1, 1])


def test_is_feasible_on_the_example_model():
    c = parse_rules(["|theta2 - theta3| <= pi/6", "0 <= theta2 <= pi/2", "60 <= r1 <= 80"], NAMES)
    lower = np.array([0.1, 0.3, 0.2, 60, 50, 40])
    upper = np.array([0.3, 0.5, 0.4, 80, 70, 60])
    assert is_feasible(c, lower, upper)
    # theta3 far from theta2 in the whole box: empty.
    lower2, upper2 = lower.copy(), upper.copy()
    lower2[2], upper2[2] = 1.2, 1.5
    assert not is_feasible(c, lower2, upper2)
