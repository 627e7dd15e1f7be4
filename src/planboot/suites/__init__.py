"""Benchmark suites: tasks whose scene, robot and success criterion are another suite's, not planboot's.

A suite task file has a ``[suite]`` table (``tasks.spec.SuiteSpec``) naming the suite, its env and
the task; planboot then takes everything else from the suite's own loaded model:

* the **engine** is the suite's own env, stepped as it is (``Adapter.make_engine``): the env, the
  rollouts and the learners see it through the same ``sim.engine.Engine`` protocol as PyBullet's
  and MuJoCo's, and ``Engine.success()`` reports the suite's own success bookkeeping;
* the **planner's model** is a copy of the suite's model (``Adapter.planner_model``, a
  ``planning.model.PlannerModel``), never the env's;
* the **object's kinematic estimate** is read from that model (``Adapter.object_model``), and
  ``[noise]`` perturbs it as for a URDF object;
* the **robot's defaults** (home, limits, base) come from the suite's robot (``Adapter.defaults``).

An adapter is one module (``registry.SUITES``: name -> module) with those four functions and
``validate(spec)``; FrankaKitchen's is ``planboot.suites.kitchen``. A second suite (Meta-World,
say) is a second module of the same shape.
"""

from __future__ import annotations

import importlib
from types import ModuleType
from typing import TYPE_CHECKING

from planboot import registry
from planboot.errors import TaskError

if TYPE_CHECKING:
    from planboot.tasks.spec import TaskSpec


def adapter(name: str) -> ModuleType:
    """The adapter module of suite ``name`` (``registry.SUITES``)."""
    if name not in registry.SUITES:
        raise TaskError(f"suite.name: got {name!r}; expected one of {', '.join(registry.SUITES)}")
    module, extra = registry.SUITES[name]
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as e:
        if (e.name or "").startswith("planboot"):
            raise
        raise TaskError(f"suite.name: {name!r} needs {e.name!r}, which is not installed; "
                        f'pip install -c constraints.txt -e ".[{extra}]"') from None


def of(task: "TaskSpec") -> ModuleType | None:
    """The adapter of ``task``'s suite, or None for a planboot task (URDFs)."""
    return adapter(task.suite.name) if task.suite.name else None
