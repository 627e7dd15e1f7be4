"""Demo files (--init demo:FILE, plan --export): exact round trips, one-line errors for bad files,
and an exported planner demo fed back reproduces the planner arm."""

import subprocess
import sys

import numpy as np
import pytest

from planboot.experiments.runner import make_experiment, run_experiment
from planboot.experiments.store import RunStore
from planboot.planning.demo_file import DemoFileError, read_demo_file, write_demo_file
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
