"""The names planboot accepts, in one place: policy classes, initialisations and physics engines.

Low on purpose: it imports nothing of planboot but :mod:`planboot.errors` (classes are named by import path and
imported only when asked for), so the task-file validation (``tasks.spec``), the learners, the labels of plots
and summaries, the runner and the CLI all read the same tables without importing torch or a
physics engine.

``POLICIES``
    ``policy`` of a task file -> :class:`PolicyEntry`: the learner class (a policy class wired to
    its search, ``experiments.learners``) and the words the labels are made of.
``INITS`` / ``FITTED`` / ``RECORDED``
    the arms of an experiment (``--init``): planner demonstrations, a random policy, recorded
    demonstrations (``--init demo:FILE``), the suite's own expert recorded (``expert``: Meta-World's
    scripted policies, ``Suite.expert_demo``), and the Stable-Baselines3 baselines; ``FITTED`` are
    the arms of the task's own policy class that are fitted to demonstrations.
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
    ``[suite] name`` -> the suite's class (a ``planboot.suites.Suite``) and its pip extra;
    :func:`suite` makes it.
``SEARCHES``
    ``[search] algorithm`` -> :class:`SearchEntry`: a search over a policy's parameter vector (the
    DMP's), ask/tell (``experiments.learners.ParameterSearch``). PI²-CMA is the built-in one.

Extension without forking: :func:`register_learner` adds a policy class with its search (a task
file's ``policy = "name"`` picks it), :func:`register_search` a parameter search (``[search]
algorithm = "name"``). Each may bring a settings dataclass: the task file's ``[name]`` table,
validated like every other table. Installed packages do the same through the entry-point group
``planboot.plugins`` (:data:`PLUGIN_GROUP`): each entry point names a function that registers, called
once before the first task is loaded (:func:`load_plugins`).
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

from planboot.errors import ConfigError, PlanbootError, TaskError

SB3_INITS = MappingProxyType({"ppo": ("PPO", False), "sac": ("SAC", False), "bc-ppo": ("PPO", True)})
INITS = ("planner", "random", "demo", *SB3_INITS, "planner-fixed", "replan", "expert")
FITTED = ("planner", "demo", "planner-fixed", "expert")
EXPERT = "expert"  # the suite's own expert, recorded in the task's scenes (experiments.demo_prep.expert_demos)
RECORDED = "demo"
# the arms of a varied task only (tasks.variation): the paper's method on the nominal scene alone,
# evaluated on varied ones; and the planner alone, planning every evaluation scene (no learning)
VARIED_ONLY = ("planner-fixed", "replan")
EVALUATION_ONLY = ("replan",)  # arms with no search: one row, iteration 0
DEMO_SOURCE = MappingProxyType(
    {"planner": "planner", "demo": "demo", "bc-ppo": "planner", "planner-fixed": "planner", "expert": "expert"}
)
INIT_STREAMS = MappingProxyType(
    {
        "planner": 0,
        "random": 1,
        "demo": 0,
        "ppo": 2,
        "sac": 3,
        "bc-ppo": 4,
        "planner-fixed": 0,
        "replan": 5,
        "expert": 0,
    }
)
# the SB3 arms' labels: what ran, whatever the task's policy class
SB3_LABELS = MappingProxyType(
    {"ppo": "SB3 PPO (from scratch)", "sac": "SB3 SAC (from scratch)", "bc-ppo": "planner → BC → SB3 PPO"}
)

# a [dmp] fit (policies.settings.FIT_METHODS) whose name in labels is not the fit's own: "planner →
# LWR → PI²-CMA", "planner → ridge → PI²-CMA"
_FIT_LABELS = MappingProxyType({"lwr": "LWR"})


@dataclass(frozen=True)
class PolicyEntry:
    """One policy class and its search: a *learner* (the protocol is
    ``experiments.learners.Learner``).

    ``learner`` is the class or its ``"module:Class"`` path. ``fit_label(task_dict)`` (or a string)
    names FitPolicy in labels (it may depend on the task, e.g. the DMP's ``dmp.fit``); ``search`` is
    the search from demonstrations and ``random_search`` the one from a random policy. ``settings``:
    a dataclass, the task file's ``[name]`` table (``TaskSpec.table(name)``), or None. ``searches``:
    whether ``[search] algorithm`` may choose the learner's parameter search (``SEARCHES``)."""

    learner: Any
    fit_label: Callable[[Mapping[str, Any]], str] | str
    search: Callable[[Mapping[str, Any]], str] | str
    random_search: str
    settings: type | None = None
    searches: bool = False
    # the learner of a varied task's planner and random arms (tasks.variation), if not ``learner``
    contextual: Any = None

    def fit_name(self, d: Mapping[str, Any]) -> str:
        return self.fit_label if isinstance(self.fit_label, str) else self.fit_label(d)

    def search_name(self, d: Mapping[str, Any]) -> str:
        """The search from demonstrations, as ``d`` (a task dict) sets it up."""
        return self.search if isinstance(self.search, str) else self.search(d)


@dataclass(frozen=True)
class SearchEntry:
    """A search over a policy's parameter vector: ``factory(theta0, blocks, context)`` returns an
    ask/tell search (``experiments.learners.ParameterSearch``); ``label`` names it in labels;
    ``settings`` is the dataclass of its ``[name]`` table, or None."""

    factory: Any
    label: str
    settings: type | None = None


def _dmp_fit(d: Mapping[str, Any]) -> str:
    fit = d.get("dmp", {}).get("fit", "lwr")
    return _FIT_LABELS.get(fit, fit)


def _mlp_search(d: Mapping[str, Any]) -> str:
    """DAPG, or NPG when ``npg.dapg_lambda0 = 0``: no demonstration term, the plain natural gradient
    from the cloned policy (a sweep's λ0 = 0 point is NPG, not DAPG)."""
    lam0 = (d.get("npg") or {}).get("dapg_lambda0", 0.01)
    return "NPG" if lam0 == 0 else "DAPG"


BUILTIN_POLICIES = ("dmp", "mlp")
_POLICIES: dict[str, PolicyEntry] = {
    "dmp": PolicyEntry(
        "planboot.experiments.learners:DMPLearner",
        _dmp_fit,
        "PI²-CMA",
        "PI²-CMA",
        searches=True,
        contextual="planboot.experiments.learners:ContextualDMPLearner",
    ),
    "mlp": PolicyEntry("planboot.experiments.learners:MLPLearner", "BC", _mlp_search, "NPG"),
}
POLICIES = MappingProxyType(_POLICIES)
DEFAULT_SEARCH = "pi2cma"  # [search] algorithm when a task file says none (for a learner that searches)
_SEARCHES: dict[str, SearchEntry] = {"pi2cma": SearchEntry("planboot.experiments.learners:pi2cma_search", "PI²-CMA")}
SEARCHES = MappingProxyType(_SEARCHES)
# the task file's own tables (and keys), which a plugin may not take as its name: tasks.spec reserves
# the fields of TaskSpec when it is imported (reserve_tables), and names registered before that are
# checked again when it reads the plugins' tables (plugin_tables)
_RESERVED_TABLES: set[str] = set()

PLUGIN_GROUP = "planboot.plugins"
_plugins_loaded = False


def _check_name(kind: str, name: Any, builtin) -> None:
    if not isinstance(name, str) or not name.replace("-", "").replace("_", "").isalnum():
        raise ConfigError(f"{kind} name", name, "letters, digits, '-' and '_'")
    if name in builtin or name in _RESERVED_TABLES:
        raise ConfigError(
            f"{kind} name",
            name,
            f"a name other than the built-in ones ({', '.join(sorted(builtin))}) and the task file's tables",
        )


def _check_settings(kind: str, name: str, settings) -> None:
    if settings is not None and not (
        isinstance(settings, type) and dataclasses.is_dataclass(settings) and settings.__dataclass_params__.frozen
    ):
        raise ConfigError(
            f"{kind} {name!r} settings",
            settings,
            "a frozen dataclass (@dataclass(frozen=True); its fields are the [name] table)",
        )


def register_learner(
    name: str,
    learner: Any,
    *,
    fit: Callable[[Mapping[str, Any]], str] | str = "fit",
    search: str = "search",
    random_search: str | None = None,
    settings: type | None = None,
    searches: bool = False,
) -> PolicyEntry:
    """Add a learner (a policy class and its search) under ``name``: a task file's ``policy =
    "name"`` then runs it everywhere planboot runs a policy (``planboot run``, ``reproduce``, the
    Python API).

    Registering the same name again replaces the entry (re-running a notebook cell).

    Parameters
    ----------
    name : str
        The task file's ``policy``; letters, digits, ``-`` and ``_``, neither a built-in one nor
        one of the task file's own tables (``robot``, ``safety``, ...: its ``[name]`` table would
        take theirs).
    learner : type or str
        A class ``learner(task, env)`` implementing ``experiments.learners.Learner``, or its
        ``"module:Class"`` path (imported when first used, so also in worker processes).
    fit, search, random_search : str
        The words of its labels: ``"planner → {fit} → {search}"``, ``"random → {random_search}"``
        (default ``search``). ``fit`` may be a function of the task's dict.
    settings : dataclass type, optional
        Its settings: the task file's ``[name]`` table, validated like every table (unknown keys and
        wrong types are errors); the learner reads them as ``task.table(name)``.
    searches : bool
        Whether ``[search] algorithm`` may pick the learner's parameter search (``SEARCHES``).
    """
    _check_name("learner", name, BUILTIN_POLICIES)
    _check_settings("learner", name, settings)
    if not (isinstance(learner, str) and ":" in learner) and not callable(learner):
        raise ConfigError(f"learner {name!r}", learner, "a class or a 'module:Class' path")
    entry = PolicyEntry(learner, fit, search, random_search or search, settings, searches)
    _POLICIES[name] = entry
    return entry


def register_search(name: str, factory: Any, *, label: str | None = None, settings: type | None = None) -> SearchEntry:
    """Add a parameter search under ``name`` (``[search] algorithm = "name"``, for a learner that
    searches over a parameter vector: the DMP's).

    ``factory(theta0, blocks, context)`` (or its ``"module:function"`` path) returns an ask/tell
    search, ``experiments.learners.ParameterSearch``; ``context`` is a
    ``experiments.learners.SearchContext`` (rollouts per update, whether the policy was fitted to
    demonstrations, the search's settings). ``label`` names it in labels (default ``name``);
    ``settings`` is the dataclass of its ``[name]`` table. ``name`` is refused as ``register_learner``
    refuses one.
    """
    _check_name("search", name, (DEFAULT_SEARCH,))
    _check_settings("search", name, settings)
    entry = SearchEntry(factory, label or name, settings)
    _SEARCHES[name] = entry
    return entry


def unregister(name: str) -> None:
    """Remove a registered learner or search (not a built-in one); what a test cleans up with."""
    if name not in BUILTIN_POLICIES:
        _POLICIES.pop(name, None)
    if name != DEFAULT_SEARCH:
        _SEARCHES.pop(name, None)


def reserve_tables(names) -> None:
    """Refuse ``names`` (the task file's own tables, ``tasks.spec``) as a learner's or search's name."""
    _RESERVED_TABLES.update(names)


def reserved_tables() -> frozenset[str]:
    """The names :func:`reserve_tables` has refused so far."""
    return frozenset(_RESERVED_TABLES)


def plugin_tables() -> dict[str, type]:
    """The settings dataclass of every registered learner and search that has one, by table name.
    Raises ``ConfigError`` for a name registered before the task file's tables were reserved that is
    one of them (its table would take the task's own)."""
    load_plugins()
    for kind, entries, builtin in (("learner", _POLICIES, BUILTIN_POLICIES), ("search", _SEARCHES, (DEFAULT_SEARCH,))):
        for name in entries:
            if name not in builtin:
                _check_name(kind, name, builtin)
    out = {n: e.settings for n, e in _POLICIES.items() if e.settings is not None}
    out.update({n: e.settings for n, e in _SEARCHES.items() if e.settings is not None})
    return out


def load_plugins() -> None:
    """Call every ``planboot.plugins`` entry point's function once (installed plugins register
    their learners and searches). A plugin that fails to load is an error naming it."""
    global _plugins_loaded
    if _plugins_loaded:
        return
    _plugins_loaded = True
    from importlib.metadata import entry_points

    for ep in entry_points(group=PLUGIN_GROUP):
        try:
            hook = ep.load()
            if callable(hook):
                hook()
        except Exception as e:  # a plugin's bug: one line naming it, not planboot's traceback
            raise PlanbootError(
                f"plugin {ep.name!r} ({ep.value}, entry point group {PLUGIN_GROUP}): {type(e).__name__}: {e}"
            ) from e


def plugin_entries(policy: str, search: str = "") -> dict:
    """The registrations a task of ``policy`` and ``search`` algorithm needs, to send to worker
    processes that did not run the user's registering code (``experiments.executors``)."""
    out = {}
    if policy not in BUILTIN_POLICIES and policy in _POLICIES:
        out[("learner", policy)] = _POLICIES[policy]
    if search and search != DEFAULT_SEARCH and search in _SEARCHES:
        out[("search", search)] = _SEARCHES[search]
    return out


def install_entries(entries: Mapping) -> None:
    """Register what :func:`plugin_entries` gave (in a worker process)."""
    for (kind, name), entry in entries.items():
        (_POLICIES if kind == "learner" else _SEARCHES)[name] = entry


DEFAULT_ENGINE = "bullet"  # [sim] engine when a task file says none
ENGINES = MappingProxyType(
    {
        "bullet": "planboot.sim.bullet:BulletEngine",
        "mujoco": "planboot.sim.mujoco:MujocoEngine",
    }
)
# what to install for an engine that is not a core dependency: pip's extra of planboot
ENGINE_EXTRAS = MappingProxyType({"mujoco": "mujoco"})
# [suite] name -> (its class, a ``planboot.suites.Suite``, or the class's "module:Class" path; the pip
# extra that installs the suite, or None). Adding a suite is its module and one line here.
_SUITES: dict[str, tuple[Any, str | None]] = {
    "": ("planboot.suites.own:OwnSuite", None),  # planboot's own tasks: a task file without [suite]
    "kitchen": ("planboot.suites.kitchen:KitchenSuite", "kitchen"),
    "metaworld": ("planboot.suites.metaworld:MetaWorldSuite", "metaworld"),
}
SUITES = MappingProxyType(_SUITES)


def suite(name: str) -> Any:
    """The suite a task file's ``[suite] name`` names (``SUITES``): its class, imported and made once
    per process. What the task loader asks for a suite's settings table, its defaults and its checks
    (``tasks.spec``, as it asks for a plugin's table), and what ``planboot.suites.of`` returns.

    Raises :class:`~planboot.errors.TaskError` for a name not in ``SUITES``, and for a suite whose
    package is not installed, with the command that installs it."""
    if not isinstance(name, str) or name not in _SUITES:
        raise TaskError(f"suite.name: got {name!r}; expected one of {', '.join(n for n in _SUITES if n)}")
    cls, extra = _SUITES[name]
    try:
        return _suite_instance(cls)
    except ModuleNotFoundError as e:
        if (e.name or "").startswith("planboot"):
            raise
        how = f'pip install -c constraints.txt -e ".[{extra}]"' if extra else "install it"
        raise TaskError(f"suite.name: {name!r} needs {e.name!r}, which is not installed; {how}") from None


@functools.cache
def _suite_instance(cls: Any) -> Any:
    return resolve(cls)()


def load(path: str) -> Any:
    """The object an ``"module:attribute"`` path names (imports the module)."""
    module, _, name = path.partition(":")
    return getattr(importlib.import_module(module), name)


def resolve(obj: Any) -> Any:
    """A registered class or function, or the one its ``"module:attribute"`` path names."""
    return load(obj) if isinstance(obj, str) else obj


def learner_class(policy: str) -> type:
    """The learner class of a task's ``policy`` (imports it: torch for the MLP)."""
    load_plugins()
    return resolve(POLICIES[policy].learner)


def search_label(d: Mapping[str, Any], entry: PolicyEntry, random: bool) -> str:
    """The search's name in labels: the learner's own, or ``[search] algorithm``'s."""
    algorithm = (d.get("search") or {}).get("algorithm", "") if entry.searches else ""
    if algorithm and algorithm != DEFAULT_SEARCH:
        found = _SEARCHES.get(algorithm)
        return found.label if found is not None else algorithm
    return entry.random_search if random else entry.search_name(d)


SB3_LEARNER = "planboot.experiments.sb3:SB3Learner"


def method_label(task, init: str) -> str:
    """What an arm is, by policy class and initialisation: ``"planner → LWR → PI²-CMA"``,
    ``"random → NPG"`` etc., for a ``TaskSpec`` or its ``to_dict()`` (as a run directory's
    config.json holds it); the init itself for an unknown init, "init → policy" for a learner not
    registered in this process."""
    if init in SB3_LABELS:
        return SB3_LABELS[init]
    d = task.to_dict() if hasattr(task, "to_dict") else task
    if init not in INITS:
        return init
    load_plugins()
    entry = POLICIES.get(d.get("policy"))
    if entry is None:  # a learner registered in another process (user code): named by its policy
        return f"{init} → {d.get('policy')}"
    if varied(d):  # a skill over scene contexts (tasks.variation)
        fit = entry.fit_name(d)
        if init == "replan":  # experiments.learners.ReplanLearner: a DMP fitted, else the demo tracked
            what = fit if d.get("policy") == "dmp" else "demo tracked"
            return f"replan → {what} per scene (no learning)"
        if init == "planner-fixed":
            return f"planner, nominal scene → {fit} → {search_label(d, entry, False)}"
        if d.get("policy") == "dmp":
            per = "" if init == "random" else f" → {fit} per context + linear map"
            return f"{init}{per} → contextual PI²-CMA"
        if init in FITTED:
            return f"{init} → {fit} (all contexts) → {search_label(d, entry, False)}"
        return f"{init} → {search_label(d, entry, True)}"
    if init in FITTED:
        return f"{init} → {entry.fit_name(d)} → {search_label(d, entry, False)}"
    return f"{init} → {search_label(d, entry, True)}"


def varied(d: Mapping[str, Any]) -> bool:
    """Whether a task's ``to_dict()`` (a config.json's task) varies its scene: a ``[variation]`` range
    wider than a point (``tasks.variation``)."""
    v = d.get("variation") or {}
    pairs = [*(v.get("object_position") or ()), v.get("object_yaw") or (), v.get("object_start") or ()]
    return any(len(r) == 2 and r[1] > r[0] for r in pairs) or any(w > 0 for w in v.get("robot_home") or ())


def method_labels(task) -> dict[str, str]:
    """The label of every init the task can run (see :func:`method_label`): a task of one scene has
    no ``VARIED_ONLY`` arms, and ``EXPERT`` is left to the summaries that ran it (only a suite with
    an expert of its own runs it, which this table, below the suites, cannot ask)."""
    d = task.to_dict() if hasattr(task, "to_dict") else task
    return {init: method_label(d, init) for init in INITS if (init not in VARIED_ONLY or varied(d)) and init != EXPERT}
