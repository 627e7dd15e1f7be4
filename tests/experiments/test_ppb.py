"""Algorithm 1 end to end with tiny budgets: the planner init is ahead, search improves it, and the
numbers do not depend on interruption or worker count."""

import numpy as np
import pytest

from planboot.experiments.learners import DMPLearner
from planboot.experiments.ppb import run_ppb
from planboot.experiments.rollouts import idle_return, normalized_return
from planboot.experiments.runner import make_experiment, run_experiment
from planboot.experiments.store import RunStore
from planboot.sim.env import PlanbootEnv

TASK = "drawer"  # the conftest fixture `task` loads it with 4 rollouts per update


def test_idle_return_is_the_formula(engine_task):
    task = engine_task
    with PlanbootEnv(task) as env:
        r = idle_return(env)
    o = task.object
    assert r == pytest.approx(-task.reward.c * (o.goal - o.start) ** 2 * task.n_steps, rel=1e-4)
    assert normalized_return(r, r) == 0.0
    assert normalized_return(0.0, r) == 1.0


def test_fitted_dmp_reproduces_demo(task, demos):
    with PlanbootEnv(task) as env:
        dmp = DMPLearner(task, env).fit_policy(demos)
    d = demos.demos[0]
    y, _, _ = dmp.rollout(1.0 / task.sim.physics_hz, len(d.t))
    rmse = np.sqrt(np.mean((y[0] - d.q) ** 2))
    assert rmse < 5e-3


def test_planner_ahead_of_random_and_search_improves(engine_task, engine_demos):
    task, demos = engine_task, engine_demos
    planner = run_ppb(task, "planner", 0, 2, demos)
    random = run_ppb(task, "random", 0, 2, None)
    assert planner[0].normalized_return > 0.5
    assert abs(random[0].normalized_return) < 0.05
    assert planner[0].normalized_return > random[0].normalized_return + 0.4
    assert planner[0].object_final > 0.5 * task.object.goal
    # episodes count exploration + evaluation rollouts, and for the planner arm the demo executions
    assert len(demos.report["executed"]) == 1
    assert [r.episodes for r in planner] == [2, 7, 12]
    assert [r.episodes for r in random] == [1, 6, 11]
    # two PI²-CMA updates (4 rollouts each) already improve on the fitted policy
    assert max(r.normalized_return for r in planner[1:]) > planner[0].normalized_return


@pytest.mark.slow
def test_resume_equals_uninterrupted_and_workers_do_not_matter(engine_task, tmp_path):
    task = engine_task
    exp = make_experiment(task, ["planner", "random"], seeds=2, iterations=2, rollouts=3)
    full = tmp_path / "full"
    run_experiment(exp, full, workers=1, log=lambda *a: None)
    rows_full = RunStore(full).rows()
    assert len(rows_full) == 2 * 2 * 3

    # interrupted: keep only the rows up to iteration 0 of every run (as if killed after it)
    part = tmp_path / "part"
    exp1 = make_experiment(task, ["planner", "random"], seeds=2, iterations=2, rollouts=3)
    run_experiment(exp1, part, workers=1, log=lambda *a: None)
    store = RunStore(part)
    lines = store.results.read_text().splitlines(keepends=True)
    kept = [lines[0]] + [l for l in lines[1:] if l.split(",")[3] == "0"]
    store.results.write_text("".join(kept) + "planner,0,1,")  # and a torn last line
    for ckpt in (part / "checkpoints").rglob("*.npz"):  # killed before iteration 1's checkpoint
        if ckpt.name != "iter_0000.npz":
            ckpt.unlink()
    run_experiment(exp1, part, workers=2, log=lambda *a: None)
    rows_part = sorted(store.rows(), key=lambda r: (r["init"], r["seed"], r["iteration"]))
    rows_full = sorted(rows_full, key=lambda r: (r["init"], r["seed"], r["iteration"]))
    assert rows_part == rows_full
    # the search's statistics: one record per update, the resumed ones equal to the uninterrupted
    for init in ("planner", "random"):
        for seed in (0, 1):
            ups = RunStore(full).updates(init, seed)
            assert [u["iteration"] for u in ups] == [0, 1]
            assert all(u["updated"] and np.isfinite(u["cost_mean"]) for u in ups)
            assert RunStore(part).updates(init, seed) == ups
    assert (part / "curves.png").stat().st_size > 10_000


def test_torn_row_is_restored_from_its_checkpoint(task, tmp_path):
    """A power cut mid-row: the row comes back from the checkpoint written just before it, and
    nothing is recomputed; earlier rows are untouched."""
    from planboot.experiments.runner import run_one

    exp = make_experiment(task, ["planner"], seeds=1, iterations=2, rollouts=3)
    run_experiment(exp, tmp_path, workers=1, log=lambda *a: None)
    store = RunStore(tmp_path)
    text = store.results.read_text()
    lines = text.splitlines(keepends=True)
    assert len(lines) == 4
    store.results.write_text("".join(lines[:-1]) + lines[-1][: len(lines[-1]) // 2])  # torn
    assert [r["iteration"] for r in store.rows()] == [0, 1]
    assert run_one(exp.resolved_task(), "planner", 0, 2, str(tmp_path)) == 0  # nothing recomputed
    assert store.results.read_text() == text
    # a row never written at all (killed between checkpoint and row) comes back the same way
    store.results.write_text("".join(lines[:-1]))
    assert run_one(exp.resolved_task(), "planner", 0, 2, str(tmp_path)) == 0
    assert store.results.read_text() == text
