"""The project's exception hierarchy.

Every error that a user can cause (bad task file, bad CLI argument, an unreachable object) is a
:class:`PlanbootError`. The CLI prints such an error as one line and exits with status 2; anything
else is a bug and keeps its traceback.
"""

from __future__ import annotations

from dataclasses import dataclass


class PlanbootError(Exception):
    """Base class of every error planboot raises on purpose."""


class ConfigError(PlanbootError):
    """A configuration value is wrong: names the field, the value and what is accepted."""

    def __init__(self, field: str, value: object, accepted: str):
        self.field = field
        self.value = value
        self.accepted = accepted
        super().__init__(f"{field}: got {value!r}; expected {accepted}")

    def __reduce__(self):  # picklable: a worker process hands it back to the parent whole
        return type(self), (self.field, self.value, self.accepted)


class TaskError(PlanbootError):
    """A task file or its assets are invalid."""


@dataclass(frozen=True)
class Diagnosis:
    """Why a planning stage failed, as data a caller can act on without reading the message.

    Attributes
    ----------
    short:
        The reason in a few words (what ``approach = "auto"`` lists for a direction it rejects),
        e.g. ``"unreachable (closest: 3.2 cm and 1.0° off)"``.
    far:
        The point the robot had to reach lies beyond (or at the very edge of) the arm's reach.
    near:
        How near the failed reach came, to rank failures (``approach = "auto"`` refines around the
        nearest): the move in's reached fraction (0 to 1); 0 when every pre-grasp solution collides;
        minus the closest IK attempt's error (1 per cm plus 1 per 10°) when it is unreachable;
        ``-inf`` when there was nothing to reach (the grasp has no point along this approach).
    """

    short: str
    far: bool = False
    near: float = 0.0


class PlanningError(PlanbootError):
    """A stage of Algorithm 2 failed.

    Parameters
    ----------
    stage:
        One of ``"object_plan"``, ``"estimate_grasp"``, ``"grasp_path"``, ``"robot_path"``.
    message:
        What went wrong, in words a user can act on.
    diagnosis:
        The same as data (:class:`Diagnosis`), where the stage knows it (the robot's reach of the
        grasp), else ``None``. Kept through pickling, so a worker process hands it back whole.
    """

    def __init__(self, stage: str, message: str, diagnosis: Diagnosis | None = None):
        self.stage = stage
        self.reason = message
        self.diagnosis = diagnosis
        super().__init__(f"planning stage {stage!r} failed: {message}")

    def __reduce__(self):  # picklable: a seed's run plans in a worker process and may raise it there
        return type(self), (self.stage, self.reason, self.diagnosis)


class RunDirectoryError(PlanbootError):
    """A run directory cannot be used (different configuration, locked, corrupt)."""
