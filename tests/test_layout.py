"""The house's dependency directions (DESIGN.md): low modules never import high ones, the planner
never imports the simulator, nothing above the engine seam imports an engine, and there is one
place for atomic writes and one registry of names. Read from the source (every import, including
those inside functions), so a function-local import cannot hide a wrong direction."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "planboot"


def _module(path: Path) -> str:
    parts = path.relative_to(SRC.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> set[str]:
    """Every module ``path`` imports anywhere in it (``from a.b import c`` counts as a.b and a.b.c)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
            out.update(f"{node.module}.{a.name}" for a in node.names)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
    return out


FILES = {_module(p): p for p in SRC.rglob("*.py")}


def _files_under(*prefixes: str) -> list[str]:
    return sorted(m for m in FILES if any(m == p or m.startswith(p + ".") for p in prefixes))


# a subsystem's settings (its task-file table and its names) is low wherever the subsystem is: it
# imports only the bottom (errors, io, registry), so the task spec assembles it without the subsystem
SETTINGS = sorted(m for m in FILES if m.endswith(".settings"))


def _offending(modules, forbidden) -> dict[str, list[str]]:
    bad = {}
    for m in modules:
        hits = sorted(i for i in _imports(FILES[m]) if any(i == f or i.startswith(f + ".") for f in forbidden)
                      and not any(i == s or i.startswith(s + ".") for s in SETTINGS))
        if hits:
            bad[m] = hits
    return bad


def test_the_planner_imports_nothing_of_the_simulator():
    planning = _files_under("planboot.planning")
    assert "planboot.planning.model" in planning and "planboot.planning.scene" in planning
    assert _offending(planning, ["planboot.sim", "planboot.experiments"]) == {}


LOW = ["planboot.errors", "planboot.io", "planboot.registry", "planboot.faults", "planboot._bullet", "planboot.tasks",
       "planboot.kinematics", "planboot.policies", "planboot.search"]


def test_low_modules_never_import_high_ones():
    high = ["planboot.sim", "planboot.planning", "planboot.experiments", "planboot.cli", "planboot.benchmarks"]
    assert _offending(_files_under(*LOW), high) == {}
    # the bottom: errors, io and the registry import nothing of planboot but errors
    bottom = _offending(["planboot.io", "planboot.registry", "planboot.errors", "planboot.faults"], ["planboot"])
    assert {m: [h for h in hits if not h.startswith("planboot.errors")] for m, hits in bottom.items()} == {
        m: [] for m in bottom}
    # the task spec reads the registry's names, never the learners, torch or an engine
    assert "planboot.registry" in _imports(FILES["planboot.tasks.spec"])
    assert _offending(["planboot.tasks.spec"], ["torch", "pybullet", "planboot._bullet", "mujoco"]) == {}


def test_the_settings_modules_import_only_the_bottom():
    assert {"planboot.planning.settings", "planboot.sim.settings", "planboot.robot.settings"} <= set(SETTINGS)
    for m in SETTINGS:
        ours = {i for i in _imports(FILES[m]) if i.startswith("planboot")}
        assert {i.rsplit(".", 1)[0] if i not in FILES else i for i in ours} <= {"planboot.errors", "planboot.io",
                                                                                "planboot.registry"}, m


def test_nothing_above_the_engine_seam_imports_an_engine():
    above = ["planboot.sim.env", "planboot.sim.engine", "planboot.envs", "planboot.benchmarks", "planboot.cli",
             *_files_under("planboot.experiments")]
    engines = ["planboot.sim.bullet", "planboot.sim.mujoco", "planboot._bullet", "pybullet", "pybullet_data", "mujoco"]
    assert _offending(above, engines) == {}


def test_the_robot_bridge_is_above_the_planner():
    """planboot.robot reads bags into planning's demos (robot.bags uses planning.demo_file's checks):
    the planner and the low modules never import it back (an optional extra's package, and above them)."""
    assert "planboot.planning.demo_file" in _imports(FILES["planboot.robot.bags"])
    assert _offending(_files_under("planboot.planning", *LOW), ["planboot.robot"]) == {}


def test_the_executors_do_not_import_the_runner():
    assert _offending(["planboot.experiments.executors"], ["planboot.experiments"]) == {}


@pytest.mark.parametrize("module", ["planboot.planning.demos", "planboot.planning.demo_file",
                                    "planboot.kinematics.urdf", "planboot.experiments.store"])
def test_files_are_written_through_the_io_module(module):
    assert "planboot.io" in _imports(FILES[module])


def test_one_atomic_write():
    """Only planboot.io makes temporary files and renames them into place."""
    writers = {m for m, p in FILES.items() if any(w in p.read_text() for w in ("mkstemp", "os.replace(", ".replace(path)"))}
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
    for m in ("planboot.experiments.learners", "planboot.experiments.rollouts", "planboot.experiments.runner",
              "planboot.tasks.spec", "planboot.cli"):
        text = FILES[m].read_text()
        assert '("dmp", "mlp")' not in text and '_INIT_IDS' not in text and 'INITS = (' not in text, m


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
