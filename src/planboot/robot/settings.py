"""The robot bridge's settings: the ``[safety]`` table of a task file, what a command stream must
respect before it is sent to a robot (``robot.safety.SafetyLimits`` applies it).

Low on purpose (it imports only ``planboot.errors``): the task spec (``planboot.tasks.spec``)
assembles it without importing the robot bridge or its optional dependencies.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from planboot.errors import TaskError


@dataclass(frozen=True)
class SafetySpec:
    """``[safety]``: what a command stream must respect before it is sent to a robot (``planboot run
    --robot``, ``planboot robot-server``; ``planboot.robot.safety``): the joint position limits (the
    URDF's), ``velocity_limits`` (rad/s per joint) and ``acceleration_limits`` (rad/s² per joint),
    and, with ``workspace_min`` / ``workspace_max`` (m, world frame, ``[x, y, z]`` each; both or
    neither), a box the end effector (``robot.ee_link``'s frame) must stay in at every commanded
    position. Set them to your robot's hardware limits. Empty velocity or acceleration limits are
    ``margin`` times ``robot.velocity_limits`` / ``robot.acceleration_limits``, the limits the
    planner retimes its demos to (a fitted DMP overshoots those by 8-20 %, exploration by more:
    ``docs/robot.md``).

    ``learning`` (default false: the paper's numbers stay the paper's) makes these limits part of
    every policy's execution, in simulation and on a robot alike (``docs/robot.md``, "Learning
    within the limits"): a DMP's τ is stretched to the smallest value whose stream passes them
    (``robot.safety.stretch``, in ``experiments.learners.DMPLearner``), and every command the
    simulator sends goes through a rate limiter on velocity and acceleration
    (``sim.limits.RateLimiter``), what a feedback policy learns through."""

    velocity_limits: tuple[float, ...] = ()
    acceleration_limits: tuple[float, ...] = ()
    margin: float = 2.0
    workspace_min: tuple[float, ...] = ()
    workspace_max: tuple[float, ...] = ()
    learning: bool = False

    def joint_limits(self, key: str, robot: Sequence[float]) -> tuple[float, ...]:
        """``velocity_limits`` or ``acceleration_limits`` (``key``) as given, or, empty, ``margin``
        times ``robot``, the robot's own (``robot.velocity_limits``, ``robot.acceleration_limits``)."""
        return tuple(getattr(self, key)) or tuple(self.margin * float(x) for x in robot)

    def check(self, prefix: str) -> None:
        """Positive limits and margin; the workspace box: both corners or neither, three finite
        numbers each, min < max. (The limits' lengths are checked against the arm where they are
        used, ``SafetyLimits.from_task``.)"""
        if not (math.isfinite(self.margin) and self.margin > 0):
            raise TaskError(
                f"{prefix}.margin: got {self.margin!r}; expected a number > 0 (a factor on the robot's limits)"
            )
        for key in ("velocity_limits", "acceleration_limits"):
            v = getattr(self, key)
            if any(not (math.isfinite(x) and x > 0) for x in v):
                raise TaskError(
                    f"{prefix}.{key}: got {list(v)!r}; expected positive numbers, one per arm joint (or [] "
                    f"for {prefix}.margin x robot.{key})"
                )
        lo, hi = self.workspace_min, self.workspace_max
        if not lo and not hi:
            return
        for key, v in (("workspace_min", lo), ("workspace_max", hi)):
            if len(v) != 3 or not all(math.isfinite(x) for x in v):
                raise TaskError(
                    f"{prefix}.{key}: got {list(v)!r}; expected [x, y, z] in metres (with the other "
                    "corner), or neither corner for no workspace box"
                )
        bad = [i for i in range(3) if not lo[i] < hi[i]]
        if bad:
            raise TaskError(
                f"{prefix}.workspace_max: got {list(hi)!r}; expected each coordinate above "
                f"workspace_min's ({list(lo)!r}; {'xyz'[bad[0]]} is not)"
            )
