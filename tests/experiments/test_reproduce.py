"""planboot reproduce: executors give identical numbers, a kill -9 loses nothing, a failing run is
isolated, the summaries carry the statistics of every arm (the statistics themselves:
test_stats.py) and the figure has the paper's three panels."""

import importlib.util
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from planboot.cpu_kind import cpu_kind
from planboot.experiments.reproduce import QUICK_ITERATIONS, TASKS, figure3, make_figure3, plan_reproduction, reproduce
from planboot.experiments.run_config import git_state, versions
from planboot.experiments.runner import start_run
from planboot.experiments.store import RunStore, format_row

TINY = dict(tasks=["tball"], seeds=2, iterations=3, rollouts=2)
KEY = lambda r: (r["task"], r["init"], r["seed"], r["iteration"])  # noqa: E731


def _rows(out: Path) -> list[dict]:
    return sorted(RunStore(out / "tball").rows(), key=KEY)


def _final_checkpoints(out: Path) -> dict:
    store = RunStore(out / "tball")
    return {(i, s): store.load_checkpoint(i, s, TINY["iterations"]) for i in ("planner", "random") for s in (0, 1)}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial")
    summary = reproduce(plan_reproduction(out=out, **TINY), executor="serial", log=lambda *a: None)
    return out, summary


@pytest.fixture(scope="module")
def engine_reference(request, engine, tmp_path_factory):
    """The serial reference on ``engine``: the module's ``reference`` on the task's own engine."""
    if engine == "bullet":
        return request.getfixturevalue("reference")
    out = tmp_path_factory.mktemp(f"serial_{engine}")
    summary = reproduce(plan_reproduction(out=out, engine=engine, **TINY), executor="serial", log=lambda *a: None)
    return out, summary


def _same_checkpoints(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for k in a:
        assert a[k].keys() == b[k].keys()
        for name in a[k]:
            assert np.array_equal(a[k][name], b[k][name]), (k, name)


def test_serial_run_is_complete_and_planner_ahead(reference):
    out, summary = reference
    rows = _rows(out)
    assert len(rows) == 2 * 2 * 4 and len({KEY(r) for r in rows}) == len(rows)
    arms = summary["tasks"]["tball"]["arms"]
    assert arms["tball/planner"]["iteration0_mean"] > arms["tball/random"]["iteration0_mean"] + 0.05
    assert summary["failed"] == [] and summary["executor"] == "serial"
    for name in ("figure3.png", "figure3.pdf", "summary.md", "summary.json", "tball/curves.png", "tball/summary.json"):
        assert (out / name).stat().st_size > 500, name
    assert json.loads((out / "summary.json").read_text()) == json.loads(json.dumps(summary))
    md = (out / "summary.md").read_text()
    assert "| tball | planner → LWR → PI²-CMA | 2 |" in md and "Welch" in md
    assert "| tball | random → PI²-CMA | 2 |" in md and "2000 resamples" in md
    # the statistics of every arm at the final iteration, the planner against the others
    for init in ("planner", "random"):
        arm = arms[f"tball/{init}"]
        lo, hi = arm["final_iqm_ci"]
        assert lo <= arm["final_iqm"] <= hi and arm["samples_to_threshold"]["seeds"] == 2
        assert arm["statistics"]["bootstrap_reps"] == 2000
    vs = arms["tball/random"]["vs_planner"]
    assert (vs["a"], vs["b"], vs["iteration"]) == ("planner", "random", 3) and 0.0 <= vs["p_improvement"] <= 1.0
    assert "vs_planner" not in arms["tball/planner"]
    assert summary["tasks"]["tball"]["final_test"]["p_improvement"] == vs["p_improvement"]
    assert summary["statistics"]["ci_level"] == 0.95 and summary["tasks"]["tball"]["inits"] == ["planner", "random"]


def test_each_run_directory_records_what_computed_it(reference):
    """A reproduction's run directories carry config.json's provenance like planboot run's: the
    versions, the checkout's commit and dirty flag, the CPU kind."""
    out, _ = reference
    cfg = json.loads((out / "tball" / "config.json").read_text())
    assert cfg["provenance"]["git"] == git_state() and cfg["provenance"]["cpu"] == cpu_kind()
    assert cfg["versions"] == versions()


@pytest.mark.slow
@pytest.mark.parametrize("executor", ["process", "ray"])
def test_process_and_ray_give_the_serial_numbers(engine_reference, engine, tmp_path, executor, monkeypatch):
    if executor == "ray":
        pytest.importorskip("ray")
        monkeypatch.setenv("RAY_USAGE_STATS_ENABLED", "0")
    out = tmp_path / executor
    environ = dict(os.environ)
    summary = reproduce(
        plan_reproduction(out=out, engine=engine, **TINY), executor=executor, workers=2, log=lambda *a: None
    )
    # the process's environment as it was: what planboot set for Ray, and Ray for itself, undone
    assert dict(os.environ) == environ
    ref_out, ref_summary = engine_reference
    for d in (out, ref_out):  # both ran on the engine asked for
        assert RunStore(d / "tball").config()["experiment"]["task"]["sim"]["engine"] == engine
    assert _rows(out) == _rows(ref_out)
    _same_checkpoints(_final_checkpoints(out), _final_checkpoints(ref_out))
    # the same numbers; only the planning wall times in the bootstrap summaries are clocks
    assert _without_clocks(summary["tasks"]) == _without_clocks(ref_summary["tasks"]) and summary["workers"] == 2


def _without_clocks(d):
    if isinstance(d, dict):
        return {k: _without_clocks(v) for k, v in d.items() if not k.startswith("planning_seconds")}
    if isinstance(d, list):
        return [_without_clocks(v) for v in d]
    return d


def _cli(*args, **kw):
    return subprocess.Popen(
        [sys.executable, "-m", "planboot.cli", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw
    )


def _children(pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if int((d / "stat").read_text().rsplit(")", 1)[1].split()[1]) == pid:
                    out.append(int(d.name))
            except (OSError, IndexError, ValueError):
                pass
    return out


def _data_rows(path: Path) -> int:
    try:
        return max(0, len(path.read_text().splitlines()) - 1)
    except OSError:
        return 0


def _wait_for_rows(path: Path, n: int, proc, timeout=600.0) -> None:
    t0 = time.monotonic()
    while _data_rows(path) < n:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() - t0 < timeout
        time.sleep(0.05)


ARGS = ["reproduce", "--tasks", "tball", "--seeds", "2", "--iterations", "3", "--rollouts", "2", "--workers", "2"]


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_sigkill_mid_run_then_rerun_equals_uninterrupted(reference, tmp_path):
    out = tmp_path / "killed"
    proc = _cli(*ARGS, "--out", str(out))
    _wait_for_rows(out / "tball" / "results.csv", 3, proc)
    workers = _children(proc.pid)
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate()
    # the kernel takes the workers down with the parent (PR_SET_PDEATHSIG): no orphan keeps writing
    t0 = time.monotonic()
    while (
        any(Path(f"/proc/{w}").exists() and "Z" not in Path(f"/proc/{w}/stat").read_text().split()[2] for w in workers)
        and time.monotonic() - t0 < 60
    ):
        time.sleep(0.05)
    partial = _data_rows(out / "tball" / "results.csv")
    assert 3 <= partial < 16
    again = _cli(*ARGS, "--out", str(out))
    stdout, stderr = again.communicate(timeout=300)
    assert again.returncode == 0, stderr
    rows = _rows(out)
    assert len(rows) == 16 and len({KEY(r) for r in rows}) == 16  # none missing, none twice
    assert rows == _rows(reference[0])
    _same_checkpoints(_final_checkpoints(out), _final_checkpoints(reference[0]))
    assert "resuming" in stdout


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_worker_that_dies_is_reported_and_its_run_restarted(reference, tmp_path):
    out = tmp_path / "worker_died"
    proc = _cli(*ARGS, "--out", str(out))
    _wait_for_rows(out / "tball" / "results.csv", 2, proc)
    pool = [c for c in _children(proc.pid) if "resource_tracker" not in Path(f"/proc/{c}/cmdline").read_text()]
    assert pool
    os.kill(pool[0], signal.SIGKILL)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0, stderr
    assert "its worker process died; restarting it" in stdout
    assert _rows(out) == _rows(reference[0])


def test_a_failing_run_is_isolated_and_listed(reference, tmp_path):
    out = tmp_path / "failing"
    plan = plan_reproduction(out=out, **TINY)
    exp = plan.experiments[0]
    store = RunStore(plan.run_dir(exp))
    start_run(exp, store, log=lambda *a: None)
    # random seed 1 claims a stored iteration whose checkpoint does not exist, with numbers the run does
    # not give: recomputed from its start, it must fail on that row
    with open(store.results, "a") as f:
        f.write(
            format_row(
                {
                    "task": "tball",
                    "init": "random",
                    "seed": 1,
                    "iteration": 0,
                    "episodes": 1,
                    "return": -1.0,
                    "normalized_return": 0.0,
                    "success": False,
                    "object_final": 0.0,
                    "left_tee": False,
                }
            )
        )
    logs = []
    summary = reproduce(plan, executor="process", workers=2, log=logs.append)
    assert [(f["task"], f["init"], f["seed"]) for f in summary["failed"]] == [("tball", "random", 1)]
    err = summary["failed"][0]["error"]
    assert "has rows but not its checkpoint" in err and "iteration 0's return came out" in err and "-1.0" in err, err
    assert any("run tball/random/seed 1 failed" in line for line in logs)
    # every other run completed, with the numbers of the uninterrupted reference
    ok = [r for r in _rows(out) if (r["init"], r["seed"]) != ("random", 1)]
    ref = [r for r in _rows(reference[0]) if (r["init"], r["seed"]) != ("random", 1)]
    assert ok == ref and len(ok) == 12
    arm = summary["tasks"]["tball"]["arms"]["tball/random"]
    assert arm["failed"][0]["seed"] == 1
    assert "tball/random/seed 1" in (out / "summary.md").read_text()


def test_rows_without_their_checkpoint_are_recomputed_and_checked(reference, tmp_path):
    """A run directory copied without checkpoints/ (published rows in a fresh checkout): finished runs
    are kept as they are; a run cut short is recomputed from its start, its stored rows checked digit
    for digit, and completed; the result is the uninterrupted reference's, with checkpoints again."""
    import shutil

    src, _ = reference
    out = tmp_path / "copied"
    shutil.copytree(src, out)
    shutil.rmtree(out / "tball" / "checkpoints")
    lines = (out / "tball" / "results.csv").read_text().splitlines(keepends=True)
    keep = [ln for ln in lines if not (",planner,1," in ln and int(ln.split(",")[3]) >= 2)]  # 2 of its 4 rows
    (out / "tball" / "results.csv").write_text("".join(keep))
    said = []
    summary = reproduce(plan_reproduction(out=out, **TINY), executor="serial", log=said.append)
    assert summary["failed"] == [] and summary["incomplete"] == []
    assert _rows(out) == _rows(reference[0])
    start = next(m for m in said if m.startswith("reproducing "))
    assert (
        "), 4 of " in start
        and "(1 unfinished run without its checkpoint: recomputed from its start, 2 stored rows checked)" in start
    ), start
    assert (out / "tball" / "checkpoints" / "planner_seed1" / "iter_0003.npz").exists()
    assert not (out / "tball" / "checkpoints" / "planner_seed0").exists()  # finished: not recomputed


def test_figure_has_the_panels_of_figure_3_and_the_near_microwave(tmp_path):
    plan = plan_reproduction(seeds=2, iterations=3, out=tmp_path)
    rows = {}
    for e in plan.experiments:  # the planner starts after 5 + seed demo episodes; both spend 3 per iteration
        rows[e.task.name] = [
            {
                "task": e.task.name,
                "init": init,
                "seed": s,
                "iteration": i,
                "episodes": (5 + s if init == "planner" else 1) + 3 * i,
                "success": init == "planner" and i >= 2 + s,
                "normalized_return": (0.5 + 0.1 * i if init == "planner" else 0.01 * i) + 0.01 * s,
            }
            for init in ("planner", "random")
            for s in (0, 1)
            for i in range(4)
        ]
    fig = make_figure3(plan, rows)
    assert len(fig.axes) == 8  # a return panel per task, its success rate under it
    assert [a.get_title() for a in fig.axes[:4]] == [
        "a) microwave closing (MLP)",
        "a') microwave closing, arm 10 cm from the handle (MLP)",
        "b) drawer opening (DMP)",
        "c) t-ball (DMP)",
    ]
    # per arm: two seed traces and the mean, against the arm's own mean episodes
    assert all(len(a.get_lines()) == 2 * 3 for a in fig.axes[:4])
    means = {line.get_label(): line for line in fig.axes[3].get_lines() if not line.get_label().startswith("_")}
    assert sorted(means) == ["planner → LWR → PI²-CMA (n=2)", "random → PI²-CMA (n=2)"]
    assert np.allclose(means["planner → LWR → PI²-CMA (n=2)"].get_xdata(), [5.5, 8.5, 11.5, 14.5])
    assert np.allclose(means["random → PI²-CMA (n=2)"].get_xdata(), [1, 4, 7, 10])
    success = [line.get_ydata() for line in fig.axes[7].get_lines()]
    assert np.allclose(success[0], [0, 0, 0.5, 1]) and np.allclose(success[1], 0)
    assert fig.axes[3].child_axes[0].get_xlabel() == "environment steps (thousands; 240 per episode)"
    paths = figure3(plan, rows, tmp_path / "figure3.png")
    assert [p.name for p in paths] == ["figure3.png", "figure3.pdf"]
    assert paths[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and paths[1].read_bytes()[:5] == b"%PDF-"


def test_quick_and_full_budgets():
    quick = plan_reproduction(quick=True)
    assert [e.task.name for e in quick.experiments] == ["microwave", "microwave-near", "drawer", "tball"]
    assert all(len(e.seeds) == 3 and e.inits == ("planner", "random") for e in quick.experiments)
    assert {e.task.name: e.iterations for e in quick.experiments} == {
        k: v for k, v in QUICK_ITERATIONS.items() if k in TASKS
    }
    kitchen = plan_reproduction(quick=True, suite="kitchen")
    assert [e.task.name for e in kitchen.experiments] == [
        "kitchen-microwave",
        "kitchen-slide-cabinet",
        "kitchen-hinge-cabinet",
        "kitchen-light-switch",
    ]
    assert all(e.iterations == 10 and len(e.seeds) == 3 for e in kitchen.experiments)
    full = plan_reproduction()
    assert all(len(e.seeds) == 20 for e in full.experiments)
    assert {e.task.name: (e.iterations, e.rollouts) for e in full.experiments} == {
        "microwave": (20, 40),
        "microwave-near": (20, 40),
        "drawer": (30, 10),
        "tball": (30, 10),
    }


def test_the_time_left_counts_each_arms_own_rows_left():
    """On a resume the estimate is what is left of each run at its arm's cost: with every row stored
    but SAC's, the estimate is SAC's, not a share of all iterations at the average cost (a resume of
    the drawer + t-ball reproduction once said "about 6 min" with 2.4 h of SAC left)."""
    from planboot.experiments.reproduce import expected_seconds, iteration_seconds

    plan = plan_reproduction(tasks=["drawer"], seeds=2, baselines=["sac"], baseline_seeds=2)
    (e,) = plan.experiments
    rows = [
        {"task": "drawer", "init": i, "seed": s, "iteration": k} for i, s in e.runs() for k in range(e.iterations + 1)
    ]
    fresh = expected_seconds(plan, 2)
    assert fresh == pytest.approx(sum(iteration_seconds(e, i) * (e.iterations + 1) for i, _ in e.runs()) / 2)
    assert expected_seconds(plan, 2, rows) == 0.0
    sac = iteration_seconds(e, "sac")
    assert sac > 5 * iteration_seconds(e, "planner")
    # SAC's seed 0 done to iteration 9, seed 1 not started; everything else stored
    left = [r for r in rows if r["init"] != "sac" or (r["seed"] == 0 and r["iteration"] < 10)]
    want = sac * (e.iterations + 1 - 10 + e.iterations + 1) / 2
    assert expected_seconds(plan, 2, left) == pytest.approx(max(want, sac * (e.iterations + 1)))
    assert expected_seconds(plan, 1, left) == pytest.approx(sac * (2 * e.iterations + 2 - 10))


def test_the_time_left_counts_a_run_without_its_checkpoint_whole(tmp_path):
    """Rows copied without their checkpoints (published results in a fresh checkout) are recomputed
    from the run's start: the estimate counts that run whole, and the log line says so (it once
    said "about 172 min" for three rounds of 76-min SAC runs on 2 workers, counting 7 stored rows
    of two restarted runs as done)."""
    from planboot.experiments.reproduce import expected_seconds, iteration_seconds, restarted_runs, rows_done

    plan = plan_reproduction(tasks=["drawer"], seeds=1, baselines=["sac"], baseline_seeds=3, out=tmp_path)
    (e,) = plan.experiments
    store = RunStore(plan.run_dir(e))
    # planner, random and SAC seed 0 finished (no checkpoints kept); SAC seed 1 at 10 rows with its
    # checkpoint, seed 2 at 7 rows without
    rows = (
        [
            {"task": "drawer", "init": i, "seed": s, "iteration": k}
            for i, s in e.runs()
            if i != "sac" or s == 0
            for k in range(e.iterations + 1)
        ]
        + [{"task": "drawer", "init": "sac", "seed": 1, "iteration": k} for k in range(10)]
        + [{"task": "drawer", "init": "sac", "seed": 2, "iteration": k} for k in range(7)]
    )
    ckpt = store.checkpoint_path("sac", 1, 9)
    ckpt.parent.mkdir(parents=True)
    ckpt.write_bytes(b"")
    assert restarted_runs([(e, store)], rows) == {("drawer", "sac", 2)}
    sac = iteration_seconds(e, "sac")
    n = e.iterations + 1
    assert expected_seconds(plan, 1, rows, restarted_runs([(e, store)], rows)) == pytest.approx(sac * (n - 10 + n))
    assert expected_seconds(plan, 1, rows) == pytest.approx(sac * (n - 10 + n - 7))  # without: 7 rows short
    # progress counts seed 2's stored rows only as its recomputation reaches them (a checkpoint each)
    restart = restarted_runs([(e, store)], rows)
    assert len(rows_done([(e, store)], rows, restart)) == len(rows) - 7
    ckpt2 = store.checkpoint_path("sac", 2, 3)
    ckpt2.parent.mkdir(parents=True)
    ckpt2.write_bytes(b"")
    assert len(rows_done([(e, store)], rows, restart)) == len(rows) - 3
    # a checkpoint left from before the recomputation began (--checkpoints all) says nothing of it
    old = store.checkpoint_path("sac", 2, 5)
    old.write_bytes(b"")
    os.utime(old, (1.0e9, 1.0e9))
    assert len(rows_done([(e, store)], rows, restart)) == len(rows) - 1  # taken at its word
    began = ckpt2.stat().st_mtime
    assert len(rows_done([(e, store)], rows, restart, began)) == len(rows) - 3  # only what came since
    ckpt.unlink()  # now seed 1 restarts too
    assert restarted_runs([(e, store)], rows) == {("drawer", "sac", 1), ("drawer", "sac", 2)}


def test_report_summarises_the_rows_a_run_holds_and_runs_nothing(reference, tmp_path, capsys):
    """--report: the same summary as the run's from its complete rows, also while a reproduction
    holds the directory; a run cut short listed as incomplete; an arm the command adds listed as not
    run; config.json untouched; a different experiment or no run directory refused in one line."""
    import shutil

    from planboot.cli import main
    from planboot.errors import RunDirectoryError
    from planboot.experiments.reproduce import report, results_table, summary_markdown

    src, summary = reference
    out = tmp_path / "copy"
    shutil.copytree(src, out)
    (out / "summary.json").unlink()
    config = (out / "tball" / "config.json").read_bytes()
    with RunStore(out / "tball").lock():  # a reproduction still running there: read, not refused
        again = report(plan_reproduction(out=out, **TINY), log=lambda *a: None)
    assert again["incomplete"] == [] and json.loads((out / "summary.json").read_text()) == again
    assert json.dumps(again["tasks"], sort_keys=True) == json.dumps(summary["tasks"], sort_keys=True)
    # random's seed 1 stopped after iteration 1 (2 of 4 rows)
    lines = (out / "tball" / "results.csv").read_text().splitlines(keepends=True)
    keep = [ln for ln in lines if not (",random,1," in ln and int(ln.split(",")[3]) >= 2)]
    assert len(keep) == len(lines) - 2
    (out / "tball" / "results.csv").write_text("".join(keep))
    part = report(plan_reproduction(out=out, **TINY), log=lambda *a: None)
    assert part["incomplete"] == [{"task": "tball", "init": "random", "seed": 1, "rows": 2, "of": 4}]
    arm = part["tasks"]["tball"]["arms"]["tball/random"]
    seed0 = next(
        r for r in RunStore(out / "tball").rows() if (r["init"], r["seed"], r["iteration"]) == ("random", 0, 3)
    )
    assert arm["final_mean"] == pytest.approx(seed0["normalized_return"], rel=1e-12)  # seed 1 never got there
    assert "- tball/random/seed 1: 2 of 4 rows" in (out / "summary.md").read_text()
    assert "| tball | random → PI²-CMA | 1 of 2 |" in (out / "summary.md").read_text()  # final columns: 1 seed
    line = next(ln for ln in (out / "summary.md").read_text().splitlines() if ln.startswith("| tball | random"))
    assert "| 0/1 (+1 under way): not reached |" in line  # seed 1 is not known to miss 0.8
    # seed 1 not begun: its arm is still one of 2 seeds, not "1" (the seeds that have rows)
    (out / "tball" / "results.csv").write_text("".join(ln for ln in lines if ",random,1," not in ln))
    part = report(plan_reproduction(out=out, **TINY), log=lambda *a: None)
    assert part["incomplete"] == [{"task": "tball", "init": "random", "seed": 1, "rows": 0, "of": 4}]
    assert part["tasks"]["tball"]["arms"]["tball/random"]["seeds"] == 1
    assert "| tball | random → PI²-CMA | 1 of 2 |" in (out / "summary.md").read_text()
    assert "| tball | random → PI²-CMA | 1 of 2 |" in results_table(part)
    # no seed at the final iteration yet: said so, with no nan (the final columns have no seed)
    (out / "tball" / "results.csv").write_text(
        "".join(ln for ln in lines if not (",random," in ln and int(ln.split(",")[3]) >= 2))
    )
    part = report(plan_reproduction(out=out, **TINY), log=lambda *a: None)
    md = (out / "summary.md").read_text()
    assert "| tball | random → PI²-CMA | 0 of 2 | " in md and "| no seed finished |" in md and "nan" not in md
    assert "| tball | random → PI²-CMA | 0 of 2 | no seed finished |" in results_table(part)
    # read back from summary.json (the unfinished arm's final mean is null there, nan in memory): the same tables
    stored = json.loads((out / "summary.json").read_text())
    assert results_table(stored) == results_table(part) and summary_markdown(stored) == md
    assert (out / "tball" / "config.json").read_bytes() == config
    # another experiment in the directory: refused, naming the difference
    with pytest.raises(
        RunDirectoryError, match=r"--report: .* holds a different experiment \(iterations: stored 3, requested 4\)"
    ):
        report(plan_reproduction(out=out, **{**TINY, "iterations": 4}), log=lambda *a: None)
    rc = main(["reproduce", "--tasks", "drawer", "--seeds", "2", "--report", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and "--report" in err and "drawer" in err and len(err.strip().splitlines()) == 1, err
    assert not (out / "drawer").exists()
    if importlib.util.find_spec("stable_baselines3") is not None:  # an arm the command adds: not run
        added = report(plan_reproduction(out=out, baselines=["ppo"], baseline_seeds=1, **TINY), log=lambda *a: None)
        assert {"task": "tball", "init": "ppo", "seed": 0, "rows": 0, "of": 4} in added["incomplete"]
        assert "tball/ppo" not in added["tasks"]["tball"]["arms"]
        assert "| tball | SB3 PPO (from scratch) | 0 of 1 (not run) | – |" in (out / "summary.md").read_text()
        assert "| tball | SB3 PPO (from scratch) | 0 of 1 | not run |" in results_table(added)
        assert (out / "tball" / "config.json").read_bytes() == config


def test_overrides_are_set_in_every_task_and_recorded():
    given = ["pi2cma.eliteness=5", "reward.c=50"]
    plan = plan_reproduction(tasks=["drawer", "tball"], quick=True, overrides=given)
    assert [(e.task.pi2cma.eliteness, e.task.reward.c, e.overrides) for e in plan.experiments] == [
        (5.0, 50.0, tuple(given))
    ] * 2
    assert all(e.to_dict()["overrides"] == given for e in plan.experiments)
    # the rest as without them (the quick budgets too), and no "overrides" key without any
    plain = plan_reproduction(tasks=["drawer", "tball"], quick=True)
    assert [e.iterations for e in plan.experiments] == [e.iterations for e in plain.experiments]
    assert all("overrides" not in e.to_dict() and e.task.pi2cma.eliteness == 10.0 for e in plain.experiments)


@pytest.mark.parametrize(
    "args, words",
    [
        (["--tasks", "drawer,drawer"], ["--tasks", "each task once"]),
        (["--tasks", "nosuch"], ["task", "nosuch"]),
        (["--suite", "kitchen", "--engine", "bullet"], ["engine", "'bullet'", "suite's own env"]),
        (["--seeds", "0"], ["--seeds", "0"]),
        (["--executor", "slurm"], ["--executor", "slurm"]),
        (["--address", "ray://x:1"], ["--address", "--executor ray"]),
        (["--tasks", "drawer", "--contexts", "3"], ["--contexts", "3", "[variation]"]),
        (["--tasks", "drawer-varied", "--contexts", "0"], ["--contexts", "got 0", "1..100000"]),
    ],
)
def test_bad_reproduce_arguments_get_one_line(tmp_path, args, words):
    r = subprocess.run(
        [sys.executable, "-m", "planboot.cli", "reproduce", *args, "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    for w in words:
        assert w in lines[0]
    assert not (tmp_path / "o").exists()
