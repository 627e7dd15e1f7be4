"""The Stable-Baselines3 arms (experiments.sb3): the budget grid, BC → PPO's initial policy, resume."""

from __future__ import annotations

import dataclasses
import json
import shutil

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from planboot.experiments import sb3 as sb3mod  # noqa: E402
from planboot.experiments.runner import make_experiment, run_experiment  # noqa: E402
from planboot.experiments.store import RunStore  # noqa: E402
from planboot.registry import method_label  # noqa: E402
from planboot.tasks.spec import load_task  # noqa: E402

QUIET = dict(log=lambda *a: None)


def _sorted(rows):
    return sorted(rows, key=lambda r: (r["init"], r["seed"], r["iteration"]))


def test_budget_grid_matches_the_planner_arm():
    task = load_task("drawer")  # 300 steps an episode, 1 demo
    task = dataclasses.replace(task, search=dataclasses.replace(task.search, rollouts=4))
    from planboot.sim.env import PlanbootEnv

    with PlanbootEnv(task) as env:
        ppo, sac, bc = (sb3mod.SB3Learner(task, env, i) for i in ("ppo", "sac", "bc-ppo"))
        for learner in (ppo, sac):
            learner._boot = learner.bootstrap_episodes(None)
        bc._boot = 1
    assert sb3mod.ppo_n_steps(task) == 2100 and ppo.hp["n_steps"] == 2100  # 2048 rounded to 7 episodes
    assert sac.bootstrap_episodes(None) == task.demos.n == 1
    # E(i) = 1 + 5 i + 1 episodes of 300 steps; PPO: whole rollouts of 2100 within it
    assert [sac.budget(i) for i in range(4)] == [600, 2100, 3600, 5100]
    assert [ppo.budget(i) for i in range(4)] == [0, 2100, 2100, 4200]
    assert [bc.budget(i) for i in range(3)] == [0, 0, 2100]  # (E(i) - 1) x 300: 300, 1800, 3300
    assert method_label(task, "ppo") == "SB3 PPO (from scratch)"
    assert method_label(task, "bc-ppo") == "planner → BC → SB3 PPO"


@pytest.mark.slow
def test_four_arms_compare_at_equal_episodes_and_resume_exactly(tmp_path, monkeypatch):
    # SAC learns after 200 random steps here (RL Zoo: 10 000), so that its updates and its replay
    # buffer are exercised and checkpointed in a budget of a few episodes; and on small networks
    # (RL Zoo: 256 x 256, batch 256, about 10 ms an update on one core): this tests the mechanics
    monkeypatch.setitem(
        sb3mod.HYPERPARAMETERS,
        "sac",
        {**sb3mod.HYPERPARAMETERS["sac"], "learning_starts": 200, "net_arch": [32, 32], "batch_size": 32},
    )
    task = load_task("drawer")
    inits = ["planner", "random", "ppo", "sac"]
    exp = make_experiment(task, inits, seeds=1, iterations=2, rollouts=6)
    full = tmp_path / "full"
    res = run_experiment(exp, full, **QUIET)
    assert res["failures"] == []
    rows = _sorted(RunStore(full).rows())
    assert len(rows) == 4 * 3
    by = {(r["init"], r["iteration"]): r for r in rows}
    for it in range(3):  # the planner arm's episodes at every row, demo execution included
        assert (
            by[("ppo", it)]["episodes"]
            == by[("sac", it)]["episodes"]
            == by[("planner", it)]["episodes"]
            == 1 + 7 * it + 1
        )
        assert by[("random", it)]["episodes"] == 7 * it + 1
    cfg = json.loads((full / "config.json").read_text())["experiment"]
    assert cfg["sb3"]["ppo"]["n_steps"] == 2100 and cfg["sb3"]["sac"]["learning_starts"] == 200
    assert cfg["sb3"]["sac"]["stable_baselines3"].startswith("2.")
    ups = {u["iteration"]: u for u in RunStore(full).updates("sac", 0)}
    # the update after row i trains to row i + 1's budget: E(i + 1) x 300 steps (9, 16 episodes)
    assert [ups[i]["timesteps"] for i in (0, 1)] == [2700, 4800]
    assert ups[0]["sb3_updates"] == 2700 - 200 and ups[1]["sb3_updates"] == 4800 - 200  # one per step after 200
    ppo_ups = RunStore(full).updates("ppo", 0)
    assert [u["timesteps"] for u in ppo_ups] == [2100, 4200]  # whole rollouts of 2100 within 2700, 4800
    assert [u["sb3_updates"] for u in ppo_ups] == [10, 20]  # n_epochs 10 per rollout
    # every row is a real evaluation, finite and at most 1 (in a budget of 16 episodes neither SB3
    # arm is expected to move the drawer: what they learn is measured by the reproduction, not here)
    assert all(np.isfinite(r["normalized_return"]) and r["normalized_return"] <= 1.0 for r in rows)
    assert "SB3 SAC (from scratch)" in {s["method"] for s in res["summary"].values()}

    # killed after iteration 0's row: the resumed run equals the uninterrupted one, row for row
    part = tmp_path / "part"
    shutil.copytree(full, part)  # what an identical run writes (a third of this test's time to recompute)
    store = RunStore(part)
    lines = store.results.read_text().splitlines(keepends=True)
    store.results.write_text("".join([lines[0]] + [ln for ln in lines[1:] if ln.split(",")[3] == "0"]))
    for ckpt in (part / "checkpoints").rglob("*.npz"):
        if ckpt.name != "iter_0000.npz":
            ckpt.unlink()
    run_experiment(make_experiment(task, inits, seeds=1, iterations=2, rollouts=6), part, workers=2, **QUIET)
    assert _sorted(store.rows()) == rows
    for init in ("ppo", "sac"):
        assert store.updates(init, 0) == RunStore(full).updates(init, 0)


def test_bc_ppo_starts_from_the_planner_arms_clone(tmp_path):
    # an MLP task: bc-ppo's row 0 is the planner arm's clone (the same BC, the same generators),
    # evaluated through PPO's actor in normalised actions: the same episode up to float32
    task = load_task("microwave")
    exp = make_experiment(task, ["planner", "bc-ppo"], seeds=1, iterations=1, rollouts=2)
    run_experiment(exp, tmp_path, **QUIET)
    rows = {r["init"]: r for r in RunStore(tmp_path).rows() if r["iteration"] == 0}
    assert rows["bc-ppo"]["episodes"] == rows["planner"]["episodes"]
    assert rows["planner"]["normalized_return"] > 0.2  # the clone closes the door part of the way
    # float32 weights in PPO's actor against the clone's float64: equal to far below any learning effect
    assert rows["bc-ppo"]["normalized_return"] == pytest.approx(rows["planner"]["normalized_return"], abs=1e-4)
    assert rows["bc-ppo"]["object_final"] == pytest.approx(rows["planner"]["object_final"], abs=1e-4)
    assert not (tmp_path / "demos_recorded").exists()
    assert len(list((tmp_path / "demos" / "seed_0").glob("demo_*.npz"))) >= 1  # planned once, shared


def test_missing_sb3_is_named_in_one_line(monkeypatch):
    import builtins

    real = builtins.__import__

    def no_sb3(name, *a, **k):
        if name.startswith("stable_baselines3"):
            raise ImportError(name)
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_sb3)
    from planboot.errors import ConfigError

    with pytest.raises(ConfigError) as e:
        make_experiment(load_task("drawer"), ["planner", "sac"])
    assert "\n" not in str(e.value) and ".[sb3]" in str(e.value) and "sac" in str(e.value)


def test_fixed_length_scores_a_failed_episode_as_every_arm_does(monkeypatch):
    """FixedLength: after a failed step the episode goes on to the horizon, frozen, without stepping
    the simulation, each step scored by the task's FaultPenalty: the same rewards as run_policy's
    scored episode (the other arms'), so a training episode is always the horizon long."""
    from planboot._bullet import pybullet as p
    from planboot.sim.bullet import World
    from planboot.sim.env import PlanbootEnv, StandardEnv
    from planboot.sim.episode import run_policy

    calls = [0]
    original = World.step

    def step(self, n=1):  # NaN in the arm's state on the 41st call: control step 40
        calls[0] += 1
        original(self, n)
        if calls[0] == 41:
            p.resetJointState(self.robot, self.arm_joints[1], float("nan"), 0.0, physicsClientId=self.client)

    monkeypatch.setattr(World, "step", step)
    task = load_task("drawer")
    with PlanbootEnv(task) as inner:
        env = sb3mod.FixedLength(StandardEnv(inner), task.n_steps, inner.penalty)
        obs, _ = env.reset()
        rewards, frozen = [], None
        for t in range(task.n_steps):
            o, r, terminated, truncated, info = env.step(np.zeros(7, dtype=np.float32))
            rewards.append(r)
            assert not terminated and truncated == (t == task.n_steps - 1)
            if t == 40:
                assert "fault" in info
                frozen = o
            elif t > 40:
                assert info["padded"] and not info["success"]
                np.testing.assert_array_equal(o, frozen)
        assert calls[0] == 41  # nothing was simulated after the failed step
    calls[0] = 0
    with PlanbootEnv(task) as env:
        scored = run_policy(env, lambda obs, i: np.zeros(7))
    assert scored.n_valid == 41
    np.testing.assert_array_equal(np.array(rewards), scored.rewards)
    assert np.all(scored.rewards[40:] == env.penalty.step_reward)
