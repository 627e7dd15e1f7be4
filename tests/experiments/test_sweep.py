"""planboot sweep: a grid of task-file settings x seeds on Ray Tune, each point a planboot run directory."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from planboot.cli import main
from planboot.errors import ConfigError
from planboot.experiments import sweep as sw
from planboot.experiments.store import RunStore
from planboot.tasks.spec import load_task, with_engine

tune = pytest.importorskip("ray.tune")

SWEEP = ["sweep", "drawer", "--grid", "pi2cma.eliteness=5,10", "--seeds", "1", "--iterations", "1", "--rollouts", "2"]


def _cli(*args, env=None, **kw):
    return subprocess.run(
        [sys.executable, "-m", "planboot.cli", *args],
        capture_output=True,
        text=True,
        env={**os.environ, **(env or {})},
        timeout=900,
        **kw,
    )


def _until(condition, proc, timeout=600.0):
    """Poll ``condition()`` until it returns a true value, and return that; fail if ``proc`` ends first
    (or after ``timeout`` seconds: a hung sweep, not a slow machine)."""
    deadline = time.monotonic() + timeout
    while not (value := condition()):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "the sweep made no progress"
        time.sleep(0.1)
    return value


@pytest.mark.slow
def test_a_sweep_is_planboot_runs_on_tune_and_resumes_without_recomputing(tmp_path):
    """Two points on one worker; interrupted after the first finished, the rerun keeps it (its files
    untouched) and runs the second; each point's numbers are `planboot run --set`'s."""
    out = tmp_path / "sweep"
    proc = subprocess.Popen(
        [sys.executable, "-m", "planboot.cli", *SWEEP, "--workers", "1", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        first = _until(
            lambda: next((p for p in (out / "trials").glob("*") if (p / "summary.json").is_file()), None), proc
        )
        # Tune has recorded the first trial as finished when it starts the second: one worker of one CPU
        _until(lambda: len(list((out / "trials").glob("*"))) == 2, proc)
        os.killpg(proc.pid, signal.SIGINT)
        proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    files = [first / "results.csv", *sorted((first / "checkpoints").rglob("*.npz"))]
    kept = {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in files}
    summary = (first / "summary.json").read_bytes()
    res = _cli(*SWEEP, "--workers", "1", "--out", str(out))
    assert res.returncode == 0, res.stderr
    assert "resuming" in res.stdout
    # nothing of the finished trial is computed again: its rows and checkpoints are untouched (Tune
    # may start it again if the interrupt came before Tune recorded it; its run directory then
    # resumes with nothing to do, and its summary is written again, the same)
    for path, (data, mtime) in kept.items():
        assert path.read_bytes() == data and path.stat().st_mtime_ns == mtime, path
    assert (first / "summary.json").read_bytes() == summary
    rows = json.loads((out / "sweep.json").read_text())["rows"]
    assert [r["pi2cma.eliteness"] for r in rows] == ["5", "10"] and all(r["seeds"] == 1 for r in rows)
    assert (out / "sweep.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "| 5 | planner → LWR → PI²-CMA | 1 |" in (out / "sweep.md").read_text()
    for r in rows:  # each point is a planboot run directory with its overrides recorded...
        trial = out / "trials" / f"eliteness={r['pi2cma.eliteness']}"
        cfg = json.loads((trial / "config.json").read_text())["experiment"]
        assert cfg["overrides"] == [f"pi2cma.eliteness={r['pi2cma.eliteness']}"]
        assert cfg["task"]["pi2cma"]["eliteness"] == float(r["pi2cma.eliteness"])
        final = [x for x in RunStore(trial).rows() if x["iteration"] == 1]
        assert r["final_mean"] == pytest.approx(final[0]["normalized_return"], abs=1e-12)
    # ... and its numbers are what planboot run with the same --set gives
    assert (
        main(
            [
                "run",
                "drawer",
                "--init",
                "planner",
                "--seeds",
                "1",
                "--iterations",
                "1",
                "--rollouts",
                "2",
                "--set",
                "pi2cma.eliteness=10",
                "--workers",
                "1",
                "--out",
                str(tmp_path / "direct"),
            ]
        )
        == 0
    )
    direct = RunStore(tmp_path / "direct").rows()
    assert direct == RunStore(out / "trials" / "eliteness=10").rows()


@pytest.mark.parametrize(
    "args, words",
    [
        (["--grid", "pi2cma.eliteness"], ["--grid", "'pi2cma.eliteness'", "KEY=V1,V2"]),
        (["--grid", "pi2cma.eliteness=5,5"], ["--grid", "distinct values"]),
        (["--grid", "pi2cma.eliteness=5", "--grid", "pi2cma.eliteness=6"], ["--grid", "given twice"]),
        (["--grid", "pi2cma.elitness=5,10"], ["pi2cma.elitness: unknown key", "(from --set pi2cma.elitness=5)"]),
        (["--grid", "search.rollouts=10,x"], ["search.rollouts: got 'x'; expected an integer"]),
        ([], ["--grid", "at least one"]),
    ],
)
def test_bad_grids_are_one_line_before_anything_runs(tmp_path, capsys, args, words):
    out = tmp_path / "s"
    assert main(["sweep", "drawer", *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and all(w in err for w in words), err
    assert not out.exists()


def test_an_out_of_another_sweep_is_refused(tmp_path, capsys):
    out = tmp_path / "s"
    sw.plan_sweep(load_task("drawer"), ["pi2cma.eliteness=5,10"], None, 1, 1, 2, out)
    assert (
        main(
            [
                "sweep",
                "drawer",
                "--grid",
                "pi2cma.eliteness=5,20",
                "--seeds",
                "1",
                "--iterations",
                "1",
                "--rollouts",
                "2",
                "--out",
                str(out),
            ]
        )
        == 2
    )
    assert "holds another sweep's configuration" in capsys.readouterr().err


def test_each_trial_keeps_and_logs_what_the_sweep_says(tmp_path, monkeypatch):
    """--checkpoints and --log reach every trial's run_experiment (they are not the sweep: a resume
    may change them); a bad value is refused before anything is written."""
    seen = []
    monkeypatch.setattr(
        sw, "run_experiment", lambda exp, out, **kw: seen.append((out, kw)) or {"failures": [], "summary": {}}
    )
    monkeypatch.setattr(tune, "report", lambda report: None)
    plan = sw.plan_sweep(
        load_task("drawer"),
        ["pi2cma.eliteness=5,10"],
        None,
        1,
        1,
        2,
        tmp_path / "a",
        checkpoints="all",
        trackers=["tensorboard"],
    )
    sw._trial({"point": [["pi2cma.eliteness", "10"]]}, plan)
    assert seen[0][0] == tmp_path / "a" / "trials" / "eliteness=10"
    assert seen[0][1]["checkpoints"] == "all" and seen[0][1]["trackers"] == ["tensorboard"]
    default = sw.plan_sweep(load_task("drawer"), ["pi2cma.eliteness=5,10"], None, 1, 1, 2, tmp_path / "a")
    sw._trial({"point": [["pi2cma.eliteness", "5"]]}, default)  # the same sweep: its own choices may change
    assert seen[1][1]["checkpoints"] == "last" and seen[1][1]["trackers"] is None
    with pytest.raises(ConfigError, match="--checkpoints"):
        sw.plan_sweep(load_task("drawer"), ["pi2cma.eliteness=5,10"], None, 1, 1, 2, tmp_path / "b", checkpoints="some")
    assert not (tmp_path / "b").exists()


def test_a_sweep_directory_from_before_a_newer_task_table_resumes(tmp_path):
    """The published λ0 sweep (sweep_config.json written before [safety]) is the same sweep today."""
    src = Path(__file__).resolve().parents[2] / "docs" / "sweeps" / "lambda0"
    cfg = json.loads((src / "sweep_config.json").read_text())
    assert "safety" not in cfg["task"]
    shutil.copy2(src / "sweep_config.json", tmp_path / "sweep_config.json")
    grid = [f"{k}={','.join(v)}" for k, v in cfg["grid"].items()]
    task = with_engine(load_task("microwave"), "mujoco")
    sw.plan_sweep(task, grid, cfg["inits"], cfg["seeds"], cfg["iterations"], cfg["rollouts"], tmp_path)
    assert json.loads((tmp_path / "sweep_config.json").read_text()) == cfg  # read, not rewritten
    with pytest.raises(Exception, match="another sweep"):
        sw.plan_sweep(task, grid, cfg["inits"], cfg["seeds"], cfg["iterations"] + 1, cfg["rollouts"], tmp_path)
