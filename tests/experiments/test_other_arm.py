"""Other robots from a task file alone: the Franka Panda (7 arm joints and two held fingers) and the
6-joint xArm6 closing the microwave door with a DMP, planned and learned like the KUKA's tasks."""

import numpy as np
import pytest

from planboot.experiments.rollouts import replay_demo
from planboot.experiments.runner import make_experiment, run_experiment
from planboot.experiments.store import RunStore
from planboot.planning.demos import initial_mp_demo
from planboot.sim.bullet import World
from planboot.tasks.spec import TASK_DIR, load_task, with_engine

PANDA = f"""
name = "panda-door"
policy = "dmp"
horizon = 5.0

[robot]
urdf = "franka_panda/panda.urdf"
ee_link = "panda_hand"
tool_offset = [0.0, 0.0, 0.11]     # 1 cm behind the fingertips
home = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]

[object]
urdf = "{(TASK_DIR / "assets" / "microwave.urdf").as_posix()}"
base_position = [0.95, -0.45, 0.0]
joint = "door_hinge"
grasp_link = "handle_grasp"
start = 1.5708
goal = 0.0

[sim.bullet]
joint_erp = 0.01
"""


XARM6 = (
    PANDA.replace('urdf = "franka_panda/panda.urdf"', 'urdf = "xarm/xarm6_robot.urdf"')
    .replace('ee_link = "panda_hand"', 'ee_link = "link6"')
    .replace("tool_offset = [0.0, 0.0, 0.11]     # 1 cm behind the fingertips", "tool_offset = [0.0, 0.0, 0.02]")
    .replace("home = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]", "home = [0.0, -0.5, -0.5, 0.0, 1.0, 0.0]")
    .replace("base_position = [0.95, -0.45, 0.0]", "base_position = [0.85, -0.45, 0.0]")
)
ARMS = {"panda": (PANDA, 7, 2), "xarm6": (XARM6, 6, 0)}


@pytest.fixture(scope="module", params=sorted(ARMS))
def arm(request, tmp_path_factory):
    text, n_arm, n_held = ARMS[request.param]
    assert text.count("urdf =") == 2
    path = tmp_path_factory.mktemp(request.param) / f"{request.param}_door.toml"
    path.write_text(text)
    return load_task(path), n_arm, n_held


@pytest.fixture(scope="module")
def task(arm):
    return arm[0]


def test_the_arm_is_the_chain_to_ee_link_and_other_joints_are_held(arm):
    task, n_arm, n_held = arm
    assert len(task.robot.home) == n_arm and task.robot.acceleration_limits == (5.0,) * n_arm
    if n_arm == 7:  # the Panda's URDF velocity limits
        assert task.robot.velocity_limits == (2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61)
    with World(task) as w:
        assert len(w.arm_joints) == n_arm and len(w.held_joints) == n_held
        w.reset()
        np.testing.assert_allclose(w.robot_q(), task.robot.home, atol=1e-12)


@pytest.fixture(scope="module")
def demo(task):
    return initial_mp_demo(task)  # the planner plans on its own PyBullet model, whatever the engine


def test_planner_closes_the_door_partway_with_the_panda(task, demo, engine):
    assert demo.report["reached_fraction"] > 0.3
    rep = replay_demo(with_engine(task, engine), demo)
    # executed by contact: the door swings most of the way shut (measured: Panda 0.740 on PyBullet,
    # 0.722 on MuJoCo; xArm6 0.807, 0.808)
    assert rep["fraction_of_goal"] > 0.5


@pytest.mark.slow
def test_panda_learns_and_the_planner_init_is_ahead(task, engine, tmp_path):
    exp = make_experiment(with_engine(task, engine), ["planner", "random"], seeds=2, iterations=2, rollouts=4)
    run_experiment(exp, tmp_path / "run", workers=1, log=lambda *a: None)
    rows = RunStore(tmp_path / "run").rows()
    p0 = [r["normalized_return"] for r in rows if r["init"] == "planner" and r["iteration"] == 0]
    r0 = [r["normalized_return"] for r in rows if r["init"] == "random" and r["iteration"] == 0]
    assert min(p0) > max(r0) + 0.3  # measured: planner 0.417-0.432 (Panda), 0.441 (xArm6), random 0.000, both engines
    later = [r["normalized_return"] for r in rows if r["init"] == "planner" and r["iteration"] > 0]
    assert max(later) > max(p0)  # two PI²-CMA updates already improve on the cloned plan
