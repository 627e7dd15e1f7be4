"""Executing trajectories and policies in the env, and the quantities every experiment reports.

A desired joint trajectory (a DMP sample, a planner demo) is executed as joint-velocity commands
with a tracking term on its position, a_t = ẏ(t) + k (y(t) − q_R(t)), clipped to the velocity limits.
The same controller turns demos into (state, action) pairs for behaviour cloning.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from planboot import suites
from planboot.registry import FITTED, INIT_STREAMS, INITS  # noqa: F401 (FITTED, INITS: re-exported)
from planboot.sim.env import PlanbootEnv, is_success, score_failed_episode  # noqa: F401 (is_success: re-exported)
from planboot.tasks.spec import TaskSpec

if TYPE_CHECKING:
    from planboot.planning.demos import Demo

log = logging.getLogger("planboot")

# The inits, which are fitted to demonstrations, and each one's random-number stream are in
# planboot.registry. An arm fitted to recorded demonstrations ("demo", from --init demo:FILE) draws
# the planner arm's random numbers: the two differ only in their demonstrations (common random
# numbers), so a demo file exported by `planboot plan` and fed back reproduces the planner arm exactly.
# what a generator is for (the third element of its key)
POLICY_INIT, EXPLORATION, TORCH_INIT = 0, 1, 2


def generator(seed: int, init: str, purpose: int, iteration: int = 0) -> np.random.Generator:
    """The one way experiments make randomness: a Generator keyed by what it is for.

    Keys are (run seed, init, purpose, iteration): a run resumed at iteration i draws exactly what
    an uninterrupted run draws there, whatever process it runs in.
    """
    return np.random.default_rng([int(seed), INIT_STREAMS[init], purpose, int(iteration)])


@dataclass
class Rollouts:
    """Results of K episodes."""

    costs: np.ndarray  # (K, N) per-step costs = -r_t
    returns: np.ndarray  # (K,)
    object_final: np.ndarray  # (K,)
    left_rest: list  # (K,) a free object left its rest support (the ball the tee); None if articulated
    faults: int = 0  # episodes whose simulation failed (scored with the penalty, see run_policy)


@dataclass
class Trajectory:
    """What one episode recorded: obs[i] is seen before actions[i]; rewards[i], q_object[i] after."""

    obs: np.ndarray  # (N, n_obs)
    actions: np.ndarray  # (N, d), the clipped actions the robot was sent
    rewards: np.ndarray  # (N,)
    q_object: np.ndarray  # (N,)
    left_rest: bool | None = None  # at the end: a free object off its support (None: articulated)
    fault: str | None = None  # the simulation failed (see PlanbootEnv): what, and at which step
    n_valid: int | None = None  # steps actually simulated (N unless there was a fault)


def run_policy(env: PlanbootEnv, act, start: dict | None = None, n: int | None = None,
               on_step=None) -> Trajectory:
    """One episode of a feedback policy ``act(obs, step) -> action``, ``n`` steps (default: the
    horizon) from the task's start, or from ``start`` (reset options ``q_robot``, ``q_object``).
    ``on_step(step)`` is called after each step (rendering uses it).

    The actions recorded are the policy's own (the env clips what it applies): a policy gradient
    needs the log-likelihood of what was sampled.

    If the simulation fails at step ``i`` (the env terminates, see :class:`PlanbootEnv`), the episode
    ends there: ``n_valid = i + 1``, ``fault`` says what failed, a warning is logged, and the steps
    after it get the penalty: the idle reward each (no action, the object where it last was sane).
    """
    obs, _ = env.reset(options=start)
    n = env.max_steps if n is None else n
    d = env.n_joints
    out = Trajectory(np.empty((n, len(obs))), np.empty((n, d)), np.empty(n), np.empty(n), n_valid=n)
    for i in range(n):
        out.obs[i] = obs
        a = act(obs, i)
        obs, out.rewards[i], terminated, _, info = env.step(a)
        out.actions[i] = a
        out.q_object[i] = obs[d]
        if on_step is not None:
            on_step(i)
        if terminated:
            out.fault, out.n_valid = info["fault"], i + 1
            out.obs[i + 1:], out.actions[i + 1:], out.q_object[i + 1:] = obs, 0.0, obs[d]
            score_failed_episode(out.rewards, out.n_valid, env.idle_reward)
            log.warning("planboot: simulation failed at %s; the episode is scored with the idle "
                        "reward from there on", out.fault)
            break
    out.left_rest = env.engine.object_left_rest()
    return out


def track(env: PlanbootEnv, y: np.ndarray, yd: np.ndarray, gain: float, start: dict | None = None,
          on_step=None) -> Trajectory:
    """Track one desired joint trajectory (N, d) in ``env``: a_t = clip(ẏ(t) + k (y(t) − q_R(t))).

    The controller clips to the velocity limits itself, so the recorded actions are what the robot
    was sent. ``start``: see :func:`run_policy`. An env with ``track_episode`` (a robot,
    ``planboot.robot.interface.RobotEnv``) is handed the whole trajectory: the robot runs the controller.
    """
    episodic = getattr(env, "track_episode", None)  # a robot (planboot.robot.RobotEnv): one request per episode
    if episodic is not None:
        return episodic(y, yd, gain, start)
    lim = env.velocity_limits
    neg = -lim
    d = env.n_joints
    # np.minimum(np.maximum()) is np.clip without its dispatch overhead (the same numbers)
    return run_policy(env, lambda obs, i: np.minimum(np.maximum(yd[i] + gain * (y[i] - obs[:d]), neg), lim),
                      start, len(y), on_step)


def demo_transitions(env: PlanbootEnv, demo: "Demo", gain: float, on_step=None) -> Trajectory:
    """Execute a demo in the simulator from its own start state and record (state, action) pairs.

    The demo is sampled at the control rate over the env's horizon and tracked with the same
    controller the DMP policies use; what the robot was actually sent is the demo's action.
    """
    times = np.arange(env.max_steps) * env.dt
    y, yd = demo.sample(times)
    return track(env, y, yd, gain, start={"q_robot": demo.q[0]}, on_step=on_step)


def idle_return(env: PlanbootEnv) -> float:
    """R_idle: return of the zero-velocity policy from the start (the normaliser)."""
    episodic = getattr(env, "velocity_episode", None)  # a robot: the zero command as one episode
    if episodic is not None:
        # summed in order, as the loop below: the same float
        return float(np.cumsum(episodic(np.zeros((env.max_steps, env.n_joints))).rewards)[-1])
    env.reset()
    zero = np.zeros(env.n_joints)
    total = 0.0
    for _ in range(env.max_steps):
        total += env.step(zero)[1]
    return total


def normalized_return(ret: float, r_idle: float) -> float:
    """1 − R / R_idle: 0 = no better than standing still, 1 = at the goal at once with no effort."""
    return 1.0 - ret / r_idle


def progress(q_object: float, task: TaskSpec) -> float:
    """Fraction of the way from the object's start to its goal."""
    o = task.object
    return (q_object - o.start) / (o.goal - o.start)


def replay_demo(task: TaskSpec, demo: "Demo", gui: bool = False) -> dict:
    """Execute a demo in the simulator with the env's tracking controller, by contact alone.

    The demo is sampled at the control rate and tracked from its own start state for the whole
    horizon (the robot holds the demo's last configuration afterwards).
    """
    env = PlanbootEnv(task, gui=gui, engine=suites.of(task).make_engine)
    try:
        r_idle = idle_return(env)
        tr = demo_transitions(env, demo, task.sim.tracking_gain)
        total = float(tr.rewards.sum())
        q_obj = tr.q_object
        return {
            "object_final": float(q_obj[-1]),
            "left_rest": tr.left_rest,
            "fraction_of_goal": float(progress(q_obj[-1], task)),
            "object_max_fraction": float(np.max(progress(q_obj, task))),
            "return": total,
            "normalized_return": normalized_return(total, r_idle),
            "object_trajectory": q_obj,
        }
    finally:
        env.close()
