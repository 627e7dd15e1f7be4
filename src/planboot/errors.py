"""The project's exception hierarchy.

Every error that a user can cause (bad task file, bad CLI argument, an unreachable object) is a
:class:`PlanbootError`. The CLI prints such an error as one line and exits with status 2; anything
else is a bug and keeps its traceback.
"""

from __future__ import annotations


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


class PlanningError(PlanbootError):
    """A stage of Algorithm 2 failed.

    Parameters
    ----------
    stage:
        One of ``"object_plan"``, ``"estimate_grasp"``, ``"grasp_path"``, ``"robot_path"``.
    message:
        What went wrong, in words a user can act on.
    """

    def __init__(self, stage: str, message: str):
        self.stage = stage
        self.reason = message
        super().__init__(f"planning stage {stage!r} failed: {message}")

    def __reduce__(self):  # picklable: a seed's run plans in a worker process and may raise it there
        return type(self), (self.stage, self.reason)


class RunDirectoryError(PlanbootError):
    """A run directory cannot be used (different configuration, locked, corrupt)."""
