"""The suite seam (``planboot.suites.base.Suite``): a suite is one class and one line of
``registry.SUITES``; its ``[suite]`` keys are its settings table, read like a plugin's; nothing below
the suites (tasks, kinematics, sim, planning) imports them or asks which suite a task is."""

import ast
import dataclasses
import json
import re
from pathlib import Path

import numpy as np
import pytest

from planboot import registry, suites
from planboot.errors import TaskError
from planboot.sim.engine import Engine
from planboot.sim.env import PlanbootEnv
from planboot.suites.base import NoExpert
from planboot.suites.own import OWN, OwnSuite
from planboot.tasks.spec import builtin_tasks, load_task, task_from_dict, upgrade_task_dict, with_engine

SRC = Path(__file__).resolve().parents[2] / "src" / "planboot"


# ------------------------------------------------------------------ a whole suite, in a few lines


@dataclasses.dataclass(frozen=True)
class SlideSettings:
    stiffness: float = 1.0
    label: str = "slide"


class SlideEngine:
    """A one-joint arm pushing a slide at its own velocity: q_O follows the arm's joint 0."""

    n_joints = 7

    def __init__(self, task, gui=False):
        self.task = task
        self.k = task.suite.settings.stiffness
        self.reset()

    def reset(self, q_robot=None, q_object=None):
        self.q = np.zeros(7) if q_robot is None else np.asarray(q_robot, float).copy()
        self.qo = self.task.object.start if q_object is None else float(q_object)
        self.qd = np.zeros(7)

    def command_velocity(self, qd):
        self.qd = np.asarray(qd, float)

    def step(self, n=1):
        for _ in range(n):
            self.q = self.q + self.qd * 0.1
            self.qo = self.qo + self.k * self.qd[0] * 0.1

    def robot_q(self):
        return self.q.copy()

    def object_q(self):
        return self.qo

    def object_left_rest(self):
        return None

    def success(self):
        return self.qo >= 0.4  # the suite's own criterion (planboot's: within 10 % of the goal, 1.0)

    def joint_limits(self):
        return np.full(7, -3.0), np.full(7, 3.0)

    def object_sane_range(self):
        return -10.0, 10.0

    def object_escaped(self):
        return None

    def camera_image(self, width=480, height=360, target=None, distance=1.6, yaw=50.0, pitch=-30.0):
        return np.zeros((height, width, 3), np.uint8)

    def place(self, task):  # a slide that does not move
        self.task = task

    def close(self):
        pass


class SlideSuite(NoExpert):
    name = "slide"
    settings = SlideSettings
    draws_scenes = False

    def complete(self, data):
        data = dict(data)
        robot = dict(data.get("robot", {}))
        if "urdf" in robot:
            raise TaskError("robot.urdf: a slide task's robot is the suite's; leave it out")
        robot.update(
            urdf="", home=[0.0] * 7, velocity_limits=[1.0] * 7, acceleration_limits=[5.0] * 7, effort_limits=[10.0] * 7
        )
        data.update(robot=robot, sim={**data.get("sim", {}), "physics_hz": 10.0, "control_hz": 10.0})
        return data

    def validate(self, task):
        if task.suite.settings.stiffness > 2:
            raise TaskError(f"suite.stiffness: got {task.suite.settings.stiffness!r}; expected at most 2")

    def check_engine(self, task, engine):  # it runs only in its own env
        raise TaskError(f"engine: got {engine!r}; task {task.name!r} runs in its suite's own env")

    def make_engine(self, task, *, gui=False):
        return SlideEngine(task, gui)

    def planner_model(self, task, estimate=None):
        raise NotImplementedError

    def object_model(self, task):
        raise NotImplementedError

    def arm_joints(self, task):
        return [f"j{i}" for i in range(7)], np.full(7, -3.0), np.full(7, 3.0)

    def success_criterion(self, task):
        return "suite: the slide's own, q_O >= 0.4"

    def source(self, task):
        return f"the slide ({task.suite.settings.label})"

    def object_position(self, task):
        return np.zeros(3)


@pytest.fixture
def slide(monkeypatch, tmp_path):
    """The registry line, and nothing else: the suite is then a task file's [suite] name."""
    monkeypatch.setitem(registry._SUITES, "slide", (SlideSuite, None))
    p = tmp_path / "slide.toml"
    p.write_text(
        'horizon = 1.0\n[suite]\nname = "slide"\nstiffness = 0.5\n[object]\njoint = "slide"\nstart = 0.0\ngoal = 1.0\n'
    )
    return p


def test_a_suite_is_one_class_and_one_registry_line(slide):
    t = load_task(slide)
    s = suites.of(t)
    assert isinstance(s, SlideSuite) and isinstance(s, suites.Suite) and suites.named("slide") is s
    assert t.suite.settings == SlideSettings(stiffness=0.5)  # its own table, its defaults where none
    assert t.robot.home == (0.0,) * 7 and t.sim.control_hz == 10.0 and t.n_steps == 10  # completed by it
    assert t.to_dict()["suite"] == {"name": "slide", "stiffness": 0.5, "label": "slide"}
    assert task_from_dict(json.loads(json.dumps(t.to_dict()))) == t
    with suites.make_env(t) as env:  # its engine, through the Engine protocol
        assert isinstance(env.engine, SlideEngine) and isinstance(env.engine, Engine)
        env.reset()
        for _ in range(10):
            obs, *_ = env.step(np.array([1.0, 0, 0, 0, 0, 0, 0]))
        assert obs[7] == pytest.approx(0.5) and env.engine.success()
    from planboot.experiments.ppb import success_criterion

    assert success_criterion(t) == "suite: the slide's own, q_O >= 0.4"


@pytest.mark.parametrize(
    "edit, words",
    [
        (lambda s: s.replace("stiffness = 0.5", "stiffness = 5.0"), "suite.stiffness: got 5.0; expected at most 2"),
        (
            lambda s: s.replace("stiffness = 0.5", 'stiffness = "stiff"'),
            "suite.stiffness: got 'stiff'; expected a number",
        ),
        (
            lambda s: s.replace("stiffness = 0.5", "colour = 1"),
            "suite.colour: unknown key; accepted keys are label, stiffness",
        ),
        (
            lambda s: s.replace("[object]", '[robot]\nurdf = "kuka_iiwa/model.urdf"\n[object]'),
            "robot.urdf: a slide task's",
        ),
        (
            lambda s: s.replace('name = "slide"', 'name = "slyde"'),
            "suite.name: got 'slyde'; expected one of kitchen, metaworld, slide",
        ),
    ],
)
def test_a_suites_settings_are_checked_like_a_plugins_table(slide, edit, words):
    bad = edit(slide.read_text())
    slide.write_text(bad)
    with pytest.raises(TaskError) as e:
        load_task(slide)
    assert words in str(e.value) and "\n" not in str(e.value)


def test_a_suite_task_refuses_another_engine_and_planboots_own(slide):
    t = load_task(slide)
    with pytest.raises(TaskError, match="runs in its suite's own env"):
        with_engine(t, "mujoco")
    with pytest.raises(TaskError, match=r"engine=planboot\.suites\.of\(task\)\.make_engine"):
        PlanbootEnv(t)  # planboot's engines are for URDF tasks: the suite's is handed down


def test_the_engine_factory_rebuilds_the_suites_engine_after_a_fault(slide):
    built = []

    def factory(task, gui=False):
        built.append(SlideEngine(task, gui))
        return built[-1]

    env = PlanbootEnv(load_task(slide), engine=factory)
    env.reset()
    assert len(built) == 1
    built[0].qo = np.nan  # the simulation fails
    _, _, terminated, _, info = env.step(np.zeros(7))
    assert terminated and "non-finite" in info["fault"]
    env.reset()  # a new engine, from the same factory: nothing of the failed one survives
    assert len(built) == 2 and env.engine is built[1] and env.engine.object_q() == 0.0
    env.close()


# ------------------------------------------------------------------ planboot's own tasks are a suite


def test_planboots_own_tasks_are_the_default_suite():
    t = load_task("drawer")
    assert type(suites.of(t)) is OwnSuite and suites.of(t) is suites.named("") and isinstance(OWN, suites.Suite)
    assert t.suite.settings is None
    assert t.to_dict()["suite"] == {"name": ""}
    assert OWN.success_criterion(t).startswith("planboot: q_O within 10 %")
    assert OWN.source(t) == "" and list(OWN.object_position(t)) == list(t.object.base_position)
    names, lo, hi = OWN.arm_joints(t)
    assert len(names) == 7 and np.all(lo < hi)
    model = OWN.planner_model(t)
    try:
        r = model.arm_reach()  # the KUKA's second joint, 0.36 m above its base
        assert r.joint == "lbr_iiwa_joint_2" and np.allclose(r.shoulder, [0.0, 0.0, 0.36], atol=1e-6)
    finally:
        model.close()


def test_a_config_json_of_before_the_suite_seam_still_loads():
    """Every task's config.json held the kitchen's keys at their defaults: read as no [suite] table."""
    t = load_task("drawer")
    old = {
        **json.loads(json.dumps(t.to_dict())),
        "suite": {"name": "", "env": "", "task": "", "grasp_rpy": [0.0, 0.0, 0.0], "gripper": "open", "seed": 0},
    }
    assert task_from_dict(old) == t
    assert upgrade_task_dict(old)["suite"] == {"name": ""}
    with pytest.raises(TaskError, match=r"suite\.gripper: unknown key; a task of no suite has none but name"):
        task_from_dict({**old, "suite": {"name": "", "gripper": "closed"}})


# ------------------------------------------------------------------ the direction of the seam

BELOW = ("tasks", "kinematics", "sim", "planning")


def _imports(path: Path) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
            out.update(f"{node.module}.{a.name}" for a in node.names)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
    return out


def test_nothing_below_the_suites_imports_them():
    bad = {
        str(p.relative_to(SRC)): sorted(
            i for i in _imports(p) if i == "planboot.suites" or i.startswith("planboot.suites.")
        )
        for sub in BELOW
        for p in (SRC / sub).rglob("*.py")
    }
    assert {k: v for k, v in bad.items() if v} == {}


def test_no_module_outside_the_suites_asks_which_suite_a_task_is():
    """Only the suites read a task's [suite] table (and the loader that builds it, tasks.spec)."""
    attr = re.compile(r"\b(?!registry\b|args\b)\w+\.suite\b")
    hits = [
        f"{p.relative_to(SRC)}:{i}: {line.strip()}"
        for p in SRC.rglob("*.py")
        if "suites" not in p.relative_to(SRC).parts and p != SRC / "tasks" / "spec.py"
        for i, line in enumerate(p.read_text().splitlines(), 1)
        if attr.search(line)
    ]
    assert hits == []


@pytest.mark.parametrize("name", sorted(n for n in builtin_tasks() if n.startswith(("kitchen-", "metaworld-"))))
def test_a_suite_task_is_read_back_from_its_run_directory(name):
    """``planboot run`` reads the task back from config.json at its end (the final evaluation of a varied
    task): a suite's filled-in keys (its robot, its rates) must not read as the user's there."""
    from planboot.experiments.evaluate import run_task

    task = load_task(name)
    exp = json.loads(json.dumps({"task": task.to_dict()}))  # as config.json holds it
    assert run_task(exp) == task


def test_planboot_run_of_a_suite_task_ends_with_status_0(tmp_path):
    import subprocess
    import sys

    r = subprocess.run(
        [sys.executable, "-m", "planboot.cli", "run", "metaworld-drawer-open", "--init", "planner", "--seeds", "1"]
        + ["--iterations", "1", "--rollouts", "2", "--executor", "serial", "--out", str(tmp_path / "run")],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    rows = (tmp_path / "run" / "results.csv").read_text().splitlines()[1:]
    assert [row.split(",")[:4] for row in rows] == [["metaworld-drawer-open", "planner", "0", str(i)] for i in (0, 1)]
    assert all(row.split(",")[7] == "1" for row in rows)  # the planner's demo reaches the suite's success
