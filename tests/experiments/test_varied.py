"""A varied task end to end with tiny budgets (drawer-varied, issue 34): Algorithm 2 plans every
training scene, the contextual DMP reproduces each training demo and interpolates between two
scenes, the planner arm is ahead of planner-fixed on held-out scenes, ``planboot evaluate`` reads a
contexts file (and refuses a malformed one in one line), the replan arm reports its planning time,
and a varied run resumes bit for bit whatever the workers.

One small run serves most tests (``run``): drawer-varied with 4 training scenes, one seed, one
update of 3 rollouts, rows on 2 curve scenes: about 40 s on a free core, most of it Algorithm 2."""

from __future__ import annotations

import dataclasses
import json
import shutil
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from planboot import suites
from planboot.errors import PlanbootError
from planboot.experiments.demo_prep import demo_dir
from planboot.experiments.evaluate import evaluate_run, read_contexts
from planboot.experiments.learners import ContextualDMPLearner
from planboot.experiments.ppb import training_contexts
from planboot.experiments.runner import make_experiment, run_experiment
from planboot.experiments.store import RunStore
from planboot.planning.demo import DemoSet
from planboot.planning.demos import initial_mp_demos
from planboot.policies.dmp import DMP
from planboot.sim.env import PlanbootEnv
from planboot.tasks import variation
from planboot.tasks.spec import load_task

pytestmark = pytest.mark.slow

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from test_cli import run_cli  # noqa: E402

TASK = load_task("drawer-varied", ["demos.contexts=4", "variation.curve_contexts=2", "search.rollouts=3"])
QUIET = lambda *a: None  # noqa: E731


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("varied") / "run"
    exp = make_experiment(TASK, ["planner", "planner-fixed"], seeds=1, iterations=1, rollouts=3)
    run_experiment(exp, out, workers=1, log=QUIET)
    return out


@pytest.fixture(scope="module")
def demos(run):
    return DemoSet.load(demo_dir(run, TASK, "planner", 0))


def rollout(dmp: DMP, theta: np.ndarray) -> np.ndarray:
    y, _, _ = dmp.rollout_params(np.asarray(theta)[None, :], TASK.control_dt, TASK.n_steps)
    return y[0]


def own_fit(demo, learner) -> np.ndarray:
    """The trajectory of the scene's own LWR fit (what the map is fitted to)."""
    fit = DMP.fit(demo.t - demo.t[0], demo.q, learner.config)
    return rollout(fit, fit.get_params())


# ------------------------------------------------------------------------------------------------
# Algorithm 2 per scene
# ------------------------------------------------------------------------------------------------
def test_algorithm_2_plans_every_training_scene(demos, run):
    """ppb.collect_demos (the run's seed-0 demos): 4 scenes, the task file's and 3 drawn from the
    planning seed, each planned on the moved scene and executed there at least 90 % of the way."""
    rep = demos.report
    want = training_contexts(TASK)
    assert rep["contexts"] == want and len(want) == 4
    assert want[0] == {"object_position": [0.0, 0.0, 0.0], "object_yaw": 0.0}
    assert [d.report["context_index"] for d in demos.demos] == [0, 1, 2, 3]
    assert [d.report["context"] for d in demos.demos] == want
    assert len(rep["context_planning_seconds"]) == 4 and min(rep["context_planning_seconds"]) > 0
    assert [e["context_index"] for e in rep["executed"]] == [0, 1, 2, 3]
    assert min(e["executed_progress"] for e in rep["executed"]) >= 0.9
    # the scenes differ, and so do the plans: the pre-grasps are apart by more than the IK's tolerance
    pre = np.array([d.report["stages"]["robot_path"]["pregrasp_q"] for d in demos.demos])
    assert min(np.abs(pre[i] - pre[j]).max() for i in range(4) for j in range(i)) > 0.02
    # every kept demo's execution is counted: the planner arm's first row, 4 executions + 2 curve scenes
    rows = {(r["init"], r["iteration"]): r for r in RunStore(run).rows()}
    assert rows[("planner", 0)]["episodes"] == 4 + 2
    assert rows[("planner-fixed", 0)]["episodes"] == 1 + 2  # the nominal scene's demo only
    assert rows[("planner", 1)]["episodes"] == 4 + 2 + 3 + 2


# ------------------------------------------------------------------------------------------------
# The contextual DMP
# ------------------------------------------------------------------------------------------------
# measured: 4 scenes and 3 features (x, y, yaw): θ(c_m) is the scene's own fit but for the ridge
# (λ = 1e-6 on features in [-1, 1]); its rollout is within 1.5e-5 to 3.1e-5 rad of the scene's own
# LWR fit's (joint-space max over the episode)
INTERPOLATING = 1e-4  # rad
# measured: the same 4 scenes regressed on x and y alone (yaw dropped: 4 scenes > 2 features + 1),
# a least-squares fit that cannot pass through all 4: 0.032 to 0.070 rad off
LEAST_SQUARES = 0.15  # rad


def test_the_contextual_dmp_reproduces_each_training_demo(demos):
    """With n_features + 1 affinely independent scenes (here 4 for x, y, yaw) the linear map
    θ(c) = W φ(c) has as many unknowns per parameter as equations: it interpolates, and θ(c_m)'s
    rollout is the scene's own LWR fit's, to the ridge's pull. With more scenes than that (here: the
    same 4 scenes on 2 features), W is a least-squares fit and misses each scene by its residual."""
    contexts = [d.report["context"] for d in demos.demos]
    with PlanbootEnv(TASK) as env:
        learner = ContextualDMPLearner(TASK, env)
        learner.init_policy("planner", demos, 0)
        thetas = learner.search.map.params(learner.context_features(contexts))
        errors = [np.abs(rollout(learner.dmp, th) - own_fit(d, learner)).max() for th, d in zip(thetas, demos.demos)]
    assert max(errors) < INTERPOLATING, errors

    no_yaw = dataclasses.replace(TASK, variation=dataclasses.replace(TASK.variation, object_yaw=()))
    with PlanbootEnv(no_yaw) as env:
        ls = ContextualDMPLearner(no_yaw, env)
        ls.init_policy("planner", demos, 0)
        thetas = ls.search.map.params(ls.context_features(contexts))
        residual = [np.abs(rollout(ls.dmp, th) - own_fit(d, ls)).max() for th, d in zip(thetas, demos.demos)]
    assert max(residual) < LEAST_SQUARES, residual
    assert min(residual) > 100 * max(errors), (residual, errors)  # not exact: the map cannot pass through all 4


# measured: the map of the y = ±0.08 m scenes, at y = 0, is 0.035 rad (joint-space max over the
# episode, joint 3's; 0.020 at the end) from the y = 0 scene's own LWR fit, whose trajectories are
# 0.354 rad apart, and opens the drawer 94 % of the way (±0.04 m: 0.028 rad, 96 %). Not exact: the
# planned trajectory is not linear in y (the arm's inverse kinematics), the map is
MIDPOINT = 0.05  # rad


def test_the_map_interpolates_a_scene_between_two_training_scenes(demos):
    """Two scenes 0.16 m apart in y, planned by Algorithm 2 (their pre-grasp IK seeded by the task
    file's scene, as a run seeds every scene's): the map fitted on them alone gives at y = 0 (held
    out) a trajectory close to the one Algorithm 2 plans there, and it opens the drawer."""
    nominal = demos.demos[0]
    only_y = dataclasses.replace(
        TASK, variation=variation.VariationSpec(object_position=((0.0, 0.0), (-0.10, 0.10), (0.0, 0.0)))
    )
    planned = []
    for y in (-0.08, 0.08):
        ctx = {"object_position": [0.0, y, 0.0]}
        got, failures = initial_mp_demos(
            variation.task_at(only_y, ctx), world=suites.of(only_y), reference_demo=nominal
        )
        assert got, failures
        got[0].report["context"] = ctx
        planned.append(got[0])
    with PlanbootEnv(only_y) as env:
        learner = ContextualDMPLearner(only_y, env)
        learner.init_policy("planner", types.SimpleNamespace(demos=planned), 0)
        mid = learner.search.map.params(learner.context_features([{"object_position": [0.0, 0.0, 0.0]}]))[0]
        error = np.abs(rollout(learner.dmp, mid) - own_fit(nominal, learner)).max()
        # not the trivial case: the two scenes' own trajectories are far apart
        apart = np.abs(own_fit(planned[0], learner) - own_fit(planned[1], learner)).max()
        ev = learner.evaluate(contexts=[{"object_position": [0.0, 0.0, 0.0]}])
    assert error < MIDPOINT, error
    assert apart > 10 * error, (apart, error)
    assert ev.object_final[0] >= 0.9 * TASK.object.goal
    assert ev.success[0]


# ------------------------------------------------------------------------------------------------
# Evaluation on held-out scenes
# ------------------------------------------------------------------------------------------------
def test_planner_is_ahead_of_planner_fixed_on_held_out_scenes(run):
    """8 held-out scenes (evaluation seed 3): the contextual DMP of 4 scenes succeeds in more of
    them than the paper's method fitted on the task file's scene alone (measured here, 1 update of 3
    rollouts: 5 of 8 against 0 of 8; with `planboot run drawer-varied --init planner,planner-fixed
    --seeds 1 --iterations 2` and its 8 scenes, 8 of 8 against 4 of 8)."""
    contexts = variation.evaluation_contexts(TASK.variation, 8, 3)
    ev = evaluate_run(run, contexts, source="test", log=QUIET)
    s = ev["summary"]
    assert s["planner"]["episodes"] == s["planner-fixed"]["episodes"] == 8
    assert s["planner"]["success"] > s["planner-fixed"]["success"], (s["planner"], s["planner-fixed"])
    assert ev["in_range"] == [True] * 8
    assert s["planner"]["planning_seconds_per_episode"] is None  # learned arms plan nothing per episode
    stored = json.loads((run / "evaluation.json").read_text())
    assert stored["summary"]["planner"]["success"] == s["planner"]["success"]


def test_evaluate_reads_a_contexts_file_and_flags_one_out_of_range(run, tmp_path):
    f = tmp_path / "contexts.json"
    ctxs = [{"object_position": [0.01, -0.05, 0.0], "object_yaw": 0.1}, {"object_position": [0.1, 0.0, 0.0]}]
    f.write_text(json.dumps(ctxs))
    r = run_cli("evaluate", str(run), "--contexts", str(f), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    ev = json.loads((run / "evaluation.json").read_text())
    assert ev["contexts"] == ctxs
    assert ev["in_range"] == [True, False]  # x = +0.1 is beyond the task's +0.02: evaluated, flagged
    assert "1 outside the task's ranges, flagged" in r.stdout
    for init in ("planner", "planner-fixed"):
        eps = ev["episodes"][init]["0"]
        assert [e["context"] for e in eps] == ctxs and [e["in_range"] for e in eps] == [True, False]
        assert ev["summary"][init]["out_of_range_success"] is not None
    # --set widens the ranges the contexts are flagged against: now both are in range (the episodes
    # are the stored ones, evaluated once: only their flags change)
    wide = ["variation.object_position=[[-0.06, 0.12], [-0.1, 0.1], [0.0, 0.0]]"]
    ev = evaluate_run(run, read_contexts(f, TASK), source="test", overrides=wide, log=QUIET)
    assert ev["in_range"] == [True, True]
    assert all(e["in_range"] for e in ev["episodes"]["planner"]["0"])
    assert ev["summary"]["planner"]["out_of_range_success"] is None


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('{"object_yaw": 0.1}', r"^--contexts: got '.*bad\.json'; expected a non-empty JSON list of contexts"),
        ('[{"object_pose": [0, 0, 0]}]', r"^--contexts bad\.json\[0\]\.object_pose: unknown key; accepted keys are"),
        (
            '[{"object_position": [0.0, 0.0]}]',
            r"^--contexts bad\.json\[0\]\.object_position: got \[0\.0, 0\.0\]; expected a list of 3 finite numbers",
        ),
        (
            '[{}, {"object_yaw": "0.1"}]',
            r"^--contexts bad\.json\[1\]\.object_yaw: got '0\.1'; expected a finite number",
        ),
    ],
)
def test_a_malformed_contexts_file_is_refused_in_one_line(text, message, tmp_path):
    f = tmp_path / "bad.json"
    f.write_text(text)
    with pytest.raises(PlanbootError, match=message) as e:  # ConfigError or TaskError: both exit 2
        read_contexts(f, TASK)
    assert "\n" not in str(e.value)


def test_evaluate_refuses_a_malformed_contexts_file_exit_2(run, tmp_path):
    f = tmp_path / "bad.json"
    f.write_text('[{"object_position": [0.0, "x", 0.0]}]')
    before = (run / "evaluation.json").read_bytes() if (run / "evaluation.json").exists() else None
    r = run_cli("evaluate", str(run), "--contexts", str(f), cwd=tmp_path)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "bad.json[0].object_position" in lines[0] and "3 finite numbers" in lines[0], r.stderr
    assert "Traceback" not in r.stderr
    after = (run / "evaluation.json").read_bytes() if (run / "evaluation.json").exists() else None
    assert after == before  # nothing written


# ------------------------------------------------------------------------------------------------
# Resume, workers, and the replan arm
# ------------------------------------------------------------------------------------------------
def test_a_varied_run_resumes_bit_for_bit_with_other_workers(run, tmp_path):
    """The run (1 worker), killed after iteration 0 of each arm (its later rows and checkpoints
    gone, a torn last line) and resumed with 2 workers: the same results.csv and update records."""
    part = tmp_path / "part"
    shutil.copytree(run, part, ignore=shutil.ignore_patterns("evaluation*"))
    store = RunStore(part)
    lines = store.results.read_text().splitlines(keepends=True)
    kept = [lines[0]] + [line for line in lines[1:] if line.split(",")[3] == "0"]
    assert len(kept) == 3
    store.results.write_text("".join(kept) + "drawer-varied,planner,0,1,")
    for ckpt in (part / "checkpoints").rglob("*.npz"):
        if ckpt.name != "iter_0000.npz":
            ckpt.unlink()
    for ups in (part / "updates").glob("*.jsonl"):  # the update records of iteration 0 only
        ups.write_text(
            "".join(line for line in ups.read_text().splitlines(keepends=True) if json.loads(line)["iteration"] == 0)
        )
    assert not list(part.rglob("iter_0001.npz"))
    exp = make_experiment(TASK, ["planner", "planner-fixed"], seeds=1, iterations=1, rollouts=3)
    run_experiment(exp, part, workers=2, log=QUIET)
    # the same rows (the order of the lines is the order the arms finished in: 2 workers, either)
    assert sorted(store.results.read_text().splitlines()) == sorted(RunStore(run).results.read_text().splitlines())
    assert len(store.rows()) == 4
    assert len(list(part.rglob("iter_0001.npz"))) == 2  # iteration 1 recomputed, not restored
    for init in ("planner", "planner-fixed"):
        assert store.updates(init, 0) == RunStore(run).updates(init, 0)
        assert [u["iteration"] for u in store.updates(init, 0)] == [0]


def test_the_replan_arm_is_one_row_and_reports_its_planning_time(tmp_path):
    task = load_task("drawer-varied", ["variation.curve_contexts=1"])
    exp = make_experiment(task, ["replan"], seeds=1, iterations=3)
    run_experiment(exp, tmp_path / "run", workers=1, log=QUIET)
    rows = RunStore(tmp_path / "run").rows()
    assert [(r["init"], r["iteration"], r["episodes"]) for r in rows] == [("replan", 0, 1)]  # no learning
    assert rows[0]["success"] == 1.0  # the planner alone, in the first curve scene
    ev = evaluate_run(tmp_path / "run", variation.evaluation_contexts(task.variation, 1, 3), source="test", log=QUIET)
    s = ev["summary"]["replan"]
    assert s["planning_seconds_per_episode"] > 0
    assert s["success"] == 1.0
    assert ev["episodes"]["replan"]["0"][0]["planning_seconds"] == s["planning_seconds_per_episode"]


def test_an_evaluation_after_the_run_resumed_evaluates_the_final_policy(run, tmp_path):
    part = tmp_path / "part"
    shutil.copytree(run, part, ignore=shutil.ignore_patterns("evaluation*"))
    store = RunStore(part)
    lines = store.results.read_text().splitlines(keepends=True)
    store.results.write_text("".join([lines[0]] + [line for line in lines[1:] if line.split(",")[3] == "0"]))
    for ckpt in (part / "checkpoints").rglob("iter_0001.npz"):
        ckpt.unlink()
    contexts = variation.evaluation_contexts(TASK.variation, 1, 3)
    early = evaluate_run(part, contexts, source="test", log=QUIET)
    assert early["episodes"]["planner"]["0"][0]["iteration"] == 0  # the partial run's policy
    exp = make_experiment(TASK, ["planner", "planner-fixed"], seeds=1, iterations=1, rollouts=3)
    run_experiment(exp, part, workers=1, log=QUIET)
    late = evaluate_run(part, contexts, source="test", log=QUIET)
    assert late["episodes"]["planner"]["0"][0]["iteration"] == 1  # fails: the stored iteration-0 episodes
