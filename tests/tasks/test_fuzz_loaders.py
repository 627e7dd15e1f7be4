"""Property-based fuzzing of the project's two file loaders.

* ``planboot.tasks.spec.load_task`` (task TOML files and the URDFs they name), and
* ``planboot.planning.demo_file.read_demo_file`` (CSV and NPZ demonstration files).

The property, for any input: the loader returns a valid result or raises a
:class:`planboot.errors.PlanbootError` whose message is one non-empty line; never another exception
(KeyError, TypeError, ValueError, OverflowError, RecursionError, pybullet.error ...). (A hang, as
the URDF joint cycle that once made ``chain_joints`` loop forever, stalls the test.) For fuzzed URDFs that ``load_task`` accepts, building the simulator (``PlanbootEnv``) must succeed
or raise a PlanbootError too; that runs in a worker process, so that a PyBullet crash (it segfaults
on some malformed trees) fails one test instead of killing the test session.

Every test is deterministic (``derandomize=True``); the example counts are the module constants
below (cited in docs/RELIABILITY.md). The inputs that once broke a loader are pinned as regression
cases at the end of each section.
"""

from __future__ import annotations

import copy
import csv
import io
import json
import math
import pickle
import re
import select
import subprocess
import sys
import tempfile
import textwrap
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from planboot.errors import PlanbootError, TaskError
from planboot.kinematics.urdf import parse_urdf
from planboot.planning.demo_file import DemoFileError, read_demo_file
from planboot.tasks.spec import TASK_DIR, TaskSpec, builtin_tasks, load_task, task_from_dict

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

# ------------------------------------------------------------------ example counts (docs/RELIABILITY.md)

TASK_EXAMPLES = 300  # mutated built-in task dicts, serialised back to TOML
TOML_TEXT_EXAMPLES = 200  # each of: garbage text, truncated built-in text, random bytes, TOML-ish tokens
URDF_EXAMPLES = 150  # each of: random URDF trees, mutated real assets, truncated assets, garbage XML
ENV_EXAMPLES = 25  # accepted, mildly mutated URDFs built into a PlanbootEnv (PyBullet, in a worker)
DEMO_EXAMPLES = 200  # each of: CSV tables, NPZ archives of random arrays, near-valid demos, raw bytes
# plus test_every_single_edit, exhaustive rather than sampled: every key of each built-in task deleted,
# every value replaced by each edge case of its kind (SINGLE_EDITS below counts them)

FUZZ = settings(
    derandomize=True,
    deadline=None,
    database=None,
    suppress_health_check=[
        HealthCheck.function_scoped_fixture,
        HealthCheck.too_slow,
        HealthCheck.filter_too_much,
        HealthCheck.data_too_large,
    ],
)


def fuzz(n: int):
    return settings(FUZZ, max_examples=n)


ASSETS = TASK_DIR / "assets"
TASKS = tuple(builtin_tasks())  # every shipped task file
JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar", "spherical")  # PyBullet's


def one_line(err: BaseException) -> str:
    """The error's message, checked: non-empty, one line (CLI prints it as one)."""
    msg = str(err)
    assert msg.strip(), f"{type(err).__name__} with an empty message"
    assert len(msg.splitlines()) == 1 and "\n" not in msg, f"{type(err).__name__} message is not one line: {msg!r}"
    return msg


# ------------------------------------------------------------------ a tiny TOML writer


_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+\Z")


def toml_str(s: str) -> str:
    out = []
    for ch in s:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def toml_key(k: str) -> str:
    return k if _BARE_KEY.match(k) else toml_str(k)


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return toml_str(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{toml_key(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"no TOML for {v!r}")


def toml_dumps(d: dict) -> str:
    """Top-level tables as ``[table]`` sections, everything deeper inline."""
    lines = [f"{toml_key(k)} = {toml_value(v)}" for k, v in d.items() if not isinstance(v, dict)]
    for k, v in d.items():
        if isinstance(v, dict):
            lines.append(f"[{toml_key(k)}]")
            lines += [f"{toml_key(k2)} = {toml_value(v2)}" for k2, v2 in v.items()]
    return "\n".join(lines) + "\n"


def _absolute_assets(d: dict) -> dict:
    """The task dict with its asset paths made absolute (the fuzzed copy lives in a temp dir)."""
    d = copy.deepcopy(d)

    def fix(table: dict, key: str):
        if key in table and (TASK_DIR / table[key]).is_file():
            table[key] = (TASK_DIR / table[key]).resolve().as_posix()

    fix(d["object"], "urdf")
    fix(d.get("robot", {}), "tool")  # a Meta-World task file has no [robot] table
    for f in d.get("fixtures", []):
        fix(f, "urdf")
    return d


BUILTIN = {name: _absolute_assets(tomllib.loads((TASK_DIR / f"{name}.toml").read_text())) for name in TASKS}


def _absolute_text(name: str) -> str:
    text = (TASK_DIR / f"{name}.toml").read_text()
    return re.sub(r'"(assets/[^"]+)"', lambda m: f'"{(TASK_DIR / m.group(1)).resolve().as_posix()}"', text)


BUILTIN_TEXT = {name: _absolute_text(name) for name in TASKS}


# ------------------------------------------------------------------ what a valid TaskSpec is


def _walk_values(obj, where=""):
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _walk_values(v, f"{where}.{k}" if where else k)
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            yield from _walk_values(v, f"{where}[{i}]")
    else:
        yield where, obj


def check_valid_spec(spec, round_trip: bool = True) -> None:
    assert isinstance(spec, TaskSpec)
    d = spec.to_dict()
    for where, v in _walk_values(d):
        if isinstance(v, float):
            assert math.isfinite(v), f"{where} = {v!r} in a loaded task"
    json.dumps(d, allow_nan=False)
    assert isinstance(spec.substeps, int) and spec.substeps >= 1
    assert math.isfinite(spec.control_dt) and spec.control_dt > 0
    assert isinstance(spec.n_steps, int) and spec.n_steps >= 1
    r = spec.robot
    # an arm's 6 or 7 joints; a hand-commanded robot's x, y, z and gripper
    assert len(r.home) == 4 if r.action == "hand_velocity" else 6 <= len(r.home) <= 7
    assert len(r.velocity_limits) == len(r.home) == len(r.acceleration_limits)
    assert min(r.velocity_limits) > 0 and min(r.acceleration_limits) > 0
    assert spec.object.kind in ("articulated", "free") and spec.object.start != spec.object.goal
    if spec.suite.name:  # a suite's task: its scene is the suite's model, no URDF
        assert spec.robot.urdf == spec.object.urdf == ""
    else:
        assert spec.robot_urdf().is_file() and spec.resolve(spec.object.urdf).is_file()
    if round_trip:  # the run directory's config.json round trip (task_from_dict) gives the same task
        assert task_from_dict(json.loads(json.dumps(d))) == spec


def load_or_error(path: Path, round_trip: bool = True):
    """load_task(path): a valid TaskSpec, or None after a one-line PlanbootError. Anything else fails."""
    try:
        spec = load_task(path)
    except PlanbootError as e:
        one_line(e)
        return None
    check_valid_spec(spec, round_trip)
    return spec


def write(dirname: str, name: str, data: str | bytes) -> Path:
    path = Path(dirname) / name
    if isinstance(data, bytes):
        path.write_bytes(data)
    else:
        path.write_text(data, encoding="utf-8")
    return path


@pytest.fixture(scope="module", autouse=True)
def _private_urdf_cache(tmp_path_factory):
    """Composed arm+tool URDFs of fuzzed tools go to a private cache, not $TMPDIR/planboot."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("PLANBOOT_CACHE", str(tmp_path_factory.mktemp("urdf_cache")))
        yield


def test_builtin_tasks_load_and_are_valid():
    for name in TASKS:
        check_valid_spec(load_task(name))
    with tempfile.TemporaryDirectory() as d:  # the fuzzers' starting points: the absolute-path copies
        for name in TASKS:
            assert load_or_error(write(d, f"{name}.toml", toml_dumps(BUILTIN[name]))) is not None
            assert load_or_error(write(d, f"{name}_text.toml", BUILTIN_TEXT[name])) is not None


# ------------------------------------------------------------------ task files: mutated dicts

FLOAT_EDGES = [math.nan, math.inf, -math.inf, 1e308, -1e308, -0.0, 0.0, 5e-324, 1e-300, 2.5, -1.0]
INT_EDGES = [10**400, -(10**400), 2**63, -(2**63) - 1, 2**64, 0, -1, 1]

keys = st.one_of(
    st.text(max_size=12),
    st.sampled_from(
        [
            "path",
            "name",
            "urdf",
            "joint",
            "goal",
            "start",
            "c",
            "hidden",
            "tool",
            "kind",
            "n",
            "seed",
            "robot",
            "object",
            "fixtures",
            "joint_erp",
            "a\nb",
            "",
            " ",
            "ünïcode",
        ]
    ),
)
scalars = st.one_of(
    st.text(max_size=20),
    st.integers(),
    st.sampled_from(INT_EDGES),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from(FLOAT_EDGES),
    st.booleans(),
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=4), st.dictionaries(keys, inner, max_size=3)),
    max_leaves=8,
)
# the edge cases on their own, so that a single replacement hits them often
# a fresh copy per draw: the lists and dicts among them are edited in place by later edits of the
# same case, and a shared one would carry those edits into the next case (hypothesis then finds its
# data generation inconsistent between a case and its replay)
edge_values = st.sampled_from(
    FLOAT_EDGES
    + INT_EDGES
    + ["", "x", "x" * 300, "a\x00b", "../" * 100, True, False, [], {}, [1, "a", 2.5, True], [[0.0]]]
).map(copy.deepcopy)


def _paths(node, prefix=()):
    """Every path (tuple of keys / indices) into the dict, the root () included."""
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, prefix + (i,))


def _at(d, path):
    for k in path:
        d = d[k]
    return d


@st.composite
def mutated_tasks(draw):
    """(name, dict): a built-in task with 1-3 random edits: delete, replace by any value, nudge a number,
    add an unknown (or misplaced) key, at any depth."""
    name = draw(st.sampled_from(TASKS))
    d = copy.deepcopy(BUILTIN[name])
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(list(_paths(d))))
        node = _at(d, path)
        ops = ["add"] if isinstance(node, (dict, list)) else []
        if path:
            ops += ["delete", "replace"]
            if isinstance(node, (int, float)) and not isinstance(node, bool):
                ops.append("nudge")
        op = draw(st.sampled_from(ops))
        if op == "delete":
            del _at(d, path[:-1])[path[-1]]
        elif op == "replace":
            _at(d, path[:-1])[path[-1]] = draw(st.one_of(edge_values, values))
        elif op == "nudge":
            _at(d, path[:-1])[path[-1]] = draw(
                st.one_of(
                    st.floats(-10, 10),
                    st.integers(-3, 3),
                    st.just(node * draw(st.sampled_from([-1, 0.5, 2, 10]))),
                    st.sampled_from(FLOAT_EDGES),
                )
            )
        elif isinstance(node, dict):
            node[draw(keys)] = draw(values)
        else:
            node.append(draw(values))
    return name, d


@fuzz(TASK_EXAMPLES)
@given(case=mutated_tasks())
def test_mutated_task_dicts(case):
    name, d = case
    with tempfile.TemporaryDirectory() as tmp:
        load_or_error(write(tmp, f"fuzz_{name}.toml", toml_dumps(d)))


# Every single edit, exhaustively: each key of each built-in task deleted, and each value (at any depth;
# of a list of numbers, the first) replaced by each edge case of its kind. Random mutation reaches a
# given (key, value) pair rarely.
def edge_sweep(v) -> list:
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return [10**400, 1e308, -1e308, 5e-324, -0.0, math.nan, True, "1"]
    if isinstance(v, str):
        return ["", "x" * 300, "a\x00b", "a\nb", 1, []]
    if isinstance(v, list):
        return [[], [1, "a", 2.5], [[0.0]], {}, 0.0]
    return [{}, [], 1]


def _single_edit_paths(base: dict) -> list:
    # a list's elements past the first are alike (home[3] is checked as home[0] is)
    return [p for p in _paths(base) if p and not (isinstance(p[-1], int) and p[-1] > 0)]


SINGLE_EDITS = {
    name: sum(1 + len(edge_sweep(_at(BUILTIN[name], p))) for p in _single_edit_paths(BUILTIN[name])) for name in TASKS
}


@pytest.mark.parametrize("name", TASKS)
def test_every_single_edit(name):
    base = BUILTIN[name]
    with tempfile.TemporaryDirectory() as tmp:
        for i, path in enumerate(_single_edit_paths(base)):
            d = copy.deepcopy(base)
            del _at(d, path[:-1])[path[-1]]
            load_or_error(write(tmp, f"del{i}.toml", toml_dumps(d)), round_trip=False)
            for j, v in enumerate(edge_sweep(_at(base, path))):
                d = copy.deepcopy(base)
                _at(d, path[:-1])[path[-1]] = v
                load_or_error(write(tmp, f"set{i}_{j}.toml", toml_dumps(d)), round_trip=False)


@fuzz(50)
@given(d=st.dictionaries(keys, values, max_size=4))
def test_toml_writer_round_trips(d):
    """The test's TOML writer is exact (else the mutation fuzzer would test the writer)."""
    back = tomllib.loads(toml_dumps(d))
    assert json.dumps(back, sort_keys=True, default=str) == json.dumps(d, sort_keys=True, default=str)


# ------------------------------------------------------------------ task files: raw text and bytes

TOML_TOKENS = [
    "[robot]",
    "[object]",
    "[sim]",
    "[[fixtures]]",
    "[[fixtures]]\nurdf = ",
    "[a.b]",
    "[",
    "]",
    "{",
    "}",
    "=",
    " = ",
    '"',
    "'",
    "'''",
    '"""',
    ",",
    ".",
    "\n",
    "\n",
    "#",
    "x",
    "name",
    "horizon",
    "urdf",
    "1",
    "-1",
    "1e400",
    "inf",
    "nan",
    "-0.0",
    "0x1f",
    "1979-05-27",
    "true",
    "\\",
    "\\u0000",
    "[[",
    "]]",
    "a.b.c",
    "[1, [2, [3]]]",
    "{a = {b = 1}}",
    "\u00e9",
    "\x00",
    "\r",
    "\t",
]


@fuzz(TOML_TEXT_EXAMPLES)
@given(text=st.text())
@example(text="a = " + "[" * 3000 + "]" * 3000)  # was RecursionError (tomllib recurses per level)
@example(text="a = {b = " * 1500 + "1" + "}" * 1500)
@example(text="horizon = " + "9" * 5000)  # was ValueError: int() refuses more than 4300 digits
@example(text='"colour\\nof the robot" = 1')  # was a two-line "unknown key" message
def test_garbage_text(text):
    with tempfile.TemporaryDirectory() as tmp:
        load_or_error(write(tmp, "garbage.toml", text))


@fuzz(TOML_TEXT_EXAMPLES)
@given(tokens=st.lists(st.sampled_from(TOML_TOKENS), max_size=40))
def test_tomlish_token_soup(tokens):
    with tempfile.TemporaryDirectory() as tmp:
        load_or_error(write(tmp, "soup.toml", "".join(tokens)))


@fuzz(TOML_TEXT_EXAMPLES)
@given(name=st.sampled_from(TASKS), cut=st.floats(0, 1), tail=st.sampled_from(["", "\n", "=", "[", '"', "]]"]))
def test_truncated_builtin_text(name, cut, tail):
    text = BUILTIN_TEXT[name]
    with tempfile.TemporaryDirectory() as tmp:
        load_or_error(write(tmp, "cut.toml", text[: int(cut * len(text))] + tail))


@fuzz(TOML_TEXT_EXAMPLES)
@given(
    data=st.one_of(
        st.binary(max_size=200),
        st.tuples(st.sampled_from(TASKS), st.floats(0, 1), st.binary(min_size=1, max_size=8)).map(
            lambda t: (lambda b: b[: int(t[1] * len(b))] + t[2] + b[int(t[1] * len(b)) :])(BUILTIN_TEXT[t[0]].encode())
        ),
    )
)
@example(data=b'description = "caf\xe9"\n')
@example(data=b"\xef\xbb\xbfname = 'bom'\n")
@example(data=b"\xff\xfen\x00a\x00m\x00e\x00")
def test_random_bytes(data):
    with tempfile.TemporaryDirectory() as tmp:
        load_or_error(write(tmp, "bytes.toml", data))


# ------------------------------------------------------------------ task files: plain regressions


def _edit(text: str, old: str, new: str) -> str:
    assert text.count(old) == 1, f"{old!r} occurs {text.count(old)} times"
    return text.replace(old, new)


def task_error(name: str, *edits: tuple[str, str], tmp: Path) -> str:
    text = BUILTIN_TEXT[name]
    for old, new in edits:
        text = _edit(text, old, new)
    path = write(str(tmp), f"{name}_edited.toml", text)
    with pytest.raises(TaskError) as err:
        load_task(path)
    return one_line(err.value)


# name -> (task, edits, words the message must contain). Each once raised something else (noted).
TASK_REGRESSIONS = {
    # OverflowError: math.isfinite(10**400)
    "huge_int_for_float": ("drawer", [("horizon = 5.0", "horizon = " + "1" + "0" * 400)], ["horizon", "finite"]),
    "huge_int_in_list": (
        "drawer",
        [("tool_offset = [0.0, 0.0, 0.045]", "tool_offset = [0.0, 0.0, -1" + "0" * 400 + "]")],
        ["robot.tool_offset[2]", "finite"],
    ),
    # OverflowError: round(inf) of physics_hz / control_hz
    "rate_ratio_overflows": (
        "drawer",
        [("physics_hz = 240.0", "physics_hz = 1e308"), ("control_hz = 60.0", "control_hz = 1e-10")],
        ["sim.control_hz", "whole number"],
    ),
    # loaded, then OverflowError in TaskSpec.n_steps (PlanbootEnv's constructor)
    "horizon_overflows_steps": ("drawer", [("horizon = 5.0", "horizon = 1e308")], ["horizon", "control step"]),
    "horizon_below_one_step": ("drawer", [("horizon = 5.0", "horizon = 1e-9")], ["horizon", "at least one"]),
    # OSError [Errno 36] File name too long, from Path.is_file / Path.exists
    "urdf_name_too_long": (
        "drawer",
        [('urdf = "kuka_iiwa/model.urdf"', 'urdf = "' + "x" * 300 + '.urdf"')],
        ["robot.urdf", "not found"],
    ),
    "tool_name_too_long": (
        "tball",
        [(f'tool = "{(ASSETS / "paddle.urdf").as_posix()}"', 'tool = "' + "y" * 5000 + '"')],
        ["robot.tool", "not found"],
    ),
    # ValueError: embedded null byte, from Path.resolve
    "urdf_with_nul": (
        "microwave",
        [('urdf = "kuka_iiwa/model.urdf"', 'urdf = "kuka\\u0000.urdf"')],
        ["robot.urdf", "not found"],
    ),
    # a quoted key holding a newline made the unknown-key message two lines
    "newline_in_unknown_key": ("drawer", [("[sim]\n", '[sim]\n"physics\\nhz" = 240.0\n')], ["sim.", "unknown key"]),
}


@pytest.mark.parametrize("case", sorted(TASK_REGRESSIONS))
def test_task_regressions(case, tmp_path):
    name, edits, words = TASK_REGRESSIONS[case]
    msg = task_error(name, *edits, tmp=tmp_path)
    for w in words:
        assert w in msg, msg


# ------------------------------------------------------------------ object start, goal and joint


def _obj_line(name: str, key: str) -> str:
    m = re.search(rf"^{key} = .*$", BUILTIN_TEXT[name].split("[object]")[1], re.M)
    return m.group(0)


OBJECT_CASES = [
    # (task, key, new value, words the message must contain)
    ("drawer", "goal", "0.31", ["object.goal", "0.31", "joint limits"]),
    ("drawer", "start", "-0.01", ["object.start", "-0.01", "joint limits"]),
    ("microwave", "start", "1.6", ["object.start", "1.6", "joint limits"]),
    ("microwave", "goal", "-3.2", ["object.goal", "-3.2", "joint limits"]),
    ("drawer", "goal", "nan", ["object.goal", "nan", "finite"]),
    ("drawer", "start", "inf", ["object.start", "inf", "finite"]),
    ("microwave", "goal", "-inf", ["object.goal", "-inf", "finite"]),
    ("tball", "goal", "nan", ["object.goal", "finite"]),
    ("tball", "start", "inf", ["object.start", "finite"]),
    ("tball", "goal", "-1.0", ["object.goal", "object.start"]),  # a free object: goal must exceed start
    ("drawer", "joint", '"handle_mount"', ["object.joint", "handle_mount", "fixed"]),
    ("drawer", "joint", '"grasp_mount"', ["object.joint", "grasp_mount", "fixed"]),
    ("microwave", "joint", '"handle_mount"', ["object.joint", "handle_mount", "fixed"]),
    ("drawer", "joint", '"no_such_joint"', ["object.joint", "no_such_joint", "drawer_slide"]),
    ("microwave", "joint", '"Door_Hinge"', ["object.joint", "Door_Hinge", "door_hinge"]),
    ("drawer", "joint", '""', ["object.joint", "''"]),
    ("drawer", "joint", "3", ["object.joint", "string"]),
]


@pytest.mark.parametrize("name, key, value, words", OBJECT_CASES, ids=[f"{c[0]}-{c[1]}-{c[2]}" for c in OBJECT_CASES])
def test_object_start_goal_and_joint(tmp_path, name, key, value, words):
    line = _obj_line(name, key)
    msg = task_error(name, (line, f"{key} = {value}"), tmp=tmp_path)
    for w in words:
        assert w in msg, msg


# ------------------------------------------------------------------ a PlanbootEnv in a worker process

_WORKER = textwrap.dedent("""
    import json, os, sys
    out = os.fdopen(os.dup(1), "w")
    null = os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, 1)  # PyBullet's C++ prints on the process's stdout and stderr
    os.dup2(null, 2)
    from planboot.errors import PlanbootError
    from planboot.suites import make_env  # PlanbootEnv on the task's suite's engine
    from planboot.tasks.spec import load_task
    out.write("ready\\n"); out.flush()
    for line in sys.stdin:
        try:
            env = make_env(load_task(line.rstrip("\\n")))
            env.close()
            r = {"ok": True}
        except PlanbootError as e:
            r = {"ok": True, "error": type(e).__name__, "message": str(e)}
        except BaseException as e:
            r = {"ok": False, "error": type(e).__name__, "message": str(e)}
        out.write(json.dumps(r) + "\\n"); out.flush()
""")


class EnvWorker:
    """A process that builds a PlanbootEnv for each task path it is sent (a PyBullet crash kills it,
    not the test session)."""

    TIMEOUT = 120.0

    def __init__(self):
        self.proc = None

    def _start(self):
        self.proc = subprocess.Popen(
            [sys.executable, "-c", _WORKER],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
            bufsize=1,
        )
        assert self._readline() == "ready\n"

    def _readline(self) -> str:
        ready, _, _ = select.select([self.proc.stdout], [], [], self.TIMEOUT)
        if not ready:
            self.close()
            raise AssertionError(f"PlanbootEnv worker gave no answer in {self.TIMEOUT} s")
        line = self.proc.stdout.readline()
        if not line:
            rc = self.proc.wait()
            self.proc = None
            raise AssertionError(f"the PlanbootEnv worker died (exit status {rc}: a PyBullet crash)")
        return line

    def build(self, task_path: Path) -> dict:
        if self.proc is None or self.proc.poll() is not None:
            self._start()
        self.proc.stdin.write(f"{task_path}\n")
        self.proc.stdin.flush()
        return json.loads(self._readline())

    def close(self):
        if self.proc is not None:
            self.proc.kill()
            self.proc.wait()
            self.proc = None


@pytest.fixture(scope="module")
def env_worker():
    worker = EnvWorker()
    yield worker
    worker.close()


def check_env(worker: EnvWorker, task_path: Path) -> dict:
    r = worker.build(task_path)
    assert r["ok"], f"PlanbootEnv raised {r['error']}: {r['message']}"
    if "error" in r:
        assert r["message"].strip() and len(r["message"].splitlines()) == 1, r
    return r


# ------------------------------------------------------------------ URDF fuzzing

NAME_POOL = [
    "base",
    "cabinet",
    "drawer",
    "handle",
    "handle_grasp",
    "door",
    "ball",
    "paddle_handle",
    "paddle_blade",
    "paddle_face",
    "drawer_slide",
    "door_hinge",
    "handle_mount",
    "a",
    "b",
    "",
    " ",
    "a b",
    "x\ny",
    "\u00e4",
    "lbr_iiwa_link_7",
]
NUMBER_TEXT = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(["nan", "inf", "-inf", "1e400", "abc", "", "1 2", "0x10", "-0", "1,5", " 0.3 ", "1_0"]),
    st.integers(-5, 5).map(str),
)
TRIPLE_TEXT = st.one_of(
    st.lists(NUMBER_TEXT, min_size=0, max_size=4).map(" ".join),
    st.sampled_from(["0 0 1", "1 0 0", "0 0 0", "nan 0 1", "1e300 1e300 0"]),
)
names = st.one_of(st.sampled_from(NAME_POOL), st.text(max_size=6))


def _xml(root: ET.Element) -> str:
    return '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode")


@st.composite
def urdf_trees(draw):
    """A URDF built from scratch: random link and joint sets, joint types, references, limits, axes."""
    root = ET.Element(draw(st.sampled_from(["robot"] * 9 + ["sdf"])))
    if draw(st.integers(0, 9)):
        root.set("name", draw(names))
    links = draw(st.lists(names, max_size=5))
    for l in links:
        el = ET.SubElement(root, "link")
        if draw(st.integers(0, 9)):
            el.set("name", l)
        if draw(st.integers(0, 3)) == 0:
            geom = ET.SubElement(ET.SubElement(el, "collision"), "geometry")
            ET.SubElement(geom, "sphere", radius=draw(NUMBER_TEXT))
    refs = st.sampled_from(links + ["ghost"]) if links else st.just("ghost")
    for _ in range(draw(st.integers(0, 5))):
        j = ET.SubElement(root, "joint")
        if draw(st.integers(0, 9)):
            j.set("name", draw(names))
        if draw(st.integers(0, 9)):
            j.set("type", draw(st.sampled_from(list(JOINT_TYPES) + ["foo", "", "Revolute"])))
        for tag in ("parent", "child"):
            if draw(st.integers(0, 9)):
                el = ET.SubElement(j, tag)
                if draw(st.integers(0, 9)):
                    el.set("link", draw(refs))
        if draw(st.booleans()):
            ET.SubElement(j, "axis", xyz=draw(TRIPLE_TEXT))
        if draw(st.booleans()):
            ET.SubElement(j, "origin", xyz=draw(TRIPLE_TEXT), rpy=draw(TRIPLE_TEXT))
        if draw(st.integers(0, 3)):
            lim = ET.SubElement(j, "limit")
            for attr in ("lower", "upper", "velocity", "effort"):
                if draw(st.booleans()):
                    lim.set(attr, draw(NUMBER_TEXT))
        if draw(st.booleans()):
            ET.SubElement(j, "dynamics", damping=draw(NUMBER_TEXT), friction=draw(NUMBER_TEXT))
    return _xml(root)


KINEMATIC_TAGS = {
    "link",
    "joint",
    "parent",
    "child",
    "limit",
    "axis",
    "origin",
    "dynamics",
    "inertial",
    "visual",
    "collision",
    "material",
}
KINEMATIC_ATTRS = {
    "link": ["name"],
    "joint": ["name", "type"],
    "parent": ["link"],
    "child": ["link"],
    "limit": ["lower", "upper", "velocity"],
    "axis": ["xyz"],
    "origin": ["xyz", "rpy"],
    "dynamics": ["damping", "friction"],
    "sphere": ["radius"],
}


def _parents(root: ET.Element) -> dict:
    return {c: p for p in root.iter() for c in p}


@st.composite
def mutated_assets(draw, asset: str):
    """A real asset URDF with 1-3 structural edits: delete an element, set a kinematic attribute to
    anything, duplicate a link or joint, swap a joint's parent and child, add a joint between any two
    names, rename the root element."""
    root = ET.parse(ASSETS / asset).getroot()
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(["delete", "attr", "attr", "duplicate", "swap", "add_joint", "root"]))
        parents = _parents(root)
        elements = [e for e in root.iter() if e is not root]
        if op == "delete":
            cands = [e for e in elements if e.tag in KINEMATIC_TAGS]
            if cands:
                e = draw(st.sampled_from(cands))
                parents[e].remove(e)
        elif op == "attr":
            cands = [e for e in elements if e.tag in KINEMATIC_ATTRS]
            if cands:
                e = draw(st.sampled_from(cands))
                attr = draw(st.sampled_from(KINEMATIC_ATTRS[e.tag]))
                value = draw(st.one_of(NUMBER_TEXT, TRIPLE_TEXT, names, st.sampled_from(JOINT_TYPES)))
                e.set(attr, value)
        elif op == "duplicate":
            cands = [e for e in root if e.tag in ("link", "joint")]
            if cands:
                root.append(copy.deepcopy(draw(st.sampled_from(cands))))
        elif op == "swap":
            cands = [e for e in root.findall("joint") if e.find("parent") is not None and e.find("child") is not None]
            if cands:
                j = draw(st.sampled_from(cands))
                p, c = j.find("parent"), j.find("child")
                a, b = p.get("link"), c.get("link")
                p.set("link", b or ""), c.set("link", a or "")
        elif op == "add_joint":
            link_names = [l.get("name") or "" for l in root.findall("link")] + ["ghost"]
            j = ET.SubElement(root, "joint", name=draw(names), type=draw(st.sampled_from(JOINT_TYPES)))
            ET.SubElement(j, "parent", link=draw(st.sampled_from(link_names)))
            ET.SubElement(j, "child", link=draw(st.sampled_from(link_names)))
            if draw(st.booleans()):
                ET.SubElement(j, "limit", lower=draw(NUMBER_TEXT), upper=draw(NUMBER_TEXT))
        else:
            root.tag = draw(st.sampled_from(["Robot", "sdf", "robot"]))
            if draw(st.booleans()):
                root.attrib.pop("name", None)
    return _xml(root)


# Where a fuzzed URDF goes: (task, the task-file line naming the asset, the asset file)
URDF_SLOTS = {
    "drawer.object": ("drawer", "drawer.urdf"),
    "microwave.object": ("microwave", "microwave.urdf"),
    "tball.object": ("tball", "ball.urdf"),
    "tball.tool": ("tball", "paddle.urdf"),
    "tball.fixture": ("tball", "tee.urdf"),
}


def _task_with_urdf(slot: str, urdf_path: Path) -> str:
    name, asset = URDF_SLOTS[slot]
    return _edit(BUILTIN_TEXT[name], f'"{(ASSETS / asset).as_posix()}"', f'"{urdf_path.as_posix()}"')


def check_urdf_slot(slot: str, urdf: str | bytes | None, worker=None):
    """Write ``urdf`` (None: no file at all) into the slot's task; load_task loads it or says why in one
    line. With ``worker``, a task it loads must also build a PlanbootEnv (or raise a PlanbootError)."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "fuzzed.urdf"
        if urdf is not None:
            write(tmp, "fuzzed.urdf", urdf)
        task_path = write(tmp, "task.toml", _task_with_urdf(slot, path))
        spec = load_or_error(task_path)
        if spec is not None and worker is not None:
            check_env(worker, task_path)
        return spec


slots = st.sampled_from(sorted(URDF_SLOTS))


@fuzz(URDF_EXAMPLES)
@given(slot=slots, urdf=urdf_trees())
def test_random_urdf_trees(env_worker, slot, urdf):
    check_urdf_slot(slot, urdf, env_worker)


@fuzz(URDF_EXAMPLES)
@given(data=st.data(), slot=slots)
def test_mutated_asset_urdfs(env_worker, data, slot):
    """About a quarter of these load; each of those is built into a PlanbootEnv too."""
    check_urdf_slot(slot, data.draw(mutated_assets(URDF_SLOTS[slot][1])), env_worker)


@fuzz(URDF_EXAMPLES)
@given(slot=slots, cut=st.floats(0, 1), tail=st.sampled_from(["", "\n", "</robot>", "<", "&", "/>"]))
def test_truncated_asset_urdfs(slot, cut, tail):
    text = (ASSETS / URDF_SLOTS[slot][1]).read_text()
    check_urdf_slot(slot, text[: int(cut * len(text))] + tail)


@fuzz(URDF_EXAMPLES)
@given(
    slot=slots,
    urdf=st.one_of(
        st.text(max_size=200),
        st.binary(max_size=200),
        st.none(),
        st.lists(
            st.sampled_from(
                [
                    "<robot",
                    ">",
                    "</robot>",
                    "<link",
                    ' name="a"',
                    "/>",
                    "<joint",
                    ' type="fixed"',
                    "<parent",
                    ' link="a"',
                    "<!--",
                    "-->",
                    "<?xml",
                    "?>",
                    "&amp;",
                    "&x;",
                    "\x00",
                ]
            ),
            max_size=30,
        ).map("".join),
    ),
)
@example(slot="drawer.object", urdf=None)  # no such file
@example(slot="drawer.object", urdf='<?xml version="1.0" encoding="foo"?><robot name="r"/>')  # was LookupError
@example(slot="tball.tool", urdf='<?xml version="1.0" encoding="shift_jis"?><robot name="r"/>')  # was ValueError
@example(slot="tball.object", urdf="<robot name='r'><link name='a'/></robot>" + " " * 10)
def test_garbage_urdfs(slot, urdf):
    check_urdf_slot(slot, urdf)


def _drawer(*edits: tuple[str, str]) -> str:
    text = (ASSETS / "drawer.urdf").read_text()
    for old, new in edits:
        text = _edit(text, old, new)
    return text


_DRAWER_TEXT = (ASSETS / "drawer.urdf").read_text()
_SLIDE_XML = re.search(r'<joint name="drawer_slide".*?</joint>', _DRAWER_TEXT, re.S).group(0)
GRASP_MOUNT = '<joint name="grasp_mount" type="fixed">'
URDF_REGRESSIONS = {
    # ValueError: float('soft') of <dynamics damping>
    "damping_not_a_number": ("drawer.object", _drawer(('damping="4.0"', 'damping="soft"')), ["damping", "'soft'"]),
    "friction_nan": ("drawer.object", _drawer(('friction="2.0"', 'friction="nan"')), ["friction", "finite"]),
    # loaded (the NaN friction too), then PyBullet segfaulted on these in PlanbootEnv (two roots, two
    # parents, a repeated joint name, an empty joint name) or raised pybullet.error "Cannot load URDF
    # file." (a repeated link name, an unknown joint type, no robot name)
    "two_roots": ("drawer.object", _drawer(("</robot>", '<link name="stray"/></robot>')), ["2 root links", "stray"]),
    "two_parents": (
        "drawer.object",
        _drawer(
            (
                "</robot>",
                '<joint name="extra" type="fixed"><parent link="cabinet"/><child link="handle"/></joint></robot>',
            )
        ),
        ["'handle'", "'handle_mount'", "'extra'", "tree"],
    ),
    "repeated_joint_name": (
        "drawer.object",
        _drawer(("</robot>", _SLIDE_XML + "\n</robot>")),
        ["'drawer_slide'", "twice"],
    ),
    "empty_joint_name": (
        "drawer.object",
        _drawer((GRASP_MOUNT, '<joint name="" type="fixed">')),
        ["joint ''", "non-empty"],
    ),
    "repeated_link_name": (
        "drawer.object",
        _drawer(("</robot>", '<link name="drawer"/></robot>')),
        ["'drawer'", "twice"],
    ),
    # refused before, but by a later check (object.grasp_link); PyBullet fails on an empty link name
    "empty_link_name": (
        "drawer.object",
        _drawer(('<link name="handle_grasp">', '<link name="">'), ('<child link="handle_grasp"/>', '<child link=""/>')),
        ["link name ''"],
    ),
    "unknown_joint_type": (
        "drawer.object",
        _drawer((GRASP_MOUNT, '<joint name="grasp_mount" type="welded">')),
        ["'welded'", "fixed"],
    ),
    "robot_without_name": ("drawer.object", _drawer(('<robot name="drawer_cabinet">', "<robot>")), ["<robot>", "name"]),
    # refused before in a two-line message (the link names are listed in it)
    "newline_in_link_name": (
        "drawer.object",
        _drawer(
            ('<link name="handle_grasp">', '<link name="handle&#10;grasp">'),
            ('<child link="handle_grasp"/>', '<child link="handle&#10;grasp"/>'),
        ),
        ["printable"],
    ),
    # a cycle: hung in chain_joints (articulated object) ...
    "cycle": (
        "drawer.object",
        _drawer(
            (
                "</robot>",
                '<joint name="back" type="fixed"><parent link="handle_grasp"/><child link="cabinet"/></joint></robot>',
            )
        ),
        ["cycle", "tree"],
    ),
    # ... or raised IndexError in Urdf.root (a free object, a tool)
    "cycle_in_ball": (
        "tball.object",
        '<robot name="b"><link name="a"/><link name="b"/>'
        '<joint name="j" type="fixed"><parent link="a"/><child link="b"/></joint>'
        '<joint name="k" type="fixed"><parent link="b"/><child link="a"/></joint></robot>',
        ["no root link", "cycle"],
    ),
    "cycle_in_tool": (
        "tball.tool",
        (ASSETS / "paddle.urdf")
        .read_text()
        .replace(
            "</robot>",
            '<joint name="loop" type="fixed"><parent link="paddle_face"/><child link="paddle_handle"/></joint></robot>',
        ),
        ["robot.tool", "tree"],
    ),
    # LookupError "unknown encoding" and ValueError "multi-byte encodings are not supported", from expat
    "encoding_unknown": ("drawer.object", '<?xml version="1.0" encoding="foo"?><robot name="r"/>', ["malformed XML"]),
    "encoding_multibyte": (
        "tball.fixture",
        '<?xml version="1.0" encoding="shift_jis"?><robot name="r"/>',
        ["malformed XML"],
    ),
    # refused before too (the brief's cases: bad limits, unknown links)
    "lower_above_upper": (
        "drawer.object",
        _drawer(('lower="0.0" upper="0.30"', 'lower="0.5" upper="0.30"')),
        ["lower limit 0.5 > upper limit 0.3"],
    ),
    "nan_limit": (
        "microwave.object",
        (ASSETS / "microwave.urdf").read_text().replace('upper="1.5708"', 'upper="nan"'),
        ["upper", "finite"],
    ),
    "joint_to_unknown_link": (
        "drawer.object",
        _drawer(('<child link="drawer"/>', '<child link="drawerr"/>')),
        ["'drawerr'", "not defined"],
    ),
}


@pytest.mark.parametrize("case", sorted(URDF_REGRESSIONS))
def test_urdf_regressions(case, tmp_path):
    slot, urdf, words = URDF_REGRESSIONS[case]
    write(str(tmp_path), "fuzzed.urdf", urdf)
    with pytest.raises(TaskError) as err:
        load_task(write(str(tmp_path), "task.toml", _task_with_urdf(slot, tmp_path / "fuzzed.urdf")))
    msg = one_line(err.value)
    for w in words:
        assert w in msg, msg


# ------------------------------------------------------------------ accepted URDFs into the simulator

FINITE = st.floats(-3, 3, allow_nan=False).map(repr)
DIRECTION = (
    st.lists(st.floats(-1, 1), min_size=3, max_size=3)
    .filter(lambda v: sum(x * x for x in v) > 1e-6)
    .map(lambda v: " ".join(map(repr, v)))
)


@st.composite
def mildly_mutated_assets(draw, asset: str):
    """Edits that keep a URDF plausible, so that load_task accepts it often: joint limits, axes,
    origins, damping, a movable/fixed type swap, an extra fixed link, a dropped visual or inertial."""
    root = ET.parse(ASSETS / asset).getroot()
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(["limits", "axis", "origin", "dynamics", "type", "extra_link", "drop", "radius"]))
        joints, links = root.findall("joint"), root.findall("link")
        if op == "limits" and root.findall("joint/limit"):
            lim = draw(st.sampled_from(root.findall("joint/limit")))
            lo, hi = sorted(draw(st.lists(st.floats(-4, 4), min_size=2, max_size=2)))
            lim.set("lower", repr(lo)), lim.set("upper", repr(hi))
        elif op == "axis" and root.findall("joint/axis"):
            draw(st.sampled_from(root.findall("joint/axis"))).set("xyz", draw(DIRECTION))
        elif op == "origin" and root.findall("joint/origin"):
            o = draw(st.sampled_from(root.findall("joint/origin")))
            o.set("xyz", " ".join(draw(st.lists(FINITE, min_size=3, max_size=3))))
            o.set("rpy", " ".join(draw(st.lists(FINITE, min_size=3, max_size=3))))
        elif op == "dynamics" and joints:
            j = draw(st.sampled_from(joints))
            dyn = j.find("dynamics")
            if dyn is None:
                dyn = ET.SubElement(j, "dynamics")
            dyn.set("damping", repr(draw(st.floats(0, 100)))), dyn.set("friction", repr(draw(st.floats(0, 10))))
        elif op == "type" and joints:
            j = draw(st.sampled_from(joints))
            j.set("type", draw(st.sampled_from(["revolute", "prismatic", "continuous", "fixed"])))
            if j.find("limit") is None:
                ET.SubElement(j, "limit", lower="-1", upper="1", effort="10", velocity="1")
            if j.find("axis") is None:
                ET.SubElement(j, "axis", xyz="0 0 1")
        elif op == "extra_link" and links:
            parent = draw(st.sampled_from(links)).get("name")
            k = len(links)
            ET.SubElement(root, "link", name=f"extra_{k}")
            j = ET.SubElement(root, "joint", name=f"extra_joint_{k}", type="fixed")
            ET.SubElement(j, "parent", link=parent), ET.SubElement(j, "child", link=f"extra_{k}")
            ET.SubElement(j, "origin", xyz=" ".join(draw(st.lists(FINITE, min_size=3, max_size=3))))
        elif op == "drop":
            parents = _parents(root)
            cands = [e for e in root.iter() if e.tag in ("visual", "inertial", "material", "contact")]
            if cands:
                e = draw(st.sampled_from(cands))
                parents[e].remove(e)
        elif op == "radius" and root.findall("link/collision/geometry/sphere"):
            draw(st.sampled_from(root.findall("link/collision/geometry/sphere"))).set(
                "radius", repr(draw(st.floats(0.01, 0.2)))
            )
    return _xml(root)


@fuzz(ENV_EXAMPLES)
@given(data=st.data(), slot=slots)
def test_accepted_fuzzed_urdfs_build_a_simulator(env_worker, data, slot):
    """Most of these load (about 9 in 10), and each that does is built into a PlanbootEnv."""
    check_urdf_slot(slot, data.draw(mildly_mutated_assets(URDF_SLOTS[slot][1])), env_worker)


def test_env_worker_builds_the_builtin_tasks(env_worker):
    """The worker itself works (else the fuzz test above would pass vacuously)."""
    for name in TASKS:
        assert check_env(env_worker, TASK_DIR / f"{name}.toml") == {"ok": True}


# Geometry and inertia: PyBullet refuses these ("Cannot load URDF file", after printing its own
# errors), so kinematics.urdf checks them at load time and names the link and the element.
GEOMETRY_ERRORS = {
    "empty_geometry": (
        ('<geometry><box size="0.02 0.42 0.17"/></geometry>', "<geometry></geometry>"),
        "expected exactly one of box",
    ),
    "cylinder_without_length": (
        ('<geometry><box size="0.02 0.42 0.17"/></geometry>', '<geometry><cylinder radius="0.1"/></geometry>'),
        "cylinder length: missing",
    ),
    "missing_mesh": (
        (
            '<geometry><box size="0.02 0.42 0.17"/></geometry>',
            '<geometry><mesh filename="no_such_mesh.obj"/></geometry>',
        ),
        "file 'no_such_mesh.obj' not found",
    ),
    "inertial_without_inertia": (
        ('<inertia ixx="0.0342" ixy="0" ixz="0" iyy="0.0264" iyz="0" izz="0.0510"/>', ""),
        "no <inertia>",
    ),
    "negative_box": (('<box size="0.02 0.42 0.17"/>', '<box size="0.02 -0.42 0.17"/>'), "expected numbers >= 0"),
}


@pytest.mark.parametrize("case", sorted(GEOMETRY_ERRORS))
def test_geometry_errors_are_named_at_load_time(case, tmp_path):
    (old, new), words = GEOMETRY_ERRORS[case]
    text = (ASSETS / "drawer.urdf").read_text()
    assert old in text
    urdf = tmp_path / "bad.urdf"
    urdf.write_text(text.replace(old, new, 1))
    task = write(str(tmp_path), "task.toml", _task_with_urdf("drawer.object", urdf))
    with pytest.raises(PlanbootError) as err:
        load_task(task)
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith("object.urdf: ") and words in msg, msg


# ------------------------------------------------------------------ demo files

DEMO_TASK = load_task("drawer")
_ARM = parse_urdf(DEMO_TASK.robot_urdf())
ARM_JOINTS = _ARM.chain_joints(DEMO_TASK.robot.ee_link)
N = len(ARM_JOINTS)
LOWER = np.array([_ARM.joints[j].lower for j in ARM_JOINTS])
UPPER = np.array([_ARM.joints[j].upper for j in ARM_JOINTS])


def check_demos(demos) -> None:
    assert isinstance(demos, list) and demos
    for d in demos:
        m = len(d.t)
        assert m >= 2 and d.t.shape == (m,) and d.q.shape == (m, N) and d.qd.shape == (m, N)
        assert d.object_q.shape == (m,)
        for k in ("t", "q", "qd", "object_q"):
            assert np.all(np.isfinite(getattr(d, k))), f"non-finite {k} in a loaded demo"
        assert d.t[0] == 0.0 and np.all(np.diff(d.t) > 0), "time not strictly increasing from 0"
        assert np.all(d.q >= LOWER - 1e-6) and np.all(d.q <= UPPER + 1e-6), "q outside the joint limits"


def read_or_error(path: Path):
    try:
        demos = read_demo_file(path, DEMO_TASK)
    except PlanbootError as e:
        assert isinstance(e, DemoFileError), f"{type(e).__name__} rather than DemoFileError: {e}"
        one_line(e)
        return None
    check_demos(demos)
    return demos


COLUMN_POOL = (
    ["t", "demo", "q_object", "time", "q", "qd", "q-1", "q²", "q٣", "q07", "qd²", "qd00", " t", "t ", "", "Q0", "t,q0"]
    + [f"q{i}" for i in range(9)]
    + [f"qd{i}" for i in range(9)]
)
CELL = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.floats(-3, 3).map(repr),
    st.integers(-3, 3).map(str),
    st.sampled_from(["nan", "inf", "-inf", "1e400", "", " ", "x", "1_0", "0x1", "1,5", '"1"', "\x00", "١"]),
    st.text(max_size=4),
)


NUMBER_CELL = st.one_of(st.floats(0, 1).map(repr), st.integers(0, 3).map(str))


@st.composite
def csv_tables(draw):
    """Headers from the columns' names and near misses; rows mostly numbers, of the header's length."""
    column = st.one_of(st.sampled_from(COLUMN_POOL), st.text(max_size=4))
    if draw(st.booleans()):  # the format's own columns, then 0-2 of them replaced, added or removed
        header = ["t", *[f"q{i}" for i in range(N)]]
        header += [f"qd{i}" for i in range(N)] if draw(st.booleans()) else []
        header += [k for k in ("q_object", "demo") if draw(st.booleans())]
        for _ in range(draw(st.integers(0, 2))):
            i = draw(st.integers(0, len(header) - 1))
            op = draw(st.sampled_from(["replace", "insert", "delete"]))
            if op == "delete" and len(header) > 1:
                del header[i]
            else:
                header[i : i + (op == "replace")] = [draw(column)]
        if draw(st.booleans()):
            header = draw(st.permutations(header))
    else:
        header = draw(st.lists(column, max_size=20))
    rows = []
    numeric = draw(st.integers(0, 2)) > 0  # a table of numbers only (gets past the cell checks)
    for _ in range(draw(st.integers(0, 6))):
        n = len(header) if draw(st.integers(0, 5)) else draw(st.integers(0, len(header) + 2))
        rows.append([draw(NUMBER_CELL if numeric else CELL) for _ in range(n)])
    sep = draw(st.sampled_from(["\n", "\r\n", "\n\n"]))
    out = io.StringIO()
    w = csv.writer(out, lineterminator=sep)
    w.writerow(header)
    w.writerows(rows)
    return out.getvalue()


@st.composite
def near_valid_demos(draw):
    """Mostly well-formed demos (t, q within limits, optional qd, q_object, demo), then 0-2 defects."""
    m = draw(st.integers(0, 8))
    t0 = draw(st.sampled_from([0.0, 1.0, -5.0, 1e9, -1e20, -1e308, 1e300]))
    step = draw(
        st.sampled_from(
            [st.floats(1e-3, 1.0)] * 2 + [st.sampled_from([5e-324, 1e-310, 1e-300]), st.sampled_from([1e300, 1e308])]
        )
    )
    steps = draw(st.lists(step, min_size=m, max_size=m))
    with np.errstate(over="ignore"):
        t = t0 + np.cumsum(np.r_[0.0, steps[:-1]]) if m else np.zeros(0)
    q = LOWER + (UPPER - LOWER) * np.array(
        draw(st.lists(st.lists(st.floats(0, 1), min_size=N, max_size=N), min_size=m, max_size=m)) or np.zeros((0, N))
    )
    arrays = {"t": t, "q": q.reshape(m, N)}
    if draw(st.integers(0, 2)) == 0:
        arrays["qd"] = np.array(
            draw(st.lists(st.lists(st.floats(-3, 3), min_size=N, max_size=N), min_size=m, max_size=m))
            or np.zeros((0, N))
        ).reshape(m, N)
    if draw(st.booleans()):
        arrays["q_object"] = np.linspace(0, 0.3, m)
    if draw(st.booleans()):
        arrays["demo"] = np.sort(np.array(draw(st.lists(st.integers(0, 2), min_size=m, max_size=m)), dtype=float))
    for _ in range(draw(st.integers(0, 2))):
        k = draw(st.sampled_from(sorted(arrays)))
        a = arrays[k]
        defect = draw(
            st.sampled_from(
                ["nan", "inf", "outside", "reverse", "drop_column", "extra_column", "drop_row", "zero_d", "delete"]
            )
        )
        if defect in ("nan", "inf", "outside", "reverse") and a.size:
            a = a.copy()
            idx = tuple(draw(st.integers(0, s - 1)) for s in a.shape)
            a[idx] = {"nan": np.nan, "inf": np.inf, "outside": 7.0, "reverse": -1e9}[defect]
        elif defect == "drop_column" and a.ndim == 2 and a.shape[1]:
            a = a[:, 1:]
        elif defect == "extra_column" and a.ndim == 2:
            a = np.c_[a, np.zeros(len(a))]
        elif defect == "drop_row" and a.ndim and len(a):
            a = a[1:]
        elif defect == "zero_d":
            a = np.array(a.ravel()[0] if a.size else 0.0)
        elif defect == "delete":
            del arrays[k]
            continue
        arrays[k] = a
    return arrays


def as_csv(arrays: dict) -> str:
    """The arrays in the CSV format (only when they fit a table; else a header-only file)."""
    cols = {}
    for k, v in arrays.items():
        if v.ndim == 1:
            cols[k] = v
        elif v.ndim == 2:
            for i in range(v.shape[1]):
                cols[f"{k}{i}"] = v[:, i]
    lengths = {len(v) for v in cols.values()}
    if len(lengths) > 1:
        return ",".join(cols) + "\n"
    m = lengths.pop() if lengths else 0
    return ",".join(cols) + "\n" + "".join(",".join(repr(float(v[r])) for v in cols.values()) + "\n" for r in range(m))


def savez_bytes(arrays: dict) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


DTYPES = st.sampled_from(
    [
        np.float64,
        np.float32,
        np.float16,
        np.int64,
        np.int8,
        np.uint64,
        np.bool_,
        np.complex128,
        "U3",
        "S2",
        "M8[s]",
        "m8[s]",
        [("a", "f8"), ("b", "i4")],
    ]
)
npz_arrays = st.dictionaries(
    st.one_of(
        st.sampled_from(["t", "q", "qd", "q_object", "demo"]),
        st.text(min_size=1, max_size=5).filter(
            lambda s: "/" not in s and "\x00" not in s and s not in ("file", "allow_pickle")
        ),
    ),
    DTYPES.flatmap(lambda dt: hnp.arrays(dt, hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=8))),
    max_size=5,
)


def _big_header_npz() -> bytes:
    """A .npy header over numpy's 10000-byte limit: its error message is three lines."""
    arr = np.zeros(2, dtype=[(f"field_{i:04d}", "f8") for i in range(600)])
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        with z.open("t.npy", "w") as f:
            np.lib.format.write_array(f, arr, version=(3, 0))
    return buf.getvalue()


def _zip(members: dict[str, bytes]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for k, v in members.items():
            z.writestr(k, v)
    return buf.getvalue()


def _npy(arr) -> bytes:
    buf = io.BytesIO()
    np.save(buf, arr, allow_pickle=True)
    return buf.getvalue()


def check_demo_bytes(suffix: str, data: bytes | str):
    with tempfile.TemporaryDirectory() as tmp:
        return read_or_error(write(tmp, f"fuzzed{suffix}", data))


@fuzz(DEMO_EXAMPLES)
@given(text=csv_tables())
@example(text="t,q²\n0,0\n")  # was ValueError: int('²') (str.isdigit accepts superscripts)
@example(text="t,qd²,q0\n0,0,0\n")
@example(text="t\n\n")
def test_csv_tables(text):
    check_demo_bytes(".csv", text)


@fuzz(DEMO_EXAMPLES)
@given(arrays=npz_arrays)
@example(arrays={"t": np.zeros(0), "q": np.zeros((0, N))})  # was IndexError: no samples
@example(arrays={"t": np.arange(3.0), "q": np.zeros((3, N)), "q_object": np.array(0.0)})  # was IndexError
@example(arrays={"t": np.arange(3.0), "q": np.zeros((3, N)), "q_object": np.array(np.nan)})  # was IndexError
@example(arrays={"t": np.arange(3.0), "q": np.zeros((3, N)), "demo": np.array(1.0)})  # was IndexError
@example(arrays={"t": np.arange(3.0), "q": np.zeros((3, N)), "demo": np.zeros(5)})  # was accepted (5 ids, 3 rows)
@example(arrays={"t": np.arange(3.0), "q": np.zeros((3, N)), "q_object": np.zeros(2)})  # was accepted: a demo of 3
# samples with 2 object values
@example(arrays={"t": np.array([0.0, 1.0]), "q": np.zeros((2, N), dtype=object)})
def test_npz_arrays(arrays):
    check_demo_bytes(".npz", savez_bytes(arrays))


@fuzz(DEMO_EXAMPLES)
@given(arrays=near_valid_demos(), fmt=st.sampled_from([".npz", ".csv"]))
@example(arrays={"t": np.array([-1e308, 1e308]), "q": np.zeros((2, N))}, fmt=".npz")  # was accepted: t = [0, inf]
@example(
    arrays={"t": np.array([0.0, 5e-324]), "q": np.c_[np.zeros((2, 1)), [[0.0], [0.1]], np.zeros((2, N - 2))]},
    fmt=".csv",
)  # was accepted: qd = 0.1 / 5e-324 = inf
@example(
    arrays={"t": np.array([-1e20, 1.0, 1.0000000000000002]), "q": np.zeros((3, N))}, fmt=".npz"
)  # was accepted: t - t[0] = [0, 1e20, 1e20], not increasing
def test_near_valid_demos(arrays, fmt):
    data = savez_bytes(arrays) if fmt == ".npz" else as_csv(arrays)
    check_demo_bytes(fmt, data)


@fuzz(DEMO_EXAMPLES)
@given(
    data=st.one_of(
        st.binary(max_size=300),
        st.tuples(npz_arrays.map(savez_bytes), st.floats(0, 1)).map(lambda t: t[0][: int(t[1] * len(t[0]))]),
        st.dictionaries(
            st.sampled_from(["t.npy", "q.npy", "t", "q", "x/y.npy", "demo.npy"]), st.binary(max_size=64), max_size=3
        ).map(_zip),
    ),
    suffix=st.sampled_from([".npz", ".csv"]),
)
@example(data=_big_header_npz(), suffix=".npz")  # was a three-line message (numpy's header-size error)
@example(data=pickle.dumps({"t": np.arange(3.0), "q": np.zeros((3, N))}), suffix=".npz")
@example(data=_zip({"t.npy": _npy(np.array([object()], dtype=object)), "q.npy": _npy(np.zeros((1, N)))}), suffix=".npz")
@example(data=_npy(np.zeros(3)), suffix=".npz")  # an .npy, not an archive
@example(data=b"t,q0\n\xff\xfe\n", suffix=".csv")
@example(data=b"t,q0\n" + b"1" * 200_000 + b"\n", suffix=".csv")  # over the csv module's field limit
@example(data=b"", suffix=".npz")
@example(data=b"", suffix=".csv")
def test_demo_file_bytes(data, suffix):
    check_demo_bytes(suffix, data)


def test_velocity_columns_without_gaps(tmp_path):
    """qd0, qd2: was accepted, the second velocity column taken for joint 1."""
    header = ["t", *[f"q{i}" for i in range(N)], "qd0", *[f"qd{i}" for i in range(2, N + 1)]]
    rows = [[k * 0.1, *[0.0] * N, *[0.0] * N] for k in range(3)]
    path = tmp_path / "gap.csv"
    path.write_text(",".join(header) + "\n" + "".join(",".join(map(str, r)) + "\n" for r in rows))
    with pytest.raises(DemoFileError) as err:
        read_demo_file(path, DEMO_TASK)
    assert "qd0..qd6 without gaps" in one_line(err.value)


def test_round_trip_of_a_valid_demo_is_accepted(tmp_path):
    """The near-valid generator's base case loads (so the fuzzers do reach the validated result)."""
    t = np.arange(5) * 0.1
    q = np.tile((LOWER + UPPER) / 2, (5, 1))
    for fmt, data in ((".npz", savez_bytes({"t": t, "q": q})), (".csv", as_csv({"t": t, "q": q}))):
        demos = read_or_error(write(str(tmp_path), f"ok{fmt}", data))
        assert demos is not None and len(demos) == 1
