"""The house's dependency directions (DESIGN.md), read from the source.

Every ``import`` of a planboot file counts, the function-local ones included (so a function-local
import cannot hide a wrong direction or a circle), and those under ``if TYPE_CHECKING:`` too
(``TYPE_ONLY_IMPORTS_COUNT``). An import names one file: ``from planboot.a import b`` is the file ``planboot/a/b.py``
when there is one, else ``planboot/a/__init__.py``; the parent packages' ``__init__`` files that
Python also runs are not edges (a package re-exporting its own modules is not a circle). Names
resolved from strings (``importlib``, the registry's ``"module:attr"`` entries) are not imports.

The checks are transitive: a module may not *reach* a forbidden one through any chain of imports.
``LAYERS`` and ``APART`` below are the whole rule; each failure lists every offending edge, chain or
circle.
"""

from __future__ import annotations

import ast
import fnmatch
from functools import cache
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "planboot"
ROOT = "planboot"

# Bottom to top. A module may import modules of its own row or of rows below it, never above.
# An entry names a module and every module under it (``planboot.sim`` is the package and its
# files); a wildcard entry matches by ``fnmatch``. A module belongs to the longest entry matching it
# (``planboot.planning.settings`` to ``planboot.*.settings``, not to ``planboot.planning``); the
# entry ``planboot`` is the package's ``__init__`` only.
LAYERS = [
    (
        "bottom",
        [
            "planboot.errors",
            "planboot.io",
            "planboot.registry",
            "planboot.faults",
            "planboot._threads",
            "planboot._environ",
            "planboot.cpu_kind",
            "planboot.exact",  # fixed-order numerics of the DMP path (numpy only)
        ],
    ),
    ("settings", ["planboot.*.settings"]),  # a subsystem's settings dataclass and its checks
    # _bullet: the PyBullet client helpers (quiet import, URDF loading), which the planner's
    # kinematics (kinematics.robot: FK and Jacobians on a PyBullet body) and the engine share
    ("low", ["planboot.tasks", "planboot.kinematics", "planboot.policies", "planboot.search", "planboot._bullet"]),
    ("engines and planner", ["planboot.sim", "planboot.planning"]),
    ("suites", ["planboot.suites"]),  # build engines and planner models
    ("robot and experiments", ["planboot.robot", "planboot.experiments"]),
    ("top", ["planboot.api", "planboot.cli", "planboot.benchmarks", "planboot.envs", "planboot._docs", ROOT]),
]

# An import under ``if TYPE_CHECKING:`` never runs, but a lower module naming a higher one's type
# depends on it all the same (and such imports closed the circle suites <-> tasks.spec): they count.
TYPE_ONLY_IMPORTS_COUNT = True

# (a, b): a module under a must not reach one under b, although their rows allow it.
APART = [
    ("planboot.planning", "planboot.sim"),  # the planner imports nothing of the simulator
    ("planboot.robot", "planboot.experiments"),  # the robot bridge is below the experiments
]


def _module(path: Path) -> str:
    parts = path.relative_to(SRC.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


FILES = {_module(p): p for p in sorted(SRC.rglob("*.py"))}


def _package(module: str) -> str:
    return module if FILES[module].name == "__init__.py" else module.rpartition(".")[0]


def _type_checking_nodes(tree: ast.AST) -> set[int]:
    """The ids of the nodes under ``if TYPE_CHECKING:`` (not run)."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for child in node.body:
                out.update(id(n) for n in ast.walk(child))
    return out


@cache
def _statements(module: str) -> tuple[tuple[str, tuple[str, ...]], ...]:
    """Every import in ``module``, anywhere in it: ``(base, names)`` for ``from base import names``
    (relative ones resolved), ``(name, ())`` for ``import name``."""
    tree = ast.parse(FILES[module].read_text())
    skip = set() if TYPE_ONLY_IMPORTS_COUNT else _type_checking_nodes(tree)
    out = []
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                pkg = _package(module).split(".")
                pkg = pkg[: len(pkg) - node.level + 1]
                base = ".".join(pkg + ([base] if base else []))
            out.append((base, tuple(a.name for a in node.names)))
        elif isinstance(node, ast.Import):
            out.extend((a.name, ()) for a in node.names)
    return tuple(out)


@cache
def _imports(module: str) -> frozenset[str]:
    """Every module name ``module`` imports, third-party ones included (``from a.b import c``
    counts as a.b and a.b.c)."""
    return frozenset(n for base, names in _statements(module) for n in (base, *(f"{base}.{a}" for a in names)))


@cache
def _edges(module: str) -> frozenset[str]:
    """The planboot files ``module`` imports: ``from a import b`` is the file a.b if there is one,
    else the file a."""
    out = set()
    for base, names in _statements(module):
        if not (base == ROOT or base.startswith(ROOT + ".")):
            continue
        for name in names or ("",):
            target = f"{base}.{name}" if f"{base}.{name}" in FILES else base
            while target not in FILES:  # import planboot.a.b.name_of_no_file: its nearest file
                target = target.rpartition(".")[0]
            out.add(target)
    out.discard(module)
    return frozenset(out)


def _path(source: str, goal) -> list[str] | None:
    """A shortest chain of imports from ``source`` to a module for which ``goal`` holds."""
    back, frontier = {source: None}, [source]
    while frontier:
        nxt = []
        for m in frontier:
            for t in sorted(_edges(m)):
                if t in back:
                    continue
                back[t] = m
                if goal(t):
                    chain = [t]
                    while back[chain[-1]] is not None:
                        chain.append(back[chain[-1]])
                    return chain[::-1]
                nxt.append(t)
        frontier = nxt
    return None


def _under(module: str, entry: str) -> bool:
    if entry == ROOT:
        return module == ROOT
    return any(fnmatch.fnmatchcase(module, p) for p in (entry, entry + ".*"))


def _entry(module: str) -> str | None:
    """The longest LAYERS entry that holds ``module``."""
    hits = [e for _, entries in LAYERS for e in entries if _under(module, e)]
    return max(hits, key=lambda e: (e.count("."), "*" not in e), default=None)


RANK = {e: i for i, (_, entries) in enumerate(LAYERS) for e in entries}


def _rank(module: str) -> int:
    return RANK[_entry(module)]


def _chain(chain: list[str]) -> str:
    return " -> ".join(chain)


def test_every_module_has_a_row():
    unplaced = sorted(m for m in FILES if _entry(m) is None)
    assert not unplaced, "modules in no row of LAYERS:\n  " + "\n  ".join(unplaced)
    unused = sorted(
        e for _, entries in LAYERS for e in entries if "*" not in e and not any(_entry(m) == e for m in FILES)
    )  # a pattern may wait for its files
    assert not unused, "LAYERS entries that hold no module:\n  " + "\n  ".join(unused)
    assert {"planboot.suites.kitchen", "planboot.robot.bags", "planboot.sim.mujoco.engine"} <= set(FILES)


def test_no_import_goes_up_a_layer():
    """Every edge: from a module to one of its own row or below (the direct cause of every chain
    that the transitive test below reports)."""
    bad = [
        f"{m} ({LAYERS[_rank(m)][0]}) imports {t} ({LAYERS[_rank(t)][0]})"
        for m in sorted(FILES)
        for t in sorted(_edges(m))
        if _rank(t) > _rank(m)
    ]
    assert not bad, f"{len(bad)} imports go up a layer:\n  " + "\n  ".join(bad)


def test_no_module_reaches_a_higher_layer():
    """Transitively: the shortest chain from each module to the first module above its row."""
    bad = []
    for m in sorted(FILES):
        chain = _path(m, lambda t, r=_rank(m): _rank(t) > r)  # noqa: B008 (m's rank, bound now)
        if chain:
            bad.append(f"{_chain(chain)}  ({LAYERS[_rank(m)][0]} reaches {LAYERS[_rank(chain[-1])][0]})")
    assert not bad, f"{len(bad)} modules reach a higher layer:\n  " + "\n  ".join(bad)


@pytest.mark.parametrize(("low", "high"), APART, ids=[f"{a}-{b}" for a, b in APART])
def test_apart(low, high):
    bad = []
    for m in sorted(FILES):
        if _under(m, low):
            # a subsystem's settings module is below both (the settings row): reaching it is no contact
            chain = _path(m, lambda t: _under(t, high) and LAYERS[_rank(t)][0] != "settings")
            if chain:
                bad.append(_chain(chain))
    assert not bad, f"{len(bad)} modules of {low} reach {high}:\n  " + "\n  ".join(bad)


def _cycles() -> list[list[str]]:
    """The strongly connected components of more than one file (Tarjan), each sorted."""
    index, low, stack, on, comps = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(_edges(v)):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                comps.append(sorted(comp))

    for v in sorted(FILES):
        if v not in index:
            visit(v)
    return sorted(comps)


def test_no_import_circle():
    """The module-level graph of planboot's files, function-local imports included, has no circle."""
    lines = []
    for comp in _cycles():
        first = comp[0]  # one shortest circle through the component's first file
        back = min(
            ([first] + (_path(s, lambda t, f=first: t == f) or [s]) for s in sorted(_edges(first)) if s in comp),
            key=len,
        )
        lines.append(f"{len(comp)} files: {', '.join(comp)}\n    e.g. {_chain(back)}")
    assert not lines, f"{len(lines)} import circles:\n  " + "\n  ".join(lines)


def test_the_planner_model_and_the_io_imports_are_there():
    """The tests above see the graph (a parser that found no imports would pass them)."""
    assert "planboot.registry" in _edges("planboot.tasks.spec")
    assert "planboot.planning.demo_file" in _edges("planboot.robot.bags")
    assert "planboot.errors" in _edges("planboot.registry")  # function-local imports are seen
    assert _path("planboot.cli", lambda t: t == "planboot.errors") is not None


def test_the_task_spec_imports_no_heavy_dependency():
    """The task spec reads the registry's names, never the learners, torch or an engine."""
    chain = _path(
        "planboot.tasks.spec",
        lambda t: any(i == h or i.startswith(h + ".") for i in _imports(t) for h in ("torch", "pybullet", "mujoco")),
    )
    assert chain is None, _chain(chain)
    assert not {i for i in _imports("planboot.tasks.spec") if i.split(".")[0] in ("torch", "pybullet", "mujoco")}


def test_nothing_above_the_engine_seam_imports_an_engine():
    above = [
        "planboot.sim.env",
        "planboot.sim.engine",
        "planboot.envs",
        "planboot.benchmarks",
        "planboot.cli",
        *sorted(m for m in FILES if _under(m, "planboot.experiments")),
    ]
    engines = ["planboot.sim.bullet", "planboot.sim.mujoco", "planboot._bullet"]
    third = ("pybullet", "pybullet_data", "mujoco")
    bad = {
        m: sorted(
            {t for t in _edges(m) if any(_under(t, e) for e in engines)}
            | {i for i in _imports(m) if i.split(".")[0] in third}
        )
        for m in above
    }
    assert {m: v for m, v in bad.items() if v} == {}


def test_the_executors_do_not_import_the_runner():
    chain = _path("planboot.experiments.executors", lambda t: _under(t, "planboot.experiments"))
    assert chain is None, _chain(chain)


@pytest.mark.parametrize(
    "module",
    [
        "planboot.planning.demo",
        "planboot.planning.demo_file",
        "planboot.kinematics.urdf",
        "planboot.experiments.store",
    ],
)
def test_files_are_written_through_the_io_module(module):
    assert "planboot.io" in _edges(module)


def test_one_atomic_write():
    """Only planboot.io makes temporary files and renames them into place."""
    writers = {
        m for m, p in FILES.items() if any(w in p.read_text() for w in ("mkstemp", "os.replace(", ".replace(path)"))
    }
    assert writers == {"planboot.io"}


def test_one_registry_of_policies_and_inits():
    """The names live in planboot.registry: the spec's validation, the learners and the labels read it."""
    from planboot import registry
    from planboot.experiments import learners, rollouts
    from planboot.tasks import spec

    assert set(registry.POLICIES) == {"dmp", "mlp"}
    assert registry.learner_class("dmp") is learners.DMPLearner and registry.learner_class("mlp") is learners.MLPLearner
    assert rollouts.INITS is registry.INITS and rollouts.FITTED is registry.FITTED
    assert learners.method_label is registry.method_label
    assert spec.POLICIES is registry.POLICIES and spec.ENGINES is registry.ENGINES
    for m in (
        "planboot.experiments.learners",
        "planboot.experiments.rollouts",
        "planboot.experiments.runner",
        "planboot.tasks.spec",
        "planboot.cli",
    ):
        text = FILES[m].read_text()
        assert '("dmp", "mlp")' not in text and "_INIT_IDS" not in text and "INITS = (" not in text, m


def test_the_planners_model_and_the_engine_are_their_protocols():
    from planboot.kinematics.robot import RobotModel
    from planboot.planning.model import ArmKinematics, PlannerModel, make_planner_model
    from planboot.tasks.spec import load_task

    scene = make_planner_model(load_task("drawer"))
    try:
        assert isinstance(scene, PlannerModel) and isinstance(scene.robot, ArmKinematics)
        assert isinstance(scene.robot, RobotModel)
        check = scene.validity_fn(margin=0.01, reference_q=scene.robot.home)
        assert check(scene.robot.home) and check.margin == 0.01
    finally:
        scene.close()
