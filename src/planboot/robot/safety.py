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

A violation is one line naming the check, the joint (or coordinate), the time, the value and the
limit: :class:`SafetyViolation`. The episode is then not sent: the learner scores it as a failed
episode (the idle reward from its start, ``experiments.rollouts``), so exploration that would
break a limit is penalised, never executed.

A tolerance of ``TOLERANCE`` (relative) absorbs floating-point rounding at a limit that a stream
meets exactly (a DMP's clipped goal, a velocity at its limit).

The measurement (:meth:`SafetyLimits.excess`: how far every point goes beyond every limit) is the
one thing both checks share: a command stream refused at its first violation (:meth:`violation`)
and an exported trajectory refused with its worst point and the ``--time-scale`` that passes
(``robot.export.check_limits``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planboot import suites
from planboot.errors import PlanbootError

TOLERANCE = 1e-9


class SafetyViolation(PlanbootError):
    """A command stream breaks a safety limit (the message says which, where and by how much)."""


def accelerations(velocities: np.ndarray, times: np.ndarray) -> np.ndarray:
    """(N, d): ``(v_i - v_{i-1}) / (t_i - t_{i-1})``, the arm at rest (``v_{-1} = 0``) one step
    (``t_1 - t_0``) before the first point."""
    v = np.asarray(velocities, float)
    t = np.asarray(times, float)
    dt = np.diff(t)
    steps = np.concatenate([dt[:1] if len(dt) else [1.0], dt])
    return np.diff(np.vstack([np.zeros((1, v.shape[1])), v]), axis=0) / steps[:, None]


@dataclass(frozen=True)
class Excess:
    """How far a stream of N points goes beyond an arm's limits, per point and joint (N, d):
    ``position`` the radians (or metres) outside ``[lower, upper]`` (0 inside, and for a joint with
    ``lower >= upper``, which bounds nothing), ``velocity`` and ``acceleration`` the ratios of their
    magnitudes to the limits (a point breaks a limit where :meth:`over` says so)."""

    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    position_tolerance: float

    def over(self, kind: str) -> np.ndarray:
        """(N, d) bool: where ``kind`` (position, velocity, acceleration) breaks its limit, beyond
        the rounding ``TOLERANCE`` absorbs."""
        x = getattr(self, kind)
        return x > (self.position_tolerance if kind == "position" else 1.0 + TOLERANCE)


@dataclass(frozen=True)
class SafetyLimits:
    """The limits of one arm; ``fk(q) -> (3,)`` the end effector's position (only with a box)."""

    joint_names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    dt: float
    workspace_min: np.ndarray | None = None
    workspace_max: np.ndarray | None = None
    fk: object = None

    @classmethod
    def from_task(cls, task) -> "SafetyLimits":
        """The task's limits: URDF position limits, ``robot.velocity_limits``,
        ``robot.acceleration_limits`` and ``[safety]``'s workspace box (FK on the planner's model)."""
        from planboot.errors import TaskError

        names, lo, hi = suites.of(task).arm_joints(task)
        s = task.safety
        limits = {}
        for key in ("velocity_limits", "acceleration_limits"):
            v = np.asarray(getattr(s, key) or np.multiply(s.margin, getattr(task.robot, key)), float)
            if v.shape != (len(names),):
                raise TaskError(f"safety.{key}: got {list(getattr(s, key))!r}; expected {len(names)} numbers, one per "
                                f"arm joint ({', '.join(names)})")
            limits[key] = v
        box = s.workspace_min and s.workspace_max
        fk = _ee_position(task) if box else None
        return cls(tuple(names), np.asarray(lo, float), np.asarray(hi, float),
                   limits["velocity_limits"], limits["acceleration_limits"], float(task.control_dt),
                   np.asarray(task.safety.workspace_min, float) if box else None,
                   np.asarray(task.safety.workspace_max, float) if box else None, fk)

    def _joint(self, j: int) -> str:
        return f"joint {j} ({self.joint_names[j]})"

    def excess(self, positions: np.ndarray, velocities: np.ndarray, times: np.ndarray | None = None) -> Excess:
        """How far ``positions`` and ``velocities`` (N, d) go beyond these limits at ``times`` (N,)
        (default: one control step apart from 0), accelerations from rest (:func:`accelerations`)."""
        y, v = np.asarray(positions, float), np.asarray(velocities, float)
        times = np.arange(len(v)) * self.dt if times is None else np.asarray(times, float)
        a = accelerations(v, times)
        lo, hi = np.asarray(self.lower, float), np.asarray(self.upper, float)
        bounded = lo < hi
        out = np.where(bounded, np.maximum(lo - y, y - hi), 0.0).clip(min=0.0)
        scale = np.abs(np.concatenate([lo[bounded], hi[bounded]]))
        tol = TOLERANCE * max(1.0, float(scale.max()) if scale.size else 1.0)
        return Excess(y, v, a, out, np.abs(v) / np.asarray(self.velocity, float),
                      np.abs(a) / np.asarray(self.acceleration, float), tol)

    def violation(self, velocities: np.ndarray, positions: np.ndarray | None = None,
                  start: np.ndarray | None = None) -> str | None:
        """The first limit the stream breaks, in one line, or None if it respects them all.

        ``velocities`` (N, d): the commanded (feed-forward) joint velocities, rad/s;
        ``positions`` (N, d): the desired positions (a trajectory), or None for open-loop velocities
        from ``start`` (d,), whose positions are then their integral ``start + dt Σ ẏ``."""
        v = np.asarray(velocities, float)
        if positions is None:
            if start is None:
                raise ValueError("open-loop velocities need the start configuration")
            positions = np.asarray(start, float) + self.dt * np.cumsum(v, axis=0)
        y = np.asarray(positions, float)
        if not (np.all(np.isfinite(v)) and np.all(np.isfinite(y))):
            i, j = np.argwhere(~(np.isfinite(v) & np.isfinite(y)))[0]
            return f"safety: {self._joint(j)} has a non-finite command at t = {i * self.dt:.3f} s"
        e = self.excess(y, v)
        bad = np.argwhere(e.over("position"))
        if len(bad):
            i, j = bad[0]
            side = ("below its lower limit", self.lower[j]) if y[i, j] < self.lower[j] else \
                ("above its upper limit", self.upper[j])
            return (f"safety: {self._joint(j)} position {y[i, j]:.4f} rad at t = {i * self.dt:.3f} s is "
                    f"{side[0]} {side[1]:.4f} rad")
        bad = np.argwhere(e.over("velocity"))
        if len(bad):
            i, j = bad[0]
            return (f"safety: {self._joint(j)} velocity {v[i, j]:.4f} rad/s at t = {i * self.dt:.3f} s exceeds its "
                    f"limit {self.velocity[j]:.4f} rad/s ([safety] velocity_limits)")
        bad = np.argwhere(e.over("acceleration"))
        if len(bad):
            i, j = bad[0]
            return (f"safety: {self._joint(j)} acceleration {e.accelerations[i, j]:.4f} rad/s² at t = {i * self.dt:.3f} s "
                    f"exceeds its limit {self.acceleration[j]:.4f} rad/s² ([safety] acceleration_limits)")
        return self.workspace_violation(y)

    def workspace_violation(self, positions: np.ndarray, times: np.ndarray | None = None) -> str | None:
        """The first commanded position (N, d) whose end effector leaves the workspace box, in one
        line; None if there is no box or every one is inside. ``times`` (N,): when each position is
        commanded (default: one control step apart, from 0)."""
        y = np.asarray(positions, float)
        times = np.arange(len(y)) * self.dt if times is None else np.asarray(times, float)
        if self.fk is not None:
            for i in range(len(y)):
                p = self.fk(y[i])
                out = np.flatnonzero((p < self.workspace_min) | (p > self.workspace_max))
                if len(out):
                    k = int(out[0])
                    lim = self.workspace_min[k] if p[k] < self.workspace_min[k] else self.workspace_max[k]
                    key = "workspace_min" if p[k] < self.workspace_min[k] else "workspace_max"
                    return (f"safety: the end effector's {'xyz'[k]} {p[k]:.4f} m at t = {times[i]:.3f} s is "
                            f"outside the workspace box ({key} {'xyz'[k]} = {lim:.4f} m, [safety])")
        return None

    def check(self, velocities, positions=None, start=None) -> None:
        """:meth:`violation`, raised as :class:`SafetyViolation`."""
        why = self.violation(velocities, positions, start)
        if why is not None:
            raise SafetyViolation(why)


def _ee_position(task):
    """``q -> (3,)`` the end effector's position on the planner's model of ``task`` (built once)."""
    model = suites.of(task).planner_model(task)

    def position(q, model=model):  # the closure keeps the model (and its physics client) alive
        return np.asarray(model.robot.fk(q)[0], float)

    return position
