"""Linear constraints on a named parameter vector, written as a person writes them.

A *rule* is a text such as ``"|theta2 - theta3| <= pi/6"`` or ``"60 <= r1 <= 80"``.
:func:`parse_rule` turns it into half-spaces ``phi_k^T x <= b_k`` over a named parameter
vector ``x`` (a :class:`LinearConstraints`). Rules are parsed with :mod:`ast`; nothing is
ever evaluated by Python itself.

Grammar
-------
* A rule is a chain of comparisons ``e0 op e1 op e2 ...`` with ``op`` one of ``<=``, ``<``,
  ``≤``, ``>=``, ``>``, ``≥`` (strict comparisons are treated as non-strict).
* Each ``e`` is a linear expression in the parameter names: numbers, the constants ``pi``
  (also ``π``) and ``deg`` (``pi/180``, so ``30*deg`` is 30 degrees), ``+ - * /``,
  parentheses and unary minus. A product needs a constant factor and a division a constant
  divisor.
* ``|e|`` and ``abs(e)`` are the absolute value. With ``e`` involving parameters they are
  allowed only as a whole side compared with an upper bound (``|e| <= c`` or ``c >= |e|``),
  which gives the two rows ``e <= c`` and ``-e <= c``; ``|e| >= c`` is not convex and is
  refused.

Every error is a :class:`ValueError` with a one-line message naming the rule.
"""

from __future__ import annotations

import ast
import difflib
import math
import re
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import linprog

__all__ = [
    "CONSTANTS",
    "LinearConstraints",
    "evaluate_constant",
    "interval_rows",
    "is_feasible",
    "parse_rule",
    "parse_rules",
]

#: Named constants usable in rules and in constant expressions (read-only).
CONSTANTS: Mapping[str, float] = MappingProxyType(
    {"pi": math.pi, "π": math.pi, "deg": math.pi / 180.0}
)

_CMP_HINT = "expected a comparison with <=, >=, < or >"
_ABS_HINT = (
    "an absolute value |e| of parameters is allowed only as a whole side compared with an "
    "upper bound (|e| <= c)"
)
_TRANSLATE = str.maketrans({"≤": "<=", "≥": ">=", "−": "-", "×": "*", "·": "*"})


# ----------------------------------------------------------------------------------------
# The constraint set
# ----------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class LinearConstraints:
    """Half-spaces ``phi_k^T x <= b_k`` over a named parameter vector.

    Parameters
    ----------
    phi : NDArray[np.float64], shape (K, n)
        Row ``k`` holds the coefficients of constraint ``k`` over the ``n`` parameters, in
        the order of `names`. Units are those of the parameters (rad, px, ...).
    b : NDArray[np.float64], shape (K,)
        Right-hand sides, in the units of the corresponding rows.
    names : tuple of str, length n
        The parameter names, in order; unique.
    labels : tuple of str, length K
        The source text each row came from (both rows of ``"|a - b| <= 1"`` carry that
        text).

    Notes
    -----
    The arrays are copied to float64 and made read-only. Equality is identity (arrays do not
    define a truth value); compare the fields with :func:`numpy.array_equal` if needed.
    """

    phi: NDArray[np.float64]
    b: NDArray[np.float64]
    names: tuple[str, ...]
    labels: tuple[str, ...]

    def __post_init__(self) -> None:
        names = tuple(self.names)
        for name in names:
            if not isinstance(name, str):
                raise ValueError(f"parameter names must be strings, got {name!r}")
        _check_unique(names)
        n = len(names)
        phi = np.array(self.phi, dtype=np.float64, copy=True)
        if phi.size == 0 and phi.ndim != 2:
            phi = phi.reshape(0, n)
        if phi.ndim != 2 or phi.shape[1] != n:
            raise ValueError(
                f"phi must have shape (K, {n}) for {n} parameter names, got shape {phi.shape}"
            )
        k = phi.shape[0]
        b = np.array(self.b, dtype=np.float64, copy=True).reshape(-1)
        if b.shape != (k,):
            raise ValueError(f"b must have shape ({k},) to match phi, got shape {b.shape}")
        labels = tuple(self.labels)
        if len(labels) != k or not all(isinstance(s, str) for s in labels):
            raise ValueError(f"labels must be {k} strings (one per row), got {len(labels)}")
        if not (np.all(np.isfinite(phi)) and np.all(np.isfinite(b))):
            raise ValueError("phi and b must be finite (got inf or NaN)")
        phi.setflags(write=False)
        b.setflags(write=False)
        object.__setattr__(self, "phi", phi)
        object.__setattr__(self, "b", b)
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "labels", labels)

    def __len__(self) -> int:
        """Number of rows ``K``."""
        return int(self.phi.shape[0])

    def residual(self, x: ArrayLike) -> NDArray[np.float64]:
        """Constraint residuals ``phi @ x - b`` (``<= 0`` where satisfied).

        Parameters
        ----------
        x : array_like, shape (n,) or (..., n)
            Parameter vector(s), in the order of `names`.

        Returns
        -------
        NDArray[np.float64], shape (K,) or (..., K)
            Residual of each row, in the units of that row.
        """
        xa = np.asarray(x, dtype=np.float64)
        n = len(self.names)
        if xa.ndim == 0 or xa.shape[-1] != n:
            raise ValueError(
                f"x must have shape (n,) or (..., n) with n = {n} parameters "
                f"({', '.join(self.names)}), got shape {xa.shape}"
            )
        return xa @ self.phi.T - self.b

    def satisfied(self, x: ArrayLike, tol: float = 0.0) -> bool | NDArray[np.bool_]:
        """Whether every row holds, ``phi @ x - b <= tol``.

        Parameters
        ----------
        x : array_like, shape (n,) or (..., n)
            Parameter vector(s), in the order of `names`.
        tol : float, optional
            Allowed excess of each residual (units of the rows). Default 0.

        Returns
        -------
        bool or NDArray[np.bool_], shape (...)
            A Python bool for a single vector, an array over the leading axes otherwise.
            NaN residuals count as violated.
        """
        ok = np.all(self.residual(x) <= tol, axis=-1)
        if np.ndim(ok) == 0:
            return bool(ok)
        return ok

    def concat(self, other: LinearConstraints) -> LinearConstraints:
        """Rows of `self` followed by the rows of `other`.

        Parameters
        ----------
        other : LinearConstraints
            Constraints over the same parameter names (its columns are reordered to
            ``self.names`` if only the order differs).

        Returns
        -------
        LinearConstraints
            ``len(self) + len(other)`` rows over ``self.names``.

        Raises
        ------
        ValueError
            If the two sets of names differ.
        """
        if not isinstance(other, LinearConstraints):
            raise TypeError(f"can only concat LinearConstraints, got {type(other).__name__}")
        if set(other.names) != set(self.names):
            raise ValueError(
                "cannot concat constraints over different parameters: "
                f"expected ({', '.join(self.names)}), got ({', '.join(other.names)}); "
                "use embed() first"
            )
        if other.names != self.names:
            other = other.embed(self.names)
        return LinearConstraints(
            phi=np.vstack([self.phi, other.phi]),
            b=np.concatenate([self.b, other.b]),
            names=self.names,
            labels=self.labels + other.labels,
        )

    def embed(self, names: Sequence[str]) -> LinearConstraints:
        """Re-express the same rows over a superset of parameter names.

        Parameters
        ----------
        names : sequence of str, length m
            New parameter names, containing every name of ``self.names`` (any order).

        Returns
        -------
        LinearConstraints
            Same rows, `phi` of shape (K, m) with zero coefficients for the new names.

        Raises
        ------
        ValueError
            If a name of ``self.names`` is missing from `names`, or `names` has duplicates.
        """
        new = tuple(names)
        _check_unique(new)
        missing = [s for s in self.names if s not in new]
        if missing:
            raise ValueError(
                f"cannot embed: parameter(s) {', '.join(missing)} missing from the new names "
                f"({', '.join(new)})"
            )
        index = {s: i for i, s in enumerate(new)}
        phi = np.zeros((len(self), len(new)))
        phi[:, [index[s] for s in self.names]] = self.phi
        return LinearConstraints(phi=phi, b=self.b, names=new, labels=self.labels)

    @staticmethod
    def empty(names: Sequence[str]) -> LinearConstraints:
        """No rows over the given names.

        Parameters
        ----------
        names : sequence of str, length n
            Parameter names.

        Returns
        -------
        LinearConstraints
            `phi` of shape (0, n), `b` of shape (0,).
        """
        names = tuple(names)
        return LinearConstraints(
            phi=np.zeros((0, len(names))), b=np.zeros(0), names=names, labels=()
        )


def _check_unique(names: tuple[str, ...]) -> None:
    dup = sorted(s for s, count in Counter(names).items() if count > 1)
    if dup:
        raise ValueError(f"parameter names must be unique, got duplicate(s): {', '.join(dup)}")


# ----------------------------------------------------------------------------------------
# Parsing
# ----------------------------------------------------------------------------------------


class _RuleError(Exception):
    """Internal: what is wrong, without the rule prefix."""


@dataclass(frozen=True, eq=False)
class _Lin:
    """A linear expression ``coef @ x + const``; `params` is True if a parameter occurs."""

    coef: NDArray[np.float64]
    const: float
    params: bool


def _one_line(text: str) -> str:
    return " ".join(text.split())


def _replace_pipes(text: str) -> str:
    """Rewrite ``|e|`` as ``abs(e)``, pairing the bars by position (operand expected or not)."""
    out: list[str] = []
    depth = 0
    prev = ""  # last significant character emitted (in the source sense)
    prev_bar = ""  # "open" / "close" if the last significant token was a bar
    for ch in text:
        if ch == "|":
            opening = prev_bar == "open" or (
                prev_bar != "close" and (prev == "" or prev in "+-*/(<>=,")
            )
            if opening:
                out.append("abs(")
                depth += 1
                prev_bar = "open"
            else:
                if depth == 0:
                    raise _RuleError("unbalanced '|' (absolute value bars must come in pairs)")
                out.append(")")
                depth -= 1
                prev_bar = "close"
            prev = "|"
            continue
        out.append(ch)
        if not ch.isspace():
            prev = ch
            prev_bar = ""
    if depth != 0:
        raise _RuleError("unbalanced '|' (absolute value bars must come in pairs)")
    return "".join(out)


def _parse_expression(text: str, *, comparison: bool) -> ast.expr:
    src = text.translate(_TRANSLATE)
    if not src.strip():
        raise _RuleError("empty text")
    src = _replace_pipes(src)
    try:
        tree = ast.parse(src.strip(), mode="eval")
    except RecursionError:
        raise _RuleError("expression too deeply nested") from None
    except (SyntaxError, ValueError) as err:
        if comparison and re.search(r"(?<![<>=!])=(?!=)", src):
            raise _RuleError(_CMP_HINT) from None
        msg = _one_line(getattr(err, "msg", None) or str(err))
        what = "invalid syntax" if msg == "invalid syntax" else f"invalid syntax ({msg})"
        col, body = getattr(err, "offset", None), src.strip()
        if isinstance(col, int) and body == text.strip():  # no place after a rewrite of |, ≤
            # 0 or past the end: the text stops where more was due
            where = "at its end" if not 0 < col <= len(body) else f"at character {col}"
            what += f" {where}"
        raise _RuleError(what) from None
    return tree.body


class _Builder:
    """Turns an expression AST into a :class:`_Lin` over `names`."""

    def __init__(self, names: tuple[str, ...]) -> None:
        self.names = names
        self.index = {s: i for i, s in enumerate(names)}
        self.n = len(names)

    def const(self, value: float) -> _Lin:
        return _Lin(np.zeros(self.n), float(value), False)

    def unknown(self, name: str) -> _RuleError:
        if not self.names:
            return _RuleError(f"unknown name '{name}' (constants: {', '.join(CONSTANTS)})")
        hint = difflib.get_close_matches(name, (*self.names, *CONSTANTS), n=1)
        did = f"; did you mean '{hint[0]}'?" if hint else ""
        return _RuleError(
            f"unknown parameter '{name}' (known: {', '.join(self.names)}; constants: "
            f"{', '.join(CONSTANTS)}){did}"
        )

    def build(self, node: ast.AST) -> _Lin:
        try:
            return self._build(node)
        except RecursionError:
            raise _RuleError("expression too deeply nested") from None

    def _build(self, node: ast.AST) -> _Lin:
        if isinstance(node, ast.Constant):
            v = node.value
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise _RuleError(f"unsupported constant {v!r} (expected a number)")
            try:
                return self.const(float(v))
            except OverflowError:
                raise _RuleError(f"number too large: {v}") from None
        if isinstance(node, ast.Name):
            if node.id in self.index:
                coef = np.zeros(self.n)
                coef[self.index[node.id]] = 1.0
                return _Lin(coef, 0.0, True)
            if node.id in CONSTANTS:
                return self.const(CONSTANTS[node.id])
            raise self.unknown(node.id)
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub | ast.UAdd):
            e = self._build(node.operand)
            if isinstance(node.op, ast.UAdd):
                return e
            return _Lin(-e.coef, -e.const, e.params)
        if isinstance(node, ast.BinOp):
            return self._binop(node)
        if _is_abs(node):
            e = self._build(node.args[0])  # type: ignore[attr-defined]
            if e.params:
                raise _RuleError(_ABS_HINT)
            return self.const(abs(e.const))
        if isinstance(node, ast.Call):
            fname = node.func.id if isinstance(node.func, ast.Name) else ast.unparse(node.func)
            raise _RuleError(f"unsupported function '{fname}' (only abs(e) or |e| is allowed)")
        if isinstance(node, ast.Compare):
            raise _RuleError("a comparison cannot be nested inside an expression")
        what = _describe(node)
        raise _RuleError(
            f"unsupported {what} (expected numbers, parameters, pi, deg, + - * / and parentheses)"
        )

    def _binop(self, node: ast.BinOp) -> _Lin:
        op = node.op
        if not isinstance(op, ast.Add | ast.Sub | ast.Mult | ast.Div):
            raise _RuleError(
                f"unsupported operator '{_OP_TEXT.get(type(op), type(op).__name__)}' "
                "(expected + - * /)"
            )
        a = self._build(node.left)
        c = self._build(node.right)
        if isinstance(op, ast.Add):
            return _Lin(a.coef + c.coef, a.const + c.const, a.params or c.params)
        if isinstance(op, ast.Sub):
            return _Lin(a.coef - c.coef, a.const - c.const, a.params or c.params)
        if isinstance(op, ast.Mult):
            if a.params and c.params:
                raise _RuleError("not linear (product of two parameters)")
            if a.params:
                return _Lin(a.coef * c.const, a.const * c.const, True)
            return _Lin(c.coef * a.const, c.const * a.const, c.params)
        if c.params:
            raise _RuleError("not linear (division by a parameter)")
        if c.const == 0.0:
            raise _RuleError("division by zero")
        return _Lin(a.coef / c.const, a.const / c.const, a.params)


_OP_TEXT = {
    ast.Pow: "**",
    ast.Mod: "%",
    ast.FloorDiv: "//",
    ast.MatMult: "@",
    ast.BitOr: "|",
    ast.BitAnd: "&",
    ast.BitXor: "^",
    ast.LShift: "<<",
    ast.RShift: ">>",
}


def _describe(node: ast.AST) -> str:
    if isinstance(node, ast.UnaryOp):
        return f"unary operator in '{ast.unparse(node)}'"
    return f"expression '{ast.unparse(node)}'" if isinstance(node, ast.expr) else "syntax"


def _is_abs(node: ast.AST) -> bool:
    return (
        isinstance(node, ast.Call)
        and isinstance(node.func, ast.Name)
        and node.func.id == "abs"
        and len(node.args) == 1
        and not node.keywords
        and not isinstance(node.args[0], ast.Starred)
    )


def _rule_rows(text: str, names: tuple[str, ...]) -> tuple[list[NDArray[np.float64]], list[float]]:
    """Rows (coefficients, bound) of one rule; raises :class:`_RuleError`."""
    body = _parse_expression(text, comparison=True)
    if not isinstance(body, ast.Compare):
        raise _RuleError(_CMP_HINT)
    for op in body.ops:
        if not isinstance(op, ast.Lt | ast.LtE | ast.Gt | ast.GtE):
            raise _RuleError(_CMP_HINT)
    builder = _Builder(names)
    sides = [body.left, *body.comparators]
    # Each side is either ("lin", _Lin) or ("abs", _Lin of the inner expression).
    built: list[tuple[str, _Lin]] = []
    for node in sides:
        if _is_abs(node):
            inner = builder.build(node.args[0])  # type: ignore[attr-defined]
            if inner.params:
                built.append(("abs", inner))
                continue
            built.append(("lin", builder.const(abs(inner.const))))
        else:
            built.append(("lin", builder.build(node)))
    if not any(e.params for _, e in built):
        raise _RuleError(f"involves no parameter (known: {', '.join(names)})")
    rows: list[NDArray[np.float64]] = []
    bounds: list[float] = []
    for i, op in enumerate(body.ops):
        lo, hi = built[i], built[i + 1]
        if isinstance(op, ast.Gt | ast.GtE):
            lo, hi = hi, lo
        if len(body.ops) > 1:
            shown = f"{ast.unparse(sides[i])} {_CMP_TEXT[type(op)]} {ast.unparse(sides[i + 1])}"
            part, where = f"comparison '{shown}'", f"in '{shown}' "
        else:
            part, where = "the comparison", ""
        if hi[0] == "abs":
            raise _RuleError(
                f"{part} bounds an absolute value from below (|e| >= c), which is not convex; "
                "only |e| <= c can be written as linear constraints"
            )
        if not (lo[1].params or hi[1].params):
            raise _RuleError(f"{part} involves no parameter")
        big = hi[1]
        if lo[0] == "abs":
            pairs = [(lo[1].coef, lo[1].const), (-lo[1].coef, -lo[1].const)]
        else:
            pairs = [(lo[1].coef, lo[1].const)]
        for coef, const in pairs:
            row = coef - big.coef + 0.0  # + 0.0 turns -0.0 into 0.0
            bound = big.const - const
            if not np.any(row):
                raise _RuleError(f"{where}the parameters cancel out")
            if not (np.all(np.isfinite(row)) and math.isfinite(bound)):
                raise _RuleError(f"{where}a coefficient or bound is not finite")
            rows.append(row)
            bounds.append(bound)
    return rows, bounds


_CMP_TEXT = {ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">="}


def parse_rule(text: str, names: Sequence[str]) -> LinearConstraints:
    """Parse one rule into linear constraint rows.

    Parameters
    ----------
    text : str
        The rule, e.g. ``"|theta2 - theta3| <= pi/6"`` or ``"60 <= r1 <= 80"`` (see the
        module docstring for the grammar).
    names : sequence of str, length n
        The parameter names the rule may use, in the order of the columns of `phi`.

    Returns
    -------
    LinearConstraints
        One row per comparison (two per ``|e| <= c``), each labelled with `text`.

    Raises
    ------
    ValueError
        One line ``constraint "TEXT": what is wrong``.
    """
    if not isinstance(text, str):
        raise TypeError(f"a constraint rule must be a str, got {type(text).__name__}")
    names = tuple(names)
    _check_unique(names)
    try:
        rows, bounds = _rule_rows(text, names)
    except _RuleError as err:
        raise ValueError(f'constraint "{_one_line(text)}": {err}') from None
    label = _one_line(text)
    return LinearConstraints(
        phi=np.array(rows, dtype=np.float64).reshape(len(rows), len(names)),
        b=np.array(bounds, dtype=np.float64),
        names=names,
        labels=(label,) * len(rows),
    )


def parse_rules(texts: Iterable[str], names: Sequence[str]) -> LinearConstraints:
    """Parse several rules and stack their rows (in order).

    Parameters
    ----------
    texts : iterable of str
        The rules; an empty iterable gives no rows.
    names : sequence of str, length n
        The parameter names.

    Returns
    -------
    LinearConstraints
        All rows over `names`.

    Raises
    ------
    ValueError
        For the first rule that does not parse (see :func:`parse_rule`).
    """
    if isinstance(texts, str):
        raise TypeError("parse_rules expects an iterable of rule strings, got one str")
    names = tuple(names)
    result = LinearConstraints.empty(names)
    for text in texts:
        result = result.concat(parse_rule(text, names))
    return result


def evaluate_constant(text: str) -> float:
    """Evaluate a constant expression such as ``"pi/4"`` or ``"-30*deg"``.

    Parameters
    ----------
    text : str
        Numbers, ``pi``/``π``, ``deg`` (pi/180), ``+ - * /``, parentheses, unary minus and
        ``abs``/``|...|``.

    Returns
    -------
    float
        The finite value.

    Raises
    ------
    ValueError
        One line ``constant "TEXT": what is wrong``.
    """
    if not isinstance(text, str):
        raise TypeError(f"a constant expression must be a str, got {type(text).__name__}")
    try:
        node = _parse_expression(text, comparison=False)
        value = _Builder(()).build(node).const
        if not math.isfinite(value):
            raise _RuleError("value is not finite")
    except _RuleError as err:
        raise ValueError(f'constant "{_one_line(text)}": {err}') from None
    return value


# ----------------------------------------------------------------------------------------
# Boxes and feasibility
# ----------------------------------------------------------------------------------------


def _bounds(names: tuple[str, ...], lower: ArrayLike, upper: ArrayLike) -> tuple[NDArray, NDArray]:
    n = len(names)
    lo = np.asarray(lower, dtype=np.float64)
    hi = np.asarray(upper, dtype=np.float64)
    for what, arr in (("lower", lo), ("upper", hi)):
        if arr.ndim > 1 or (arr.ndim == 1 and arr.shape[0] != n):
            raise ValueError(f"{what} must be a scalar or have shape ({n},), got shape {arr.shape}")
        if np.any(np.isnan(arr)):
            raise ValueError(f"{what} bounds must not be NaN")
    return np.broadcast_to(lo, (n,)), np.broadcast_to(hi, (n,))


def _fmt(v: float) -> str:
    return np.format_float_positional(float(v), trim="-")


def interval_rows(names: Sequence[str], lower: ArrayLike, upper: ArrayLike) -> LinearConstraints:
    """Box bounds ``lower <= x <= upper`` as constraint rows.

    Parameters
    ----------
    names : sequence of str, length n
        Parameter names.
    lower, upper : array_like, shape (n,) or scalar
        Bounds in the units of each parameter; ``-inf``/``+inf`` give no row.

    Returns
    -------
    LinearConstraints
        Rows ``-x_i <= -lower_i`` and ``x_i <= upper_i`` for the finite bounds, labelled like
        ``"60 <= r1 <= 80"``, ``"60 <= r1"`` or ``"r1 <= 80"``.

    Raises
    ------
    ValueError
        If a bound is NaN, ``lower > upper``, ``lower = +inf`` or ``upper = -inf``.
    """
    names = tuple(names)
    _check_unique(names)
    lo, hi = _bounds(names, lower, upper)
    rows: list[NDArray[np.float64]] = []
    b: list[float] = []
    labels: list[str] = []
    for i, name in enumerate(names):
        if lo[i] > hi[i] or lo[i] == np.inf or hi[i] == -np.inf:
            raise ValueError(
                f"interval of {name}: expected lower <= upper with finite ends or -inf/+inf, "
                f"got [{lo[i]}, {hi[i]}]"
            )
        has_lo, has_hi = bool(np.isfinite(lo[i])), bool(np.isfinite(hi[i]))
        if has_lo and has_hi:
            label = f"{_fmt(lo[i])} <= {name} <= {_fmt(hi[i])}"
        elif has_lo:
            label = f"{_fmt(lo[i])} <= {name}"
        else:
            label = f"{name} <= {_fmt(hi[i])}"
        if has_lo:
            row = np.zeros(len(names))
            row[i] = -1.0
            rows.append(row)
            b.append(-float(lo[i]))
            labels.append(label)
        if has_hi:
            row = np.zeros(len(names))
            row[i] = 1.0
            rows.append(row)
            b.append(float(hi[i]))
            labels.append(label)
    return LinearConstraints(
        phi=np.array(rows).reshape(len(rows), len(names)),
        b=np.array(b, dtype=np.float64),
        names=names,
        labels=tuple(labels),
    )


def is_feasible(constraints: LinearConstraints, lower: ArrayLike, upper: ArrayLike) -> bool:
    """Whether ``{x : lower <= x <= upper, phi @ x <= b}`` is non-empty.

    Solved as a linear program with :func:`scipy.optimize.linprog` (``method="highs"``), so
    the answer is subject to HiGHS' feasibility tolerance (about 1e-7 in the units of the
    rows): a set that is empty by less than that may be reported non-empty.

    Parameters
    ----------
    constraints : LinearConstraints
        The half-spaces, over n parameters.
    lower, upper : array_like, shape (n,) or scalar
        Box bounds in the units of each parameter; may contain ``-inf``/``+inf``.

    Returns
    -------
    bool
        True if some parameter vector satisfies the box and every row.

    Raises
    ------
    ValueError
        If the bounds have the wrong shape or contain NaN.
    RuntimeError
        If the LP solver fails for another reason than infeasibility.
    """
    names = constraints.names
    lo, hi = _bounds(names, lower, upper)
    if np.any(lo > hi) or np.any(lo == np.inf) or np.any(hi == -np.inf):
        return False
    n = len(names)
    if len(constraints) == 0:
        return True
    if n == 0:
        return bool(np.all(constraints.b >= 0.0))
    bounds = [
        (float(a) if np.isfinite(a) else None, float(c) if np.isfinite(c) else None)
        for a, c in zip(lo, hi, strict=True)
    ]
    res = linprog(
        c=np.zeros(n),
        A_ub=np.asarray(constraints.phi),
        b_ub=np.asarray(constraints.b),
        bounds=bounds,
        method="highs",
    )
    if res.status == 0:
        return True
    if res.status == 2:
        return False
    raise RuntimeError(f"feasibility LP failed (status {res.status}): {res.message}")
