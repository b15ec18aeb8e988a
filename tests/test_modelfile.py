"""Tests of artipose.modelfile: MODEL.toml and OBSERVATIONS.csv."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from artipose.constraints import parse_rules
from artipose.modelfile import InputError, ModelSpec, Observations, load_model, load_observations

EXAMPLE = """\
[chain]
links = 3
space = "2d"          # planar chain, 1-D camera
root = "fixed"
root_position = [0.0]

[initial]
theta1 = [0.1, 0.3]
theta2 = [0.3, 0.5]
theta3 = [0.2, 0.4]
r1 = [60, 80]
r2 = [50, 70]
r3 = [40, 60]

[constraints]
rules = ["|theta2 - theta3| <= pi/6", "0 <= theta2 <= pi/2", "60 <= r1 <= 80"]

[noise]
observation = 3.0
angle_change = 0.1
root_change = 0.0
rotation_change = 0.0

[ekf]
observation_std = 2.0
acceleration_std = 0.05
"""


def write(tmp_path, text, name="MODEL.toml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def model_text(
    links=2, space="2d", root="fixed", initial=None, rules=(), noise=None, chain_extra=""
):
    """A small valid model; pieces can be overridden to make it invalid."""
    if initial is None:
        initial = {}
        if root == "free":
            initial["u0"] = "[-5, 5]"
            if space == "3d":
                initial["v0"] = "[-5, 5]"
        n = links if isinstance(links, int) and links > 0 else 2
        for i in range(1, n + 1):
            initial[f"theta{i}"] = "[0.0, 0.5]"
            initial[f"r{i}"] = "[10, 20]"
    if noise is None:
        noise = {"observation": "1.0", "angle_change": "0.05"}
    lines = ["[chain]", f"links = {links}", f'space = "{space}"', f'root = "{root}"', chain_extra]
    lines += ["[initial]"] + [f"{k} = {v}" for k, v in initial.items()]
    lines += ["[constraints]", "rules = [" + ", ".join(f'"{r}"' for r in rules) + "]"]
    lines += ["[noise]"] + [f"{k} = {v}" for k, v in noise.items()]
    return "\n".join(lines) + "\n"


def assert_input_error(path, pattern, line=None):
    """load_model(path) fails with one line 'PATH[:LINE]: ...' matching pattern."""
    with pytest.raises(InputError) as info:
        load_model(path)
    message = str(info.value)
    prefix = f"{path}:{line}: " if line is not None else f"{path}: "
    assert message.startswith(prefix), message
    assert "\n" not in message
    assert re.search(pattern, message), message
    assert isinstance(info.value, ValueError)
    return message


# --- MODEL.toml: valid files ----------------------------------------------------------------


def test_example_model_loads(tmp_path):
    path = write(tmp_path, EXAMPLE)
    spec = load_model(path)
    assert spec.path == str(path)
    assert (spec.links, spec.space, spec.root) == (3, "2d", "fixed")
    assert spec.root_position == (0.0,)
    assert spec.parameter_names() == ("theta1", "theta2", "theta3", "r1", "r2", "r3")
    assert spec.initial["theta2"] == (0.3, 0.5) and spec.initial["r1"] == (60.0, 80.0)
    assert spec.rules == ("|theta2 - theta3| <= pi/6", "0 <= theta2 <= pi/2", "60 <= r1 <= 80")
    assert spec.observation_bound == 3.0 and spec.angle_change_bound == 0.1
    assert spec.root_change_bound == 0.0 and spec.rotation_change_bound == 0.0
    assert spec.ekf_observation_std == 2.0 and spec.ekf_acceleration_std == 0.05
    lower, upper = spec.initial_bounds()
    assert lower.shape == upper.shape == (6,)
    c = spec.constraints()
    assert c.names == spec.parameter_names() and len(c) == 6
    # The centre of the initial box satisfies the example's rules.
    assert c.satisfied((lower + upper) / 2)


@pytest.mark.parametrize("space", ["2d", "3d"])
@pytest.mark.parametrize("root", ["fixed", "free"])
@pytest.mark.parametrize("links", [1, 2, 5])
def test_parameter_names_order(tmp_path, space, root, links):
    spec = load_model(write(tmp_path, model_text(links=links, space=space, root=root)))
    names = spec.parameter_names()
    d = 1 if space == "2d" else 2
    head = (("u0",) if d == 1 else ("u0", "v0")) if root == "free" else ()
    head += ("omega_x", "omega_y", "omega_z") if space == "3d" else ()
    assert names[: len(head)] == head
    assert names[len(head) :] == tuple(f"theta{i}" for i in range(1, links + 1)) + tuple(
        f"r{i}" for i in range(1, links + 1)
    )
    assert set(spec.initial) == set(names)
    assert len(spec.root_position) == d and not any(spec.root_position)
    if space == "3d":
        assert spec.initial["omega_y"] == (0.0, 0.0)
    assert spec.ekf_observation_std is None and spec.ekf_acceleration_std is None
    assert spec.rules == ()


def test_interval_strings_use_the_constant_grammar(tmp_path):
    initial = {
        "theta1": '["-30*deg", "pi/4"]',
        "r1": '[10, "2*(5 + 5)"]',
        "omega_x": '["-π/2", 0.5]',
    }
    text = model_text(links=1, space="3d", initial=initial, chain_extra="root_position = [3, 4]")
    spec = load_model(write(tmp_path, text))
    assert spec.initial["theta1"] == pytest.approx((-math.pi / 6, math.pi / 4))
    assert spec.initial["r1"] == (10.0, 20.0)
    assert spec.initial["omega_x"] == pytest.approx((-math.pi / 2, 0.5))
    assert spec.initial["omega_z"] == (0.0, 0.0)
    assert spec.root_position == (3.0, 4.0)


def test_noise_values_may_be_constant_texts(tmp_path):
    noise = {"observation": "2", "angle_change": '"2*deg"', "rotation_change": '"deg"'}
    spec = load_model(write(tmp_path, model_text(space="3d", noise=noise)))
    assert spec.angle_change_bound == pytest.approx(math.pi / 90)
    assert spec.rotation_change_bound == pytest.approx(math.pi / 180)


def test_pathlike_and_str_paths(tmp_path):
    path = write(tmp_path, EXAMPLE)
    assert load_model(str(path)).path == str(path)


# --- MODEL.toml: errors ---------------------------------------------------------------------


def test_missing_file(tmp_path):
    assert_input_error(tmp_path / "nope.toml", r"no such file$")


def test_invalid_toml_names_the_line(tmp_path):
    path = write(tmp_path, "[chain]\nlinks = 3\nspace = \n")
    assert_input_error(path, r"invalid TOML: ", line=3)
    path = write(tmp_path, "[chain]\nlinks = 3\nlinks = 4\n")
    assert_input_error(path, r"invalid TOML: ", line=3)


BAD_MODELS = [
    (dict(links=0), r"\[chain\] links: expected a positive integer, got 0"),
    (dict(links='"3"'), r"links: expected a positive integer, got '3'"),
    (dict(links="2.5"), r"links: expected a positive integer"),
    (dict(links="true"), r"links: expected a positive integer"),
    (dict(space="4d"), r'space: expected "2d" or "3d", got \'4d\''),
    (dict(root="floating"), r'root: expected "fixed" or "free"'),
    (dict(chain_extra="lenks = 3"), r"\[chain\]: unknown key 'lenks' \(known: links, space, root"),
    (dict(chain_extra="root_position = [1, 2]"), r"root_position: expected an array of 1"),
    (dict(chain_extra='root_position = "0"'), r"root_position: expected an array"),
    (dict(root="free", chain_extra="root_position = [5]"), r"only meaningful with root"),
    (
        dict(initial={"theta1": "[0, 1]", "theta2": "[0, 1]", "r1": "[1, 2]"}),
        r"missing interval for 'r2'",
    ),
    (
        dict(links=1, initial={"theta1": "[0, 1]", "r1": "[1, 2]", "theta2": "[0, 1]"}),
        r"\[initial\]: unknown key 'theta2' \(known: theta1, r1\)",
    ),
    (
        dict(links=1, initial={"theta1": "[0, 1]", "r1": "[1, 2]", "omega_x": "[0, 1]"}),
        r"unknown key 'omega_x'",
    ),
    (dict(links=1, initial={"theta1": "[1, 0]", "r1": "[1, 2]"}), r"theta1: expected lo <= hi"),
    (dict(links=1, initial={"theta1": "0.5", "r1": "[1, 2]"}), r"theta1: expected an interval"),
    (dict(links=1, initial={"theta1": "[0, 1, 2]", "r1": "[1, 2]"}), r"got 3 values"),
    (dict(links=1, initial={"theta1": '["pi/x", 1]', "r1": "[1, 2]"}), r'constant "pi/x"'),
    (dict(links=1, initial={"theta1": "[0, true]", "r1": "[1, 2]"}), r"expected a number"),
    (dict(links=1, initial={"theta1": "[0, inf]", "r1": "[1, 2]"}), r"finite number"),
    (dict(links=1, initial={"theta1": "[0, 1]", "r1": "[-1, 2]"}), r"r1: a link length"),
    (
        dict(links=1, root="free", initial={"theta1": "[0, 1]", "r1": "[1, 2]"}),
        r"missing interval for 'u0'",
    ),
    (dict(rules=["theta1*theta2 <= 1"]), r'constraint "theta1\*theta2 <= 1": not linear'),
    (dict(rules=["|theta9| <= 1"]), r"unknown parameter 'theta9' \(known: theta1, theta2, r1"),
    (dict(rules=["r1 = 3"]), r"expected a comparison"),
    (
        dict(noise={"observation": "-1", "angle_change": "0.1"}),
        r"observation: expected a number > 0",
    ),
    (
        dict(noise={"observation": "0", "angle_change": "0.1"}),
        r"observation: expected a number > 0",
    ),
    (dict(noise={"observation": "1"}), r"\[noise\]: missing key 'angle_change'"),
    (dict(noise={"observation": "1", "angle_change": '"x"'}), r'angle_change: constant "x"'),
    (
        dict(root="free", noise={"observation": "1", "angle_change": "0.1", "root_change": "-2"}),
        r"root_change: expected a number >= 0",
    ),
    (
        dict(noise={"observation": "1", "angle_change": "0.1", "root_change": "2"}),
        r"root_change: must be 0 with root",
    ),
    (
        dict(noise={"observation": "1", "angle_change": "0.1", "rotation_change": "0.2"}),
        r'rotation_change: only meaningful with space = "3d"',
    ),
    (dict(noise={"observation": "1", "angle_change": "0.1", "sigma": "1"}), r"unknown key 'sigma'"),
]


@pytest.mark.parametrize(("kwargs", "pattern"), BAD_MODELS)
def test_bad_models(tmp_path, kwargs, pattern):
    assert_input_error(write(tmp_path, model_text(**kwargs)), pattern)


@pytest.mark.parametrize(
    ("edit", "pattern"),
    [
        (lambda t: t.replace("[ekf]", "[ekff]"), r"unknown table or key 'ekff'"),
        (lambda t: t.replace("observation_std = 2.0", "observation_std = -2.0"), r"> 0"),
        (lambda t: t.replace("acceleration_std", "accel_std"), r"\[ekf\]: unknown key"),
        (
            lambda t: re.sub(r"rules = .*", 'rules = "0 <= theta2"', t),
            r"rules: expected an array of strings",
        ),
        (lambda t: re.sub(r"rules = .*", "rules = [1, 2]", t), r"expected an array of strings"),
        (lambda t: t.replace("[noise]", "[noize]"), r"unknown table or key 'noize'"),
        (lambda t: t.split("[initial]")[0], r"missing table \[initial\]"),
        (lambda t: t.replace("links = 3\n", ""), r"\[chain\]: missing key 'links'"),
        (lambda t: "chain = 3\n[initial]" + t.split("[initial]")[1], r"chain: expected a table"),
    ],
)
def test_bad_example_edits(tmp_path, edit, pattern):
    assert_input_error(write(tmp_path, edit(EXAMPLE)), pattern)


def test_empty_initial_region_is_refused(tmp_path):
    # Each interval is fine on its own, but |theta1 - theta2| <= 0.1 cannot hold.
    initial = {"theta1": "[0, 0.2]", "theta2": "[0.5, 0.9]", "r1": "[10, 20]", "r2": "[10, 20]"}
    path = write(tmp_path, model_text(initial=initial, rules=["|theta1 - theta2| <= 0.1"]))
    message = assert_input_error(path, r"empty initial region")
    assert message == (
        f"{path}: the initial intervals and the constraints admit no parameter value "
        "(empty initial region)"
    )
    # Loosening the rule makes it feasible again.
    path = write(tmp_path, model_text(initial=initial, rules=["|theta1 - theta2| <= 0.3"]))
    assert load_model(path).rules == ("|theta1 - theta2| <= 0.3",)


def test_constraint_outside_the_box_is_refused(tmp_path):
    path = write(tmp_path, model_text(rules=["r1 + r2 >= 50"]))  # r1, r2 in [10, 20]
    assert_input_error(path, r"empty initial region")


def test_modelspec_checks_itself():
    kwargs = dict(
        path="m.toml",
        links=1,
        space="2d",
        root="fixed",
        root_position=(0.0,),
        initial={"theta1": (0.0, 1.0), "r1": (1.0, 2.0)},
        rules=(),
        observation_bound=1.0,
        angle_change_bound=0.1,
    )
    spec = ModelSpec(**kwargs)
    assert spec.parameter_names() == ("theta1", "r1") and spec.dim == 1
    with pytest.raises(ValueError, match="root_position"):
        ModelSpec(**{**kwargs, "root_position": (0.0, 0.0)})
    with pytest.raises(ValueError, match="missing: r1"):
        ModelSpec(**{**kwargs, "initial": {"theta1": (0.0, 1.0)}})
    with pytest.raises(ValueError, match="observation_bound"):
        ModelSpec(**{**kwargs, "observation_bound": 0.0})


# --- OBSERVATIONS.csv -----------------------------------------------------------------------


@pytest.fixture
def spec2d(tmp_path):
    return load_model(write(tmp_path, model_text(links=3)))


@pytest.fixture
def spec3d(tmp_path):
    return load_model(write(tmp_path, model_text(links=2, space="3d", root="free")))


def write_csv(tmp_path, text, name="OBSERVATIONS.csv"):
    return write(tmp_path, text, name)


@pytest.mark.parametrize("space", ["2d", "3d"])
@pytest.mark.parametrize("seed", range(6))
def test_csv_round_trip(tmp_path, spec2d, spec3d, space, seed):
    spec = spec2d if space == "2d" else spec3d
    rng = np.random.default_rng(seed)
    d = 1 if space == "2d" else 2
    frames = np.sort(rng.choice(40, size=rng.integers(1, 15), replace=False))
    truth = rng.normal(0.0, 100.0, size=(frames.size, spec.links + 1, d))
    present = rng.random((frames.size, spec.links + 1)) < 0.6
    present[:, 0] |= ~present.any(axis=1)  # every listed frame has at least one row
    unobserved_cell = rng.random((frames.size, spec.links + 1, d)) < 0.1
    rows = []
    for t, f in enumerate(frames):
        for j in range(spec.links + 1):
            if present[t, j]:
                cells = [
                    rng.choice(["", "nan", " NaN "]) if unobserved_cell[t, j, k] else repr(float(v))
                    for k, v in enumerate(truth[t, j])
                ]
                rows.append(",".join([str(f), str(j), *cells]))
    rng.shuffle(rows)
    header = " frame , joint , u" + (" , v" if d == 2 else "")
    path = write_csv(tmp_path, "\n".join([header, *rows]) + "\n")
    obs = load_observations(path, spec)
    assert isinstance(obs, Observations) and obs.path == str(path)
    assert obs.frames.dtype == np.int64 and obs.points.dtype == np.float64
    np.testing.assert_array_equal(obs.frames, frames)
    assert obs.points.shape == (frames.size, spec.links + 1, d)
    expected = np.where(present[..., None] & ~unobserved_cell, truth, np.nan)
    np.testing.assert_array_equal(obs.points, expected)  # NaN where equal-positioned NaN
    with pytest.raises(ValueError):
        obs.points[0, 0, 0] = 1.0


def test_csv_comments_blank_lines_and_gaps(tmp_path, spec2d):
    text = "# exported by a tracker\n\nframe,joint,u\n# frame 7 lost\n9,1,2.5\n\n3,0,1\n"
    obs = load_observations(write_csv(tmp_path, text), spec2d)
    np.testing.assert_array_equal(obs.frames, [3, 9])
    assert obs.points[0, 0, 0] == 1.0 and obs.points[1, 1, 0] == 2.5
    assert np.isnan(obs.points[0, 1:]).all() and np.isnan(obs.points[1, [0, 2, 3]]).all()


def test_csv_frame_numbers_far_apart_are_refused(tmp_path, spec2d):
    """A gap is predicted through frame by frame: a span far beyond the observed frames
    (10 T + 1000) is refused before any work; one just within it loads."""
    ok = load_observations(write_csv(tmp_path, "frame,joint,u\n0,1,2\n1019,1,3\n"), spec2d)
    np.testing.assert_array_equal(ok.frames, [0, 1019])  # span 1020 <= 10 * 2 + 1000
    path = write_csv(tmp_path, "frame,joint,u\n0,1,2\n1020,1,3\n")
    with pytest.raises(InputError) as info:
        load_observations(path, spec2d)
    message = str(info.value)
    assert message.startswith(f"{path}: the frame numbers span 1021 frames for 2 observed")
    assert "\n" not in message


def test_csv_unobserved_rows_still_list_their_frame(tmp_path, spec2d):
    obs = load_observations(write_csv(tmp_path, "frame,joint,u\n4,2,\n5,2,nan\n"), spec2d)
    np.testing.assert_array_equal(obs.frames, [4, 5])
    assert np.isnan(obs.points).all()


CSV_ERRORS_2D = [
    ("frame,joint,u\n1,5,3.0\n", 2, r"joint 5 out of range 0\.\.3$"),
    ("frame,joint,u\n1,-1,3.0\n", 2, r"joint -1 out of range 0\.\.3$"),
    ("frame,joint,u\n\n# c\n1,1,abc\n", 4, r"u is not a number: 'abc'$"),
    ("frame,joint,u\n1,1,inf\n", 2, r"u is not finite"),
    ("frame,joint,u\n3,2,1\n3,1,1\n\n3,2,4\n", 5, r"duplicate observation of joint 2 in frame 3"),
    ("frame,joint,u\n-1,1,3.0\n", 2, r"frame must be a non-negative integer, got '-1'"),
    ("frame,joint,u\n1.5,1,3.0\n", 2, r"frame must be a non-negative integer, got '1.5'"),
    ("frame,joint,u\nx,1,3.0\n", 2, r"frame must be a non-negative integer"),
    ("frame,joint,u\n1,one,3.0\n", 2, r"joint is not an integer: 'one'"),
    ("frame,joint,u\n1,1,3.0,4\n", 2, r"expected 3 fields \(frame,joint,u\), got 4"),
    ("frame,joint,u\n1,1\n", 2, r"expected 3 fields"),
    (
        "frame,joint,u,v\n1,1,3.0,4\n",
        1,
        r"unexpected column\(s\) 'v' \(expected header frame,joint,u\)",
    ),
    ("frame,joint,u,w,x\n", 1, r"unexpected column\(s\) 'w', 'x'"),
    ("frame,joint\n1,1\n", 1, r"missing column\(s\) u"),
    ("frame,joint,u,u\n", 1, r"duplicate column"),
    ('frame,joint,u\n1,1,"3\n', 2, r"invalid CSV"),
]


@pytest.mark.parametrize(("text", "line", "pattern"), CSV_ERRORS_2D)
def test_csv_errors_name_the_line(tmp_path, spec2d, text, line, pattern):
    path = write_csv(tmp_path, text)
    with pytest.raises(InputError) as info:
        load_observations(path, spec2d)
    message = str(info.value)
    assert message.startswith(f"{path}:{line}: "), message
    assert "\n" not in message
    assert re.search(pattern, message), message


@pytest.mark.parametrize(
    ("text", "pattern"),
    [
        ("frame,joint,u\n", r"no observation rows$"),
        ("frame,joint,u\n\n# only comments\n", r"no observation rows$"),
        ("", r"empty file"),
        ("# nothing\n\n", r"empty file"),
    ],
)
def test_csv_whole_file_errors(tmp_path, spec2d, text, pattern):
    path = write_csv(tmp_path, text)
    with pytest.raises(InputError, match=pattern) as info:
        load_observations(path, spec2d)
    assert str(info.value).startswith(f"{path}: ")


def test_csv_missing_file(tmp_path, spec2d):
    path = tmp_path / "missing.csv"
    with pytest.raises(InputError, match=re.escape(f"{path}: no such file")):
        load_observations(path, spec2d)


def test_csv_3d_needs_v(tmp_path, spec3d):
    path = write_csv(tmp_path, "frame,joint,u\n1,1,3\n")
    with pytest.raises(InputError, match=re.escape(f"{path}:1: missing column(s) v")):
        load_observations(path, spec3d)
    path = write_csv(tmp_path, "frame,joint,u,v\n0,0,1,abc\n")
    with pytest.raises(InputError, match=re.escape(f"{path}:2: v is not a number: 'abc'")):
        load_observations(path, spec3d)
    obs = load_observations(write_csv(tmp_path, "frame,joint,u,v\n0,2,1.5,\n"), spec3d)
    assert obs.points[0, 2, 0] == 1.5 and np.isnan(obs.points[0, 2, 1])


def test_csv_with_the_example_model(tmp_path):
    spec = load_model(write(tmp_path, EXAMPLE))
    c = parse_rules(spec.rules, spec.parameter_names())
    assert len(c) == 6
    obs = load_observations(write_csv(tmp_path, "frame,joint,u\n0,3,150.0\n1,3,151\n"), spec)
    assert obs.points.shape == (2, 4, 1)
