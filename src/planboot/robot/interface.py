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
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from planboot import suites
from planboot.errors import PlanbootError
from planboot.robot.safety import SafetyLimits
from planboot.sim.env import RecordingEnv, is_success, task_reward
from planboot.sim.episode import FaultPenalty, Trajectory, idle_reward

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


@runtime_checkable
class RobotInterface(Protocol):
    """A robot (or a stand-in) that executes whole episodes."""

    def info(self) -> RobotInfo:
        """The task it serves and its control loop."""

    def execute(self, command: Command) -> Episode:
        """Reset to ``command.start`` (default home), execute the stream, return the measurements."""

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

    def __init__(self, task, engine: str | None = None):
        self.env = suites.make_env(task, engine=engine, cls=RecordingEnv)
        self.task = self.env.task
        self._info = robot_info(self.task)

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
    ``real_time``: an episode takes at least its reset time plus its duration on the wall clock, as
    on a robot (to rehearse a lab's schedule; the numbers do not change)."""

    latency: float = 0.0
    reset_seconds: float = 0.0
    object_delay: int = 0
    object_noise: float = 0.0
    object_window: int = 1
    drop: float = 0.0
    seed: int = 0
    real_time: bool = False  # pace each episode to the wall clock: its reset, then N control steps of 1/control_hz

    def rng(self, command: Command, purpose: int) -> np.random.Generator:
        """The generator of ``purpose`` (0 noise, 1 drops) for ``command``."""
        return np.random.default_rng([self.seed, purpose, *np.frombuffer(bytes.fromhex(command.digest()[:32]), "<u4")])

    def to_dict(self) -> dict:
        return dict(self.__dict__)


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


class StandInRobot:
    """A robot to test against: a :class:`SimRobot` with :class:`HardwareEffects`."""

    def __init__(self, task, engine: str | None = None, effects: HardwareEffects = HardwareEffects()):
        self.sim = SimRobot(task, engine)
        self.effects = effects
        self.task = self.sim.task

    def info(self) -> RobotInfo:
        return self.sim.info()

    def execute(self, command: Command) -> Episode:
        e = self.effects
        t0 = time.perf_counter()
        if e.reset_seconds:
            time.sleep(e.reset_seconds)
        ep = self.sim.execute(command)
        if e.object_delay or e.object_noise or e.object_window > 1:
            ep.q_object = tracked(ep.q_object, e, e.rng(command, 0))
        if e.real_time:
            due = t0 + e.reset_seconds + len(command.velocities) / self.sim.info().control_hz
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

    A feedback policy that needs the state at every step (the MLP and SB3 arms) cannot run through
    it: a robot is not stepped (``experiments.runner`` refuses such arms with ``--robot``).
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
        self.stats = RobotStats()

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
        return Trajectory(
            obs, ep.actions.copy(), rewards, q_after.copy(), ep.left_rest, ep.fault, ep.n_valid, success, ep.q_robot[n]
        )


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
