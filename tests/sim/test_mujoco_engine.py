"""The MuJoCo engine (planboot.sim.mujoco): the engine protocol, the arm's motors, the tasks' contacts
executed from planner demos, rendering, determinism."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys

import numpy as np
import pytest

import planboot.sim.mujoco  # noqa: F401  (imports mujoco with its headless GL back end)

pytest.importorskip("mujoco")

from planboot.errors import TaskError  # noqa: E402
from planboot.planning.demos import initial_mp_demos  # noqa: E402
from planboot.sim.engine import Engine  # noqa: E402
from planboot.sim.mujoco import MujocoEngine, gl  # noqa: E402
from planboot.tasks.spec import load_task  # noqa: E402

HOME = np.array([0.0, 0.496, 0.0, -1.083, 0.0, 1.563, 0.0])  # drawer.toml: the arm out, flange down


def with_sim(task, **mujoco):
    return dataclasses.replace(
        task, sim=dataclasses.replace(task.sim, mujoco=dataclasses.replace(task.sim.mujoco, **mujoco))
    )


def with_effort(task, effort):
    return dataclasses.replace(task, robot=dataclasses.replace(task.robot, effort_limits=tuple(effort)))


@pytest.fixture(scope="module")
def drawer():
    return load_task("drawer")


@pytest.fixture(scope="module")
def engine(drawer):
    e = MujocoEngine(drawer)
    yield e
    e.close()


def execute(engine, task, demo) -> np.ndarray:
    """The demo tracked as the env tracks it (a = clip(ẏ + k (y − q)) at the control rate, physics
    substeps in between), from its own start; q_O after each control step."""
    times = np.arange(task.n_steps) * task.control_dt
    y, yd = demo.sample(times)
    lim = np.asarray(task.robot.velocity_limits)
    engine.reset(q_robot=demo.q[0])
    q_o = np.empty(len(y))
    for i in range(len(y)):
        engine.command_velocity(np.clip(yd[i] + task.sim.tracking_gain * (y[i] - engine.robot_q()), -lim, lim))
        engine.step(task.substeps)
        q_o[i] = engine.object_q()
    return q_o


def planned_demo(name):
    task = load_task(name)
    task = dataclasses.replace(task, demos=dataclasses.replace(task.demos, n=1))
    demos, failures = initial_mp_demos(task)
    assert demos, failures
    return task, demos[0]


# ------------------------------------------------------------------ the protocol


def test_engine_satisfies_the_protocol(engine, drawer):
    assert isinstance(engine, Engine)
    assert engine.task is drawer and engine.n_joints == 7
    lower, upper = engine.joint_limits()
    np.testing.assert_allclose(
        upper, [2.96705972839, 2.09439510239, 2.96705972839, 2.09439510239, 2.96705972839, 2.09439510239, 3.05432619099]
    )
    np.testing.assert_allclose(lower, -upper)
    assert engine.object_sane_range() == pytest.approx((-0.3, 0.6))  # [0, 0.3] widened by its length
    assert engine.object_left_rest() is None and engine.object_escaped() is None
    assert engine.success() is None  # no criterion of its own: planboot's applies


def test_reset_puts_robot_and_object_where_asked(engine):
    q = HOME + 0.1
    engine.reset(q, 0.12)
    np.testing.assert_allclose(engine.robot_q(), q)
    assert engine.object_q() == pytest.approx(0.12)
    engine.reset()
    np.testing.assert_allclose(engine.robot_q(), HOME)
    assert engine.object_q() == 0.0


def test_reset_places_a_free_object_along_its_axis():
    e = MujocoEngine(load_task("tball"))
    try:
        assert e.object_q() == pytest.approx(0.0) and e.object_left_rest() is False
        e.reset(q_object=0.3)
        assert e.object_q() == pytest.approx(0.3)
        assert e.object_left_rest() is True and e.object_escaped() is None
        assert e.object_sane_range() == (-50.0, 50.0)
    finally:
        e.close()


# ------------------------------------------------------------------ the motors


def test_zero_command_holds_the_arm_against_gravity(engine):
    engine.reset()
    engine.step(480)  # 2 s, the arm reaching out (datasheet torques)
    assert np.abs(engine.robot_q() - HOME).max() < 2e-3
    assert np.abs(engine.motor_torques()[1]) > 10  # joint 2 carries the arm


def test_motor_impedance_is_how_stiff_the_motors_hold(drawer):
    creep = {}
    for impedance in (0.999, 0.9999):
        e = MujocoEngine(with_sim(drawer, motor_impedance=impedance))
        try:
            assert np.all(e.model.tendon_solimp_fri[:, :2] == impedance)
            assert np.all(e.model.jnt_solimp[e._arm_jnt, :2] == 0.9999)  # the limits stay MuJoCo's stiffest
            e.step(1200)  # 5 s
            creep[impedance] = np.abs(e.robot_q() - HOME).max()
        finally:
            e.close()
    assert creep[0.9999] < 1e-3 < creep[0.999] < 4e-3  # measured 5e-4 and 2.5e-3; PyBullet 2.3e-3


def test_a_weak_arm_sags(drawer):
    e = MujocoEngine(with_effort(drawer, [5.0] * 7))
    try:
        e.step(60)  # 0.25 s, falling (later the arm lands on the floor)
        assert e.robot_q()[1] - HOME[1] > 0.25  # the shoulder gives way (PyBullet: 0.34 rad, MuJoCo 0.34)
        assert abs(e.motor_torques()[1]) == pytest.approx(5.0, rel=1e-6)  # saturated
    finally:
        e.close()


def test_a_velocity_command_is_tracked(engine):
    engine.reset()
    qd = np.array([0.5, -0.5, 0.5, 0.5, 0.5, 1.0, 1.0])
    engine.command_velocity(qd)
    engine.step(24)  # 0.1 s
    np.testing.assert_allclose(engine.robot_qd(), qd, rtol=0.03)


def test_a_motor_saturates_at_its_effort_limit(drawer):
    effort = [5.0, 176.0, 110.0, 110.0, 110.0, 40.0, 40.0]
    e = MujocoEngine(with_effort(drawer, effort))
    try:
        import mujoco

        M = np.zeros((e.model.nv, e.model.nv))
        mujoco.mj_fullM(e.model, M, e.data.qM) if hasattr(e.data, "qM") else mujoco.mj_fullM(e.model, e.data, M)
        inertia = M[0, 0]  # about the vertical axis, the other joints held rigid by their motors
        e.command_velocity(np.array([10.0, 0, 0, 0, 0, 0, 0]))
        e.step(24)
        assert abs(e.motor_torques()[0]) == pytest.approx(5.0, rel=1e-6)
        # 5 N·m less the URDF's damping (0.5 N·m s/rad) for 0.1 s, far from the commanded 10 rad/s
        expected = 5.0 / inertia * 0.1
        assert e.robot_qd()[0] == pytest.approx(expected, rel=0.05)
    finally:
        e.close()


def test_joint_limits_are_enforced(engine):
    lower, upper = engine.joint_limits()
    q = HOME.copy()
    q[0] = upper[0] - 0.05
    engine.reset(q)
    engine.command_velocity(np.array([1.0, 0, 0, 0, 0, 0, 0]))
    engine.step(240)
    assert upper[0] - 1e-3 < engine.robot_q()[0] < upper[0] + 1e-3  # PyBullet: within 1e-7


def test_a_slammed_door_stops_dead_at_its_frame():
    e = MujocoEngine(load_task("microwave"))
    try:
        e.reset(q_object=0.5)
        e.data.qvel[e.model.jnt_dofadr[e.model.joint("object/door_hinge").id]] = -5.0  # shut, hard
        q = []
        for _ in range(120):
            e.step(1)
            q.append(e.object_q())
    finally:
        e.close()
    assert -0.03 < min(q) and max(q[40:]) < 0.02  # PyBullet (joint_erp 0.01): -0.016, then -0.006


def test_restitution_is_calibrated_on_a_simulated_impact():
    from planboot.sim.mujoco.scene import rebound, restitution_dampratio

    for e in (0.14, 0.49):  # the ball on the tee, on the paddle
        assert rebound(restitution_dampratio(e, 0.02, 1 / 240), 0.02, 1 / 240) == pytest.approx(e, abs=0.01)
    assert rebound(restitution_dampratio(0.0, 0.02, 1 / 240), 0.02, 1 / 240) < 0.015  # Bullet's default: none


# ------------------------------------------------------------------ the tasks, by contact


def test_the_drawer_is_pulled_open_by_the_planners_demo():
    task, demo = planned_demo("drawer")
    e = MujocoEngine(task)
    try:
        q_o = execute(e, task, demo)
    finally:
        e.close()
    assert q_o[-1] > 0.2  # PyBullet: 0.287 of the planned 0.30


def test_the_microwave_door_closes_partway_by_the_planners_demo():
    task, demo = planned_demo("microwave")
    e = MujocoEngine(task)
    try:
        q_o = execute(e, task, demo)
    finally:
        e.close()
    assert q_o[-1] < task.object.start - 0.5  # from 1.57 rad open; PyBullet ends at 0.31


def test_the_ball_leaves_the_tee_when_hit():
    task, demo = planned_demo("tball")
    e = MujocoEngine(task)
    try:
        q_o = execute(e, task, demo)
        assert e.object_left_rest() is True
        assert e.object_escaped() is None
    finally:
        e.close()
    assert q_o[-1] > 0.1  # along +y; PyBullet: 0.23


def test_primitive_collision_builds_and_pulls_the_drawer_too():
    import mujoco

    task, demo = planned_demo("drawer")
    e = MujocoEngine(with_sim(task, collision="primitive"))
    try:
        colliding = {int(e.model.geom_type[g]) for g in range(e.model.ngeom) if e.model.geom_contype[g] == 2}
        assert colliding <= {int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_CYLINDER)}
        q_o = execute(e, task, demo)
    finally:
        e.close()
    assert q_o[-1] > 0.2


OTHER_ARM = """
name = "other-arm"
[robot]
urdf = "{urdf}"
ee_link = "{ee}"
[object]
urdf = "{door}"
base_position = [0.95, -0.45, 0.0]
joint = "door_hinge"
grasp_link = "handle_grasp"
start = 1.5708
goal = 0.0
"""


@pytest.mark.parametrize(
    "urdf, ee, n, held", [("franka_panda/panda.urdf", "panda_hand", 7, 2), ("xarm/xarm6_robot.urdf", "link6", 6, 0)]
)
def test_other_arms_from_a_task_file(tmp_path, urdf, ee, n, held):
    """The Panda's fingers are held where they are; the xArm6's URDF inertia, which MuJoCo refuses as
    it is, is balanced."""
    from planboot.kinematics.urdf import parse_urdf

    door = (load_task("microwave").path.parent / "assets" / "microwave.urdf").as_posix()
    path = tmp_path / "arm.toml"
    path.write_text(OTHER_ARM.format(urdf=urdf, ee=ee, door=door))
    task = load_task(path)
    e = MujocoEngine(task)
    try:
        assert e.n_joints == n and len(e.scene.held_joints) == held
        joints = parse_urdf(task.robot_urdf())
        np.testing.assert_allclose(e.joint_limits()[1], [joints.joints[j].upper for j in joints.chain_joints(ee)])
        q0 = e.robot_q()
        e.step(240)
        assert np.abs(e.robot_q() - q0).max() < 2e-3
    finally:
        e.close()


def test_unknown_collision_kind_is_a_task_error(tmp_path):
    text = (load_task("drawer").path.read_text() + '\n[sim.mujoco]\ncollision = "hull"\n').replace(
        'urdf = "assets/drawer.urdf"', f'urdf = "{load_task("drawer").path.parent / "assets/drawer.urdf"}"'
    )
    path = tmp_path / "t.toml"
    path.write_text(text)
    with pytest.raises(TaskError, match="sim.mujoco.collision"):
        load_task(path)


# ------------------------------------------------------------------ rendering, determinism


def test_camera_image_is_a_non_blank_rgb_image(engine):
    img = engine.camera_image(width=160, height=120)
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8
    assert img.std() > 10 and len(np.unique(img.reshape(-1, 3), axis=0)) > 50


def test_no_renderer_is_one_line_naming_the_fix():
    code = (
        "import os; os.environ['MUJOCO_GL'] = 'disable'\n"
        "from planboot.sim.mujoco import MujocoEngine\n"
        "from planboot.tasks.spec import load_task\n"
        "e = MujocoEngine(load_task('drawer'))\n"
        "try:\n    e.camera_image()\nexcept Exception as x:\n    print(type(x).__name__, '|', x)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120).stdout
    assert out.startswith("MujocoUnavailable |") and "libosmesa6" in out and len(out.strip().splitlines()) == 1


def _in_a_fresh_process(code: str, **env: str | None) -> str:
    environ = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    environ.update({k: v for k, v in env.items() if v is not None})
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=environ)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip().splitlines()[-1]


_ENVIRON = (
    "import os\n"
    "def gl_vars():\n"
    "    return {k: os.environ.get(k) for k in ('MUJOCO_GL', 'PYOPENGL_PLATFORM')}\n"
    "before = gl_vars()\n"
)


def test_importing_the_engine_leaves_a_users_gl_choice_and_the_environment_as_they_were():
    code = _ENVIRON + (
        "import planboot.sim.mujoco\n"
        "from planboot.sim.mujoco import gl\n"
        "import sys\n"
        "print(before == gl_vars(), before['MUJOCO_GL'], gl.BACKEND, 'mujoco' in sys.modules)\n"
    )
    assert _in_a_fresh_process(code, MUJOCO_GL="egl") == "True egl egl True"
    assert _in_a_fresh_process(code, MUJOCO_GL="disable") == "True disable disable True"


def test_the_headless_back_end_is_set_for_mujocos_import_only_and_renders():
    """With MUJOCO_GL unset, planboot imports mujoco with OSMesa (or EGL) and puts os.environ back:
    the image still renders, and a child process sees the user's environment."""
    code = _ENVIRON + (
        "from planboot.sim.mujoco import MujocoEngine, gl\n"
        "from planboot.tasks.spec import load_task\n"
        "e = MujocoEngine(load_task('drawer'))\n"
        "img = e.camera_image(width=80, height=60)\n"
        "e.close()\n"
        "print(before == gl_vars(), before['MUJOCO_GL'], gl.BACKEND, img.std() > 10)\n"
    )
    chosen = "osmesa" if gl._library("OSMesa") else "egl" if gl._library("EGL") else None
    if chosen is None:
        pytest.skip("no OSMesa or EGL library to render with")
    assert _in_a_fresh_process(code) == f"True None {chosen} True"


def test_same_commands_give_bit_identical_states(drawer):
    rng = np.random.default_rng(0)
    commands = rng.uniform(-1, 1, size=(60, 7))
    states = []
    engines = [MujocoEngine(drawer), MujocoEngine(drawer)]
    for e in engines + engines[:1]:  # two instances, then the first again after a reset
        e.reset()
        for c in commands:
            e.command_velocity(c)
            e.step(4)
        states.append((e.data.qpos.copy(), e.data.qvel.copy(), e.object_q()))
    for e in engines:
        e.close()
    for other in states[1:]:
        np.testing.assert_array_equal(states[0][0], other[0])
        np.testing.assert_array_equal(states[0][1], other[1])
        assert states[0][2] == other[2]


def test_same_seed_same_rows_on_mujoco_whatever_the_executor(tmp_path):
    """Algorithm 1 on the MuJoCo engine gives the same rows in one process and on a pool of two."""
    import dataclasses

    from planboot.experiments.runner import make_experiment, run_experiment
    from planboot.experiments.store import RunStore

    t = load_task("drawer")
    t = dataclasses.replace(t, sim=dataclasses.replace(t.sim, engine="mujoco"))
    exp = make_experiment(t, ["planner", "random"], seeds=2, iterations=1, rollouts=2)
    rows = {}
    for workers in (1, 2):
        out = tmp_path / f"w{workers}"
        run_experiment(exp, out, workers=workers, log=lambda *a: None)
        rows[workers] = sorted(RunStore(out).rows(), key=lambda r: (r["init"], r["seed"], r["iteration"]))
    assert len(rows[1]) == 2 * 2 * 2 and rows[1] == rows[2]
    by = {(r["init"], r["seed"], r["iteration"]): r for r in rows[1]}
    assert by[("planner", 0, 0)]["normalized_return"] > 0.5  # the cloned plan opens the drawer on MuJoCo too
