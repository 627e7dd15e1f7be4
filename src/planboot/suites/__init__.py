"""Suites: where a task's world comes from, behind one protocol (``suites.base.Suite``).

planboot's own tasks (URDF files) are the default suite (``suites.own``); a task file with a
``[suite]`` table is another benchmark suite's, run in the suite's own env and scored by its own
success (``suites.kitchen``: gymnasium-robotics' FrankaKitchen). A suite provides:

* its **task-file keys**: its ``[suite]`` table's settings dataclass (``Suite.settings``, read as a
  plugin's table is), the task file completed with what it decides (``Suite.complete``: its robot's
  home, limits and base, its rates) and its checks (``Suite.validate``). The task loader asks the
  registry for them (``registry.suite``); it never imports this package;
* its **engine** (``Suite.make_engine``): the env, the rollouts and the learners see it through the
  same ``sim.engine.Engine`` protocol as PyBullet's and MuJoCo's, and ``Engine.success()`` reports a
  suite's own success bookkeeping. ``sim.env.PlanbootEnv`` takes it as ``engine=`` (a factory),
  :func:`make_env` passes it;
* the **planner's model** (``Suite.planner_model``, a ``planning.model.PlannerModel``, with the
  arm's reach), the **object's kinematic estimate** (``Suite.object_model``; ``[noise]`` perturbs it
  as for a URDF object) and the **arm's joints** (``Suite.arm_joints``): the planner takes the suite
  as its ``planning.model.PlannerWorld`` (``world=``);
* its **words**: what ``success`` means (``Suite.success_criterion``), where the task comes from
  (``Suite.source``), where a camera looks (``Suite.object_position``).

The modules below this package (tasks, kinematics, sim, planning) never import it; the modules
above (experiments, robot, api, cli, envs, benchmarks) ask :func:`of`. A suite is one module with a
class implementing ``Suite``, and one line of ``registry.SUITES`` (name -> the class's path and its
pip extra); a second suite (Meta-World, say) is a second module and a second line.
"""

from __future__ import annotations

from planboot import registry
from planboot.sim.env import PlanbootEnv
from planboot.suites.base import Suite
from planboot.tasks.spec import TaskSpec, load_task, with_engine


def named(name: str) -> Suite:
    """The suite ``[suite] name`` names: planboot's own for ``""``, else ``registry.SUITES``'s (a
    :class:`~planboot.errors.TaskError` for an unknown or uninstalled one)."""
    return registry.suite(name)


def of(task: TaskSpec) -> Suite:
    """The suite of ``task``: always one (planboot's own for a task without a ``[suite]`` table)."""
    return named(task.suite.name)


def make_env(
    task: TaskSpec | str = "drawer", *, engine: str | None = None, cls: type[PlanbootEnv] = PlanbootEnv, **kw
) -> PlanbootEnv:
    """``PlanbootEnv`` (or its subclass ``cls``, e.g. ``sim.env.RecordingEnv``) of ``task`` (a spec,
    or a task's name or path) on its suite's engine; ``engine`` (``"bullet"``, ``"mujoco"``)
    overrides a planboot task's ``[sim] engine`` (a suite's task refuses another engine); ``kw`` are
    ``PlanbootEnv``'s (``gui``, ``render_mode``)."""
    spec = with_engine(task if isinstance(task, TaskSpec) else load_task(task), engine)
    return cls(spec, engine=of(spec).make_engine, **kw)


__all__ = ["Suite", "make_env", "named", "of"]
