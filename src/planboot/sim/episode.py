"""What an episode is, for every env planboot's learners run: the result of one, the rules that score
it, and the protocol an env implements to run whole episodes.

* :class:`Trajectory`: one episode's result, returned whole: what was observed and done, the
  rewards, whether it succeeded, whether a free object left its rest, and a failure if there was one.
* :class:`FaultPenalty`: the one rule that scores an episode whose simulation failed (or whose
  command a robot refused), and :func:`idle_reward`, its reward (the normaliser's too).
* :class:`EpisodicEnv`: the protocol of an env that runs whole episodes, a desired trajectory
  (:meth:`~EpisodicEnv.run_trajectory`, what a DMP sends) or open-loop joint velocities
  (:meth:`~EpisodicEnv.run_velocities`, what ``experiments.rollouts.idle_return`` sends).
  :class:`~planboot.sim.env.PlanbootEnv` (the simulator) and
  :class:`~planboot.robot.interface.RobotEnv` (a robot, one request per episode) implement it.
* :func:`run_policy`: one episode of a feedback policy ``act(obs, step)`` in a *stepped* env
  (gymnasium's ``reset`` / ``step``): what the MLP and SB3 arms run, and how ``PlanbootEnv`` runs
  the two episodic commands. A robot is not stepped: it streams no state back during an episode.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:
    from planboot.tasks.spec import TaskSpec

log = logging.getLogger("planboot")


def idle_reward(task: TaskSpec) -> float:
    """The reward of a step that does nothing with the object at its start, ``-c (q_O* - q_O,start)²``
    (no action cost): what every step of the zero-velocity policy scores while the object stays put,
    and what :class:`FaultPenalty` scores a failed step and each one after it."""
    return -float(task.reward.c) * (float(task.object.goal) - float(task.object.start)) ** 2


@dataclass(frozen=True)
class FaultPenalty:
    """The one rule for an episode whose simulation failed at step ``f`` (0-based; a stream a robot
    refused before it was sent fails at step 0): step ``f`` and every step after it, to the end of the
    episode, score ``step_reward`` (:func:`idle_reward`), as if the arm had done nothing from there
    on (normalised return 0 from the fault on). Applied to a whole episode (:meth:`score`:
    :func:`run_policy`, ``RobotEnv``), step by step (``step_reward``: ``PlanbootEnv.step``'s failed
    step, ``experiments.sb3.FixedLength``'s steps after it) or to a path cut at the fault
    (:meth:`fold`: ``MLPLearner``'s NPG / DAPG paths)."""

    step_reward: float

    def score(self, rewards: np.ndarray, n_valid: int) -> None:
        """Score ``rewards`` (the episode's, in place) of an episode that failed at step ``n_valid - 1``
        (``n_valid = 0``: nothing was executed)."""
        rewards[max(n_valid - 1, 0) :] = self.step_reward

    @staticmethod
    def fold(rewards: np.ndarray, n_valid: int) -> np.ndarray:
        """The rewards of the ``n_valid`` steps simulated of a scored episode (:meth:`score`), the last
        one carrying the sum of the rest: a path that ends at the fault with the same return."""
        out = rewards[:n_valid].copy()
        out[-1] += rewards[n_valid:].sum()
        return out


@dataclass
class Trajectory:
    """What one episode did, returned whole: ``obs[i]`` is seen before ``actions[i]``;
    ``rewards[i]``, ``q_object[i]`` after it.

    After a failure at step ``n_valid - 1`` the observations and ``q_object`` repeat the last sane
    state, the actions are 0 and the rewards are :class:`FaultPenalty`'s."""

    obs: np.ndarray  # (N, n_obs)
    actions: np.ndarray  # (N, d): as the policy gave them, before the env clips them to the velocity limits
    # (a policy gradient needs the log-likelihood of what it sampled); the reward's action cost is on the
    # clipped velocity the arm was sent. The tracking controller clips itself: there they are what was sent.
    rewards: np.ndarray  # (N,)
    q_object: np.ndarray  # (N,)
    left_rest: bool | None = None  # at the end: a free object off its support (None: articulated)
    fault: str | None = None  # the simulation failed (see PlanbootEnv): what, and at which step
    n_valid: int | None = None  # steps actually simulated (N unless there was a fault)
    success: bool | None = None  # the task's success criterion at the end (None: the env reports none)
    q_robot_final: np.ndarray | None = None  # (d,) the arm after the last step (run_policy's; None: not reported)


@runtime_checkable
class EpisodicEnv(Protocol):
    """An env that runs whole episodes from the task's start (or ``start``: reset options, a
    ``q_robot`` to start from) and returns each one's :class:`Trajectory` (rewards, success,
    left-rest and failure together). What the DMP learner, ``experiments.rollouts.track`` /
    ``idle_return`` / ``demo_transitions`` and ``experiments.ppb`` use; ``PlanbootEnv`` and
    ``RobotEnv`` implement it.

    Attributes
    ----------
    task : TaskSpec
    n_joints : int
        Arm joints ``d``.
    max_steps : int
        Control steps of an episode (``task.n_steps``).
    dt : float
        The control step, s.
    velocity_limits : numpy.ndarray
        (d,) rad/s: what every command is clipped to.
    idle_reward : float
        :func:`idle_reward` of the task (the normaliser ``R_idle`` is ``max_steps`` of it).
    limiter : sim.limits.RateLimiter or None
        ``[safety] learning``'s rate limiter, applied to every command the env sends (its counts
        are the learners' statistics), or None: no limiter here (a robot limits on its own side).
    """

    task: TaskSpec
    n_joints: int
    max_steps: int
    dt: float
    velocity_limits: np.ndarray
    idle_reward: float
    limiter: Any

    def world_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) position limits of the arm joints."""

    def run_trajectory(
        self,
        y: np.ndarray,
        yd: np.ndarray,
        gain: float,
        start: dict | None = None,
        on_step: Callable[[int], None] | None = None,
    ) -> Trajectory:
        """Track the desired trajectory ``y``, ``yd`` (N, d) for N steps with
        ``a_t = clip(yd_t + gain (y_t - q_R,t))`` (:func:`tracking_controller`)."""

    def run_velocities(
        self, velocities: np.ndarray, start: dict | None = None, on_step: Callable[[int], None] | None = None
    ) -> Trajectory:
        """Send the open-loop joint velocities (N, d) for N steps (clipped to the velocity limits)."""

    def close(self) -> None:
        """Release the simulator or the connection."""


def tracking_controller(y: np.ndarray, yd: np.ndarray, gain: float, velocity_limits: np.ndarray):
    """The tracking controller as a feedback policy ``act(obs, i)``:
    ``a_i = clip(yd_i + gain (y_i - q_R,i), -velocity_limits, velocity_limits)``, ``q_R`` the first
    ``d`` entries of the observation: what a DMP sample or a planner demo is executed with (in the
    simulator, and on a robot by its runner)."""
    lim = np.asarray(velocity_limits, dtype=float)
    neg = -lim
    d = len(lim)
    # np.minimum(np.maximum()) is np.clip without its dispatch overhead (the same numbers)
    return lambda obs, i: np.minimum(np.maximum(yd[i] + gain * (y[i] - obs[:d]), neg), lim)


def run_policy(env, act, start: dict | None = None, n: int | None = None, on_step=None) -> Trajectory:
    """One episode of a feedback policy ``act(obs, step) -> action`` in the stepped env ``env``, ``n``
    steps (default: its horizon, ``env.max_steps``) from the task's start, or from ``start`` (reset
    options ``q_robot``, ``q_object``). ``on_step(step)`` is called after each step (rendering uses it).

    ``env`` is stepped as gymnasium's envs are (``reset(options=)``, ``step(a)``); it has
    ``n_joints``, ``max_steps``, ``idle_reward`` and an ``engine`` with ``object_left_rest()``. A
    step that fails terminates with ``info["fault"]``; the last step's ``info["success"]`` is the
    episode's success (``PlanbootEnv`` reports it at every step; None from an env that does not).

    The actions recorded are the policy's own (the env clips what it applies): a policy gradient
    needs the log-likelihood of what was sampled.

    If the simulation fails at step ``i`` (the env terminates, see ``PlanbootEnv``), the episode
    ends there: ``n_valid = i + 1``, ``fault`` says what failed, a warning is logged, and that step
    and the ones after it are scored by :class:`FaultPenalty` (the idle reward each: no action, the
    object where it last was sane).
    """
    obs, _ = env.reset(options=start)
    n = env.max_steps if n is None else n
    d = env.n_joints
    out = Trajectory(np.empty((n, len(obs))), np.empty((n, d)), np.empty(n), np.empty(n), n_valid=n)
    info: dict = {}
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
            out.obs[i + 1 :], out.actions[i + 1 :], out.q_object[i + 1 :] = obs, 0.0, obs[d]
            FaultPenalty(env.idle_reward).score(out.rewards, out.n_valid)
            log.warning(
                "planboot: simulation failed at %s; the episode is scored with the idle reward from there on", out.fault
            )
            break
    out.success = info.get("success")
    out.left_rest = env.engine.object_left_rest()
    out.q_robot_final = np.array(obs[:d], dtype=float)
    return out
