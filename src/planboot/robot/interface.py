"""The robot interface: the only thing Algorithm 1's rollouts need from a robot.

An episode is one request: *reset to the start, execute a command stream at the control rate,
return what was measured*. A :class:`Command` is either a desired joint trajectory ``y(t), ẏ(t)``
(tracked on the robot by ``a_t = clip(ẏ_t + k (y_t - q_R,t))``, the controller of
``sim.episode.tracking_controller``; what a DMP policy sends) or open-loop joint velocities. The robot
returns an :class:`Episode`: ``q_R`` and ``q_O`` at the start and after every control step, and
the joint velocities its motors were sent. The robot computes no reward: it does not know the task's
goal. ``q_O`` may come from an external tracker (the paper: AR tags, OptiTrack), noisy and late.

Implementations of :class:`RobotInterface`:

* :class:`SimRobot`: the simulator (a :class:`~planboot.sim.env.PlanbootEnv` of the task), in process;
* :class:`StandInRobot`: a SimRobot with what hardware adds (latency, a tracker's delay and noise on
  q_O with a moving average, the time a reset takes): what ``planboot robot-server`` serves;
* ``planboot.robot.network.RemoteRobot``: a client of ``planboot robot-server`` over ZeroMQ.

A robot runs a feedback policy too (``run_feedback``): it is sent the exported policy
(``robot.onnx_policy.ExportedPolicy``, an ONNX graph and its document) and, per episode, the
exploration noise, and runs the policy in its own control loop on what it measures.

:class:`RobotEnv` turns any of them into an :class:`~planboot.sim.episode.EpisodicEnv`, what
planboot's DMP learner runs its episodes in (``run_trajectory``, ``run_velocities``): each episode
one request, returned as a :class:`~planboot.sim.episode.Trajectory` with the task's rewards and
success. Before an episode is sent its stream is checked against the task's safety limits
(``robot.safety``); a violating one is not sent and scores as a failed episode.
"""

from __future__ import annotations

import hashlib
import json
import logging
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import gymnasium as gym
import numpy as np

from planboot import suites
from planboot.errors import PlanbootError
from planboot.robot.safety import SafetyLimits
from planboot.sim.env import RecordingEnv, is_success, task_reward
from planboot.sim.episode import FaultPenalty, Trajectory, idle_reward, run_policy

log = logging.getLogger("planboot")
PROTOCOL = 1  # the version of the episode protocol (interface and network)


class RobotError(PlanbootError):
    """The robot refused a request, or could not be reached (one line saying which and why)."""


@dataclass(frozen=True)
class RobotInfo:
    """What a robot says of itself: the task it serves and its control loop."""

    task: str  # the task's name
    task_digest: str  # task_digest(task): client and robot must agree on the MDP
    joint_names: tuple[str, ...]
    control_hz: float
    n_steps: int  # control steps per episode
    lower: tuple[float, ...]  # arm joint position limits
    upper: tuple[float, ...]
    velocity_limits: tuple[float, ...]
    home: tuple[float, ...]  # where an episode starts by default
    protocol: int = PROTOCOL

    def to_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}

    @classmethod
    def from_dict(cls, d: dict) -> RobotInfo:
        return cls(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in d.items()})


@dataclass
class Command:
    """One episode's command stream at the control rate.

    ``velocities`` (N, d): ẏ of a trajectory, or the open-loop joint velocities; ``positions``
    (N, d): y of a trajectory (None: open loop); ``gain``: the tracking gain k (1/s) of a trajectory;
    ``start`` (d,): where the robot is reset to first (None: its home)."""

    velocities: np.ndarray
    positions: np.ndarray | None = None
    gain: float = 0.0
    start: np.ndarray | None = None

    def digest(self) -> str:
        """SHA-256 of the stream (its bytes, gain and start): the same command, the same digest."""
        h = hashlib.sha256()
        for a in (self.velocities, self.positions, self.start):
            h.update(b"-" if a is None else np.ascontiguousarray(a, dtype="<f8").tobytes())
        h.update(repr(float(self.gain)).encode())
        return h.hexdigest()


@dataclass
class Episode:
    """What the robot measured: ``q_robot`` (N+1, d) and ``q_object`` (N+1,) at the start and after
    each control step, ``actions`` (N, d) the velocities sent to the motors. After a fault at step
    ``n_valid - 1`` (``fault`` says what) the rest repeat the last sane measurement and actions are 0.
    ``left_rest``: a free object left its support (None: articulated); ``success``: the robot's own
    success criterion (a suite's), None for planboot's; ``seconds``: the episode's wall time on the robot."""

    q_robot: np.ndarray
    q_object: np.ndarray
    actions: np.ndarray
    n_valid: int
    fault: str | None = None
    left_rest: bool | None = None
    success: bool | None = None
    seconds: float = 0.0
    policy_actions: np.ndarray | None = None  # (N, d) a feedback policy's own actions (before the clip)


@runtime_checkable
class RobotInterface(Protocol):
    """A robot (or a stand-in) that executes whole episodes."""

    def info(self) -> RobotInfo:
        """The task it serves and its control loop."""

    def execute(self, command: Command) -> Episode:
        """Reset to ``command.start`` (default home), execute the stream, return the measurements."""

    # A robot that runs feedback policies also has
    # ``run_feedback(policy: ExportedPolicy, noise: ndarray (N, d) | None, start: ndarray (d,) | None) -> Episode``:
    # reset, then at each control step act on what it measures (robot.onnx_policy.OnnxActor.act), the
    # episode's ``policy_actions`` the policy's actions (SimRobot.run_feedback).

    def close(self) -> None:
        """Release the connection or the simulator."""


def task_digest(task) -> str:
    """SHA-256 (16 hex digits) of what client and robot must agree on: the arm, the control loop,
    the object's start and goal and the reward. A robot serving another task refuses the client."""
    keys = {
        "robot": task.robot.urdf,
        "ee_link": task.robot.ee_link,
        "home": list(task.robot.home),
        "velocity_limits": list(task.robot.velocity_limits),
        "control_hz": task.sim.control_hz,
        "n_steps": task.n_steps,
        "object": [task.object.start, task.object.goal],
        "reward": [task.reward.c, task.reward.action_weight],
    }
    return hashlib.sha256(json.dumps(keys, sort_keys=True).encode()).hexdigest()[:16]


def robot_info(task) -> RobotInfo:
    """The :class:`RobotInfo` of a robot serving ``task``."""
    names, lo, hi = suites.of(task).arm_joints(task)
    return RobotInfo(
        task.name,
        task_digest(task),
        tuple(names),
        float(task.sim.control_hz),
        int(task.n_steps),
        tuple(map(float, lo)),
        tuple(map(float, hi)),
        tuple(map(float, task.robot.velocity_limits)),
        tuple(map(float, task.robot.home)),
    )


# ------------------------------------------------------------------------------------------------
# The simulator as a robot
# ------------------------------------------------------------------------------------------------


class SimRobot:
    """The task's simulator (a :class:`~planboot.sim.env.RecordingEnv`) behind the robot interface.

    A trajectory is tracked with the tracking controller (``env.run_trajectory``), open-loop
    velocities are sent as they are (``env.run_velocities``; the env clips them to the velocity
    limits): the same numbers as a simulated rollout. The measurements are the env's recording of
    the episode."""

    def __init__(self, task, engine: str | None = None, cls: type[RecordingEnv] = RecordingEnv):
        self.env = suites.make_env(task, engine=engine, cls=cls)
        self.task = self.env.task
        self._info = robot_info(self.task)
        self._actor = (None, None)  # (digest, robot.onnx_policy.OnnxActor) of the last feedback policy run

    def info(self) -> RobotInfo:
        return self._info

    def execute(self, command: Command) -> Episode:
        env = self.env
        t0 = time.perf_counter()
        v = np.asarray(command.velocities, float)
        n = len(v)
        start = None if command.start is None else {"q_robot": np.asarray(command.start, float)}
        if command.positions is None:
            tr = env.run_velocities(v, start)
        else:
            tr = env.run_trajectory(np.asarray(command.positions, float), v, float(command.gain), start)
        return self._measured(tr, n, t0)

    def _measured(self, tr: Trajectory, n: int, t0: float) -> Episode:
        """The :class:`Episode` of the env's last recording (``tr`` its trajectory, ``n`` steps)."""
        env = self.env
        rec = env.recordings[-1]
        env.recordings.clear()
        m = len(rec.sent)  # steps simulated; after a fault the rest repeat the last sane state, sent 0
        q = np.array(rec.positions + rec.positions[-1:] * (n - m))
        q_o = np.array(rec.q_object + rec.q_object[-1:] * (n - m))
        sent = np.zeros((n, env.n_joints))
        sent[:m] = rec.sent
        # the robot's own criterion is its engine's (a suite's), None for planboot's: the robot does
        # not know the task's goal (RobotEnv judges planboot's on the q_O it measured)
        return Episode(
            q, q_o, sent, int(tr.n_valid), tr.fault, tr.left_rest, env.engine.success(), time.perf_counter() - t0
        )

    def run_feedback(self, policy, noise=None, start=None, observe=None) -> Episode:
        """Run the exported feedback policy ``policy`` (``robot.onnx_policy.ExportedPolicy``) for an
        episode of the task's steps from ``start`` (default home): at step ``t`` the action is
        ``mean(obs_t) + std ⊙ noise[t]`` (``noise`` (N, d), None: the mean; ``robot.onnx_policy.OnnxActor``),
        applied as the env applies every action (clipped to the velocity limits). ``observe(obs, t)``:
        what the policy is shown of the state (default: the state itself). The episode's
        ``policy_actions`` are the policy's actions, its ``actions`` what the arm was sent."""
        from planboot.robot.onnx_policy import OnnxActor  # onnxruntime: the robot extra

        env = self.env
        n, d = self.task.n_steps, env.n_joints
        digest = policy.digest
        if self._actor[0] != digest:
            doc_task = policy.doc.get("task_digest")
            if doc_task != self._info.task_digest:
                raise RobotError(
                    f"robot: a policy exported for task digest {doc_task!r}; this robot serves "
                    f"{self._info.task!r} (digest {self._info.task_digest})"
                )
            self._actor = (digest, OnnxActor(policy, d + 1, d))
        actor = self._actor[1]
        if noise is not None:
            noise = np.asarray(noise, float)
            if noise.shape != (n, d) or actor.std is None:
                raise RobotError(
                    f"robot: exploration noise of shape {noise.shape} for a policy with"
                    f"{'out' if actor.std is None else ''} an exploration std; expected ({n}, {d}) and a std"
                )
        t0 = time.perf_counter()
        seen = (lambda obs, i: obs) if observe is None else observe
        act = actor.act
        if noise is None:
            policy_act = lambda obs, i: act(seen(obs, i), None)  # noqa: E731
        else:
            policy_act = lambda obs, i: act(seen(obs, i), noise[i])  # noqa: E731
        opts = None if start is None else {"q_robot": np.asarray(start, float)}
        tr = run_policy(env, policy_act, opts, n)
        ep = self._measured(tr, n, t0)
        ep.policy_actions = tr.actions.copy()
        return ep

    def close(self) -> None:
        self.env.close()


@dataclass(frozen=True)
class HardwareEffects:
    """What a real robot adds to a simulator's episode (``planboot robot-server``'s options).

    ``latency``: seconds before every reply (the network and the robot's driver); ``reset_seconds``:
    the time an episode's reset takes (the robot homing, someone putting the object back);
    ``object_delay``: control steps by which the tracker's q_O lags; ``object_noise``: the standard
    deviation of Gaussian noise on each q_O measurement (the object joint's units) and
    ``object_window``: the moving average over that many samples the tracker smooths it with (1: none),
    as the paper's AR-tag and OptiTrack estimates were; ``drop``: the probability that a reply is lost
    (a flaky link; the client retries). ``seed`` keys the noise and the drops: they are drawn from
    (seed, the command's digest), so a retried or resumed episode measures the same numbers.
    ``real_time``: every control step takes at least 1/control_hz of wall time, as a robot's control
    loop runs (to rehearse a lab's schedule; the numbers do not change). ``latency_steps``: the
    actuation latency, in control steps: the velocity commanded at step i reaches the motors at step
    i + latency_steps, and they hold still (0) before the first arrives; the last latency_steps
    commands of an episode are never applied. A tracked trajectory's controller then corrects
    errors it measured latency_steps steps ago, as on a robot with a slow driver (the numbers do
    change: :class:`ActuatedEnv`)."""

    latency: float = 0.0
    reset_seconds: float = 0.0
    object_delay: int = 0
    object_noise: float = 0.0
    object_window: int = 1
    drop: float = 0.0
    seed: int = 0
    real_time: bool = False  # pace the control loop to the wall clock: each step at least 1/control_hz
    latency_steps: int = 0  # control steps between a command and the motors applying it

    def rng(self, command: Command, purpose: int) -> np.random.Generator:
        """The generator of ``purpose`` (0 noise, 1 drops) for ``command``."""
        return self.rng_of(command.digest(), purpose)

    def rng_of(self, digest: str, purpose: int) -> np.random.Generator:
        """The generator of ``purpose`` for a request of SHA-256 ``digest`` (hex): a command's, or a
        feedback episode's (:func:`feedback_digest`)."""
        return np.random.default_rng([self.seed, purpose, *np.frombuffer(bytes.fromhex(digest[:32]), "<u4")])

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def feedback_digest(policy_digest: str, noise: np.ndarray | None, start: np.ndarray | None) -> str:
    """SHA-256 of a feedback episode's request (the policy's digest, its noise and start): the same
    episode, the same digest (what a stand-in keys its tracker noise and its drops by)."""
    h = hashlib.sha256(policy_digest.encode())
    for a in (noise, start):
        h.update(b"-" if a is None else np.ascontiguousarray(a, dtype="<f8").tobytes())
    return h.hexdigest()


def tracked(q_object: np.ndarray, effects: HardwareEffects, rng: np.random.Generator) -> np.ndarray:
    """What a tracker reports of the true ``q_object`` (N+1,): delayed by ``object_delay`` samples
    (the first repeated), plus N(0, ``object_noise``²), smoothed by a trailing moving average of
    ``object_window`` samples (shorter at the start)."""
    q = np.asarray(q_object, float)
    k = effects.object_delay
    if k:
        q = np.concatenate([np.full(min(k, len(q)), q[0]), q[: max(len(q) - k, 0)]])
    if effects.object_noise:
        q = q + rng.normal(0.0, effects.object_noise, len(q))
    w = effects.object_window
    if w > 1:
        c = np.cumsum(np.concatenate([[0.0], q]))
        idx = np.arange(1, len(q) + 1)
        lo = np.maximum(idx - w, 0)
        q = (c[idx] - c[lo]) / (idx - lo)
    return q


class ActuatedEnv(RecordingEnv):
    """A :class:`~planboot.sim.env.RecordingEnv` with a robot's control loop effects
    (:class:`HardwareEffects`' ``latency_steps`` and ``real_time``): the action given to step i is
    applied at step i + ``latency_steps`` (before that, 0: the motors hold; the recording's ``sent``
    is what was applied), and with ``step_seconds`` > 0 every step lasts at least that long on
    ``clock``, waiting with ``sleep`` for the rest. The defaults (0, 0) are the env it extends."""

    latency_steps = 0
    step_seconds = 0.0
    clock = staticmethod(time.perf_counter)
    sleep = staticmethod(time.sleep)

    def reset(self, *, seed=None, options=None):
        self._pending = deque()  # commands on their way to the motors
        return super().reset(seed=seed, options=options)

    def step(self, action):
        began = self.clock() if self.step_seconds else 0.0
        if self.latency_steps:
            self._pending.append(np.array(action, dtype=float))
            action = self._pending.popleft() if len(self._pending) > self.latency_steps else np.zeros(self.n_joints)
        out = super().step(action)
        if self.step_seconds:
            rest = began + self.step_seconds - self.clock()
            if rest > 0:
                self.sleep(rest)
        return out


class StandInRobot:
    """A robot to test against: a :class:`SimRobot` with :class:`HardwareEffects`. ``clock`` and
    ``sleep`` are the wall clock's (tests give their own)."""

    def __init__(
        self,
        task,
        engine: str | None = None,
        effects: HardwareEffects = HardwareEffects(),
        clock=time.perf_counter,
        sleep=time.sleep,
    ):
        self.sim = SimRobot(task, engine, cls=ActuatedEnv)
        self.effects = effects
        self.task = self.sim.task
        self.clock, self.sleep = clock, sleep
        env = self.sim.env
        env.latency_steps = int(effects.latency_steps)
        env.step_seconds = 1.0 / self.sim.info().control_hz if effects.real_time else 0.0
        env.clock, env.sleep = clock, sleep

    def info(self) -> RobotInfo:
        return self.sim.info()

    def execute(self, command: Command) -> Episode:
        e = self.effects
        t0 = self.clock()
        if e.reset_seconds:
            self.sleep(e.reset_seconds)
        ep = self.sim.execute(command)  # (its env applies the latency and paces the steps)
        if e.object_delay or e.object_noise or e.object_window > 1:
            ep.q_object = tracked(ep.q_object, e, e.rng(command, 0))
        ep.seconds = self.clock() - t0
        return ep

    def run_feedback(self, policy, noise=None, start=None) -> Episode:
        """:meth:`SimRobot.run_feedback` with the effects: the policy is shown the tracker's q_O
        (:func:`tracked` of the true q_O up to each step: delayed, noisy and smoothed, as a real
        sensor reports it), and the episode's ``q_object`` is that tracked series."""
        e = self.effects
        t0 = time.perf_counter()
        if e.reset_seconds:
            time.sleep(e.reset_seconds)
        observe = None
        if e.object_delay or e.object_noise or e.object_window > 1:
            key = feedback_digest(policy.digest, noise, start)
            d = len(self.sim.info().joint_names)
            truth: list[float] = []

            def observe(obs, i):
                truth.append(float(obs[d]))  # the true q_O after i steps; the tracker's is causal
                seen = obs.copy()
                seen[d] = tracked(np.array(truth), e, e.rng_of(key, 0))[-1]
                return seen

        ep = self.sim.run_feedback(policy, noise, start, observe)
        if observe is not None:
            ep.q_object = tracked(ep.q_object, e, e.rng_of(key, 0))
        if e.real_time:
            due = t0 + e.reset_seconds + self.sim.task.n_steps / self.sim.info().control_hz
            time.sleep(max(0.0, due - time.perf_counter()))
        ep.seconds = time.perf_counter() - t0
        return ep

    def close(self) -> None:
        self.sim.close()


# ------------------------------------------------------------------------------------------------
# What the learners step: a robot as an env
# ------------------------------------------------------------------------------------------------


@dataclass
class RobotStats:
    """Counts and wall time of a :class:`RobotEnv`'s episodes (sent and refused by the safety check)."""

    episodes: int = 0
    refused: int = 0
    robot_seconds: float = 0.0  # the robot's own time in its episodes (reset + execution)
    wall_seconds: float = 0.0  # the client's, round trips included
    violations: list = field(default_factory=list)


class RobotEnv:
    """A :class:`RobotInterface` as an :class:`~planboot.sim.episode.EpisodicEnv` (what the DMP
    learner and ``experiments.ppb`` run their episodes in):

    * :meth:`run_trajectory` sends a desired trajectory, :meth:`run_velocities` open-loop velocities;
      both return a :class:`~planboot.sim.episode.Trajectory` with the task's rewards computed here
      from the measured q_O and the velocities sent (``sim.env.task_reward``), the documented fault
      penalty (:class:`~planboot.sim.episode.FaultPenalty`: the idle reward from a fault on), and the
      episode's success: the robot's own criterion if it has one (``Episode.success``), else
      planboot's (``sim.env.is_success``) on the last q_O measured;
    * every stream is checked against ``limits`` (``robot.safety.SafetyLimits``; default the
      task's) before it is sent; a violating one is not sent: it scores as a fault from its first
      step (the idle reward throughout), and the violation is logged as a warning.

    * :meth:`run_exported` runs a feedback policy (the MLP and SB3 arms, through
      ``robot.feedback.run_feedback``, which exports it when it changed) on the robot with an
      episode's exploration noise; the robot runs it in its own control loop. Its stream is not
      known in advance, so nothing is refused: the robot's controller limits it.
    """

    def __init__(self, robot: RobotInterface, task, limits=None):
        self.robot = robot
        self.task = task
        info = robot.info()
        if info.protocol != PROTOCOL:
            raise RobotError(f"robot: speaks protocol {info.protocol}; expected {PROTOCOL}")
        if info.task_digest != task_digest(task):
            raise RobotError(
                f"robot: serves task {info.task!r} (digest {info.task_digest}); expected "
                f"{task.name!r} (digest {task_digest(task)}): start planboot robot-server with this task"
            )
        self.info = info
        self.n_joints = len(info.joint_names)
        self.velocity_limits = np.asarray(task.robot.velocity_limits, float)
        self.dt = task.control_dt
        self.max_steps = task.n_steps
        self.goal, self.c = float(task.object.goal), float(task.reward.c)
        self.action_weight = float(task.reward.action_weight)
        self.idle_reward = idle_reward(task)
        self.penalty = FaultPenalty(self.idle_reward)
        self.limits = SafetyLimits.from_task(task) if limits is None else limits
        self.limiter = None  # the robot's controller limits what it runs (EpisodicEnv.limiter)
        self.stats = RobotStats()
        d = self.n_joints  # what a feedback policy observes: [q_R, q_O] (PlanbootEnv's observation)
        self.observation_space = gym.spaces.Box(np.full(d + 1, -np.inf), np.full(d + 1, np.inf), dtype=np.float64)

    def world_limits(self) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(self.info.lower, float), np.asarray(self.info.upper, float)

    def close(self) -> None:
        self.robot.close()

    # ------------------------------------------------------------------------------------------
    def run_trajectory(
        self, y: np.ndarray, yd: np.ndarray, gain: float, start: dict | None = None, on_step=None
    ) -> Trajectory:
        """Execute the desired trajectory (N, d) on the robot (see the class docstring). ``on_step``
        is not called: the episode is one request."""
        return self._episode(Command(np.asarray(yd, float), np.asarray(y, float), float(gain), _start(start)))

    def run_velocities(self, velocities: np.ndarray, start: dict | None = None, on_step=None) -> Trajectory:
        """Execute open-loop joint velocities (N, d) on the robot (``on_step``: as :meth:`run_trajectory`)."""
        return self._episode(Command(np.asarray(velocities, float), None, 0.0, _start(start)))

    def _episode(self, command: Command) -> Trajectory:
        n, d = len(command.velocities), self.n_joints
        q0 = np.asarray(self.info.home if command.start is None else command.start, float)
        found = self.limits.violations(command.velocities, command.positions, start=q0)
        if found:  # refused with its first violation
            why = str(found[0])
            self.stats.refused += 1
            self.stats.violations.append(why)
            # the first refusal is a warning; the rest are counted (each update's robot_refused) and logged at INFO
            level = logging.WARNING if self.stats.refused == 1 else logging.INFO
            log.log(
                level,
                "planboot: %s; the episode was not sent (scored with the idle reward)%s",
                why,
                "; further refusals are counted in updates/ (robot_refused)" if self.stats.refused == 1 else "",
            )
            q_start = float(self.task.object.start)
            obs = np.tile(np.r_[q0, q_start], (n, 1))
            rewards = np.empty(n)
            self.penalty.score(rewards, 0)  # nothing executed: a failure at the first step
            return Trajectory(
                obs, np.zeros((n, d)), rewards, np.full(n, q_start), None, why, 0, bool(is_success(q_start, self.task))
            )
        t0 = time.perf_counter()
        ep = self.robot.execute(command)
        return self._trajectory(ep, n, d, t0)

    def _trajectory(self, ep: Episode, n: int, d: int, t0: float, actions: np.ndarray | None = None) -> Trajectory:
        """The :class:`Trajectory` of the robot's episode ``ep`` of ``n`` steps (``actions``: the
        policy's, default what the arm was sent), counted in :attr:`stats`."""
        self.stats.wall_seconds += time.perf_counter() - t0
        self.stats.robot_seconds += ep.seconds
        self.stats.episodes += 1
        if ep.q_robot.shape != (n + 1, d) or ep.q_object.shape != (n + 1,) or ep.actions.shape != (n, d):
            raise RobotError(
                f"robot: returned an episode of shapes q_R {ep.q_robot.shape}, q_O {ep.q_object.shape}, "
                f"actions {ep.actions.shape}; expected ({n + 1}, {d}), ({n + 1},), ({n}, {d})"
            )
        obs = np.column_stack([ep.q_robot[:n], ep.q_object[:n]])
        q_after = ep.q_object[1:]
        rewards = task_reward(q_after, ep.actions, self.goal, self.c, self.action_weight)
        if ep.fault is not None:
            self.penalty.score(rewards, ep.n_valid)
            log.warning(
                "planboot: the robot's episode failed at %s; it is scored with the idle reward from there on", ep.fault
            )
        q_final = float(ep.q_object[-1])
        success = bool(is_success(q_final, self.task)) if ep.success is None else bool(ep.success)
        actions = ep.actions if actions is None else actions
        return Trajectory(
            obs, actions.copy(), rewards, q_after.copy(), ep.left_rest, ep.fault, ep.n_valid, success, ep.q_robot[n]
        )

    def run_exported(self, policy, noise: np.ndarray | None = None) -> Trajectory:
        """One episode of the exported feedback policy ``policy`` (``robot.onnx_policy.ExportedPolicy``)
        on the robot from its home, with the exploration noise ``noise`` (N, d) (None: its mean):
        what ``robot.feedback.run_feedback`` sends. The trajectory's observations are what the robot
        measured (what the policy acted on), its actions the policy's (as ``sim.episode.run_policy``
        records them), its rewards computed here from the measured q_O and the velocities sent, as
        for every episode."""
        run = getattr(self.robot, "run_feedback", None)
        if run is None:
            raise RobotError(f"robot: {type(self.robot).__name__} does not run feedback policies")
        n, d = self.max_steps, self.n_joints
        t0 = time.perf_counter()
        ep = run(policy, noise, None)
        if ep.policy_actions is None or np.shape(ep.policy_actions) != (n, d):
            raise RobotError(
                f"robot: a feedback episode's policy actions of shape {np.shape(ep.policy_actions)}; expected ({n}, {d})"
            )
        return self._trajectory(ep, n, d, t0, ep.policy_actions)


def _start(start: dict | None) -> np.ndarray | None:
    if not start:
        return None
    unknown = set(start) - {"q_robot"}
    if unknown:
        raise RobotError(
            f"robot: reset option {sorted(unknown)[0]!r}; a robot is reset to a joint configuration "
            "(q_robot) only; the object starts where it is"
        )
    return np.asarray(start["q_robot"], float)
