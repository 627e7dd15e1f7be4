"""The names planboot accepts, in one place: policy classes, initialisations and physics engines.

Low on purpose: it imports nothing of planboot (classes are named by import path and imported only
when asked for), so the task-file validation (``tasks.spec``), the learners, the labels of plots
and summaries, the runner and the CLI all read the same tables without importing torch or a
physics engine.

``POLICIES``
    ``policy`` of a task file -> :class:`PolicyEntry`: the learner class (a policy class wired to
    its search, ``experiments.learners``) and the words the labels are made of.
``INITS`` / ``FITTED`` / ``RECORDED``
    the arms of an experiment (``--init``): planner demonstrations, a random policy, recorded
    demonstrations (``--init demo:FILE``), and the Stable-Baselines3 baselines; ``FITTED`` are the
    arms of the task's own policy class that are fitted to demonstrations.
``SB3_INITS``
    the Stable-Baselines3 arms (``experiments.sb3``): init -> (algorithm, whether it starts from the
    planner's demonstrations).
``DEMO_SOURCE``
    the arms that use demonstrations -> whose (``bc-ppo`` clones the planner arm's own).
``INIT_STREAMS``
    the random-number stream of each init (the second element of a generator key,
    ``experiments.rollouts.generator``). A recorded-demo arm draws the planner arm's numbers (common
    random numbers: the two differ only in their demonstrations).
``ENGINES``
    ``[sim] engine`` -> the engine class (``sim.engine.make_engine`` builds it).
``SUITES``
    ``[suite] name`` -> the suite's adapter module (``planboot.suites``) and its pip extra.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

SB3_INITS = MappingProxyType({"ppo": ("PPO", False), "sac": ("SAC", False), "bc-ppo": ("PPO", True)})
INITS = ("planner", "random", "demo", *SB3_INITS)
FITTED = ("planner", "demo")
RECORDED = "demo"
DEMO_SOURCE = MappingProxyType({"planner": "planner", "demo": "demo", "bc-ppo": "planner"})
INIT_STREAMS = MappingProxyType({"planner": 0, "random": 1, "demo": 0, "ppo": 2, "sac": 3, "bc-ppo": 4})
# the SB3 arms' labels: what ran, whatever the task's policy class
SB3_LABELS = MappingProxyType({"ppo": "SB3 PPO (from scratch)", "sac": "SB3 SAC (from scratch)",
                               "bc-ppo": "planner → BC → SB3 PPO"})

# [dmp] fit -> its name in labels ("planner → LWR → PI²-CMA")
DMP_FITS = MappingProxyType({"lwr": "LWR", "ridge": "ridge"})


@dataclass(frozen=True)
class PolicyEntry:
    """One policy class and its search.

    ``learner`` is ``"module:Class"``; ``fit_label(task_dict)`` names FitPolicy (it may depend on
    the task, e.g. the DMP's ``dmp.fit``); ``search`` is the search from demonstrations and
    ``random_search`` the one from a random policy."""

    learner: str
    fit_label: Callable[[Mapping[str, Any]], str]
    search: str
    random_search: str


def _dmp_fit(d: Mapping[str, Any]) -> str:
    fit = d.get("dmp", {}).get("fit", "lwr")
    return DMP_FITS.get(fit, fit)


POLICIES = MappingProxyType({
    "dmp": PolicyEntry("planboot.experiments.learners:DMPLearner", _dmp_fit, "PI²-CMA", "PI²-CMA"),
    "mlp": PolicyEntry("planboot.experiments.learners:MLPLearner", lambda d: "BC", "DAPG", "NPG"),
})

DEFAULT_ENGINE = "bullet"  # [sim] engine when a task file says none
ENGINES = MappingProxyType({
    "bullet": "planboot.sim.bullet:BulletEngine",
    "mujoco": "planboot.sim.mujoco:MujocoEngine",
})
# what to install for an engine that is not a core dependency: pip's extra of planboot
ENGINE_EXTRAS = MappingProxyType({"mujoco": "mujoco"})
# [suite] name -> (its adapter module, the pip extra that installs the suite); see planboot.suites
SUITES = MappingProxyType({"kitchen": ("planboot.suites.kitchen", "kitchen")})


def load(path: str) -> Any:
    """The object an ``"module:attribute"`` path names (imports the module)."""
    module, _, name = path.partition(":")
    return getattr(importlib.import_module(module), name)


def learner_class(policy: str) -> type:
    """The learner class of a task's ``policy`` (imports it: torch for the MLP)."""
    return load(POLICIES[policy].learner)


SB3_LEARNER = "planboot.experiments.sb3:SB3Learner"


def method_label(task, init: str) -> str:
    """What an arm is, by policy class and initialisation: ``"planner → LWR → PI²-CMA"``,
    ``"random → NPG"`` etc., for a ``TaskSpec`` or its ``to_dict()`` (as a run directory's
    config.json holds it); the init itself for an unknown init or policy."""
    if init in SB3_LABELS:
        return SB3_LABELS[init]
    d = task.to_dict() if hasattr(task, "to_dict") else task
    entry = POLICIES.get(d.get("policy"))
    if entry is None or init not in INITS:
        return init
    if init in FITTED:
        return f"{init} → {entry.fit_label(d)} → {entry.search}"
    return f"{init} → {entry.random_search}"


def method_labels(task) -> dict[str, str]:
    """The label of every init (see :func:`method_label`)."""
    return {init: method_label(task, init) for init in INITS}
