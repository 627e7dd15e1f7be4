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
    assert rows[0] == "task,init,seed,iteration,episodes,return,normalized_return,success,object_final,left_tee"
    assert len(rows) == 3
    before = (out / "results.csv").read_text()
    r = run_cli("run", "drawer", "--init", "random", "--seeds", "1", "--iterations", "2", "--rollouts", "2",
                "--workers", "1", "--out", str(out))
    assert r.returncode == 2
    assert "different configuration" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert (out / "results.csv").read_text() == before


def test_sigterm_stops_workers_keeps_rows_and_the_directory_is_held_meanwhile(tmp_path):
    """A stopped run (SIGTERM, as Ctrl-C) exits 130 at once, keeps what it computed, and resumes to
    exactly one row per iteration; while it runs, a second run on the same directory is refused."""
    import signal
    import time

    from planboot.errors import RunDirectoryError
    from planboot.experiments.runner import make_experiment, run_experiment
    from planboot.experiments.store import RunStore
    from planboot.tasks.spec import load_task

    out = tmp_path / "run"
    args = ["run", "drawer", "--init", "planner,random", "--seeds", "1", "--iterations", "40",
            "--rollouts", "3", "--workers", "2", "--out", str(out)]
    proc = subprocess.Popen([sys.executable, "-m", "planboot.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    exp = make_experiment(load_task("drawer"), ["planner", "random"], seeds=1, iterations=40, rollouts=3)
    try:
        deadline = time.monotonic() + 120
        while len(RunStore(out).rows()) < 4:
            assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read() if proc.poll() else ""
            time.sleep(0.2)
        with pytest.raises(RunDirectoryError, match="in use by another planboot run"):
            run_experiment(exp, out, workers=1, log=lambda *a: None)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "interrupted" in err.splitlines()[-1]
    kept = RunStore(out).rows()
    # the workers were stopped, not waited for: waiting would have let both runs write all 41 rows
    assert 4 <= len(kept) < 2 * 41
    run_experiment(exp, out, workers=2, log=lambda *a: None)
    rows = RunStore(out).rows()
    keys = [(r["init"], r["seed"], r["iteration"]) for r in rows]
    assert len(keys) == len(set(keys)) == 2 * 41
    assert all(r in rows for r in kept)
