"""The microwave experiment with tiny budgets: ten noisy planner demos that each close the door
partway, a behaviour-cloned MLP ahead of a random one, DAPG steps of the size asked for, and runs
that resume bit for bit."""

import numpy as np
import pytest

from planboot.experiments.learners import MLPLearner
from planboot.experiments.ppb import run_ppb
from planboot.experiments.rollouts import progress, replay_demo
from planboot.sim.env import PlanbootEnv

TASK = "microwave"  # the conftest fixture `task` loads it with 4 rollouts per update


def test_ten_demos_are_distinct_and_each_closes_the_door_partway(task, demos):
    assert len(demos.demos) == 10 and demos.report["dropped"] == []
    starts = np.array([d.q[0] for d in demos.demos])
    grasps = np.array([d.report["noise"]["grasp"] for d in demos.demos])
    for i in range(10):
        for j in range(i + 1, 10):
            assert np.max(np.abs(starts[i] - starts[j])) > 1e-3 or np.max(np.abs(grasps[i] - grasps[j])) > 1e-4
    # demo 0 is the noise-free plan, the others are perturbed by the documented sigmas
    assert np.allclose(starts[0], task.robot.home) and np.allclose(grasps[0], 0.0)
    dev = (starts[1:] - np.asarray(task.robot.home)).ravel()
    assert 0.3 * task.demos.start_std < dev.std() < 2.0 * task.demos.start_std
    for d, ex in zip(demos.demos, demos.report["executed"]):
        # the plan is cut short where the arm's reach ends ...
        assert 0.3 < d.report["reached_fraction"] < 0.9
        # ... and executing it closes the door partway: neither untouched nor shut
        assert 0.5 < ex["executed_progress"] < 0.95, ex
    # all demos use one arm configuration (no elbow/wrist flips between them)
    pre = np.array([d.report["stages"]["robot_path"]["pregrasp_q"] for d in demos.demos])
    assert np.max(pre.max(axis=0) - pre.min(axis=0)) < 0.3


def test_recorded_pairs_are_what_the_robot_was_sent(task, demos):
    """Sending a demo's recorded actions open loop from its start reproduces its recorded states:
    the (state, action) pairs are the env's own, not a re-derivation of the plan."""
    k = 3
    obs, acts = demos.obs[demos.episode == k], demos.actions[demos.episode == k]
    with PlanbootEnv(task) as env:
        o, _ = env.reset(options={"q_robot": demos.demos[k].q[0]})
        seen = []
        for a in acts:
            seen.append(o)
            o, *_ = env.step(a)
    assert np.array_equal(np.array(seen), obs)
    # and replaying the plan itself closes the door as far as the recording says
    rep = replay_demo(task, demos.demos[k])
    assert rep["fraction_of_goal"] == pytest.approx(demos.report["executed"][k]["executed_progress"], abs=1e-9)
    assert 0.5 < rep["fraction_of_goal"] < 0.95 and 0.0 < rep["normalized_return"] < 0.6


def test_demo_pairs_are_env_actions_from_each_demos_start(task, demos):
    n = task.n_steps
    assert demos.obs.shape == (10 * n, 8) and demos.actions.shape == (10 * n, 7)
    with PlanbootEnv(task) as env:
        lim = env.velocity_limits
    assert np.all(np.abs(demos.actions) <= lim + 1e-12)
    for k, d in enumerate(demos.demos):
        first = demos.obs[demos.episode == k][0]
        assert np.allclose(first[:7], d.q[0], atol=1e-6)
        assert first[7] == pytest.approx(task.object.start, abs=1e-6)


def test_cloned_policy_is_ahead_of_random_at_iteration_0(engine_task, engine_demos):
    task, demos = engine_task, engine_demos
    planner = run_ppb(task, "planner", 0, 0, demos)
    random = run_ppb(task, "random", 0, 0, None)
    assert planner[0].normalized_return > 0.3
    assert abs(random[0].normalized_return) < 0.05
    # the clone pushes the door at least half way shut; the random policy never touches it
    assert progress(planner[0].object_final, task) > 0.5
    assert random[0].object_final == pytest.approx(task.object.start, abs=1e-3)


def test_dapg_update_takes_a_trust_region_step_with_the_demo_term(task, demos):
    with PlanbootEnv(task) as env:
        learner = MLPLearner(task, env)
        learner.init_policy("planner", demos, 0)
        assert learner.bc_report["nll_after"] < learner.bc_report["nll_before"] - 1.0
        before = learner.policy.get_flat_params()
        stats = learner.update(0, "planner", 0)
    delta = task.npg.step_size
    assert not stats["skipped"]
    assert delta / 4 < stats["kl"] < delta
    assert stats["demo_weight"] > 0 and stats["demo_grad_norm"] > 0
    assert stats["n_samples"] == task.search.rollouts * task.n_steps
    assert not np.array_equal(before.numpy(), learner.policy.get_flat_params().numpy())


@pytest.mark.parametrize("init", ["planner", "random"])
def test_mlp_run_resumes_bit_identically(engine_task, engine_demos, init):
    task, demos = engine_task, engine_demos
    d = demos if init == "planner" else None
    ckpts = {}
    full = run_ppb(task, init, 1, 2, d, on_iteration=lambda r, c: ckpts.__setitem__(r.iteration, c))
    resumed = run_ppb(task, init, 1, 2, d, resume=lambda: (1, ckpts[1]))
    assert [r.iteration for r in resumed] == [2]
    assert resumed[0] == full[2]


@pytest.mark.slow
def test_mlp_results_do_not_depend_on_the_worker_count(engine_task, engine_demos, tmp_path):
    task, demos = engine_task, engine_demos
    import dataclasses

    from planboot.experiments.runner import make_experiment, run_experiment
    from planboot.experiments.store import RunStore

    # one set of demos for both seeds, planned once (demos.shared): this test is about learning
    shared = dataclasses.replace(task, demos=dataclasses.replace(task.demos, shared=True))
    exp = make_experiment(shared, ["planner", "random"], seeds=2, iterations=1, rollouts=2)
    rows = {}
    for workers in (1, 2):
        out = tmp_path / f"w{workers}"
        demos.save(out / "demos")
        res = run_experiment(exp, out, workers=workers, log=lambda *a: None)
        rows[workers] = sorted(RunStore(out).rows(), key=lambda r: (r["init"], r["seed"], r["iteration"]))
        assert res["summary"]["microwave/planner"]["method"] == "planner → BC → DAPG"
        assert res["summary"]["microwave/random"]["method"] == "random → NPG"
    assert len(rows[1]) == 2 * 2 * 2
    assert rows[1] == rows[2]
    # every update's statistics are logged, identical whatever the worker count
    delta = task.npg.step_size
    for init in ("planner", "random"):
        for seed in (0, 1):
            ups = [RunStore(tmp_path / f"w{w}").updates(init, seed) for w in (1, 2)]
            assert ups[0] == ups[1] and [u["iteration"] for u in ups[0]] == [0]
            u = ups[0][0]
            assert not u["skipped"] and delta / 4 < u["kl"] < delta
            assert (u.get("demo_weight", 0.0) > 0) == (init == "planner")  # NPG has no demo term


def test_the_near_placement_is_a_builtin_task_that_plans():
    """microwave-near: the task's first placement, the arm 10 cm from the pre-grasp (README: the random
    arm's noise finds the door from there). Its demo needs almost no approach and closes the door
    partway when executed, like the far placement's."""
    import dataclasses

    import gymnasium as gym

    from planboot.experiments.ppb import collect_demos
    from planboot.tasks.spec import builtin_tasks, load_task

    assert "microwave-near" in builtin_tasks()
    near, far = load_task("microwave-near"), load_task("microwave")
    assert near.robot.home != far.robot.home and near.object == far.object and near.npg == far.npg
    one = dataclasses.replace(near, demos=dataclasses.replace(near.demos, n=1))
    ds = collect_demos(one, log=lambda *a: None)
    rp = ds.demos[0].report["stages"]["robot_path"]
    # joint-space length of the approach: measured 0.77 rad here, 3.34 from the far placement's upright start
    assert rp["approach_length"] < 1.0
    assert 0.5 < ds.report["executed"][0]["executed_progress"] < 1.0
    env = gym.make("planboot/MicrowaveCloseNear-v0")
    try:
        obs, _ = env.reset()
        np.testing.assert_allclose(obs[:7], near.robot.home)
    finally:
        env.close()
