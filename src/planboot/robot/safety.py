"""Safety limits for hardware: what a command stream is checked against before it is sent.

Every episode sent to a robot (:class:`planboot.robot.interface.RobotEnv`, and again by
``planboot robot-server`` on the robot's side) is checked first, at every control step ``i`` of
the stream (``Command``: desired positions ``y_i`` and velocities ``ẏ_i``, or open-loop velocities):

* **position**: ``lower_j <= y_ij <= upper_j``, the arm joints' limits (the URDF's), for every
  joint with ``lower_j < upper_j`` (a continuous joint's ``0, 0`` bounds nothing);
* **velocity**: ``|ẏ_ij| <= v_j``, ``[safety] velocity_limits`` (default ``margin`` x
  ``robot.velocity_limits``);
* **acceleration**: ``|ẏ_(i+1)j - ẏ_ij| / dt <= a_j``, ``[safety] acceleration_limits`` (default
  ``margin`` x ``robot.acceleration_limits``; from the start state at rest: ``|ẏ_0j| / dt`` too);
* **workspace** (``[safety] workspace_min/max``, when given): the end effector's position
  ``p(y_i)`` (forward kinematics of the planner's robot model) inside the box.

A **non-finite** command (NaN, infinity) at any step is a violation too.

:meth:`SafetyLimits.violations` is the one check: it returns every violation, each a
:class:`Violation` record (which limit, the joint, the step and its time, the value, the limit
and, for a velocity or an acceleration, the ratio of the two), and each caller chooses how to
report them. A robot refuses a stream with its first one, in one line (``str(violation)``), and
the learner scores the episode as a failed one (the idle reward from its start,
``experiments.rollouts``), so exploration that would break a limit is penalised, never executed
(``robot.interface.RobotEnv``, ``robot.network.RobotServer``). An export refuses a trajectory with
its worst point and the ``--time-scale`` that passes (``robot.export.check_limits``). Where a
violation is raised, it is a :class:`SafetyViolation`, which carries the records.

A tolerance of ``TOLERANCE`` (relative) absorbs floating-point rounding at a limit that a stream
meets exactly (a DMP's clipped goal, a velocity at its limit).

**Learning within the limits** (``[safety] learning = true``; ``docs/robot.md``). The same check
decides what runs, instead of refusing it:

* a stream whose time can be stretched (a DMP's: its duration τ) is stretched by the smallest
  factor ``s >= 1`` whose stream passes :meth:`SafetyLimits.violations` with ``HEADROOM`` (0.9)
  times the velocity and acceleration limits (:meth:`SafetyLimits.scaled`; :func:`stretch`: a
  geometric grid from 1 to ``MAX_STRETCH``, then bisection between the last failing and the first
  passing point until they are within ``STRETCH_TOLERANCE`` of each other, relative; the passing
  end is returned). Stretching τ keeps the DMP's path exactly (its velocity scales by ``1/s``, its
  acceleration by ``1/s²``); over the fixed horizon the stretched stream covers less of it;
* a feedback policy's commands go through :class:`RateLimiter` (``planboot.sim.limits``, re-exported
  here), which bounds each command's velocity and its change from the one before (to ``HEADROOM``
  times the limits in the simulator);
* the executed motion is checked against the limits themselves: where it breaks them (a contact
  that stops the arm at once), a robot's reflex stops the episode (``experiments.learners.reflex``);
* what no stretch within ``MAX_STRETCH`` makes pass (a path out of the joints' limits or the
  workspace box over the whole stretched stream, a non-finite command) is refused as today: not
  executed, scored by ``sim.episode.FaultPenalty`` from its first step, counted in the update's
  ``safety_refused``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from planboot import suites
from planboot.errors import ConfigError, PlanbootError
from planboot.sim.limits import HEADROOM, RateLimiter, rate_limiter  # noqa: F401 (re-exported: the feedback loops')

TOLERANCE = 1e-9
KINDS = ("finite", "position", "velocity", "acceleration", "workspace")  # the checks, in the order they are listed
_SETTING = {"velocity": "velocity_limits", "acceleration": "acceleration_limits"}
_UNIT = {"velocity": "rad/s", "acceleration": "rad/s²"}


class SafetyViolation(PlanbootError):
    """A stream (a command, or a trajectory to export) breaks a safety limit: the message says
    which, where and by how much; ``violations`` holds every :class:`Violation` found."""

    def __init__(self, message: str, violations: list[Violation] | tuple = ()):
        super().__init__(message)
        self.violations = list(violations)

    def __reduce__(self):  # picklable: a worker process hands it back whole
        return type(self), (str(self), self.violations)


def accelerations(velocities: np.ndarray, times: np.ndarray) -> np.ndarray:
    """(N, d): ``(v_i - v_{i-1}) / (t_i - t_{i-1})``, the arm at rest (``v_{-1} = 0``) one step
    (``t_1 - t_0``) before the first point."""
    v = np.asarray(velocities, float)
    t = np.asarray(times, float)
    dt = np.diff(t)
    steps = np.concatenate([dt[:1] if len(dt) else [1.0], dt])
    return np.diff(np.vstack([np.zeros((1, v.shape[1])), v]), axis=0) / steps[:, None]


@dataclass(frozen=True)
class Violation:
    """One point of a stream beyond one limit.

    ``kind``: which limit (:data:`KINDS`): ``"finite"`` (a non-finite command), ``"position"``
    (the URDF's bounds), ``"velocity"``, ``"acceleration"`` (``[safety] velocity_limits`` /
    ``acceleration_limits``) or ``"workspace"`` (the end effector outside ``[safety]``'s box);
    ``joint``: the joint's index, or for ``"workspace"`` the coordinate's (0, 1, 2: x, y, z);
    ``name``: the joint's name (``"x"``, ``"y"`` or ``"z"``); ``step``: the point's index in the
    stream; ``time``: when it is commanded, s; ``value``: the position (rad, or m for a prismatic
    joint), velocity (/s), acceleration (/s²) or end-effector coordinate (m) there (the non-finite
    number for ``"finite"``); ``limit``: the limit it breaks, the bound it is beyond for a position
    or the workspace (``lower`` or ``upper``; ``workspace_min`` or ``workspace_max``), the largest
    magnitude allowed for a velocity or an acceleration (NaN for ``"finite"``)."""

    kind: str
    joint: int
    name: str
    step: int
    time: float
    value: float
    limit: float

    @property
    def ratio(self) -> float | None:
        """``|value| / limit`` for a velocity or an acceleration (a replay ``S`` times slower
        divides it by ``S`` or ``S²``); None for the others, which no time scale changes."""
        return abs(self.value) / self.limit if self.kind in _SETTING else None

    @property
    def excess(self) -> float:
        """How far beyond its limit ``value`` is, in its units (NaN for ``"finite"``)."""
        return abs(self.value) - self.limit if self.kind in _SETTING else abs(self.value - self.limit)

    @property
    def below(self) -> bool:
        """Whether a position or an end-effector coordinate is below its lower bound (else above)."""
        return self.value < self.limit

    def __str__(self) -> str:
        """The violation in one line (what a robot refuses a stream with)."""
        where = f"joint {self.joint} ({self.name})"
        when = f"t = {self.time:.3f} s"
        if self.kind == "finite":
            return f"safety: {where} has a non-finite command at {when}"
        if self.kind == "position":
            side = "below its lower limit" if self.below else "above its upper limit"
            return f"safety: {where} position {self.value:.4f} rad at {when} is {side} {self.limit:.4f} rad"
        if self.kind == "workspace":
            key = "workspace_min" if self.below else "workspace_max"
            return (
                f"safety: the end effector's {self.name} {self.value:.4f} m at {when} is outside the workspace box "
                f"({key} {self.name} = {self.limit:.4f} m, [safety])"
            )
        unit = _UNIT[self.kind]
        return (
            f"safety: {where} {self.kind} {self.value:.4f} {unit} at {when} exceeds its limit {self.limit:.4f} "
            f"{unit} ([safety] {_SETTING[self.kind]})"
        )


@dataclass(frozen=True)
class SafetyLimits:
    """The limits of one arm of ``d`` joints: ``lower``, ``upper``, ``velocity`` and
    ``acceleration`` (d,) each, ``dt`` the control step, s; ``workspace_min`` / ``workspace_max``
    (3,) the end effector's box, with ``fk(q) -> (3,)`` its position (both None: no box).
    Constructing it checks these shapes (a :class:`~planboot.errors.ConfigError` naming the
    ``[safety]`` key)."""

    joint_names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    dt: float
    workspace_min: np.ndarray | None = None
    workspace_max: np.ndarray | None = None
    fk: object = None

    def __post_init__(self):
        d = len(self.joint_names)
        joints = f"{d} numbers, one per arm joint ({', '.join(self.joint_names)})"
        for name, key, n, expected in (
            ("lower", "the arm's lower position limits", d, joints),
            ("upper", "the arm's upper position limits", d, joints),
            ("velocity", "safety.velocity_limits", d, joints),
            ("acceleration", "safety.acceleration_limits", d, joints),
            ("workspace_min", "safety.workspace_min", 3, "3 numbers (x, y, z)"),
            ("workspace_max", "safety.workspace_max", 3, "3 numbers (x, y, z)"),
        ):
            value = getattr(self, name)
            if value is None and name.startswith("workspace"):
                continue
            arr = np.asarray(value, float)
            if arr.shape != (n,):
                raise ConfigError(key, arr.tolist(), expected)
            object.__setattr__(self, name, arr)  # frozen: the arrays as floats, once
        if (self.workspace_min is None) != (self.workspace_max is None) or (
            self.workspace_min is not None and self.fk is None
        ):
            raise ConfigError(
                "safety.workspace_min/max",
                [self.workspace_min, self.workspace_max],
                "both or neither, with the end effector's forward kinematics (fk)",
            )

    @classmethod
    def from_task(cls, task) -> SafetyLimits:
        """The task's limits: URDF position limits, ``robot.velocity_limits``,
        ``robot.acceleration_limits`` and ``[safety]``'s workspace box (FK on the planner's model)."""
        names, lo, hi = suites.of(task).arm_joints(task)
        s = task.safety
        v, a = (
            np.asarray(s.joint_limits(key, getattr(task.robot, key)), float)
            for key in ("velocity_limits", "acceleration_limits")
        )
        box = bool(s.workspace_min and s.workspace_max)
        return cls(
            tuple(names),
            lo,
            hi,
            v,
            a,
            float(task.control_dt),
            s.workspace_min if box else None,
            s.workspace_max if box else None,
            _ee_position(task) if box else None,
        )

    def scaled(self, factor: float) -> SafetyLimits:
        """These limits with the velocity and acceleration limits times ``factor`` (the rest the same)."""
        return dataclasses.replace(self, velocity=self.velocity * factor, acceleration=self.acceleration * factor)

    def violations(
        self,
        velocities: np.ndarray,
        positions: np.ndarray | None = None,
        *,
        start: np.ndarray | None = None,
        times: np.ndarray | None = None,
    ) -> list[Violation]:
        """Every violation of these limits by a stream of N points, in the order of :data:`KINDS`,
        and within a kind by step, then joint (the first is the one a robot refuses a stream with);
        an empty list if the stream respects them all.

        ``velocities`` (N, d): the commanded (feed-forward) joint velocities, rad/s;
        ``positions`` (N, d): the desired positions (a trajectory), or None for open-loop velocities
        from ``start`` (d,), whose positions are then their integral ``start + dt Σ ẏ``;
        ``times`` (N,): when each point is commanded (default: one control step apart, from 0; an
        export slowed down stretches them). Accelerations are from rest (:func:`accelerations`).
        A stream of another shape is a ``ValueError``."""
        d = len(self.joint_names)
        v = np.asarray(velocities, float)
        if v.ndim != 2 or v.shape[1] != d:
            raise ValueError(f"velocities {v.shape}: expected (N, {d}), one column per arm joint")
        if positions is None:
            if start is None:
                raise ValueError("open-loop velocities need the start configuration")
            if np.shape(start) != (d,):
                raise ValueError(f"start {np.shape(start)}: expected ({d},)")
            positions = np.asarray(start, float) + self.dt * np.cumsum(v, axis=0)
        y = np.asarray(positions, float)
        t = np.arange(len(v)) * self.dt if times is None else np.asarray(times, float)
        if y.shape != v.shape or t.shape != (len(v),):
            raise ValueError(f"positions {y.shape}, times {t.shape}: expected {v.shape} and ({len(v)},)")
        bounded = self.lower < self.upper
        scale = np.abs(np.concatenate([self.lower[bounded], self.upper[bounded]]))
        tol = TOLERANCE * max(1.0, float(scale.max()) if scale.size else 1.0)
        finite = np.isfinite(v) & np.isfinite(y)
        with np.errstate(invalid="ignore"):  # a non-finite command is its own violation, not a warning
            a = accelerations(v, t)
            out = np.where(bounded, np.maximum(self.lower - y, y - self.upper), 0.0)
            over = {
                "position": out > tol,
                "velocity": np.abs(v) / self.velocity > 1.0 + TOLERANCE,
                "acceleration": np.abs(a) / self.acceleration > 1.0 + TOLERANCE,
            }
        found = [
            self._at("finite", i, j, t, v[i, j] if not np.isfinite(v[i, j]) else y[i, j], math.nan)
            for i, j in np.argwhere(~finite)
        ]
        found += [
            self._at("position", i, j, t, y[i, j], self.lower[j] if y[i, j] < self.lower[j] else self.upper[j])
            for i, j in np.argwhere(over["position"])
        ]
        for kind, x, lim in (("velocity", v, self.velocity), ("acceleration", a, self.acceleration)):
            found += [self._at(kind, i, j, t, x[i, j], lim[j]) for i, j in np.argwhere(over[kind])]
        if self.fk is not None:
            for i in np.flatnonzero(finite.all(axis=1)):
                p = self.fk(y[i])
                for k in np.flatnonzero((p < self.workspace_min) | (p > self.workspace_max)):
                    lim = self.workspace_min[k] if p[k] < self.workspace_min[k] else self.workspace_max[k]
                    found.append(Violation("workspace", int(k), "xyz"[k], int(i), float(t[i]), float(p[k]), float(lim)))
        return found

    def _at(self, kind: str, i, j, t: np.ndarray, value, limit) -> Violation:
        return Violation(kind, int(j), self.joint_names[j], int(i), float(t[i]), float(value), float(limit))


MAX_STRETCH = 10.0  # the largest factor stretch() puts on a stream's time
STRETCH_TOLERANCE = 1e-3  # stretch()'s bisection ends with its bracket this close, relative
_GRID = 25  # stretch()'s geometric grid over [1, MAX_STRETCH]: neighbours 10 % apart


def stretch(
    limits: SafetyLimits,
    stream,
    *,
    max_scale: float = MAX_STRETCH,
    tolerance: float = STRETCH_TOLERANCE,
) -> tuple[float, list[Violation]]:
    """The smallest factor ``s`` in ``[1, max_scale]`` on a stream's time whose stream passes
    ``limits`` (:meth:`SafetyLimits.violations`: every kind), and the violations at ``s`` (empty
    unless none passes: then ``s = max_scale``).

    ``stream(scales)`` gives the stream at each factor of ``scales`` (M,): ``(positions,
    velocities)``, (M, N, d) each (a DMP's rollouts at durations ``s τ``). The search: 1 if it
    passes; else a geometric grid of ``_GRID`` factors from 1 to ``max_scale`` in one call, its first
    passing factor ``hi`` and the one before ``lo``; then bisection (geometric mean) of ``[lo, hi]``
    until ``hi / lo <= 1 + tolerance``; ``hi`` is returned. A stream's feasibility grows with ``s``
    (its velocities fall as ``1/s``, its accelerations as ``1/s²``, and it covers less of its path),
    so ``hi`` is the smallest passing factor to ``tolerance``."""

    def check(scales) -> list[list[Violation]]:
        y, yd = stream(np.asarray(scales, float))
        return [limits.violations(v, p) for p, v in zip(y, yd)]

    found = check([1.0])[0]
    if not found:
        return 1.0, []
    grid = np.geomspace(1.0, max_scale, _GRID)
    at = check(grid[1:])
    passing = [i for i, f in enumerate(at) if not f]
    if not passing:
        return float(max_scale), at[-1]
    lo, hi = float(grid[passing[0]]), float(grid[passing[0] + 1])
    while hi / lo > 1.0 + tolerance:
        mid = math.sqrt(lo * hi)
        if check([mid])[0]:
            lo = mid
        else:
            hi = mid
    return hi, []


def _ee_position(task):
    """``q -> (3,)`` the end effector's position on the planner's model of ``task`` (built once)."""
    model = suites.of(task).planner_model(task)

    def position(q, model=model):  # the closure keeps the model (and its physics client) alive
        return np.asarray(model.robot.fk(q)[0], float)

    return position
