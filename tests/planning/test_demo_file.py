"""Demo files (--init demo:FILE, plan --export): exact round trips, one-line errors for bad files,
an exported planner demo fed back reproduces the planner arm, and a varied task's context columns
(each demonstration's scene) read back exactly or refused in one line."""

import dataclasses
import subprocess
import sys

import numpy as np
import pytest

from planboot.experiments.runner import make_experiment, run_experiment
from planboot.experiments.store import RunStore
from planboot.planning.demo import Demo
from planboot.planning.demo_file import DemoFileError, read_demo_file, write_demo_file
from planboot.tasks import variation
from planboot.tasks.spec import load_task


@pytest.mark.parametrize("ext", [".csv", ".npz"])
def test_round_trip_is_exact(task, demo, tmp_path, ext):
    path = write_demo_file(tmp_path / f"d{ext}", [demo, demo])
    back = read_demo_file(path, task)
    assert len(back) == 2
    for d in back:
        assert np.array_equal(d.t, demo.t) and np.array_equal(d.q, demo.q) and np.array_equal(d.qd, demo.qd)
        assert np.array_equal(d.object_q, demo.object_q)
    assert back[1].report["index"] == 1 and back[0].report["recorded"] is True


def _csv(tmp_path, header, rows, name="d.csv"):
    p = tmp_path / name
    p.write_text(",".join(header) + "\n" + "".join(",".join(map(str, r)) + "\n" for r in rows))
    return p


HOME = [0.0, 0.496, 0.0, -1.083, 0.0, 1.563, 0.0]
Q = [f"q{i}" for i in range(7)]


def test_minimal_csv_without_velocities_gets_finite_differences(task, tmp_path):
    rows = [[k * 0.1, *(np.array(HOME) + 0.01 * k)] for k in range(5)]
    (d,) = read_demo_file(_csv(tmp_path, ["t", *Q], rows), task)
    np.testing.assert_allclose(d.qd, 0.1, atol=1e-12)  # 0.01 rad per 0.1 s
    assert d.t[0] == 0.0 and np.all(d.object_q == task.object.start)


@pytest.mark.parametrize(
    "header, rows, words",
    [
        (["t", *Q[:6]], [[0.0, *HOME[:6]], [0.1, *HOME[:6]]], ["6 joint columns", "expected 7", "lbr_iiwa_joint_1"]),
        (["t", *Q], [[0.0, *HOME], [0.2, *HOME], [0.1, *HOME]], ["not increasing", "sample 2", "0.1"]),
        (["t", *Q], [[0.0, *HOME], [0.0, *HOME]], ["not increasing"]),
        (["t", *Q], [[0.0, *HOME], [0.1, "nan", *HOME[1:]]], ["q of sample 1", "nan", "finite"]),
        (
            ["t", *Q],
            [[0.0, *HOME], [0.1, 0.0, 3.0, *HOME[2:]]],
            ["sample 1, joint 1", "lbr_iiwa_joint_2", "3.0", "limits"],
        ),
        (["t", *Q], [[0.0, *HOME], [0.1, "x", *HOME[1:]]], ["line 3", "'x'", "numbers"]),
        (["t", *Q], [[0.0, *HOME], [0.1, *HOME[:6]]], ["line 3", "7 values", "expected 8"]),
        (["time", *Q], [[0.0, *HOME]], ["unknown column 'time'"]),
        (["t", "q0", "q2"], [[0.0, 0.0, 0.0]], ["q0..q1 without gaps"]),
        (["t", *Q], [], ["no samples"]),
        (["t", *Q], [[0.0, *HOME]], ["demo 0 has 1 sample"]),
        (["demo", "t", *Q], [[0, 0.0, *HOME], [1, 0.0, *HOME], [0, 0.1, *HOME]], ["contiguous"]),
    ],
)
def test_bad_demo_files_are_named_in_one_line(task, tmp_path, header, rows, words):
    with pytest.raises(DemoFileError) as err:
        read_demo_file(_csv(tmp_path, header, rows), task)
    msg = str(err.value)
    assert len(msg.splitlines()) == 1 and "d.csv" in msg
    for w in words:
        assert w in msg, msg


def test_bad_npz_and_extension(task, tmp_path):
    np.savez(tmp_path / "a.npz", t=np.arange(3.0), q=np.zeros((3, 7)), extra=np.zeros(3))
    with pytest.raises(DemoFileError, match="unknown array 'extra'"):
        read_demo_file(tmp_path / "a.npz", task)
    (tmp_path / "b.npz").write_bytes(b"not a zip")
    with pytest.raises(DemoFileError, match="not a readable .npz"):
        read_demo_file(tmp_path / "b.npz", task)
    (tmp_path / "c.txt").write_text("t,q0\n")
    with pytest.raises(DemoFileError, match=".csv or .npz"):
        read_demo_file(tmp_path / "c.txt", task)
    with pytest.raises(DemoFileError, match="not found"):
        read_demo_file(tmp_path / "none.csv", task)


def test_exported_planner_demo_fed_back_reproduces_the_planner_arm(tmp_path):
    export = tmp_path / "drawer_demo.npz"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "planboot.cli",
            "plan",
            "drawer",
            "--out",
            str(tmp_path / "plan"),
            "--export",
            str(export),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    assert "exported 1 demonstration" in r.stdout
    task = load_task("drawer")
    exp = make_experiment(task, ["planner", f"demo:{export}", "random"], seeds=1, iterations=1, rollouts=2)
    assert exp.inits == ("planner", "demo", "random") and exp.demo_file == str(export.resolve())
    run_experiment(exp, tmp_path / "run", workers=1, log=lambda *a: None)
    rows = RunStore(tmp_path / "run").rows()
    by = {(r["init"], r["iteration"]): r for r in rows}
    for it in (0, 1):  # same demonstration, same random numbers: the same numbers, not just within 5 %
        a, b = dict(by[("planner", it)]), dict(by[("demo", it)])
        assert a.pop("init") == "planner" and b.pop("init") == "demo"
        assert a == b
    assert by[("demo", 0)]["normalized_return"] > by[("random", 0)]["normalized_return"] + 0.4
    assert (tmp_path / "run" / "demos_recorded" / "report.json").exists()


@pytest.mark.parametrize(
    "args, words",
    [
        (["run", "drawer", "--init", "demo:/no/such.csv"], ["--init", "demo:/no/such.csv", "existing"]),
        (["run", "drawer", "--init", "demo:"], ["--init", "demo:FILE"]),
        (["plan", "drawer", "--export", "x.txt"], ["--export", "x.txt", ".csv or .npz"]),
    ],
)
def test_cli_demo_arguments_get_one_line(tmp_path, args, words):
    r = subprocess.run(
        [sys.executable, "-m", "planboot.cli", *args], capture_output=True, text=True, timeout=60, cwd=tmp_path
    )
    assert r.returncode == 2 and "Traceback" not in r.stderr
    line = r.stderr.strip()
    assert len(line.splitlines()) == 1 and all(w in line for w in words), line
    assert not (tmp_path / "runs").exists()


def test_bad_demo_file_in_a_run_is_one_line_and_runs_nothing(tmp_path):
    bad = _csv(tmp_path, ["t", *Q[:6]], [[0.0, *HOME[:6]], [0.1, *HOME[:6]]], name="bad.csv")
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "planboot.cli",
            "run",
            "drawer",
            "--init",
            f"planner,demo:{bad}",
            "--seeds",
            "1",
            "--iterations",
            "1",
            "--out",
            str(tmp_path / "o"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "6 joint columns" in r.stderr
    assert not (tmp_path / "o").exists()  # refused before anything was planned or written


# ------------------------------------------------------------------------------------------------
# Context columns: a varied task's demonstrations, each in its own scene
# ------------------------------------------------------------------------------------------------
VARIED = load_task("drawer-varied")  # varies object_position.x, object_position.y, object_yaw
# every key varied: robot_home per joint, object_start (the drawer's ranges otherwise)
WIDE = dataclasses.replace(
    VARIED,
    variation=dataclasses.replace(VARIED.variation, robot_home=(0.05,) * 7, object_start=(0.0, 0.05)),
)
XYYAW = ["object_position.x", "object_position.y", "object_yaw"]


def _demos(contexts):
    t = np.arange(4) * 0.1
    q = np.array(HOME) + 0.01 * np.arange(4)[:, None]
    return [Demo(t, q, np.full_like(q, 0.1), np.zeros(4), np.array([]), {"context": c}) for c in contexts]


@pytest.mark.parametrize("ext", [".csv", ".npz"])
def test_context_columns_round_trip_exactly(tmp_path, ext):
    """write_demo_file(task=) writes each demo's scene; read back, each demo has that context (dict
    for dict: the values the task does not vary at the task file's) and the index of its scene among
    the file's distinct scenes (a scene repeated: the same index)."""
    v = WIDE.variation
    drawn = variation.draw_many(v, np.random.default_rng(3), 2)
    contexts = [drawn[0], drawn[1], drawn[0]]
    path = write_demo_file(tmp_path / f"d{ext}", _demos(contexts), task=WIDE)
    back = read_demo_file(path, WIDE)
    assert [d.report["context"] for d in back] == contexts
    assert [d.report["context_index"] for d in back] == [0, 1, 0]
    assert [d.report["index"] for d in back] == [0, 1, 2]
    if ext == ".csv":
        header = path.read_text().splitlines()[0].split(",")
        assert header[-len(variation.feature_names(v)) :] == variation.feature_names(v)
        assert variation.feature_names(v)[:4] == [*XYYAW, "object_start"] and header[-1] == "robot_home.6"
    # contexts= in place of the demos' own: the same file
    again = write_demo_file(tmp_path / f"e{ext}", _demos([{}, {}, {}]), task=WIDE, contexts=contexts)
    assert [d.report["context"] for d in read_demo_file(again, WIDE)] == contexts


def test_a_varied_task_without_context_columns_is_the_task_files_scene(tmp_path):
    back = read_demo_file(write_demo_file(tmp_path / "d.csv", _demos([None, None])), VARIED)
    nominal = variation.nominal(VARIED.variation, VARIED)
    assert [d.report["context"] for d in back] == [nominal, nominal]
    assert [d.report["context_index"] for d in back] == [0, 0]
    # a task of one scene: no context in the report (as before)
    assert "context" not in read_demo_file(tmp_path / "d.csv", load_task("drawer"))[0].report


def test_write_demo_file_without_a_varied_task_writes_no_context_columns(tmp_path):
    ctx = {"object_position": [0.01, 0.0, 0.0], "object_yaw": 0.1}
    path = write_demo_file(tmp_path / "d.csv", _demos([ctx]))
    header = ["demo", "t", *Q, *(f"qd{i}" for i in range(7)), "q_object"]
    assert path.read_text().splitlines()[0].split(",") == header  # as before: no task, no context columns
    with pytest.raises(ValueError, match="2 contexts for 1 demos"):
        write_demo_file(tmp_path / "e.csv", _demos([ctx]), task=VARIED, contexts=[ctx, ctx])


def _rows(ctx_values, demo_ids=(0, 0)):
    """Two samples per demo id, each row with its context values (one list per row)."""
    return [[d, 0.1 * (k % 2), *HOME, *c] for k, (d, c) in enumerate(zip(demo_ids, ctx_values))]


@pytest.mark.parametrize(
    "task, columns, rows, words",
    [
        (  # some of the task's context columns without the others
            VARIED,
            XYYAW[:2],
            _rows([[0.0, 0.0], [0.0, 0.0]]),
            [
                "no context column 'object_yaw'",
                "expected all of object_position.x, object_position.y, object_yaw",
                "or none",
            ],
        ),
        (  # a value the task does not vary (a point range, or not in the table)
            VARIED,
            [*XYYAW, "object_position.z"],
            _rows([[0.0, 0.0, 0.0, 0.01]] * 2),
            [
                "context column 'object_position.z'",
                "not a value task 'drawer-varied' varies",
                "accepted context columns: object_position.x, object_position.y, object_yaw",
            ],
        ),
        (
            VARIED,
            [*XYYAW, "robot_home.3"],
            _rows([[0.0, 0.0, 0.0, 0.01]] * 2),
            ["'robot_home.3'", "accepted context columns: object_position.x, object_position.y, object_yaw"],
        ),
        (  # a scene that changes within a demonstration
            VARIED,
            XYYAW,
            _rows([[0.0, 0.0, 0.1], [0.0, 0.0, 0.2]]),
            [
                "demo 0: object_yaw changes within the demonstration",
                "0.1 at sample 0",
                "0.2 at sample 1",
                "one value per demonstration",
            ],
        ),
        (  # outside the task's ranges: the demo, the column, the value, the range
            VARIED,
            XYYAW,
            _rows([[0.0, 0.0, 0.0]] * 2 + [[0.05, 0.0, 0.0]] * 2, demo_ids=(0, 0, 1, 1)),
            ["demo 1: object_position.x = 0.05", "outside the task's range [-0.06, 0.02]", "drawer-varied"],
        ),
        (
            WIDE,
            [*XYYAW, "object_start", *(f"robot_home.{j}" for j in range(7))],
            _rows([[0.0, 0.0, 0.0, 0.0, 0, 0, 0, -0.06, 0, 0, 0]] * 2),
            ["demo 0: robot_home.3 = -0.06", "[-0.05, 0.05]"],
        ),
        (
            VARIED,
            XYYAW,
            _rows([[0.0, 0.0, 0.0], [0.0, 0.0, "nan"]]),
            ["object_yaw of sample 1 is nan", "finite"],
        ),
        (  # a task of one scene takes no context columns
            load_task("drawer"),
            ["object_yaw"],
            _rows([[0.0], [0.0]]),
            ["context column 'object_yaw'", "task 'drawer' is one scene", "expected no context columns"],
        ),
        (  # an unknown column of a varied task: the accepted ones include its context columns
            VARIED,
            ["object_pose"],
            _rows([[0.0], [0.0]]),
            [
                "unknown column 'object_pose'",
                "and the context columns object_position.x, object_position.y, object_yaw",
            ],
        ),
    ],
)
def test_bad_context_columns_are_named_in_one_line(tmp_path, task, columns, rows, words):
    with pytest.raises(DemoFileError) as err:
        read_demo_file(_csv(tmp_path, ["demo", "t", *Q, *columns], rows), task)
    msg = str(err.value)
    assert len(msg.splitlines()) == 1 and "d.csv" in msg
    for w in words:
        assert w in msg, msg


def test_bad_context_arrays_of_an_npz(tmp_path):
    t, q = np.arange(3) * 0.1, np.tile(HOME, (3, 1))
    np.savez(tmp_path / "a.npz", t=t, q=q, **{"object_position.x": np.zeros(3), "object_position.y": np.zeros(3)})
    with pytest.raises(DemoFileError, match="no context column 'object_yaw'"):
        read_demo_file(tmp_path / "a.npz", VARIED)
    np.savez(tmp_path / "b.npz", t=t, q=q, object_yaw=np.zeros(2))
    with pytest.raises(DemoFileError, match=r"object_yaw has shape \(2,\); expected \(3,\)"):
        read_demo_file(tmp_path / "b.npz", VARIED)
    np.savez(tmp_path / "c.npz", t=t, q=q, yaw=np.zeros(3))
    with pytest.raises(DemoFileError, match="unknown array 'yaw'.*context arrays object_position.x"):
        read_demo_file(tmp_path / "c.npz", VARIED)
