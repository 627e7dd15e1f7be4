"""Executing trajectories and policies in the env, and the quantities every experiment reports.

A desired joint trajectory (a DMP sample, a planner demo) is executed as joint-velocity commands
with a tracking term on its position, a_t = ẏ(t) + k (y(t) − q_R(t)), clipped to the velocity limits
(``sim.episode.tracking_controller``). The same controller turns demos into (state, action) pairs
for behaviour cloning. Whole episodes go through the env's
:class:`~planboot.sim.episode.EpisodicEnv` protocol (the simulator or a robot); a feedback policy
steps the env (``sim.episode.run_policy``, re-exported here with ``Trajectory``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from planboot import suites
from planboot.registry import FITTED, INIT_STREAMS, INITS  # noqa: F401 (FITTED, INITS: re-exported)
from planboot.sim.env import PlanbootEnv, is_success  # noqa: F401 (is_success: re-exported)
from planboot.sim.episode import EpisodicEnv, Trajectory, run_policy  # noqa: F401 (Trajectory, run_policy: re-exported)
from planboot.tasks.spec import TaskSpec

if TYPE_CHECKING:
    from planboot.planning.demo import Demo

# The inits, which are fitted to demonstrations, and each one's random-number stream are in
# planboot.registry. An arm fitted to recorded demonstrations ("demo", from --init demo:FILE) draws
# the planner arm's random numbers: the two differ only in their demonstrations (common random
# numbers), so a demo file exported by `planboot plan` and fed back reproduces the planner arm exactly.
# what a generator is for (the third element of its key)
POLICY_INIT, EXPLORATION, TORCH_INIT, CONTEXTS = 0, 1, 2, 3


def generator(seed: int, init: str, purpose: int, iteration: int = 0) -> np.random.Generator:
    """The one way experiments make randomness: a Generator keyed by what it is for.

    Keys are (run seed, init, purpose, iteration): a run resumed at iteration i draws exactly what
    an uninterrupted run draws there, whatever process it runs in.
    """
    return np.random.default_rng([int(seed), INIT_STREAMS[init], purpose, int(iteration)])


SEED_STRIDE = 1000  # planning seeds of run seed s: planning.seed + SEED_STRIDE s + k (k < demos.n <= 1000)


def task_for_seed(task: TaskSpec, seed: int) -> TaskSpec:
    """The task as run seed ``seed``'s planner sees it: planning seed ``planning.seed + 1000 seed``
    (unchanged for seed 0, and for every seed when ``demos.shared`` is set)."""
    if task.demos.shared or seed == 0:
        return task
    return dataclasses.replace(
        task, planning=dataclasses.replace(task.planning, seed=task.planning.seed + SEED_STRIDE * int(seed))
    )


@dataclass
class Rollouts:
    """Results of K episodes."""

    costs: np.ndarray  # (K, N) per-step costs = -r_t
    returns: np.ndarray  # (K,)
    object_final: np.ndarray  # (K,)
    left_rest: list  # (K,) a free object left its rest support (the ball the tee); None if articulated
    success: list  # (K,) each episode's success (Trajectory.success: the task's criterion at its end)
    faults: int = 0  # episodes whose simulation failed (scored with the penalty, sim.episode.FaultPenalty)
    planning_seconds: list | None = None  # (K,) planning before each episode (the replan arm's), s


def track(
    env: EpisodicEnv, y: np.ndarray, yd: np.ndarray, gain: float, start: dict | None = None, on_step=None
) -> Trajectory:
    """Track one desired joint trajectory (N, d) in ``env``: a_t = clip(ẏ(t) + k (y(t) − q_R(t)))
    (``env.run_trajectory``: in the simulator, or on a robot that runs the controller itself).

    The controller clips to the velocity limits itself, so the recorded actions are what the robot
    was sent. ``start``: reset options (``q_robot``; the simulator also takes ``q_object``).
    """
    return env.run_trajectory(y, yd, gain, start, on_step)


def demo_transitions(env: EpisodicEnv, demo: Demo, gain: float, on_step=None) -> Trajectory:
    """Execute a demo in the simulator from its own start state and record (state, action) pairs.

    The demo is sampled at the control rate over the env's horizon and tracked with the same
    controller the DMP policies use; what the robot was actually sent is the demo's action.
    """
    times = np.arange(env.max_steps) * env.dt
    y, yd = demo.sample(times)
    start = {"q_robot": demo.q[0]}
    if demo.report.get("context") is not None:  # planned in a varied task's scene: executed there
        start["context"] = demo.report["context"]
    return track(env, y, yd, gain, start=start, on_step=on_step)


def idle_return(env: EpisodicEnv) -> float:
    """R_idle: return of the zero-velocity policy from the start (the normaliser), one episode of
    zero velocities (``env.run_velocities``)."""
    # summed in order, step after step: np.cumsum's last entry (np.sum would sum pairwise)
    return float(np.cumsum(env.run_velocities(np.zeros((env.max_steps, env.n_joints))).rewards)[-1])


def normalized_return(ret: float, r_idle: float) -> float:
    """1 − R / R_idle: 0 = no better than standing still, 1 = at the goal at once with no effort."""
    return 1.0 - ret / r_idle


def progress(q_object: float, task: TaskSpec) -> float:
    """Fraction of the way from the object's start to its goal."""
    o = task.object
    return (q_object - o.start) / (o.goal - o.start)


def replay_demo(task: TaskSpec, demo: Demo, gui: bool = False) -> dict:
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
