"""FrankaKitchen's tasks through the suite's own env: the task files, the planner's MuJoCo model of
the suite's scene, the demos executed in the suite's env, and its own success bookkeeping."""

import dataclasses
import json

import planboot.sim.mujoco  # noqa: F401  (headless GL back end, before mujoco is imported)

# isort: split
import mujoco
import numpy as np
import pytest

from planboot import suites
from planboot.errors import TaskError
from planboot.kinematics.object_model import ObjectModel
from planboot.planning.demos import initial_mp_demo
from planboot.planning.model import arm_joints, make_planner_model
from planboot.sim.env import PlanbootEnv
from planboot.suites import kitchen
from planboot.tasks.spec import builtin_tasks, load_task, task_from_dict, with_engine

SUITE = kitchen.KitchenSuite()

KITCHEN = ("kitchen-microwave", "kitchen-slide-cabinet", "kitchen-hinge-cabinet", "kitchen-light-switch")


@pytest.fixture(scope="module")
def microwave():
    return load_task("kitchen-microwave")


@pytest.fixture(scope="module")
def microwave_demo(microwave):
    return initial_mp_demo(microwave, world=suites.of(microwave))


def test_the_kitchen_tasks_are_built_in_and_take_the_suites_robot_and_rates():
    assert set(KITCHEN) <= set(builtin_tasks())
    for name in KITCHEN:
        t = load_task(name)
        s = t.suite.settings
        assert t.suite.name == "kitchen" and isinstance(suites.of(t), kitchen.KitchenSuite)
        assert isinstance(s, kitchen.KitchenSettings) and s.env == "FrankaKitchen-v1"
        assert t.sim.physics_hz == t.sim.control_hz == pytest.approx(12.5)  # the suite's 40 x 2 ms
        assert t.robot.velocity_limits == (2.0,) * 7  # the suite's action 1 is 2 rad/s
        assert t.robot.effort_limits == (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)  # its actuators' force range
        assert t.robot.base_position == pytest.approx((0.0, 0.0, 1.8))
        f = kitchen.facts()
        goal = f.goals[s.task]
        idx = f.task_indices[s.task].tolist()
        assert t.object.goal == pytest.approx(goal[idx.index(f.joints[t.object.joint][1])])  # the suite's goal
        d = json.loads(json.dumps(t.to_dict()))
        assert d["suite"] == {"name": "kitchen", **dataclasses.asdict(s), "grasp_rpy": list(s.grasp_rpy)}  # as before
        assert task_from_dict(d) == t  # the run directory's config.json


@pytest.mark.parametrize(
    "edit, words",
    [
        (lambda s: s.replace('task = "microwave"', 'task = "oven"'), "suite.task: got 'oven'"),
        (lambda s: s.replace('joint = "microwave"', 'joint = "microwav"'), "object.joint: got 'microwav'"),
        (
            lambda s: s.replace('joint = "microwave"', 'joint = "slide_cabinet"'),
            "not a joint of suite task 'microwave'",
        ),
        (
            lambda s: s.replace('grasp_link = "microhandle_site"', 'grasp_link = "handle"'),
            "object.grasp_link: got 'handle'",
        ),
        (lambda s: s.replace('gripper = "reflex"', 'gripper = "grab"'), "suite.gripper: got 'grab'"),
        (lambda s: s.replace("[robot]", '[robot]\nurdf = "kuka_iiwa/model.urdf"'), "robot.urdf: a kitchen task's"),
        (lambda s: s.replace("[sim]", "[sim]\nphysics_hz = 500.0"), "sim.physics_hz: a kitchen task's rates"),
        (lambda s: s.replace("[sim]", '[sim]\nengine = "bullet"'), "sim.engine: got 'bullet'"),
        (lambda s: s.replace("goal = -0.75", "goal = -3.0"), "object.goal: got -3.0; expected a value within"),
        (
            lambda s: s.replace('env = "FrankaKitchen-v1"', 'env = "FrankaKitchen-v0"'),
            "suite.env: got 'FrankaKitchen-v0'",
        ),
        (lambda s: s.replace("grasp_rpy = [-1.5708, -1.5708, 0.0]", "grasp_rpy = [0.0]"), "suite.grasp_rpy: got [0.0]"),
        (
            lambda s: s.replace("[robot]", "[robot]\nhome = [9.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0]"),
            "robot.home: robot:panda0_joint1 = 9.0 is outside its limits",
        ),
    ],
)
def test_bad_kitchen_keys_are_named(tmp_path, edit, words):
    text = builtin_tasks()["kitchen-microwave"].read_text()
    bad = edit(text)
    assert bad != text
    p = tmp_path / "bad.toml"
    p.write_text(bad)
    with pytest.raises(TaskError) as e:
        load_task(p)
    assert words in str(e.value) and "\n" not in str(e.value)


def test_another_engine_is_refused(microwave):
    with pytest.raises(TaskError, match="runs in its suite's own env"):
        with_engine(microwave, "bullet")


def test_planner_fk_and_jacobian_are_mujocos_on_its_own_data(microwave):
    scene = SUITE.planner_model(microwave)
    env = suites.make_env(microwave)
    try:
        u = env.engine.env.unwrapped
        assert scene.model is not u.model and scene.data is not u.data  # the planner's own copy
        rng = np.random.default_rng(0)
        names, lo, hi = SUITE.arm_joints(microwave)
        assert names == list(kitchen.ARM_JOINTS)
        site = mujoco.mj_name2id(u.model, mujoco.mjtObj.mjOBJ_SITE, "end_effector")
        for _ in range(5):
            q = rng.uniform(lo, hi)
            p, R = scene.robot.fk_matrix(q)
            d = mujoco.MjData(u.model)  # the suite's model, a fresh state: where the site really is
            d.qpos[scene.robot.qadr] = q
            mujoco.mj_kinematics(u.model, d)
            assert np.allclose(p, d.site_xpos[site], atol=1e-12)
            J = scene.robot.jacobian(q)
            eps = 1e-6
            for i in range(7):
                dq = np.zeros(7)
                dq[i] = eps
                num = (scene.robot.fk_matrix(q + dq)[0] - scene.robot.fk_matrix(q - dq)[0]) / (2 * eps)
                assert np.allclose(J[:3, i], num, atol=1e-7)
    finally:
        env.close()
        scene.close()


def test_object_model_follows_the_suites_joint(microwave):
    """The estimate's grasp frame is the site's (turned by grasp_rpy), wherever the door is."""
    model = SUITE.object_model(microwave)
    assert model.joint_type == "revolute" and (model.lower, model.upper) == (-2.094, 0.0)
    m = kitchen.planner_mjmodel()
    d = mujoco.MjData(m)
    d.qpos[:] = kitchen.facts().init_qpos
    site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "microhandle_site")
    for q in (0.0, -0.4, -1.2):
        d.qpos[kitchen.facts().joints["microwave"][1]] = q
        mujoco.mj_kinematics(m, d)
        assert np.allclose(model.fk([q])[0][0], d.site_xpos[site], atol=1e-9)
    noisy = dataclasses.replace(microwave, noise=dataclasses.replace(microwave.noise, origin_std=0.02, seed=3))
    est = ObjectModel.estimated(noisy, SUITE.object_model(noisy))
    shift = est.T_world_joint[:3, 3] - model.T_world_joint[:3, 3]
    assert 0.0 < np.linalg.norm(shift) < 0.15  # [noise] perturbs the suite's estimate as a URDF's


def test_collision_check_sees_the_kitchen(microwave):
    scene = SUITE.planner_model(microwave)
    home = np.asarray(microwave.robot.home)
    ok = scene.validity_fn(margin=0.005, reference_q=home)
    assert ok(home)
    # the arm swung round into the counter (found by sampling): a collision the check names
    rng = np.random.default_rng(1)
    names, lo, hi = SUITE.arm_joints(microwave)
    bad = next(q for q in rng.uniform(lo, hi, (200, 7)) if not ok(q) and ok.collisions(q))
    words = ok.describe(bad)
    assert "penetrates" in words or "closer than the margin" in words
    scene.close()


def test_the_plan_reaches_the_handle_and_the_demo_opens_the_door_in_the_suites_env(microwave, microwave_demo):
    d = microwave_demo
    grasp = np.asarray(d.report["stages"]["grasp_path"]["start_position"])
    handle = SUITE.object_model(microwave).fk([0.0])[0][0]
    assert np.linalg.norm(grasp - handle) < 1e-9  # the grasp path starts at the handle site
    assert d.report["reached_fraction"] > 0.5
    from planboot.experiments.rollouts import demo_transitions

    env = suites.make_env(microwave)
    try:
        tr = demo_transitions(env, d, microwave.sim.tracking_gain)
        assert env.engine.closed_at is not None  # the grasp reflex closed the fingers on the bar
        # measured: -0.30 of the way to -0.75; the suite's own success needs < -0.45
        assert tr.q_object[-1] < -0.75 / 4
    finally:
        env.close()


def test_success_is_the_suites_own_bookkeeping():
    t = load_task("kitchen-slide-cabinet")
    env = suites.make_env(t)
    try:
        env.reset()
        assert not env.engine.success()
        f = kitchen.facts()
        # the suite counts the slide done within BONUS_THRESH (0.3) of 0.37: a start at 0.1 is done
        env.reset(options={"q_object": 0.1})
        env.step(np.zeros(7))
        assert env.engine.success() and abs(env._obs[7] - 0.37) < f.threshold
        env.reset()
        assert not env.engine.success()  # a new episode, the suite's bookkeeping cleared
    finally:
        env.close()


def test_a_tiny_run_learns_from_the_plan_and_random_does_not_move_the_door(tmp_path):
    from planboot.experiments.runner import make_experiment, run_experiment

    exp = make_experiment(load_task("kitchen-slide-cabinet"), ["planner", "random"], seeds=1, iterations=2, rollouts=4)
    summary = run_experiment(exp, tmp_path / "run", log=lambda *a: None)["summary"]
    p, r = summary["kitchen-slide-cabinet/planner"], summary["kitchen-slide-cabinet/random"]
    assert p["success_criterion"].startswith("suite: FrankaKitchen-v1's own")
    assert p["iteration0_object_mean"] > 0.37 / 4  # the planner's demo, cloned, slides the door (0.27 measured)
    assert p["final_mean"] > p["iteration0_mean"]  # and the search improves on it
    assert r["final_object_mean"] < 0.05 and p["final_mean"] > r["final_mean"] + 0.2


def test_the_mlp_examples_are_the_kitchen_tasks_with_the_other_policy_class():
    from pathlib import Path

    root = Path(__file__).resolve().parents[2] / "examples" / "kitchen"
    for name in KITCHEN:
        mlp = load_task(root / f"{name}-mlp.toml")
        dmp = load_task(name)
        assert mlp.policy == "mlp" and mlp.demos.n == 10 and mlp.demos.start_std > 0
        assert (mlp.suite, mlp.object, mlp.robot) == (dmp.suite, dmp.object, dmp.robot)


def test_a_camera_image_of_the_suites_scene(microwave):
    env = suites.make_env(microwave)
    try:
        img = env.engine.camera_image(64, 48)
        assert img.shape == (48, 64, 3) and img.dtype == np.uint8
        assert img.std() > 10  # a scene, not a blank frame
    finally:
        env.close()


def test_a_kitchen_task_built_the_wrong_way_says_how_in_one_line(microwave):
    """Below the suites, nothing knows the kitchen: planboot's own engines, planner model, object
    kinematics and arm refuse its task, each naming the suite's way (the engine factory, world=)."""
    for build, words in (
        (lambda: PlanbootEnv(microwave), "engine=planboot.suites.of(task).make_engine"),
        (lambda: PlanbootEnv(microwave, engine="bullet"), "runs in its suite's own env"),
        (lambda: make_planner_model(microwave), "world="),
        (lambda: arm_joints(microwave), "world="),
        (lambda: ObjectModel.from_task(microwave), "planboot.suites.of(task).object_model"),
        (lambda: initial_mp_demo(microwave), "world="),
    ):
        with pytest.raises(TaskError) as e:
            build()
        assert words in str(e.value) and "\n" not in str(e.value)


def test_the_suites_words_and_reach(microwave):
    assert SUITE.success_criterion(microwave) == (
        "suite: FrankaKitchen-v1's own, 'microwave' in info['episode_task_completions']"
    )
    assert SUITE.source(microwave) == "FrankaKitchen-v1: 'microwave'"
    assert np.allclose(SUITE.object_position(microwave), SUITE.object_model(microwave).fk([0.0])[0][0])
    scene = SUITE.planner_model(microwave)
    r = scene.arm_reach()  # the Franka's, from its second joint's anchor to the end-effector site
    assert r.joint == "robot:panda0_joint2" and 0.8 < r.reach < 1.2
    assert np.allclose(r.shoulder, [0.0, 0.0, 1.8 + 0.333], atol=1e-6)  # the Panda's shoulder, 0.333 m up
