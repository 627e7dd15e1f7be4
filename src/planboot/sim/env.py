"""Gymnasium environment over an :class:`~planboot.sim.engine.Engine` (whichever ``[sim] engine``
names: PyBullet by default; ``PlanbootEnv(task, engine="mujoco")`` or
``gymnasium.make("planboot/DrawerOpen-v0", engine="mujoco")`` picks another).

Two faces of the same MDP:

* :class:`PlanbootEnv`, in the paper's units (actions in rad/s, float64 observations without
  bounds): what planboot's learners and rollouts step;
* :class:`StandardEnv`, an env around it following gymnasium's conventions (actions in [-1, 1],
  float32 observations in finite bounds, ``info["is_success"]``): what the registered ids build
  (:func:`make_standard_env`, ``planboot.envs``), for any other client (SB3, vector envs).

Observation ``s_t = [q_R, q_O]`` (arm joint positions, object joint value); action: commanded arm
joint velocities, clipped to the task's velocity limits. Reward (paper, eq. 2)::

    r_t = -c ||q_O* - q_O||^2 - a_t^T R a_t,   R = action_weight * I

with ``q_O`` read after the step and ``a_t`` the clipped action. Every episode has the same fixed
number of control steps (``task.horizon`` seconds at ``task.sim.control_hz``); each control step
runs ``physics_hz / control_hz`` physics steps. The start state is fixed (robot home, object start),
so ``reset(seed=...)`` is deterministic; the seed only seeds ``self.np_random`` for API compliance.

**A failed simulation step** (NaN or infinite state, an arm joint more than ``JOINT_MARGIN`` beyond
its limit, the object's value outside the engine's ``object_sane_range()``, or a free object ejected
or fallen through the floor: ``object_escaped()``) ends the episode: ``step`` returns ``terminated=True``, the last sane
observation, ``info["fault"]`` saying what failed, and the idle reward ``-c (q_O* - q_O,start)^2``
for the step. :func:`planboot.sim.episode.run_policy` scores every remaining step of the
horizon with that same idle reward (:class:`~planboot.sim.episode.FaultPenalty`, the documented
penalty: the rest of the episode counts as doing nothing, normalised return 0 from the fault on)
and logs a warning. The next ``reset`` rebuilds the engine, so no state of the failed step survives
into the next episode.

With ``[safety] learning = true`` every action passes, after the clip, through a robot
controller's rate limiter on velocity and acceleration (:class:`~planboot.sim.limits.RateLimiter`,
``self.limiter``; None otherwise): what is applied, rewarded and recorded is what it lets through.

``PlanbootEnv`` is an :class:`~planboot.sim.episode.EpisodicEnv`: :meth:`PlanbootEnv.run_trajectory`
and :meth:`PlanbootEnv.run_velocities` run whole episodes and return each one's
:class:`~planboot.sim.episode.Trajectory` (rewards, success, left-rest, failure). Every ``step``'s
``info["success"]`` is :func:`task_success` on the state it returns (what the episode scores if it
ends there). :class:`RecordingEnv` keeps what its episodes did (``robot.interface.SimRobot``'s
measurements, ``robot.export.replay``'s trajectory).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from planboot.errors import ConfigError
from planboot.sim.engine import Engine, EngineFactory, make_engine
from planboot.sim.episode import FaultPenalty, Trajectory, idle_reward, run_policy, tracking_controller
from planboot.sim.limits import rate_limiter
from planboot.tasks import variation
from planboot.tasks.spec import TaskSpec, load_task, with_engine

log = logging.getLogger("planboot")
JOINT_MARGIN = 0.5  # rad (m for a prismatic arm joint) beyond a joint limit: the simulation failed
UNBOUNDED = 1.0e4  # rad or m: StandardEnv's observation bound for an entry without a sane range
ACTION_DTYPES = ("float32", "float64")  # StandardEnv's action_dtype


def task_reward(q_object, action: np.ndarray, goal: float, c: float, action_weight: float):
    """The paper's reward, -c (q_O* - q_O)² - w ‖a‖²; vectorised over leading axes of ``q_object`` /
    ``action`` (a float for a scalar ``q_object`` and one action: what ``PlanbootEnv.step`` returns)."""
    err = goal - q_object
    return -c * err * err - action_weight * np.add.reduce(action * action, axis=-1)


def is_success(q_final: float, task: TaskSpec) -> bool:
    """planboot's success criterion: the object ended within 10 % of the start-to-goal distance of its
    goal, ``|q_O* - q_O| <= 0.1 |q_O* - q_O,start|``."""
    o = task.object
    return abs(o.goal - q_final) <= 0.1 * abs(o.goal - o.start)


def task_success(engine: Engine, task: TaskSpec, q_object: float) -> bool:
    """Whether the episode run so far in ``engine`` succeeded, were it to end with the object at
    ``q_object``: the engine's own criterion where it has one (``Engine.success()``, e.g. a suite's
    bookkeeping), else planboot's (:func:`is_success`)."""
    own = engine.success()
    return bool(is_success(q_object, task)) if own is None else bool(own)


class PlanbootEnv(gym.Env):
    """The task's MDP. ``task`` is a :class:`TaskSpec` or the name/path of a task file. ``engine``:
    a name (``"bullet"``, ``"mujoco"``) overrides a planboot task's ``[sim] engine``; a factory
    ``engine(task, gui=...)`` builds the engine instead (a suite's task: its suite's,
    ``planboot.suites.of(task).make_engine``), again after a failed step. ``self.engine`` is the
    :class:`~planboot.sim.engine.Engine`; nothing here knows which one it is. ``penalty`` is the
    task's :class:`~planboot.sim.episode.FaultPenalty`, ``idle_reward`` its reward."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(
        self,
        task: TaskSpec | str = "drawer",
        gui: bool = False,
        render_mode: str | None = None,
        engine: str | EngineFactory | None = None,
    ):
        task = task if isinstance(task, TaskSpec) else load_task(task)
        self._make_engine: EngineFactory = engine if callable(engine) else make_engine
        self.task = task if callable(engine) else with_engine(task, engine)
        self.engine: Engine = self._make_engine(self.task, gui=gui)
        self.render_mode = render_mode
        n = self.engine.n_joints
        self.n_joints = n
        self.velocity_limits = np.asarray(self.task.robot.velocity_limits, dtype=float)
        self.action_space = gym.spaces.Box(-self.velocity_limits, self.velocity_limits, dtype=np.float64)
        self._neg_limits = -self.velocity_limits
        # a varied task's scene context (tasks.variation): its features end every observation
        self.variation = self.task.variation
        self.n_context = len(variation.feature_slots(self.variation))
        self.context: dict = variation.nominal(self.variation, self.task)
        self.scene: TaskSpec = self.task  # the task in the current episode's context
        self._placed: TaskSpec = self.task  # where the engine's object and fixtures are
        lo = np.full(n + 1 + self.n_context, -np.inf)
        hi = np.full(n + 1 + self.n_context, np.inf)
        self.observation_space = gym.spaces.Box(lo, hi, dtype=np.float64)
        self.goal = float(self.task.object.goal)
        self.c = float(self.task.reward.c)
        self.action_weight = float(self.task.reward.action_weight)
        self.substeps = self.task.substeps
        self.dt = self.task.control_dt
        self.max_steps = self.task.n_steps
        self._t = 0
        self._obs = np.zeros(n + 1 + self.n_context)
        self._obs[n + 1 :] = variation.features(self.variation, self.context)
        self._gui = gui
        self._set_sane_bounds()
        self._last_obs = self._observe()
        self._faulted = False
        self.idle_reward = idle_reward(self.task)
        self.penalty = FaultPenalty(self.idle_reward)
        # [safety] learning = true: every command sent goes through the robot controller's rate limiter
        self.limiter = rate_limiter(self.task)
        if self.limiter is not None and len(self.limiter.velocity) != n:
            raise ConfigError("safety.velocity_limits/acceleration_limits", len(self.limiter.velocity), f"{n} limits")

    def _set_sane_bounds(self) -> None:
        """(low, high) per observation entry beyond which the simulation has failed, as floats."""
        lower, upper = self.engine.joint_limits()
        arm = [
            (lo - JOINT_MARGIN, hi + JOINT_MARGIN) if lo < hi else (-np.inf, np.inf)
            for lo, hi in zip(lower.tolist(), upper.tolist())
        ]
        self._sane = arm + [self.engine.object_sane_range()] + [(-np.inf, np.inf)] * self.n_context
        self._sane_low, self._sane_high = [lo for lo, _ in self._sane], [hi for _, hi in self._sane]

    def _fault(self, obs: np.ndarray) -> str | None:
        """None if ``obs`` (just observed) is a sane state, else what failed."""
        # on Python floats: for 8 numbers, 3x cheaper than numpy's comparisons and reductions (bench:
        # env_ratio); a NaN fails both comparisons
        for v, lo, hi in zip(obs.tolist(), self._sane_low, self._sane_high):
            if not lo <= v <= hi:
                break
        else:
            return self.engine.object_escaped()
        if not np.all(np.isfinite(obs)):
            return "the simulation returned a non-finite state"
        i = next(i for i, (v, (lo, hi)) in enumerate(zip(obs.tolist(), self._sane)) if not lo <= v <= hi)
        if i == self.n_joints:
            return self.engine.object_escaped() or f"the object's joint value {v:.4g} is far outside its range"
        return f"arm joint {i} is at {v:.4g}, beyond its limit by more than {JOINT_MARGIN}"

    def _observe(self) -> np.ndarray:
        """The observation (a new array); q_O also as a Python float in ``self._q_object``."""
        obs = self._obs
        obs[: self.n_joints] = self.engine.robot_q()
        self._q_object = q_o = self.engine.object_q()
        obs[self.n_joints] = q_o
        return obs.copy()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start an episode at the task's start state, in the task file's own scene.

        ``options={"context": ctx}`` starts it in the scene of context ``ctx`` (``tasks.variation``:
        the object and fixtures moved and turned, the robot's home and the object's start offset;
        its features end every observation of the episode); a varied task's learners always say
        which. ``options={"q_robot": q, "q_object": v}`` starts elsewhere (used to execute demos
        planned from perturbed start states).
        """
        super().reset(seed=seed)
        options = options or {}
        unknown = set(options) - {"q_robot", "q_object", "context"}
        if unknown:
            raise ValueError(f"reset options: unknown keys {sorted(unknown)}; accepted: q_robot, q_object, context")
        if self._faulted:  # nothing of a failed simulation step may leak into this episode
            self.engine.close()
            self.engine = self._make_engine(self.task, gui=self._gui)
            self._placed = self.task
            self._faulted = False
        self._enter_context(options.get("context"))
        q_robot, q_object = options.get("q_robot"), options.get("q_object")
        if self.scene is not self.task:
            q_robot = self.scene.robot.home if q_robot is None else q_robot
            q_object = self.scene.object.start if q_object is None else q_object
        self.engine.reset(q_robot, q_object)
        if self.limiter is not None:
            self.limiter.reset()
        self._t = 0
        obs = self._observe()
        self._last_obs = obs
        return obs, {"q_object": obs[self.n_joints]}

    def _enter_context(self, ctx: dict | None) -> None:
        """Make ``ctx`` (None: the nominal scene) the episode's: its scene, its features in the
        observation, the idle reward of its start, and the engine's object where it puts it."""
        ctx = variation.nominal(self.variation, self.task) if ctx is None else dict(ctx)
        if ctx == self.context and self.scene is self._placed:
            return
        self.context = ctx
        self.scene = variation.task_at(self.task, ctx)
        self._obs[self.n_joints + 1 :] = variation.features(self.variation, ctx)
        if (self.scene.object.base_position, self.scene.object.base_rpy, self.scene.fixtures) != (
            self._placed.object.base_position,
            self._placed.object.base_rpy,
            self._placed.fixtures,
        ):
            self.engine.place(self.scene)
            self._placed = self.scene
        self.idle_reward = idle_reward(self.scene)
        self.penalty = FaultPenalty(self.idle_reward)

    def step(self, action):
        # np.minimum(np.maximum()) is np.clip without its dispatch overhead (same numbers; bench: env_ratio),
        # the second in place in the first's new array
        a = np.maximum(np.asarray(action, dtype=float), self._neg_limits)
        np.minimum(a, self.velocity_limits, out=a)
        if self.limiter is not None:  # [safety] learning: a robot controller's rate limiter (sim.limits)
            a = self.limiter(a)
        engine = self.engine
        engine.command_velocity(a)
        engine.step(self.substeps)
        obs = self._observe()
        self._t += 1
        truncated = self._t >= self.max_steps
        fault = self._fault(obs)
        if fault is not None:
            self._faulted = True
            obs = self._last_obs
            q_o = obs[self.n_joints]
            return (
                obs,
                self.penalty.step_reward,
                True,
                truncated,
                {
                    "q_object": q_o,
                    "action": a,
                    "fault": f"step {self._t - 1}: {fault}",
                    "success": task_success(engine, self.scene, float(q_o)),
                },
            )
        self._last_obs = obs
        # on q_O as a Python float: the same IEEE operations as on numpy's scalar, without its overhead
        reward = float(task_reward(self._q_object, a, self.goal, self.c, self.action_weight))
        return (
            obs,
            reward,
            False,
            truncated,
            {"q_object": obs[self.n_joints], "action": a, "success": task_success(engine, self.scene, self._q_object)},
        )

    # the EpisodicEnv protocol (planboot.sim.episode)
    def run_trajectory(
        self, y: np.ndarray, yd: np.ndarray, gain: float, start: dict | None = None, on_step=None
    ) -> Trajectory:
        """Track the desired trajectory (N, d) for N steps (:func:`~planboot.sim.episode.tracking_controller`,
        clipped to the velocity limits: the actions recorded are what the arm was sent)."""
        return run_policy(self, tracking_controller(y, yd, gain, self.velocity_limits), start, len(y), on_step)

    def run_velocities(self, velocities: np.ndarray, start: dict | None = None, on_step=None) -> Trajectory:
        """Send the open-loop joint velocities (N, d) for N steps (``step`` clips them)."""
        v = np.asarray(velocities, dtype=float)
        return run_policy(self, lambda obs, i: v[i], start, len(v), on_step)

    @property
    def world(self) -> Engine:
        """The engine (its name before the engine seam)."""
        return self.engine

    def world_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Position limits of the arm joints (as the engine enforces them)."""
        return self.engine.joint_limits()

    def render(self):
        return self.engine.camera_image()

    def close(self):
        self.engine.close()


@dataclass
class Recording:
    """What one episode of a :class:`RecordingEnv` did, up to its end or its failed step (then
    ``fault`` says what failed, and the failed step's entries are the last sane state's)."""

    positions: list = field(default_factory=list)  # q_R after reset and after each step: (d,) each
    q_object: list = field(default_factory=list)  # q_O after reset and after each step
    sent: list = field(default_factory=list)  # the joint velocities applied at each step (clipped): (d,) each
    rewards: list = field(default_factory=list)  # the reward of each step
    fault: str | None = None


class RecordingEnv(PlanbootEnv):
    """A :class:`PlanbootEnv` that keeps what its episodes did, one :class:`Recording` per ``reset``
    appended to ``recordings`` (a reader takes them off it): the arm's configuration and the object's
    value after reset and after each step, the velocity applied at each step (``info["action"]``:
    clipped to the velocity limits), the rewards and a simulation fault. The same numbers as the env
    it extends."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.recordings: list[Recording] = []

    def reset(self, *, seed=None, options=None):
        obs, info = super().reset(seed=seed, options=options)
        d = self.n_joints
        self.recordings.append(Recording([obs[:d].copy()], [float(obs[d])]))
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        rec = self.recordings[-1]
        rec.positions.append(obs[: self.n_joints].copy())
        rec.q_object.append(float(obs[self.n_joints]))
        rec.sent.append(np.array(info["action"], dtype=float))
        rec.rewards.append(float(reward))
        if "fault" in info and rec.fault is None:
            rec.fault = info["fault"]
        return obs, reward, terminated, truncated, info


def observation_bounds(env: PlanbootEnv) -> tuple[np.ndarray, np.ndarray]:
    """(low, high), float64: the interval of each observation entry that ``env`` can return.

    ``step`` returns only observations inside its sane bounds (a failed step returns the last sane
    one): an arm joint's limits widened by ``JOINT_MARGIN``, the object's
    ``engine.object_sane_range()`` (a limited joint's range widened by its length, a free object's
    ``±ESCAPE_DISTANCE``). An entry without them (a continuous arm joint, an object joint without
    limits) gets ``±UNBOUNDED``.
    """
    low, high = np.array(env._sane_low, dtype=float), np.array(env._sane_high, dtype=float)
    return np.where(np.isinf(low), -UNBOUNDED, low), np.where(np.isinf(high), UNBOUNDED, high)


def _action_dtype(value) -> np.dtype:
    """``value`` as one of ``ACTION_DTYPES`` (a name or a numpy dtype); ConfigError otherwise."""
    try:
        dtype = None if value is None else np.dtype(value)
    except TypeError:
        dtype = None
    if dtype is None or dtype.name not in ACTION_DTYPES:
        raise ConfigError("action_dtype", value, " or ".join(ACTION_DTYPES))
    return dtype


class StandardEnv(gym.Env):
    """A :class:`PlanbootEnv` under gymnasium's conventions; its numbers are the wrapped env's.

    * **Action**: ``Box(-1, 1, (n_joints,), action_dtype)`` (float32 by default); the wrapped env is
      sent ``clip(a, -1, 1) * velocity_limits`` rad/s, so +1 is exactly a joint's velocity limit.
    * **Observation**: ``[q_R, q_O]`` cast to float32, in ``Box(low, high, float32)`` with
      :func:`observation_bounds` (the sane bounds: arm limits ± ``JOINT_MARGIN``, the object's sane
      range; ``±UNBOUNDED`` where there are none). Each observation is clipped into the box: a
      no-op for every value ``step`` can return, except an entry bounded by ``UNBOUNDED`` beyond
      it, or a start state put outside by ``reset(options=...)``.
    * **Reward**: the wrapped env's, in the paper's units, ``-c (q_O* - q_O)^2 - w ||a||^2`` with
      ``a`` in rad/s (the penalty is on the velocity sent, not on the normalised action).
    * **Info**: the wrapped env's (``q_object``; ``action``, the rad/s sent; ``fault``;
      ``success``) plus ``is_success`` (the same bool as ``success``), on every ``reset`` and
      ``step``: :func:`task_success` (a suite's own criterion, else planboot's :func:`is_success` on
      the current q_O: what the episode would score if it ended now).
    * **Episodes** end ``truncated`` at ``task.n_steps`` (the wrapped env's own horizon; the
      registered ids also set ``max_episode_steps`` to it) or ``terminated`` by a failed step.

    ``velocity_limits`` (rad/s, read-only) and ``task`` are the wrapped env's; ``.env`` is the
    :class:`PlanbootEnv` (paper units). It is an env of its own, not a ``gym.Wrapper``: what
    ``gym.make(id).unwrapped`` gives, the env gymnasium's ``check_env`` is meant to check, follows the
    conventions. ``close`` may be called more than once.
    """

    metadata = PlanbootEnv.metadata

    def __init__(self, env: PlanbootEnv, action_dtype="float32"):
        dtype = _action_dtype(action_dtype)
        self.env = env
        self.render_mode = env.render_mode
        self.task = env.task
        self.velocity_limits = env.velocity_limits.copy()
        self.velocity_limits.flags.writeable = False
        self.action_space = gym.spaces.Box(-1.0, 1.0, (env.n_joints,), dtype=dtype)
        low, high = observation_bounds(env)
        self.observation_space = gym.spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)
        self._low, self._high = self.observation_space.low.copy(), self.observation_space.high.copy()
        self._closed = False

    def _observation(self, obs: np.ndarray) -> np.ndarray:
        """``obs`` as a new float32 array, clipped into the observation space."""
        out = obs.astype(np.float32)
        np.maximum(out, self._low, out=out)
        return np.minimum(out, self._high, out=out)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """The wrapped env's reset (same ``options``), its observation as float32. A varied task's
        episode without ``options["context"]`` draws its context from ``self.np_random`` (seeded by
        ``reset(seed=...)``: the same seed, the same sequence of scenes); ``info["context"]`` is it."""
        super().reset(seed=seed)
        options = dict(options or {})
        if self.env.n_context and "context" not in options:
            options["context"] = variation.draw(self.env.variation, self.np_random)
        obs, info = self.env.reset(seed=seed, options=options)
        if self.env.n_context:
            info["context"] = {k: list(v) if isinstance(v, list) else v for k, v in self.env.context.items()}
        info["success"] = info["is_success"] = task_success(self.env.engine, self.env.scene, float(info["q_object"]))
        return self._observation(obs), info

    def step(self, action):
        """One control step with ``clip(action, -1, 1) * velocity_limits`` rad/s."""
        qd = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
        qd *= self.velocity_limits
        obs, reward, terminated, truncated, info = self.env.step(qd)
        info["is_success"] = info["success"]  # the wrapped env's (task_success on the state returned)
        return self._observation(obs), reward, terminated, truncated, info

    def render(self):
        return self.env.render()

    def close(self):
        if not self._closed:
            self._closed = True
            self.env.close()


def make_standard_env(
    task: TaskSpec | str = "drawer",
    engine: str | EngineFactory | None = None,
    render_mode: str | None = None,
    action_dtype="float32",
    **kw,
) -> StandardEnv:
    """``StandardEnv(PlanbootEnv(task, engine=engine, render_mode=render_mode, **kw), action_dtype)``:
    the entry point of every registered id (``planboot.envs``). ``action_dtype`` is checked before
    the engine is built (:class:`~planboot.errors.ConfigError` for one not in ``ACTION_DTYPES``)."""
    _action_dtype(action_dtype)
    return StandardEnv(PlanbootEnv(task, engine=engine, render_mode=render_mode, **kw), action_dtype)
