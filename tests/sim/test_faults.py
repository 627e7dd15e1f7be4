"""A failed simulation step (NaN state, a joint far past its limit, an ejected object) ends the
episode with the documented penalty, is logged, and learning goes on with finite parameters."""

import dataclasses
import logging

import numpy as np
import pytest

from planboot._bullet import pybullet as p
from planboot.experiments.learners import make_learner
from planboot.experiments.rollouts import EXPLORATION, generator, run_policy
from planboot.sim.bullet import World
from planboot.sim.env import PlanbootEnv
from planboot.tasks.spec import load_task


def _corrupt_robot(env, value):
    w = env.engine
    p.resetJointState(w.robot, w.arm_joints[2], value, 0.0, physicsClientId=w.client)


def _place_ball(env, position):
    w = env.engine
    p.resetBasePositionAndOrientation(w.object, position, [0, 0, 0, 1], physicsClientId=w.client)


@pytest.mark.parametrize(
    "task_name, corrupt, says",
    [
        ("drawer", lambda env: _corrupt_robot(env, float("nan")), "non-finite"),
        ("drawer", lambda env: _corrupt_robot(env, env.engine.joint_limits()[1][2] + 1.0), "arm joint 2"),
        (
            "drawer",
            lambda env: p.resetJointState(
                env.engine.object, env.engine.obj.joint, 5.0, 0.0, physicsClientId=env.engine.client
            ),
            "far outside its range",
        ),
        ("tball", lambda env: _place_ball(env, [0.0, 80.0, 1.0]), "ejected"),
        ("tball", lambda env: _place_ball(env, [0.75, 0.0, -2.0]), "fell through the floor"),
    ],
)
def test_a_failed_step_ends_the_episode_with_the_idle_reward(task_name, corrupt, says):
    with PlanbootEnv(task_name) as env:
        start, _ = env.reset()
        for _ in range(3):
            sane, r, term, _, _ = env.step(np.zeros(env.n_joints))
            assert not term
        old_world = env.engine
        corrupt(env)
        obs, reward, terminated, _, info = env.step(np.zeros(env.n_joints))
        assert terminated and says in info["fault"] and info["fault"].startswith("step 3:")
        np.testing.assert_array_equal(obs, sane)  # the last sane observation, never NaN
        o = env.task.object
        assert reward == pytest.approx(-env.task.reward.c * (o.goal - o.start) ** 2)
        # the next episode starts in a rebuilt simulator, exactly where the first one started
        again, _ = env.reset()
        assert env.engine is not old_world
        np.testing.assert_allclose(again, start, atol=1e-12)
        assert not env.step(np.zeros(env.n_joints))[2]


def test_run_policy_scores_the_rest_of_the_horizon_and_logs(caplog):
    with PlanbootEnv("drawer") as env:

        def act(obs, i):
            if i == 10:
                _corrupt_robot(env, float("inf"))
            return np.zeros(env.n_joints)

        with caplog.at_level(logging.WARNING, logger="planboot"):
            tr = run_policy(env, act)
        assert tr.n_valid == 11 and "non-finite" in tr.fault
        assert np.all(np.isfinite(tr.obs)) and np.all(np.isfinite(tr.rewards))
        np.testing.assert_allclose(tr.rewards[10:], env.idle_reward)
        assert np.all(tr.actions[11:] == 0.0)
        assert any("simulation failed at step 10" in r.getMessage() for r in caplog.records)
        # a sane episode afterwards, identical to one in a fresh env
        again = run_policy(env, lambda obs, i: np.zeros(env.n_joints))
    assert again.fault is None and again.n_valid == env.max_steps
    with PlanbootEnv("drawer") as fresh:
        ref = run_policy(fresh, lambda obs, i: np.zeros(fresh.n_joints))
    np.testing.assert_array_equal(again.rewards, ref.rewards)


def _explode_on_call(monkeypatch, n_call):
    """World.step puts NaN in the arm's state on its ``n_call``-th call (in whichever World)."""
    calls = [0]
    original = World.step

    def step(self, n=1):
        calls[0] += 1
        original(self, n)
        if calls[0] == n_call:
            p.resetJointState(self.robot, self.arm_joints[1], float("nan"), 0.0, physicsClientId=self.client)

    monkeypatch.setattr(World, "step", step)
    return calls


def _small(name, rollouts):
    t = load_task(name)
    return dataclasses.replace(t, search=dataclasses.replace(t.search, rollouts=rollouts))


def test_pi2cma_update_survives_an_exploded_rollout(monkeypatch):
    from planboot.experiments.ppb import collect_demos

    task = _small("drawer", 4)
    demos = collect_demos(task, log=lambda *a: None)
    with PlanbootEnv(task) as env:
        learner = make_learner(task, env)
        learner.init_policy("planner", demos, 0)
        thetas = learner.search.ask(generator(0, "planner", EXPLORATION, 0))
        calls = _explode_on_call(monkeypatch, env.max_steps + 40)  # rollout 1, step 39
        ro = learner.rollout(thetas)
        assert ro.faults == 1 and calls[0] == 3 * env.max_steps + 40  # it stopped there
        np.testing.assert_allclose(ro.costs[1, 39:], -env.idle_reward)
        assert ro.costs[1, 38] != pytest.approx(-env.idle_reward)  # before it: the real cost
        assert np.all(np.isfinite(ro.costs))
        learner.search.tell(thetas, ro.costs)
        assert all(np.all(np.isfinite(v)) for k, v in learner.search.state_dict().items() if v.dtype.kind == "f")
        # learning goes on: the next update has no fault and finite parameters
        monkeypatch.undo()
        stats = learner.update(0, "planner", 1)
        assert stats["faults"] == 0
        assert all(np.all(np.isfinite(v)) for v in learner.state_dict().values() if v.dtype.kind == "f")


def test_npg_update_survives_an_exploded_rollout(monkeypatch):
    task = _small("microwave", 2)
    with PlanbootEnv(task) as env:
        learner = make_learner(task, env)
        learner.init_policy("random", None, 0)
        _explode_on_call(monkeypatch, 30)  # the first path ends at step 29
        seen = []
        real_update = learner.search.update
        monkeypatch.setattr(learner.search, "update", lambda paths: seen.append(paths) or real_update(paths))
        stats = learner.update(0, "random", 0)
        assert stats["faults"] == 1
        cut, whole = seen[0]
        # the failed path ends at the fault, its last reward carrying the rest of the horizon's penalty
        assert len(cut["rewards"]) == len(cut["observations"]) == len(cut["actions"]) == 30
        np.testing.assert_allclose(cut["t_frac"], np.arange(30) / env.max_steps)
        assert cut["rewards"][-1] == pytest.approx(env.idle_reward * (env.max_steps - 29))
        assert len(whole["rewards"]) == env.max_steps and "t_frac" not in whole
        for v in learner.state_dict().values():
            assert v.dtype.kind != "f" or np.all(np.isfinite(v))
        assert all(np.all(np.isfinite(t.detach().numpy())) for t in learner.policy.parameters())


def test_a_failed_episode_scores_the_same_through_the_robot_interface(monkeypatch):
    """The penalty has one rule (sim.episode.FaultPenalty): the same simulation failure, at the
    same step, gives the same rewards in a direct rollout and through RobotEnv(SimRobot)."""
    pytest.importorskip("zmq")
    from planboot.experiments.rollouts import track
    from planboot.robot.interface import RobotEnv, SimRobot

    task = load_task("drawer")
    n, d = task.n_steps, len(task.robot.home)
    yd = np.full((n, d), 0.05)  # a slow move: every sane step pays its action cost, unlike the idle reward
    y = np.asarray(task.robot.home, float) + task.control_dt * np.cumsum(yd, axis=0)
    _explode_on_call(monkeypatch, 41)  # World.step's 41st call: control step 40 of the episode
    with PlanbootEnv(task) as env:
        direct = track(env, y, yd, task.sim.tracking_gain)
        idle = env.idle_reward
    monkeypatch.undo()
    _explode_on_call(monkeypatch, 41)
    robot = RobotEnv(SimRobot(task), task)
    try:
        remote = track(robot, y, yd, task.sim.tracking_gain)
    finally:
        robot.close()
    assert direct.n_valid == remote.n_valid == 41 and "non-finite" in direct.fault and "non-finite" in remote.fault
    np.testing.assert_allclose(direct.rewards[40:], idle)
    np.testing.assert_array_equal(remote.rewards, direct.rewards)
    assert np.all(direct.rewards[:40] < idle)
