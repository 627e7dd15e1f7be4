"""T-ball: the bat is part of the robot, the ball a free body with a virtual prismatic joint in the
planner's model, the static kinematic plan knocks the ball off the tee, and a tiny run shows the
planner-initialised DMP ahead of a random one."""

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from planboot._bullet import pybullet as pb
from planboot._bullet import rpy_to_quat
from planboot.errors import TaskError
from planboot.experiments.ppb import run_ppb
from planboot.experiments.rollouts import replay_demo
from planboot.kinematics.object_model import ObjectModel
from planboot.kinematics.robot import RobotModel
from planboot.kinematics.urdf import UrdfError, compose_tool, parse_urdf
from planboot.planning.demos import initial_mp_demo
from planboot.sim.bullet import World
from planboot.sim.env import PlanbootEnv
from planboot.tasks.spec import TASK_DIR, load_task

ASSETS = TASK_DIR / "assets"
RADIUS = 0.045  # ball.urdf


TASK = "tball"  # the conftest fixture `task` loads it with 4 rollouts per update


@pytest.fixture(scope="module")
def demo(task):
    return initial_mp_demo(task)


# ------------------------------------------------------------------ the scene


def test_task_file_describes_a_free_ball_on_a_tee_and_a_paddle_on_the_flange(task):
    assert task.env_id == "planboot/TBall-v0" and task.policy == "dmp" and task.dmp.n_basis == 32
    assert task.object.free and task.object.axis == (0.0, 1.0, 0.0) and task.object.start == 0.0
    assert task.object.goal == 3.0 and task.robot.ee_link == "paddle_face"
    urdf = parse_urdf(task.robot_urdf())
    # the paddle is part of the robot: its face is at the end of the arm's 7-joint chain
    assert urdf.chain_joints("paddle_face") == [f"lbr_iiwa_joint_{i}" for i in range(1, 8)]
    assert urdf.joints["paddle_mount"].parent == "lbr_iiwa_link_7"


def test_bodies_have_the_masses_restitution_and_friction_of_their_urdfs(task):
    with World(task) as w:
        ball = pb.getDynamicsInfo(w.object, -1, physicsClientId=w.client)
        assert ball[0] == pytest.approx(0.17) and ball[1] == pytest.approx(0.5)  # mass, lateral friction
        assert ball[5] == pytest.approx(0.7) and ball[6] == pytest.approx(0.004)  # restitution, rolling
        blade = w.robot_links["paddle_blade"]
        info = pb.getDynamicsInfo(w.robot, blade, physicsClientId=w.client)
        assert info[0] == pytest.approx(0.30) and info[5] == pytest.approx(0.7)
        # the massless face frame does not get Bullet's 1 kg default
        assert pb.getDynamicsInfo(w.robot, w.ee_link, physicsClientId=w.client)[0] < 1e-3
        assert len(w.fixtures) == 1
        assert w.link_pose(w.fixtures[0], -1)[0] == pytest.approx((0.75, -0.2, 0.0), abs=1e-6)


def test_ball_rests_on_the_tee_and_the_idle_return_is_the_goal_error_throughout(task):
    with PlanbootEnv(task) as env:
        obs, _ = env.reset()
        total = 0.0
        for _ in range(env.max_steps):
            obs, r, *_ = env.step(np.zeros(7))
            total += r
        pos = env.engine.obj.position()
        # it settles into contact (< 2 mm) and stays on the tee
        assert np.linalg.norm(pos - np.array([0.75, -0.2, 0.45])) < 2e-3
        assert abs(obs[-1]) < 1e-4 and env.engine.object_left_rest() is False
        assert total == pytest.approx(-60.0 * 3.0**2 * env.max_steps, rel=1e-5)


def test_free_object_state_is_the_displacement_along_the_axis(task):
    with World(task) as w:
        w.reset(q_object=0.4)
        assert w.obj.position() == pytest.approx([0.75, 0.2, 0.45], abs=1e-12)
        assert w.object_q() == pytest.approx(0.4, abs=1e-12) and w.object_left_rest() is True
        # sideways and vertical motion is not q_O; leaving the tee is measured in 3-D
        pb.resetBasePositionAndOrientation(
            w.object, [0.75 + 0.5 * RADIUS, -0.2, 0.45 + 0.5 * RADIUS], [0, 0, 0, 1], physicsClientId=w.client
        )
        assert w.object_q() == pytest.approx(0.0, abs=1e-12) and w.object_left_rest() is False
        pb.resetBasePositionAndOrientation(
            w.object, [0.75, -0.2 - 1.1 * RADIUS, 0.45], [0, 0, 0, 1], physicsClientId=w.client
        )
        assert w.object_q() == pytest.approx(-1.1 * RADIUS) and w.object_left_rest() is True
        pb.resetBaseVelocity(w.object, [0.3, -1.5, 2.0], [0, 0, 0], physicsClientId=w.client)
        assert w.state().qd_object == pytest.approx(-1.5)


# ------------------------------------------------------------------ the planner's model


def test_virtual_joint_fk_agrees_with_the_simulated_ball(task):
    """f_O of the virtual prismatic joint: the contact frame is the ball's -y surface point, z = +y."""
    model = ObjectModel.from_task(task)
    assert model.joint_type == "prismatic" and model.surface_grasp
    assert (model.lower, model.upper) == (0.0, 3.0)
    qs = np.linspace(0.0, 1.5, 7)
    pos, quat = model.fk(qs)
    with World(task) as w:
        for q, p_model, q_model in zip(qs, pos, quat):
            w.reset(q_object=q)
            centre = w.obj.position()
            assert w.object_q() == pytest.approx(q, abs=1e-12)
            np.testing.assert_allclose(p_model, centre - RADIUS * np.array([0.0, 1.0, 0.0]), atol=1e-9)
            R = np.asarray(pb.getMatrixFromQuaternion(q_model)).reshape(3, 3)
            np.testing.assert_allclose(R[:, 2], [0.0, 1.0, 0.0], atol=1e-12)  # strike along +y
            np.testing.assert_allclose(R[:, 0], [1.0, 0.0, 0.0], atol=1e-12)  # face's long side horizontal
            # the planner's contact point touches the simulated ball's surface
            probe = pb.createCollisionShape(pb.GEOM_SPHERE, radius=1e-3, physicsClientId=w.client)
            body = pb.createMultiBody(0.0, probe, basePosition=list(p_model - 1e-3 * R[:, 2]), physicsClientId=w.client)
            d = min(c[8] for c in pb.getClosestPoints(body, w.object, 0.01, physicsClientId=w.client))
            assert abs(d) < 1e-4
            pb.removeBody(body, physicsClientId=w.client)


def test_paddle_face_fk_of_the_planner_agrees_with_the_simulator(task):
    rng = np.random.default_rng(0)
    with World(task) as w:
        c = pb.connect(pb.DIRECT)
        try:
            r = task.robot
            model = RobotModel.load(c, str(task.robot_urdf()), r.base_position, rpy_to_quat(r.base_rpy), r.ee_link)
            lo, hi = w.joint_limits()
            for _ in range(5):
                q = rng.uniform(lo, hi)
                w.reset(q_robot=q)
                p_sim, quat_sim = w.link_pose(w.robot, w.ee_link)
                p_mod, R_mod = model.fk_matrix(q)
                np.testing.assert_allclose(p_mod, p_sim, atol=1e-5)
                np.testing.assert_allclose(
                    R_mod, np.asarray(pb.getMatrixFromQuaternion(quat_sim)).reshape(3, 3), atol=1e-5
                )
        finally:
            pb.disconnect(c)


def test_contact_frame_is_orthonormal_for_any_axis():
    from planboot.kinematics.object_model import contact_frame

    for axis in ([0, 1, 0], [1, 0, 0], [0, 0, 1], [0.6, 0.0, -0.8], [1, 1, 1]):
        a = np.asarray(axis, float) / np.linalg.norm(axis)
        T = contact_frame(a, 0.05, np.array([0.0, 0.0, 1.0]))
        R = T[:3, :3]
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)
        np.testing.assert_allclose(R[:, 2], a, atol=1e-12)
        np.testing.assert_allclose(T[:3, 3], -0.05 * a, atol=1e-12)
        if abs(a[2]) < 0.99:
            assert abs(R[2, 0]) < 1e-12  # x horizontal


def test_planner_plans_a_strike_with_the_same_stages(demo):
    st = demo.report["stages"]
    assert set(st) == {"object_plan", "estimate_grasp", "grasp_path", "robot_path"}
    assert st["object_plan"]["start"] == 0.0 and st["object_plan"]["end"] == pytest.approx(3.0)
    # the grasp is the ball's -y surface point, approached along +y
    np.testing.assert_allclose(st["estimate_grasp"]["grasp_in_link"], [0.0, -RADIUS, 0.0], atol=1e-12)
    np.testing.assert_allclose(st["grasp_path"]["start_position"], [0.75, -0.2 - RADIUS, 0.45], atol=1e-9)
    # the arm follows the ball's virtual joint until its reach ends, well short of the 3 m goal
    rp = st["robot_path"]
    assert rp["stop_reason"] != "complete" and 0.1 < rp["reached_fraction"] < 0.6
    assert 0.3 < rp["object_reached"] < 1.8


def test_replayed_plan_knocks_the_ball_off_the_tee(task, demo):
    rep = replay_demo(task, demo)
    assert rep["object_final"] > 0.05  # the bound: the ball moved more than 5 cm
    assert rep["left_rest"] is True
    # treating the ball as static overestimates the push: it drops off the tee after a few cm
    assert rep["object_final"] < 0.5 * demo.report["object_reached"]
    assert rep["normalized_return"] > 0.02


# ------------------------------------------------------------------ learning


def test_tiny_run_planner_ahead_of_random_and_search_improves_on_it(engine_task, engine_demos):
    task, demos = engine_task, engine_demos
    assert len(demos.demos) == 1
    out = {}
    with PlanbootEnv(task) as env:
        for init in ("planner", "random"):
            # 6 updates: on MuJoCo (motor_impedance 0.999) the first gain comes at the 6th (ball 0.331 m at
            # iteration 0, 0.404 at 6; 4 updates stayed below 0.331)
            out[init] = run_ppb(task, init, 0, 6, demos if init == "planner" else None, env=env)
    p, r = out["planner"], out["random"]
    assert p[0].left_tee is True and p[0].object_final > 0.05  # contact at iteration 0
    assert r[0].left_tee is False and abs(r[0].object_final) < 1e-3
    assert p[0].normalized_return > r[0].normalized_return + 0.02
    # six PI²-CMA updates hit the ball further than the plan did
    assert max(x.object_final for x in p[1:]) > p[0].object_final


# ------------------------------------------------------------------ composing a tool onto an arm


def test_compose_tool_makes_mesh_paths_absolute_and_refuses_bad_mounts(tmp_path, task):
    arm = task.resolve(task.robot.urdf)
    out = compose_tool(arm, ASSETS / "paddle.urdf", "lbr_iiwa_link_7", (0, 0, 0.045), cache_dir=tmp_path)
    again = compose_tool(arm, ASSETS / "paddle.urdf", "lbr_iiwa_link_7", (0, 0, 0.045), cache_dir=tmp_path)
    assert out == again and out.parent == tmp_path and len(list(tmp_path.iterdir())) == 1
    meshes = [m.get("filename") for m in ET.parse(out).getroot().iter("mesh")]
    assert meshes and all(m.startswith("/") and (arm.parent / "meshes").as_posix() in m for m in meshes)
    mount = parse_urdf(out).joints["paddle_mount"]
    assert mount.type == "fixed" and mount.xyz.tolist() == [0.0, 0.0, 0.045]
    # another mount is another file
    other = compose_tool(arm, ASSETS / "paddle.urdf", "lbr_iiwa_link_7", (0, 0, 0.05), cache_dir=tmp_path)
    assert other != out
    with pytest.raises(UrdfError, match="no_link"):
        compose_tool(arm, ASSETS / "paddle.urdf", "no_link", cache_dir=tmp_path)
    with pytest.raises(UrdfError, match="already used"):
        compose_tool(arm, arm, "lbr_iiwa_link_7", cache_dir=tmp_path)


@pytest.mark.parametrize(
    "edit, words",
    [
        (("axis = [0.0, 1.0, 0.0]", "axis = [0.0, 2.0, 0.0]"), ["object.axis", "unit vector"]),
        (("goal = 3.0 ", "goal = -1.0 "), ["object.goal", "-1.0"]),
        (('kind = "free"', 'kind = "free"\njoint = "slide"'), ["object.joint", "free object"]),
        (('urdf = "assets/ball.urdf"', 'urdf = "assets/drawer.urdf"'), ["object.urdf", "movable joints"]),
        (('urdf = "assets/ball.urdf"', 'urdf = "assets/tee.urdf"'), ["object.urdf", "sphere"]),
        (
            ('tool_parent = "lbr_iiwa_link_7"', 'tool_parent = "lbr_iiwa_link_9"'),
            ["robot.tool_parent", "lbr_iiwa_link_9"],
        ),
        (('ee_link = "paddle_face"', 'ee_link = "bat_tip"'), ["robot.ee_link", "bat_tip"]),
    ],
)
def test_bad_free_object_and_tool_settings_are_named(tmp_path, edit, words):
    text = (TASK_DIR / "tball.toml").read_text()
    assert text.count(edit[0]) == 1
    text = text.replace(edit[0], edit[1]).replace('"assets/', f'"{ASSETS.as_posix()}/')
    path = tmp_path / "t.toml"
    path.write_text(text)
    with pytest.raises(TaskError) as err:
        load_task(path)
    for w in words:
        assert w in str(err.value)
