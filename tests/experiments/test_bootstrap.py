"""What the planner arm's numbers stand for: each seed plans its own demonstrations, the bootstrap's
own simulator episodes and planning time are counted, and the labels name the fit that ran."""

import dataclasses
import json

import numpy as np
import pytest

from planboot.experiments.learners import DMPLearner, method_label
from planboot.experiments.runner import SEED_STRIDE, demo_dir, make_experiment, run_experiment, task_for_seed
from planboot.experiments.store import RunStore
from planboot.planning.demo import DemoSet
from planboot.sim.env import PlanbootEnv
from planboot.tasks.spec import load_task


def _small(name, **demos):
    t = load_task(name)
    return dataclasses.replace(
        t, search=dataclasses.replace(t.search, rollouts=2), demos=dataclasses.replace(t.demos, **demos)
    )


@pytest.fixture(scope="module")
def tball_run(tmp_path_factory):
    """T-ball, planner arm, two seeds, one update: each seed plans its own demo in its run."""
    out = tmp_path_factory.mktemp("tball") / "run"
    exp = make_experiment(_small("tball"), ["planner", "random"], seeds=2, iterations=1, rollouts=2)
    res = run_experiment(exp, out, workers=2, log=lambda *a: None)
    return out, res


def test_each_seed_plans_its_own_demonstration(tball_run):
    out, res = tball_run
    sets = [DemoSet.load(out / "demos" / f"seed_{s}") for s in (0, 1)]
    assert [ds.report["planning_seed"] for ds in sets] == [0, SEED_STRIDE]
    assert [d.demos[0].report["seed"] for d in sets] == [0, SEED_STRIDE]
    # OMPL's approach differs with the planning seed (measured: 983 against 1085 samples)
    q0, q1 = sets[0].demos[0].q, sets[1].demos[0].q
    assert q0.shape != q1.shape or np.max(np.abs(q0 - q1)) > 1e-3
    rows = {(r["init"], r["seed"], r["iteration"]): r for r in RunStore(out).rows()}
    # so the planner arm's iteration 0 differs between seeds, the random arm's does not (no contact)
    assert rows[("planner", 0, 0)]["return"] != rows[("planner", 1, 0)]["return"]
    assert not (out / "demos" / "report.json").exists()  # no shared set was planned


def test_the_bootstrap_is_counted(tball_run):
    out, res = tball_run
    rows = {(r["init"], r["seed"], r["iteration"]): r for r in RunStore(out).rows()}
    for seed in (0, 1):
        # one demo executed, then the evaluation episode; an update adds 2 rollouts + 1 evaluation
        assert rows[("planner", seed, 0)]["episodes"] == 2 and rows[("planner", seed, 1)]["episodes"] == 5
        assert rows[("random", seed, 0)]["episodes"] == 1 and rows[("random", seed, 1)]["episodes"] == 4
    boot = json.loads((out / "summary.json").read_text())["tball/planner"]["bootstrap"]
    assert boot["shared"] is False and [p["seed"] for p in boot["per_seed"]] == [0, 1]
    for p in boot["per_seed"]:  # the planning time each seed's own demonstration set recorded
        planned = DemoSet.load(demo_dir(out, _small("tball"), "planner", p["seed"]))
        assert p["episodes"] == 1 and p["kept"] == 1 and p["planning_seconds"] == planned.report["planning_seconds"] > 0
    assert boot["planning_seconds_mean"] == pytest.approx(np.mean([p["planning_seconds"] for p in boot["per_seed"]]))
    assert "bootstrap" not in res["summary"]["tball/random"]
    assert boot["missing"] == []
    # a copy of the run directory without seed 1's demonstrations says so, and counts seed 0 only
    import shutil

    from planboot.experiments.runner import bootstrap_summary

    copy = out.parent / "copy_without_demos"
    shutil.copytree(out, copy)
    task = _small("tball")
    shutil.rmtree(demo_dir(copy, task, "planner", 1))
    part = bootstrap_summary(copy, task, "planner", [0, 1])
    assert part["missing"] == [1] and [p["seed"] for p in part["per_seed"]] == [0]
    assert part["per_seed"][0] == boot["per_seed"][0]


def test_shared_demos_plan_once_for_every_seed(tmp_path):
    task = _small("tball", shared=True)
    assert task_for_seed(task, 3) is task
    out = tmp_path / "run"
    exp = make_experiment(task, ["planner"], seeds=2, iterations=1, rollouts=2)
    res = run_experiment(exp, out, workers=1, log=lambda *a: None)
    assert DemoSet.exists(out / "demos") and not (out / "demos" / "seed_0").exists()
    rows = {(r["seed"], r["iteration"]): r for r in RunStore(out).rows()}
    assert rows[(0, 0)]["return"] == rows[(1, 0)]["return"]  # one demo, one fitted policy
    assert rows[(0, 0)]["episodes"] == 2
    assert res["summary"]["tball/planner"]["bootstrap"]["shared"] is True


def test_labels_name_the_fit_that_ran():
    lwr = load_task("drawer")
    ridge = dataclasses.replace(lwr, dmp=dataclasses.replace(lwr.dmp, fit="ridge"))
    assert method_label(lwr, "planner") == "planner → LWR → PI²-CMA"
    assert method_label(ridge, "planner") == "planner → ridge → PI²-CMA"
    assert method_label(ridge.to_dict(), "demo") == "demo → ridge → PI²-CMA"  # from a config.json
    assert method_label(ridge, "random") == "random → PI²-CMA"
    assert method_label(load_task("microwave"), "planner") == "planner → BC → DAPG"
    # without the demonstration term (λ0 = 0) the search is NPG from the cloned policy, and says so
    npg = load_task("microwave", ["npg.dapg_lambda0=0"])
    assert method_label(npg, "planner") == "planner → BC → NPG"
    assert method_label(npg.to_dict(), "demo") == "demo → BC → NPG"  # from a config.json
    assert method_label(load_task("microwave", ["npg.dapg_lambda0=0.1"]), "planner") == "planner → BC → DAPG"
    assert method_label(npg, "random") == "random → NPG"


def test_the_learner_fits_with_the_tasks_fit(tmp_path):
    """LWR (the paper's) and ridge regression are different fits of the same demo: both reproduce it
    within their error bounds, ridge closer (measured on the drawer's demo: README)."""
    task = _small("drawer")
    out = tmp_path / "run"
    run_experiment(make_experiment(task, ["planner"], seeds=1, iterations=1, rollouts=2), out, log=lambda *a: None)
    demos = DemoSet.load(out / "demos" / "seed_0")
    d = demos.demos[0]
    err = {}
    with PlanbootEnv(task) as env:
        for fit in ("lwr", "ridge"):
            t = dataclasses.replace(task, dmp=dataclasses.replace(task.dmp, fit=fit))
            dmp = DMPLearner(t, env).fit_policy(demos)
            assert dmp.config.fit_method == fit
            y, _, _ = dmp.rollout(1.0 / task.sim.physics_hz, len(d.t))
            err[fit] = float(np.sqrt(np.mean((y[0] - d.q) ** 2)))
    assert err["lwr"] < 1e-2 and err["ridge"] < 2e-3
    assert err["ridge"] < err["lwr"]
    cfg = json.loads((out / "config.json").read_text())["experiment"]["task"]
    assert cfg["dmp"]["fit"] == "lwr"
    assert json.loads((out / "summary.json").read_text())["drawer/planner"]["method"] == "planner → LWR → PI²-CMA"
