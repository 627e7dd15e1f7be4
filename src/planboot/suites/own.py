"""planboot's own tasks as a :class:`~planboot.suites.base.Suite`: the default one, of every task file
without a ``[suite]`` table.

Its world is the task file's URDFs: the engine ``[sim] engine`` names (``sim.engine.make_engine``:
PyBullet or MuJoCo), the planner's PyBullet model (``planning.model.make_planner_model``), the
object's kinematics from its URDF (``kinematics.object_model.ObjectModel.from_task``) and the arm's
joints from the robot's (``planning.model.arm_joints``); its success is planboot's criterion on q_O.
Its task file is checked by the spec's URDF checks (``tasks.spec.validate_urdf_task``: the rates, the
horizon, the URDFs, their joints and links); :meth:`OwnSuite.complete` adds nothing, and it runs on
every engine.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from planboot.planning.model import UrdfWorld
from planboot.sim.engine import Engine, make_engine
from planboot.suites.base import NoExpert
from planboot.tasks.spec import TaskSpec, validate_urdf_task

SUCCESS = "planboot: q_O within 10 % of the start-to-goal distance of the goal at the end"


class OwnSuite(UrdfWorld, NoExpert):
    """planboot's own tasks (URDF files): the default :class:`~planboot.suites.base.Suite`. Its
    planner's world (the planner's model, the object's kinematics, the arm's joints) is the
    planner's own default, ``planning.model.UrdfWorld``."""

    name = ""
    settings = None
    draws_scenes = False

    def complete(self, data: dict[str, Any]) -> dict[str, Any]:
        return data

    def validate(self, task: TaskSpec) -> None:
        validate_urdf_task(task)

    def check_engine(self, task: TaskSpec, engine: str) -> None:
        return None  # any engine of registry.ENGINES

    def make_engine(self, task: TaskSpec, *, gui: bool = False) -> Engine:
        return make_engine(task, gui=gui)

    def success_criterion(self, task: TaskSpec) -> str:
        return SUCCESS

    def source(self, task: TaskSpec) -> str:
        return ""

    def object_position(self, task: TaskSpec) -> np.ndarray:
        """The object's base."""
        return np.asarray(task.object.base_position, dtype=float)


OWN = OwnSuite()

__all__ = ["OWN", "OwnSuite", "SUCCESS"]
