"""The user's input files: ``MODEL.toml`` (the chain, its prior and noise) and
``OBSERVATIONS.csv`` (image coordinates of the joints, frame by frame).

Every problem with a file is an :class:`InputError` whose message is one line,
``PATH: what is wrong`` or ``PATH:LINE: what is wrong``.

MODEL.toml
----------
::

    [chain]
    links = 3
    space = "2d"          # "2d": planar chain, 1-D camera (u); "3d": 2-D image (u, v)
    root = "fixed"        # "fixed": root at root_position, known; "free": estimated
    root_position = [0.0] # optional, root = "fixed" only; 1 value (2d) or 2 (3d), px

    [initial]             # initial interval [lo, hi] of each parameter
    theta1 = [0.1, 0.3]   # rad; numbers or constant texts such as "pi/4", "-30*deg"
    r1 = [60, 80]         # px
    # root = "free": u0 (and v0 for 3d) required, px
    # space = "3d": omega_x, omega_y, omega_z optional (rad), default [0, 0]

    [constraints]         # optional
    rules = ["|theta2 - theta3| <= pi/6", "60 <= r1 <= 80"]

    [noise]
    observation = 3.0     # px, > 0
    angle_change = 0.1    # rad per frame, > 0
    root_change = 0.0     # px per frame, optional (root = "free")
    rotation_change = 0.0 # rad per frame, optional (space = "3d")

    [ekf]                 # optional
    observation_std = 2.0
    acceleration_std = 0.05

OBSERVATIONS.csv
----------------
Header ``frame,joint,u`` (2d) or ``frame,joint,u,v`` (3d); one row per observed joint and
frame; joint 0 is the root, joint i the end of link i. Empty cells or ``nan`` mean
unobserved. Blank lines and lines starting with ``#`` are ignored.
"""

from __future__ import annotations

import csv
import math
import os
import re
import tomllib
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .constraints import LinearConstraints, evaluate_constant, is_feasible, parse_rules

__all__ = [
    "InputError",
    "ModelSpec",
    "Observations",
    "load_model",
    "load_observations",
    "load_truth",
]


class InputError(ValueError):
    """Bad input file: ``str(err)`` is one line ``'PATH: what is wrong'`` or
    ``'PATH:LINE: what is wrong'``."""


def frame_span_problem(
    frames: NDArray[np.int64], what: str = "detections", per_row: int = 10, extra: int = 1000
) -> str | None:
    """Why the sorted frame numbers ``frames`` (T,) do not look like the frames of one
    sequence, or None: they span more than ``per_row T + extra`` frames. Every frame
    between two numbers is predicted through, so such a span costs that many steps and
    widens the bounds without limit (COCO image ids taken for frame numbers, say). Files
    get the default; the Python functions a wider one that only stops a runaway loop."""
    if len(frames) == 0:
        return None
    span = int(frames[-1] - frames[0]) + 1
    if span <= per_row * len(frames) + extra:
        return None
    return (
        f"the frame numbers span {span} frames for {len(frames)} {what}: they do not look "
        "like the frames of one sequence"
    )


def _where(path: str, line: int | None = None) -> str:
    return f"{path}:{line}" if line is not None else path


def _parameter_names(links: int, space: str, root: str) -> tuple[str, ...]:
    names: list[str] = []
    if root == "free":
        names += ["u0"] if space == "2d" else ["u0", "v0"]
    if space == "3d":
        names += ["omega_x", "omega_y", "omega_z"]
    names += [f"theta{i}" for i in range(1, links + 1)]
    names += [f"r{i}" for i in range(1, links + 1)]
    return tuple(names)


@dataclass(frozen=True)
class ModelSpec:
    """The content of a ``MODEL.toml``.

    Parameters
    ----------
    path : str
        The file it was read from (used in messages).
    links : int
        Number of links ``n >= 1``; joints are numbered ``0..n`` (0 = root).
    space : {"2d", "3d"}
        ``"2d"``: planar chain seen by a 1-D camera (image coordinate u);
        ``"3d"``: chain in space seen in a 2-D image (u, v).
    root : {"fixed", "free"}
        ``"fixed"``: the root's image position is `root_position`, known;
        ``"free"``: it is estimated (parameters ``u0`` and, in 3d, ``v0``).
    root_position : tuple of float, length 1 (2d) or 2 (3d)
        Image position of a fixed root, px.
    initial : dict of str to (float, float)
        Initial interval ``(lo, hi)`` of every parameter of :meth:`parameter_names`, in its
        unit (rad for angles, px for lengths and positions).
    rules : tuple of str
        Constraint texts (see :mod:`artipose.constraints`).
    observation_bound : float
        Maximum absolute error of each observed image coordinate, px (> 0).
    angle_change_bound : float
        Maximum absolute change of each joint angle per frame, rad (> 0).
    root_change_bound : float, optional
        Maximum change of the root position per frame, px (free root); default 0.
    rotation_change_bound : float, optional
        Maximum change of the orientation per frame, rad (3d only); default 0.
    ekf_observation_std : float or None, optional
        Observation standard deviation for the EKF, px; default None.
    ekf_acceleration_std : float or None, optional
        Acceleration standard deviation for the EKF; default None.
    """

    path: str
    links: int
    space: str
    root: str
    root_position: tuple[float, ...]
    initial: dict[str, tuple[float, float]]
    rules: tuple[str, ...]
    observation_bound: float
    angle_change_bound: float
    root_change_bound: float = 0.0
    rotation_change_bound: float = 0.0
    ekf_observation_std: float | None = None
    ekf_acceleration_std: float | None = None

    def __post_init__(self) -> None:
        if isinstance(self.links, bool) or not isinstance(self.links, int) or self.links < 1:
            raise ValueError(f"links: expected a positive integer, got {self.links!r}")
        if self.space not in ("2d", "3d"):
            raise ValueError(f'space: expected "2d" or "3d", got {self.space!r}')
        if self.root not in ("fixed", "free"):
            raise ValueError(f'root: expected "fixed" or "free", got {self.root!r}')
        d = self.dim
        position = tuple(float(v) for v in self.root_position)
        if len(position) != d:
            raise ValueError(
                f"root_position: expected {d} value(s) for space = {self.space!r}, "
                f"got {len(position)}"
            )
        initial = {str(k): (float(v[0]), float(v[1])) for k, v in dict(self.initial).items()}
        names = self.parameter_names()
        missing = [s for s in names if s not in initial]
        extra = [s for s in initial if s not in names]
        if missing or extra:
            raise ValueError(
                f"initial: expected intervals for exactly {', '.join(names)}; "
                f"missing: {', '.join(missing) or 'none'}, unexpected: {', '.join(extra) or 'none'}"
            )
        for name, (lo, hi) in initial.items():
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise ValueError(f"initial {name}: expected finite lo <= hi, got [{lo}, {hi}]")
        for name in ("observation_bound", "angle_change_bound"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}: expected a number > 0, got {getattr(self, name)!r}")
        object.__setattr__(self, "path", str(self.path))
        object.__setattr__(self, "root_position", position)
        object.__setattr__(self, "initial", {s: initial[s] for s in names})
        object.__setattr__(self, "rules", tuple(self.rules))

    @property
    def dim(self) -> int:
        """Number of image coordinates per point: 1 for 2d (u), 2 for 3d (u, v)."""
        return 1 if self.space == "2d" else 2

    def parameter_names(self) -> tuple[str, ...]:
        """Names of the estimated parameters, in order.

        Returns
        -------
        tuple of str
            ``u0`` (2d) or ``u0, v0`` (3d) for a free root; ``omega_x, omega_y, omega_z``
            for 3d; then ``theta1..thetaN``; then ``r1..rN``.
        """
        return _parameter_names(self.links, self.space, self.root)

    def initial_bounds(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The initial box as arrays.

        Returns
        -------
        lower, upper : NDArray[np.float64], shape (p,)
            Interval ends in the order of :meth:`parameter_names` (rad / px).
        """
        names = self.parameter_names()
        lower = np.array([self.initial[s][0] for s in names], dtype=np.float64)
        upper = np.array([self.initial[s][1] for s in names], dtype=np.float64)
        return lower, upper

    def constraints(self) -> LinearConstraints:
        """The rules parsed over :meth:`parameter_names`.

        Returns
        -------
        LinearConstraints
            Rows ``phi @ x <= b`` with `phi` of shape (K, p).

        Raises
        ------
        ValueError
            If a rule does not parse.
        """
        return parse_rules(self.rules, self.parameter_names())


@dataclass(frozen=True, eq=False)
class Observations:
    """The content of an ``OBSERVATIONS.csv``.

    Parameters
    ----------
    path : str
        The file it was read from.
    frames : NDArray[np.int64], shape (T,)
        Sorted unique frame numbers that appear in the file (gaps are possible).
    points : NDArray[np.float64], shape (T, links + 1, d)
        Image coordinates in px of joint ``j`` in frame ``frames[t]`` at ``points[t, j]``;
        ``d = 1`` (u) for 2d, ``d = 2`` (u, v) for 3d; NaN where unobserved.

    Notes
    -----
    The arrays are read-only. Equality is identity.
    """

    path: str
    frames: NDArray[np.int64]
    points: NDArray[np.float64]

    def __post_init__(self) -> None:
        frames = np.array(self.frames, dtype=np.int64).reshape(-1)
        points = np.array(self.points, dtype=np.float64)
        if points.ndim != 3 or points.shape[0] != frames.shape[0]:
            raise ValueError(
                f"points must have shape (T, links + 1, d) with T = {frames.shape[0]}, "
                f"got shape {points.shape}"
            )
        if frames.size > 1 and np.any(np.diff(frames) <= 0):
            raise ValueError("frames must be strictly increasing")
        frames.setflags(write=False)
        points.setflags(write=False)
        object.__setattr__(self, "path", str(self.path))
        object.__setattr__(self, "frames", frames)
        object.__setattr__(self, "points", points)


# ----------------------------------------------------------------------------------------
# MODEL.toml
# ----------------------------------------------------------------------------------------

_TABLES = ("chain", "initial", "constraints", "noise", "ekf")
_CHAIN_KEYS = ("links", "space", "root", "root_position")
_NOISE_KEYS = ("observation", "angle_change", "root_change", "rotation_change")
_EKF_KEYS = ("observation_std", "acceleration_std")
_TOML_POS = re.compile(r"\s*\(at (?:line (\d+), column \d+|end of document)\)\s*$")


def _read_text(path: str) -> str:
    try:
        with open(path, "rb") as fh:
            data = fh.read()
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a directory, expected a file") from None
    except OSError as err:
        raise InputError(f"{path}: cannot read ({err.strerror or err})") from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        line = data[: err.start].count(b"\n") + 1
        raise InputError(f"{path}:{line}: not UTF-8 text") from None


def _toml_error(path: str, text: str, err: tomllib.TOMLDecodeError) -> InputError:
    msg = str(err)
    line = getattr(err, "lineno", None)  # Python >= 3.14
    m = _TOML_POS.search(msg)
    if m:
        msg = msg[: m.start()]
        if line is None:
            line = int(m.group(1)) if m.group(1) else max(1, len(text.splitlines()))
    msg = getattr(err, "msg", msg)
    return InputError(f"{_where(path, line)}: invalid TOML: {' '.join(str(msg).split())}")


def _type_name(value: Any) -> str:
    names = {str: "a string", bool: "a boolean", int: "a number", float: "a number"}
    names.update({list: "an array", dict: "a table"})
    return names.get(type(value), type(value).__name__)


def _shown(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


class _Reader:
    """Typed access to the TOML tables with one-line errors."""

    def __init__(self, path: str) -> None:
        self.path = path

    def fail(self, what: str) -> InputError:
        return InputError(f"{self.path}: {what}")

    def table(self, doc: dict[str, Any], name: str, *, required: bool) -> dict[str, Any]:
        if name not in doc:
            if required:
                raise self.fail(f"missing table [{name}]")
            return {}
        value = doc[name]
        if not isinstance(value, dict):
            raise self.fail(f"{name}: expected a table [{name}], got {_type_name(value)}")
        return value

    def check_keys(self, table: dict[str, Any], where: str, known: tuple[str, ...]) -> None:
        for key in table:
            if key not in known:
                raise self.fail(f"{where}: unknown key '{key}' (known: {', '.join(known)})")

    def number(self, value: Any, key: str) -> float:
        """A finite number, given as a TOML number or a constant text such as "pi/4"."""
        if isinstance(value, bool):
            raise self.fail(f"{key}: expected a number, got a boolean")
        if isinstance(value, int | float):
            out = float(value)
        elif isinstance(value, str):
            try:
                out = evaluate_constant(value)
            except ValueError as err:
                raise self.fail(f"{key}: {err}") from None
        else:
            raise self.fail(f"{key}: expected a number, got {_type_name(value)}")
        if not math.isfinite(out):
            raise self.fail(f"{key}: expected a finite number, got {_shown(value)}")
        return out

    def bound(self, table: dict[str, Any], key: str, where: str, *, positive: bool) -> float:
        value = self.number(table[key], f"{where} {key}")
        if positive and not value > 0:
            raise self.fail(f"{where} {key}: expected a number > 0, got {_shown(table[key])}")
        if not positive and value < 0:
            raise self.fail(f"{where} {key}: expected a number >= 0, got {_shown(table[key])}")
        return value

    def interval(self, value: Any, key: str) -> tuple[float, float]:
        if not isinstance(value, list) or len(value) != 2:
            got = f"{len(value)} values" if isinstance(value, list) else _type_name(value)
            raise self.fail(f"{key}: expected an interval [lo, hi], got {got}")
        lo = self.number(value[0], f"{key} lower end")
        hi = self.number(value[1], f"{key} upper end")
        if lo > hi:
            raise self.fail(f"{key}: expected lo <= hi, got [{lo:g}, {hi:g}]")
        return lo, hi


def load_model(path: str | os.PathLike[str]) -> ModelSpec:
    """Read and check a ``MODEL.toml``.

    Parameters
    ----------
    path : str or os.PathLike
        The file.

    Returns
    -------
    ModelSpec
        The model, with every interval checked (lo <= hi), every rule parsed and the
        initial region (box intersected with the constraints) non-empty.

    Raises
    ------
    InputError
        One line ``PATH: what is wrong`` (``PATH:LINE: ...`` for TOML syntax errors).
    """
    p = os.fspath(path)
    text = _read_text(p)
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise _toml_error(p, text, err) from None
    r = _Reader(p)
    for key in doc:
        if key not in _TABLES:
            raise r.fail(
                f"unknown table or key '{key}' (known tables: "
                + ", ".join(f"[{t}]" for t in _TABLES)
                + ")"
            )

    # [chain]
    chain = r.table(doc, "chain", required=True)
    r.check_keys(chain, "[chain]", _CHAIN_KEYS)
    for key in ("links", "space", "root"):
        if key not in chain:
            raise r.fail(f"[chain]: missing key '{key}'")
    links = chain["links"]
    if isinstance(links, bool) or not isinstance(links, int) or links < 1:
        raise r.fail(f"[chain] links: expected a positive integer, got {_shown(links)}")
    space = chain["space"]
    if space not in ("2d", "3d"):
        raise r.fail(f'[chain] space: expected "2d" or "3d", got {_shown(space)}')
    root = chain["root"]
    if root not in ("fixed", "free"):
        raise r.fail(f'[chain] root: expected "fixed" or "free", got {_shown(root)}')
    d = 1 if space == "2d" else 2
    position = (0.0,) * d
    if "root_position" in chain:
        value = chain["root_position"]
        if not isinstance(value, list) or len(value) != d:
            got = f"{len(value)} values" if isinstance(value, list) else _type_name(value)
            raise r.fail(
                f"[chain] root_position: expected an array of {d} number(s) for "
                f'space = "{space}", got {got}'
            )
        position = tuple(r.number(v, f"[chain] root_position[{i}]") for i, v in enumerate(value))
        if root == "free" and any(position):
            raise r.fail(
                '[chain] root_position: only meaningful with root = "fixed"; for a free root '
                "give the interval of " + ("u0" if d == 1 else "u0 and v0") + " in [initial]"
            )
    names = _parameter_names(links, space, root)

    # [initial]
    initial_table = r.table(doc, "initial", required=True)
    r.check_keys(initial_table, "[initial]", names)
    initial: dict[str, tuple[float, float]] = {}
    for name in names:
        if name not in initial_table:
            if name.startswith("omega_"):
                initial[name] = (0.0, 0.0)
                continue
            raise r.fail(f"[initial]: missing interval for '{name}' (expected {name} = [lo, hi])")
        lo, hi = r.interval(initial_table[name], f"[initial] {name}")
        if name.startswith("r") and lo < 0:
            raise r.fail(
                f"[initial] {name}: a link length must be >= 0, got the interval [{lo:g}, {hi:g}]"
            )
        if name.startswith(("theta", "omega")) and max(abs(lo), abs(hi)) > 2 * math.pi:
            degrees = max(abs(lo), abs(hi)) > 10  # a plain rad value past 2 pi is rare
            hint = f' (degrees? write ["{lo:g}*deg", "{hi:g}*deg"])' if degrees else ""
            raise r.fail(
                f"[initial] {name}: [{lo:g}, {hi:g}] reaches beyond ±2 pi: angles are in rad, "
                f"within [-2*pi, 2*pi]{hint}"
            )
        initial[name] = (lo, hi)

    # [constraints]
    ctable = r.table(doc, "constraints", required=False)
    r.check_keys(ctable, "[constraints]", ("rules",))
    rules_value = ctable.get("rules", [])
    if not isinstance(rules_value, list) or not all(isinstance(s, str) for s in rules_value):
        raise r.fail(
            '[constraints] rules: expected an array of strings such as ["0 <= theta1 <= pi"], '
            f"got {_shown(rules_value)}"
        )
    rules = tuple(rules_value)
    try:
        constraints = parse_rules(rules, names)
    except ValueError as err:
        raise r.fail(str(err)) from None

    # [noise]
    noise = r.table(doc, "noise", required=True)
    r.check_keys(noise, "[noise]", _NOISE_KEYS)
    for key in ("observation", "angle_change"):
        if key not in noise:
            raise r.fail(f"[noise]: missing key '{key}' (expected a number > 0)")
    observation = r.bound(noise, "observation", "[noise]", positive=True)
    angle_change = r.bound(noise, "angle_change", "[noise]", positive=True)
    for key in ("angle_change", "rotation_change"):
        value = r.number(noise[key], f"[noise] {key}") if key in noise else 0.0
        if value >= math.pi:
            raise r.fail(
                f"[noise] {key}: {value:g} rad a frame is half a turn or more: angles are "
                f'in rad (degrees? write "{value:g}*deg")'
            )
    root_change = 0.0
    if "root_change" in noise:
        root_change = r.bound(noise, "root_change", "[noise]", positive=False)
        if root == "fixed" and root_change != 0:
            raise r.fail('[noise] root_change: must be 0 with root = "fixed" (the root is known)')
    rotation_change = 0.0
    if "rotation_change" in noise:
        rotation_change = r.bound(noise, "rotation_change", "[noise]", positive=False)
        if space == "2d" and rotation_change != 0:
            raise r.fail('[noise] rotation_change: only meaningful with space = "3d", must be 0')

    # [ekf]
    ekf = r.table(doc, "ekf", required=False)
    r.check_keys(ekf, "[ekf]", _EKF_KEYS)
    ekf_std = {
        key: r.bound(ekf, key, "[ekf]", positive=True) if key in ekf else None for key in _EKF_KEYS
    }

    lower = np.array([initial[s][0] for s in names])
    upper = np.array([initial[s][1] for s in names])
    if not is_feasible(constraints, lower, upper):
        raise r.fail(
            "the initial intervals and the constraints admit no parameter value "
            "(empty initial region)"
        )
    return ModelSpec(
        path=p,
        links=links,
        space=space,
        root=root,
        root_position=position,
        initial=initial,
        rules=rules,
        observation_bound=observation,
        angle_change_bound=angle_change,
        root_change_bound=root_change,
        rotation_change_bound=rotation_change,
        ekf_observation_std=ekf_std["observation_std"],
        ekf_acceleration_std=ekf_std["acceleration_std"],
    )


# ----------------------------------------------------------------------------------------
# OBSERVATIONS.csv
# ----------------------------------------------------------------------------------------

_INT = re.compile(r"^\+?[0-9]+$")
_INT64_MAX = int(np.iinfo(np.int64).max)


def _parse_header(path: str, line: int, fields: list[str], expected: tuple[str, ...]) -> list[str]:
    names = [f.strip() for f in fields]
    want = ",".join(expected)
    dup = sorted({s for s in names if names.count(s) > 1})
    if dup:
        raise InputError(f"{path}:{line}: duplicate column(s) {', '.join(dup)} (expected {want})")
    extra = [s for s in names if s not in expected]
    if extra:
        shown = ", ".join(repr(s) for s in extra)
        sep = next((c for c in ";\t|" if any(c in s for s in extra)), None)
        hint = f"; the separator must be ',', not {sep!r}" if sep else ""
        raise InputError(
            f"{path}:{line}: unexpected column(s) {shown} (expected header {want}){hint}"
        )
    missing = [s for s in expected if s not in names]
    if missing:
        raise InputError(
            f"{path}:{line}: missing column(s) {', '.join(missing)} (expected header {want})"
        )
    return names


def _coordinate(path: str, line: int, name: str, cell: str) -> float:
    s = cell.strip()
    if s == "" or s.lower() == "nan":
        return math.nan
    try:
        value = float(s)
    except ValueError:
        raise InputError(f"{path}:{line}: {name} is not a number: {s!r}") from None
    if not math.isfinite(value):
        raise InputError(f"{path}:{line}: {name} is not finite: {s!r}")
    return value


def _csv_rows(p: str, expected: tuple[str, ...]) -> Iterator[tuple[int, dict[str, str], int]]:
    """The data rows of the CSV file ``p`` whose header holds the columns ``expected`` (any
    order): ``(line number, cells by column, frame)``, blank and ``#`` lines skipped.
    InputError (one line, ``PATH:LINE: ...``) for a bad header, a row of the wrong width,
    a frame that is not a non-negative integer, or a file without a header."""
    header: list[str] | None = None
    for lineno, raw in enumerate(_read_text(p).splitlines(), start=1):
        stripped = raw.strip()
        if not stripped or stripped.startswith("#"):
            continue
        try:
            fields = next(csv.reader([raw], strict=True))
        except csv.Error as err:
            raise InputError(f"{p}:{lineno}: invalid CSV ({err})") from None
        if header is None:
            header = _parse_header(p, lineno, fields, expected)
            continue
        if len(fields) != len(header):
            decimal = len(fields) > len(header) and all(
                f.strip().lstrip("+-").isdigit() for f in fields if f.strip()
            )
            hint = " (a decimal comma? write 12.5, not 12,5)" if decimal else ""
            raise InputError(
                f"{p}:{lineno}: expected {len(header)} fields ({','.join(header)}), "
                f"got {len(fields)}{hint}"
            )
        cell = dict(zip(header, fields, strict=True))
        frame_text = cell["frame"].strip()
        if not _INT.match(frame_text) or int(frame_text) > _INT64_MAX:
            raise InputError(
                f"{p}:{lineno}: frame must be a non-negative integer, got {frame_text!r}"
            )
        yield lineno, cell, int(frame_text)
    if header is None:
        raise InputError(f"{p}: empty file (expected the header {','.join(expected)})")


def load_observations(path: str | os.PathLike[str], spec: ModelSpec) -> Observations:
    """Read and check an ``OBSERVATIONS.csv`` for a model.

    Parameters
    ----------
    path : str or os.PathLike
        The file; header ``frame,joint,u`` (2d) or ``frame,joint,u,v`` (3d).
    spec : ModelSpec
        The model (number of links and space).

    Returns
    -------
    Observations
        `frames` of shape (T,), `points` of shape (T, links + 1, d) in px, NaN where a
        joint has no row or an empty / ``nan`` cell.

    Raises
    ------
    InputError
        One line ``PATH:LINE: what is wrong`` (or ``PATH: ...`` for the whole file).
    """
    p = os.fspath(path)
    coords = ("u",) if spec.space == "2d" else ("u", "v")
    expected = ("frame", "joint", *coords)
    first_line: dict[tuple[int, int], int] = {}
    values: dict[tuple[int, int], tuple[float, ...]] = {}
    for lineno, cell, frame in _csv_rows(p, expected):
        joint_text = cell["joint"].strip()
        if not re.match(r"^[+-]?[0-9]+$", joint_text):
            raise InputError(f"{p}:{lineno}: joint is not an integer: {joint_text!r}")
        joint = int(joint_text)
        if not 0 <= joint <= spec.links:
            raise InputError(f"{p}:{lineno}: joint {joint} out of range 0..{spec.links}")
        key = (frame, joint)
        if key in first_line:
            raise InputError(
                f"{p}:{lineno}: duplicate observation of joint {joint} in frame {frame} "
                f"(first on line {first_line[key]})"
            )
        first_line[key] = lineno
        values[key] = tuple(_coordinate(p, lineno, c, cell[c]) for c in coords)
    if not values:
        raise InputError(f"{p}: no observation rows")
    frames = np.array(sorted({f for f, _ in values}), dtype=np.int64)
    problem = frame_span_problem(frames, "observed frames")
    if problem:
        raise InputError(f"{p}: {problem} (every frame between is predicted through)")
    index = {int(f): t for t, f in enumerate(frames)}
    points = np.full((frames.shape[0], spec.links + 1, len(coords)), np.nan)
    for (frame, joint), value in values.items():
        points[index[frame], joint] = value
    return Observations(path=p, frames=frames, points=points)


def load_truth(
    path: str | os.PathLike[str], spec: ModelSpec, frames: NDArray[np.int64]
) -> NDArray[np.float64]:
    """Read a ``TRUTH.csv`` for a model: header ``frame`` and every parameter name of the
    model (:meth:`ModelSpec.parameter_names`, any order), one row per frame with the true
    state (rad, px; ``omega_*`` the absolute rotation vector).

    Returns (T, n) the truth at each of ``frames`` (T,), NaN rows where the file has
    none. Raises :class:`InputError` (one line, ``PATH:LINE: ...``) for a bad file.
    """
    p = os.fspath(path)
    names = spec.parameter_names()
    rows: dict[int, tuple[float, ...]] = {}
    for lineno, cell, frame in _csv_rows(p, ("frame", *names)):
        if frame in rows:
            raise InputError(f"{p}:{lineno}: frame {frame} appears twice")
        rows[frame] = tuple(_coordinate(p, lineno, n, cell[n]) for n in names)
    out = np.full((len(frames), len(names)), np.nan)
    for t, f in enumerate(frames):
        if int(f) in rows:
            out[t] = rows[int(f)]
    if not np.isfinite(out).all(axis=1).any():
        raise InputError(f"{p}: no row for any frame of the observations")
    return out
