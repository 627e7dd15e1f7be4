"""The registered ids follow gymnasium's conventions (StandardEnv around PlanbootEnv): both env
checkers pass without a warning, the normalised action is the velocity limit times its clip, the
numbers are PlanbootEnv's, and the success flags, truncation and observation bounds hold."""

from __future__ import annotations

import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import planboot  # noqa: F401  (registers the envs)
from planboot.envs import ENV_IDS, EPISODE_STEPS
from planboot.errors import ConfigError
from planboot.sim.env import JOINT_MARGIN, UNBOUNDED, PlanbootEnv, StandardEnv, is_success, task_success
from planboot.tasks.spec import load_task

OWN = [i for i, t in ENV_IDS.items() if not t.startswith("kitchen-")]
KITCHEN = [i for i, t in ENV_IDS.items() if t.startswith("kitchen-")]


def _checked(env_id: str, full: bool = True, **kw) -> None:
    """gym.make, then gymnasium's env checker on its unwrapped env (the one it is meant for: gym.make
    adds TimeLimit, OrderEnforcing and PassiveEnvChecker) and SB3's on what gym.make returned, every
    warning an error."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make(env_id, **kw)
        try:
            assert isinstance(env.unwrapped, StandardEnv)
            gym_check_env(env.unwrapped, skip_render_check=not full, skip_close_check=not full)
            sb3_check_env(env, warn=True)
            assert env.action_space.dtype == np.float32 and env.observation_space.dtype == np.float32
            assert np.all(np.isfinite(env.observation_space.low)) and np.all(np.isfinite(env.observation_space.high))
        finally:
            env.close()


def test_every_shipped_task_is_registered_with_its_horizon():
    for env_id, task in ENV_IDS.items():
        spec = gym.spec(env_id)
        assert spec.entry_point == "planboot.envs:make_env" and spec.kwargs == {"task": task}
        assert spec.max_episode_steps == EPISODE_STEPS[task]
    for env_id, task in ENV_IDS.items():
        t = load_task(task)
        assert t.n_steps == EPISODE_STEPS[task]
        assert t.env_id == (env_id if env_id in OWN else "")  # a kitchen task file names no id (yet)


def test_registering_imports_no_simulator():
    code = (
        "import sys, gymnasium, planboot; assert 'planboot/KitchenMicrowave-v0' in gymnasium.registry; "
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('pybullet', 'mujoco', 'gymnasium_robotics')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("engine", ["bullet", "mujoco"])
@pytest.mark.parametrize("env_id", OWN)
def test_the_checkers_pass_on_planboots_tasks(env_id, engine):
    _checked(env_id, engine=engine)


@pytest.mark.parametrize("env_id", KITCHEN)
def test_the_checkers_pass_on_the_kitchen_tasks(env_id):
    # the render and close checks build two more suite envs (≈ 10 s): on one id only
    _checked(env_id, full=env_id == "planboot/KitchenMicrowave-v0")


@pytest.mark.parametrize("engine", ["bullet", "mujoco"])
def test_the_normalised_action_is_the_clipped_fraction_of_the_velocity_limit(engine):
    std = gym.make("planboot/DrawerOpen-v0", engine=engine)
    raw = PlanbootEnv("drawer", engine=engine)
    try:
        lim = np.asarray(load_task("drawer").robot.velocity_limits)
        np.testing.assert_array_equal(std.get_wrapper_attr("velocity_limits"), lim)
        obs, _ = std.reset(seed=0)
        obs_raw, _ = raw.reset(seed=0)
        assert obs.dtype == np.float32 and np.array_equal(obs, obs_raw.astype(np.float32))
        mixed = np.array([-3.0, -1.0, -0.5, 0.0, 0.25, 1.0, 2.0])
        for a, rad_s in [
            (np.ones(7), lim),
            (np.full(7, 2.0), lim),
            (-np.ones(7), -lim),
            (mixed, np.clip(mixed, -1, 1) * lim),
        ]:
            for _ in range(3):
                obs, r, term, trunc, info = std.step(a.astype(np.float32))
                obs_raw, r_raw, term_raw, trunc_raw, _ = raw.step(rad_s)
                np.testing.assert_array_equal(info["action"], rad_s)  # what PlanbootEnv was sent
                assert np.array_equal(obs, obs_raw.astype(np.float32)) and r == r_raw
                assert (term, trunc) == (term_raw, trunc_raw) == (False, False)
        assert np.abs(obs_raw[:7] - load_task("drawer").robot.home).max() > 0.1  # the arm did move
    finally:
        std.close()
        raw.close()


def test_float64_actions_and_a_bad_action_dtype():
    env = gym.make("planboot/TBall-v0", action_dtype="float64")
    try:
        assert env.action_space.dtype == np.float64 and env.observation_space.dtype == np.float32
        env.reset()
        _, _, _, _, info = env.step(np.full(7, 0.5))
        np.testing.assert_array_equal(info["action"], 0.5 * np.asarray(load_task("tball").robot.velocity_limits))
    finally:
        env.close()
    for bad in ["int8", "float16", None, "fast"]:
        with pytest.raises(ConfigError, match=r"action_dtype: got .*; expected float32 or float64"):
            gym.make("planboot/DrawerOpen-v0", action_dtype=bad)


@pytest.mark.parametrize("env_id, engine", [("planboot/TBall-v0", "bullet"), ("planboot/MicrowaveClose-v0", "mujoco")])
def test_a_random_episode_stays_in_the_space_flags_success_and_truncates_at_n_steps(env_id, engine):
    env = gym.make(env_id, engine=engine)
    task = env.get_wrapper_attr("task")
    n = task.n_steps
    try:
        env.action_space.seed(1)
        obs, info = env.reset(seed=1)
        assert env.observation_space.contains(obs) and info["success"] is info["is_success"] is False
        for i in range(n):
            obs, r, term, trunc, info = env.step(env.action_space.sample())
            assert env.observation_space.contains(obs), (i, obs)
            assert not term, info.get("fault")
            assert trunc == (i == n - 1)
            assert type(info["success"]) is bool and info["success"] is info["is_success"]
            assert info["success"] == is_success(info["q_object"], task)
    finally:
        env.close()


def test_success_is_planboots_criterion_on_the_current_object_value():
    env = gym.make("planboot/DrawerOpen-v0")
    try:
        _, info = env.reset(options={"q_object": 0.28})  # within 10 % of the 0.30 m stroke of the goal
        assert info["success"] and info["is_success"]
        _, _, _, _, info = env.step(np.zeros(7, np.float32))
        assert info["success"] and abs(info["q_object"] - 0.28) < 0.003
        _, info = env.reset(options={"q_object": 0.26})
        assert not info["success"] and not info["is_success"]
    finally:
        env.close()


def test_the_kitchen_ids_report_the_suites_success():
    env = gym.make("planboot/KitchenSlideCabinet-v0")
    try:
        task = env.get_wrapper_attr("task")
        assert np.array_equal(env.get_wrapper_attr("velocity_limits"), np.full(7, 2.0))
        _, info = env.reset()
        assert info["success"] is False
        # the suite counts the slide done within BONUS_THRESH (0.3) of 0.37; planboot's criterion
        # (within 0.037) does not: the flag is the suite's
        env.reset(options={"q_object": 0.1})
        _, _, _, _, info = env.step(np.zeros(7, np.float32))
        assert info["success"] is info["is_success"] is True and not is_success(info["q_object"], task)
    finally:
        env.close()


def test_observation_bounds_are_the_sane_bounds_and_finite_without_them():
    raw = PlanbootEnv("drawer")
    try:
        lo, hi = raw.engine.joint_limits()
        env = StandardEnv(raw)
        np.testing.assert_array_equal(env.observation_space.low, np.r_[lo - JOINT_MARGIN, -0.3].astype(np.float32))
        np.testing.assert_array_equal(env.observation_space.high, np.r_[hi + JOINT_MARGIN, 0.6].astype(np.float32))
        assert env.env is raw and env.unwrapped is env
        # an object joint without limits (no sane range) gets ±UNBOUNDED, and an observation is clipped to it
        raw.engine.object_sane_range = lambda: (-np.inf, np.inf)
        raw._set_sane_bounds()
        env = StandardEnv(raw)
        assert (env.observation_space.low[7], env.observation_space.high[7]) == (-1e4, 1e4) == (-UNBOUNDED, UNBOUNDED)
        obs = env._observation(np.r_[raw.engine.robot_q(), 3 * UNBOUNDED])
        assert obs[7] == UNBOUNDED and env.observation_space.contains(obs)
    finally:
        raw.close()


def test_task_success_prefers_the_engines_own_criterion():
    task = load_task("drawer")

    class Own:
        def __init__(self, verdict):
            self.verdict = verdict

        def success(self):
            return self.verdict

    assert task_success(Own(None), task, 0.28) is True and task_success(Own(None), task, 0.0) is False
    assert task_success(Own(False), task, 0.30) is False and task_success(Own(True), task, 0.0) is True


def test_an_async_vector_env_of_two():
    envs = gym.make_vec("planboot/DrawerOpen-v0", num_envs=2, vectorization_mode="async")
    try:
        obs, info = envs.reset(seed=0)
        assert obs.shape == (2, 8) and obs.dtype == np.float32
        np.testing.assert_allclose(obs[0], obs[1])
        for _ in range(3):
            obs, r, term, trunc, info = envs.step(np.ones((2, 7), np.float32))
        assert obs.shape == (2, 8) and r.shape == (2,) and not term.any() and not trunc.any()
        assert info["is_success"].tolist() == [False, False] and np.array_equal(obs[0], obs[1])
        assert obs[0, 0] > load_task("drawer").robot.home[0]  # +1 moved joint 0 forward
    finally:
        envs.close()
