"""Safety limits for hardware: what a command stream is checked against before it is sent.

Every episode sent to a robot (:class:`planboot.robot.interface.RobotEnv`, and again by
``planboot robot-server`` on the robot's side) is checked first, at every control step ``i`` of
the stream (``Command``: desired positions ``y_i`` and velocities ``ẏ_i``, or open-loop velocities):

* **position**: ``lower_j <= y_ij <= upper_j``, the arm joints' limits (the URDF's);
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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planboot.errors import PlanbootError

TOLERANCE = 1e-9


class SafetyViolation(PlanbootError):
    """A command stream breaks a safety limit (the message says which, where and by how much)."""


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
        from planboot.planning.model import arm_joints

        from planboot.errors import TaskError

        names, lo, hi = arm_joints(task)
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
        tol = lambda lim: TOLERANCE * max(1.0, float(np.max(np.abs(lim))))  # noqa: E731
        checks = (
            ("position", y, self.lower, self.upper, "rad", "below its lower limit", "above its upper limit"),
        )
        for what, x, lo, hi, unit, below, above in checks:
            bad = np.argwhere((x < lo - tol(lo)) | (x > hi + tol(hi)))
            if len(bad):
                i, j = bad[0]
                side = (below, lo[j]) if x[i, j] < lo[j] else (above, hi[j])
                return (f"safety: {self._joint(j)} {what} {x[i, j]:.4f} {unit} at t = {i * self.dt:.3f} s is "
                        f"{side[0]} {side[1]:.4f} {unit}")
        bad = np.argwhere(np.abs(v) > self.velocity + tol(self.velocity))
        if len(bad):
            i, j = bad[0]
            return (f"safety: {self._joint(j)} velocity {v[i, j]:.4f} rad/s at t = {i * self.dt:.3f} s exceeds its "
                    f"limit {self.velocity[j]:.4f} rad/s ([safety] velocity_limits)")
        acc = np.diff(np.vstack([np.zeros((1, v.shape[1])), v]), axis=0) / self.dt
        bad = np.argwhere(np.abs(acc) > self.acceleration + tol(self.acceleration))
        if len(bad):
            i, j = bad[0]
            return (f"safety: {self._joint(j)} acceleration {acc[i, j]:.4f} rad/s² at t = {i * self.dt:.3f} s "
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
    from planboot.planning.model import make_planner_model

    model = make_planner_model(task)

    def position(q, model=model):  # the closure keeps the model (and its physics client) alive
        return np.asarray(model.robot.fk(q)[0], float)

    return position
