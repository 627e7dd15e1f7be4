"""The suite seam: what a suite provides, so that nothing outside ``planboot.suites`` asks which one it is.

A *suite* is where a task's world comes from: planboot's own URDF tasks (``suites.own``, the default)
or another benchmark suite's env and model (``suites.kitchen``: gymnasium-robotics' FrankaKitchen).
:class:`Suite` is the whole interface; ``planboot.suites.of(task)`` returns the task's.

It sits above the simulator and the planner: a suite *builds* engines (``sim.engine.Engine``) and
planner models (``planning.model.PlannerModel``), and the modules below never import it. They are
handed what they need instead: ``sim.env.PlanbootEnv(task, engine=suite.make_engine)`` (an engine
factory, used again to rebuild the engine after a failed step), and the planner's functions
(``planning.demos.initial_mp_demos(task, world=suite)``) a ``planning.model.PlannerWorld``, the part
of this protocol that the planner uses. The task loader (``tasks.spec``) asks the registry for a
named suite (``registry.suite``) for the three things it needs while a task file is read: the suite's
settings table (``settings``), the task file completed with what the suite decides (``complete``) and
the suite's checks (``validate``), as it asks for a plugin's table.

A suite's own keys are its settings: the ``[suite]`` table of a task file is ``name`` (which suite)
and the fields of the suite's ``settings`` dataclass, read as a plugin's table is (unknown keys,
wrong types and wrong lengths are one-line errors naming the key), then checked by its
``validate``; a task reads them as ``task.suite.settings``.

Adding a suite is one module with a class that implements :class:`Suite`, and one line in
``registry.SUITES`` (name -> the class's ``"module:Class"`` path and its pip extra).

Units: radians (metres for a prismatic joint), metres, as everywhere.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:
    from planboot.kinematics.object_model import ObjectModel
    from planboot.planning.demo import Demo
    from planboot.planning.model import PlannerModel
    from planboot.sim.engine import Engine
    from planboot.tasks.spec import TaskSpec


@runtime_checkable
class Suite(Protocol):
    """Where a task's world comes from: its task-file keys, its engine, its planner's model, its
    object's kinematics, its robot's joints and its success criterion."""

    name: str  # the task file's [suite] name ("" for planboot's own tasks)
    settings: type | None  # the frozen dataclass of its [suite] keys besides name (None: it has none)
    # whether it draws scenes of its own: ``[variation] suite = true`` takes a fresh one per episode
    # (its ``complete`` writes the ranges of its randomisation into the table); else that key is refused
    draws_scenes: bool

    # -- the task file (tasks.spec asks these, through registry.suite) --
    def complete(self, data: dict[str, Any]) -> dict[str, Any]:
        """A task file's tables (as TOML reads them, overrides set) with what the suite decides filled
        in: its robot (home, limits, base), its rates, its engine. It gives the robot all of ``home``,
        ``velocity_limits``, ``acceleration_limits`` and ``effort_limits`` (the loader fills only a
        URDF robot's from its file). A key that names what the suite owns is a one-line
        :class:`~planboot.errors.TaskError` naming it."""

    def validate(self, task: TaskSpec) -> None:
        """The suite's checks of a loaded task (its settings, the object's joint and grasp in its
        model, the robot's start within its limits, the horizon: ``tasks.spec.validate_horizon``):
        one-line errors naming field, value and what is accepted."""

    def check_engine(self, task: TaskSpec, engine: str) -> None:
        """Refuse (a one-line :class:`~planboot.errors.TaskError`) simulating ``task`` on ``engine``
        (``--engine``, one of ``registry.ENGINES``) where the suite runs only in its own env."""

    # -- the simulator --
    def make_engine(self, task: TaskSpec, *, gui: bool = False) -> Engine:
        """The task's ground truth at its start state (``sim.env.PlanbootEnv``'s ``engine=``)."""

    # -- the planner (planning.model.PlannerWorld) --
    def planner_model(self, task: TaskSpec, estimate: ObjectModel | None = None) -> PlannerModel:
        """The planner's model of the task, the object where ``estimate`` (default: the exact model)
        puts it. Its ``arm_reach()`` is the arm's reach (the planner's diagnostics)."""

    def object_model(self, task: TaskSpec) -> ObjectModel:
        """The object's exact kinematics (``[noise]`` perturbs them: ``ObjectModel.estimated``)."""

    def arm_joints(self, task: TaskSpec) -> tuple[list[str], np.ndarray, np.ndarray]:
        """The arm joints' names and (lower, upper) position limits, without building a model."""

    # -- words --
    def success_criterion(self, task: TaskSpec) -> str:
        """What an episode's ``success`` means for the task (summary.json, the printed table): for a
        suite with a criterion of its own, words that start with ``"suite"``."""

    def source(self, task: TaskSpec) -> str:
        """Where the task's robot and scene come from, in a few words (``planboot list``, errors):
        the suite's env and task, or ``""`` for planboot's own (its URDFs say it)."""

    def object_position(self, task: TaskSpec) -> np.ndarray:
        """(3,) a world point at the object, what a camera looks at (``planboot render``)."""

    # -- the expert arm (``--init expert``: experiments.demo_prep.expert_demos) --
    def expert_source(self, task: TaskSpec) -> str | None:
        """What the suite's own expert for the task is, in a few words (a scripted policy), or None
        where the suite has none (then ``--init expert`` is refused)."""

    def expert_demo(self, task: TaskSpec) -> Demo:
        """The expert's episode in ``task``'s scene, recorded as a demonstration
        (``planning.demo.Demo``, in the env the learners use); its report says the episode's success
        and the expert's own, on the suite's env stepped bare (``"ceiling"``)."""


class NoExpert:
    """The expert methods of a suite without an expert of its own (planboot's tasks, the kitchen)."""

    def expert_source(self, task: TaskSpec) -> None:
        return None

    def expert_demo(self, task: TaskSpec) -> Demo:
        from planboot.errors import ConfigError

        raise ConfigError(
            "--init", "expert", f"an arm of a suite with experts of its own (Meta-World); {task.name!r} has none"
        )


def own_env_only(task: TaskSpec, engine: str):
    """``Suite.check_engine`` of a suite that runs only in its own env (the kitchen, Meta-World): the
    one-line refusal of any ``--engine``."""
    from planboot.errors import TaskError

    raise TaskError(
        f"engine: got {engine!r}; task {task.name!r} runs in its suite's own env "
        f"(suite {task.suite.name!r}, on {task.sim.engine})"
    )


__all__ = ["NoExpert", "Suite", "own_env_only"]
