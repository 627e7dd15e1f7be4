"""The `planboot` command: outputs, files, and one-line errors with exit status 2."""

import subprocess
import sys

import pytest

from planboot.cli import main


def run_cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "planboot.cli", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=300)


def test_tasks_lists_drawer(capsys):
    assert main(["tasks"]) == 0
    out = capsys.readouterr().out
    assert "drawer" in out and "planboot/DrawerOpen-v0" in out


@pytest.mark.parametrize(
    "args, needle",
    [
        (["run", "nosuchtask"], "task: got 'nosuchtask'"),
        (["run", "drawer", "--seeds", "0"], "--seeds: got 0"),
        (["run", "drawer", "--seeds", "abc"], "--seeds: got 'abc'"),
        (["run", "drawer", "--iterations", "-3"], "--iterations: got -3"),
        (["run", "drawer", "--rollouts", "1"], "--rollouts: got 1"),
        (["run", "drawer", "--workers", "0"], "--workers: got 0"),
        (["run", "drawer", "--init", "planner,foo"], "--init: got 'planner,foo'"),
        (["run", "drawer", "--init", "random,random"], "--init"),
        (["frobnicate"], "invalid choice"),
        (["plan", "missing.toml"], "does not exist"),
        ([], "COMMAND"),
    ],
)
def test_bad_input_one_line_exit_2(args, needle, tmp_path):
    r = run_cli(*args, cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert needle in lines[0]
    assert "Traceback" not in r.stderr
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_plot_of_missing_directory(tmp_path):
    r = run_cli("plot", str(tmp_path / "nope"))
    assert r.returncode == 2
    assert "has no results.csv" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_bad_task_file_one_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\nhorizon = "long"\n')
    r = run_cli("run", str(bad), cwd=tmp_path)
    assert r.returncode == 2
    assert r.stderr.strip() == "planboot: error: horizon: got 'long'; expected a number"


def test_plan_saves_and_replays(tmp_path):
    r = run_cli("plan", "drawer", "--out", str(tmp_path / "p"))
    assert r.returncode == 0, r.stderr
    for stage in ("object_plan", "estimate_grasp", "grasp_path", "robot_path"):
        assert stage in r.stdout
    assert "Info:" not in r.stdout  # OMPL's chatter is silenced
    line = next(l for l in r.stdout.splitlines() if l.startswith("replay:"))
    moved = float(line.split("moved ")[1].split()[0])
    assert moved > 0.15  # at least half way to the 0.30 m goal, by contact alone
    assert (tmp_path / "p" / "demo_0.npz").exists() and (tmp_path / "p" / "demo_0.json").exists()


def test_run_refuses_a_directory_of_another_configuration(tmp_path):
    out = tmp_path / "run"
    r = run_cli("run", "drawer", "--init", "random", "--seeds", "1", "--iterations", "1", "--rollouts", "2",
                "--workers", "1", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "random" in r.stdout and (out / "curves.png").exists()
    rows = (out / "results.csv").read_text().splitlines()
    assert rows[0] == "task,init,seed,iteration,episodes,return,normalized_return,success,object_final"
    assert len(rows) == 3
    before = (out / "results.csv").read_text()
    r = run_cli("run", "drawer", "--init", "random", "--seeds", "1", "--iterations", "2", "--rollouts", "2",
                "--workers", "1", "--out", str(out))
    assert r.returncode == 2
    assert "different configuration" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert (out / "results.csv").read_text() == before
