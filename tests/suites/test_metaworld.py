"""Meta-World v3's tasks through the suite's own env: the task files, the adapter's reading of the
suite's model, the hand-commanded robot's plan executed in the suite's env, its own success, the
scripted expert recorded as a demonstration, and a task file of the documented form."""

import dataclasses

import pytest

pytest.importorskip("metaworld")  # the metaworld extra (in the test extra); skipped cleanly without it

import planboot.sim.mujoco  # noqa: F401, E402  (headless GL back end, before mujoco is imported)

# isort: split
import numpy as np  # noqa: E402

from planboot import suites  # noqa: E402
from planboot.errors import TaskError  # noqa: E402
from planboot.experiments.rollouts import demo_transitions, progress  # noqa: E402
from planboot.kinematics.object_model import ObjectModel  # noqa: E402
from planboot.planning.demos import initial_mp_demo  # noqa: E402
from planboot.suites import metaworld as mw  # noqa: E402
from planboot.tasks.spec import builtin_tasks, load_task  # noqa: E402

BUILT_IN = {  # task -> (joint kind, axis in the world, grasp element kind)
    "metaworld-drawer-open": ("prismatic", [0, 1, 0], "body"),
    "metaworld-door-open": ("revolute", [0, 0, 1], "geom"),
    "metaworld-window-open": ("prismatic", [1, 0, 0], "site"),
    "metaworld-faucet-open": ("revolute", [0, 0, 1], "site"),
    "metaworld-lever-pull": ("revolute", [1, 0, 0], "site"),
    "metaworld-handle-pull": ("prismatic", [0, 0, 1], "site"),
}

DRAWER_CLOSE = """
name = "mw-drawer-close"
horizon = 3.0

[suite]
name = "metaworld"
env = "drawer-close-v3"
grasp_offset = [0.0, -0.185, 0.005]

[object]
joint = "goal_slidey"
grasp_link = "drawer_link"
goal = 0.0
approach = [0.0, 1.0, 0.0]

[planning]
gripper = "closed"
collision_margin = 0.0

[search]
iterations = 2
rollouts = 4
"""


@pytest.fixture(scope="module")
def drawer():
    return load_task("metaworld-drawer-open")


@pytest.fixture(scope="module")
def drawer_demo(drawer):
    return initial_mp_demo(drawer, world=suites.of(drawer))


@pytest.fixture(scope="module")
def drawer_run(drawer, drawer_demo):
    with suites.make_env(drawer) as env:
        return demo_transitions(env, drawer_demo, drawer.sim.tracking_gain)


def test_the_built_in_tasks_take_the_suites_hand_and_rates():
    assert set(BUILT_IN) <= set(builtin_tasks())
    for name in BUILT_IN:
        t = load_task(name)
        assert t.robot.action == "hand_velocity"
        assert t.sim.physics_hz == t.sim.control_hz == 80.0  # 2.5 ms x 5 substeps
        assert t.robot.velocity_limits == (0.8, 0.8, 0.8, mw.GRIPPER_RATE)  # 1 cm per step
        assert t.n_steps <= 500  # the suite's truncation
        assert t.robot.home[3] == -1.0  # the suite's reset opens the gripper


@pytest.mark.parametrize("name", sorted(BUILT_IN))
def test_the_adapter_reads_the_joint_and_grasp_of_each_built_in_task(name):
    import mujoco

    task = load_task(name)
    kind, axis, element = BUILT_IN[name]
    model = suites.of(task).object_model(task)
    assert model.joint_type == kind
    assert np.allclose(np.abs(model.T_world_joint[:3, :3] @ model.axis), axis, atol=1e-6)
    f = mw.facts_of(task.suite.settings)
    assert mw.grasp_element(f, task.object.grasp_link)[0] == element
    # the grasp point at the start is the grasp element's origin plus the offset, as the env has them
    with suites.make_env(task) as env:
        u = env.engine.u
        k, i = mw.grasp_element(f, task.object.grasp_link)
        T = mw._frame(k, i, u.data)
        want = T[:3, 3] + T[:3, :3] @ np.asarray(task.suite.settings.grasp_offset)
        got = model.fk([task.object.start])[0][0]
        assert np.linalg.norm(got - want) < 2e-3  # the object's start pose settles by < 2 mm at reset
        name_of = mujoco.mj_id2name(
            u.model,
            mujoco.mjtObj.mjOBJ_JOINT,
            int(np.flatnonzero(u.model.jnt_qposadr == f.joints[mw.object_joint(f, task.object.joint)][1])[0]),
        )
        assert name_of == (task.object.joint if mw.object_joint(f, task.object.joint) == task.object.joint else None)


def test_the_hand_path_reaches_the_handle_in_the_suites_env(drawer, drawer_demo, drawer_run):
    rp = drawer_demo.report["stages"]["robot_path"]
    assert rp["reached_fraction"] == 1.0 and rp["stop_reason"] == "complete"
    grasp = suites.of(drawer).object_model(drawer).fk([drawer.object.start])[0][0]
    tool = drawer_run.obs[:, :3] + np.asarray(drawer.robot.tool_offset)
    first_move = int(np.flatnonzero(np.abs(drawer_run.q_object - drawer.object.start) > 1e-3)[0])
    # the suite's tool point is at the handle (within 1.5 cm) when the drawer starts to move
    assert np.min(np.linalg.norm(tool[: first_move + 1] - grasp, axis=1)) < 0.015


def test_an_executed_demo_moves_the_object_and_the_suite_says_success(drawer, drawer_run):
    assert progress(float(drawer_run.q_object[-1]), drawer) > 0.8
    assert drawer_run.success is True


def test_the_success_reported_is_the_suites_own_on_the_same_actions(drawer, drawer_run):
    """The demo's velocities, sent to the suite's env stepped bare as its normalised action, give the
    same object path and the same success flag the wrapped env reported."""
    e = mw.bare_env(drawer)
    try:
        e.reset()
        u = e.unwrapped
        adr = mw.facts_of(drawer.suite.settings).joints["goal_slidey"][1]
        g, qo, ever = -1.0, [], False
        for a in drawer_run.actions:
            g = min(max(g + a[3] * u.dt, -1.0), 1.0)
            _, _, _, _, info = e.step(np.r_[a[:3] * u.dt / mw.ACTION_SCALE, g])
            qo.append(float(u.data.qpos[adr]))
            ever = ever or bool(info["success"])
    finally:
        e.close()
    assert np.allclose(qo, drawer_run.q_object, atol=1e-9)
    assert ever is drawer_run.success


def test_the_expert_arm_records_the_scripted_policys_episode_exactly(drawer):
    demo = mw.record_expert(drawer)
    assert demo.report["success"] is True  # the scripted policy solves the variant
    assert len(demo.t) == drawer.n_steps + 1
    with suites.make_env(drawer) as env:
        tr = demo_transitions(env, demo, drawer.sim.tracking_gain)
    # executed by the tracking controller, the recording replays its own episode
    assert np.array_equal(tr.q_object, demo.object_q[1:])
    assert np.array_equal(tr.obs[:, :4], demo.q[:-1])
    assert tr.success is True
    assert mw.expert_ceiling(drawer)["success"] is True


def test_a_task_file_of_the_documented_form_plans_and_runs_a_task_not_built_in(tmp_path):
    path = tmp_path / "mw-drawer-close.toml"
    path.write_text(DRAWER_CLOSE)
    task = load_task(path)
    assert task.object.start == pytest.approx(-0.15, abs=1e-3)  # the suite's start
    demo = initial_mp_demo(task, world=suites.of(task))
    assert demo.report["stages"]["robot_path"]["reached_fraction"] == 1.0
    with suites.make_env(task) as env:
        tr = demo_transitions(env, demo, task.sim.tracking_gain)
    assert progress(float(tr.q_object[-1]), task) > 0.5


@pytest.mark.parametrize(
    "edit, words",
    [
        (lambda s: s.replace('"drawer-close-v3"', '"drawer-closed-v3"'), "suite.env: got 'drawer-closed-v3'; expected"),
        (
            lambda s: s.replace('env = "drawer-close-v3"', 'env = "drawer-close-v3"\nvariant = 50'),
            "suite.variant: got 50",
        ),
        (lambda s: s.replace('"goal_slidey"', '"goal_slide"'), "object.joint: got 'goal_slide'; expected a joint of"),
        (lambda s: s.replace('"drawer_link"', '"drawer_lnk"'), "object.grasp_link: got 'drawer_lnk'"),
        (lambda s: s.replace("[0.0, 1.0, 0.0]", '"auto"'), "object.approach: got 'auto'"),
        (lambda s: s + '\n[robot]\naction = "joint_velocity"\n', "robot.action: got 'joint_velocity'"),
        (lambda s: s.replace('gripper = "closed"', 'gripper = "shut"'), "planning.gripper: got 'shut'"),
        (lambda s: s.replace("horizon = 3.0", "horizon = 7.0"), "the suite truncates at 500"),
        (lambda s: s + "\n[sim]\ncontrol_hz = 100\n", "sim.control_hz: a Meta-World task's rates are the suite's"),
    ],
)
def test_every_key_of_the_documented_form_is_checked_with_one_line(tmp_path, edit, words):
    path = tmp_path / "bad.toml"
    path.write_text(edit(DRAWER_CLOSE))
    with pytest.raises(TaskError) as e:
        load_task(path)
    assert words in str(e.value) and "\n" not in str(e.value)


def test_a_urdf_arm_refuses_the_hand_action():
    with pytest.raises(TaskError, match="robot.action: got 'hand_velocity'; a URDF arm"):
        load_task("drawer", ['robot.action="hand_velocity"'])


def test_a_tiny_run_has_the_planner_ahead_of_random(drawer):
    from planboot.experiments.ppb import collect_demos, run_ppb

    task = dataclasses.replace(drawer, search=dataclasses.replace(drawer.search, iterations=2, rollouts=4))
    demos = collect_demos(task, log=lambda *a: None)
    planner = run_ppb(task, "planner", 0, 2, demos)
    random = run_ppb(task, "random", 0, 2, None)
    assert planner[0].success and planner[-1].success  # the suite's success from the demo on
    assert planner[-1].normalized_return > random[-1].normalized_return + 0.2


def test_noise_perturbs_the_planners_estimate_from_the_suites_model(drawer, drawer_demo):
    noisy = load_task("metaworld-drawer-open", ["noise.origin_std=0.01", "noise.seed=3"])
    exact = suites.of(drawer).object_model(drawer)
    estimate = ObjectModel.estimated(noisy, exact)
    shift = estimate.T_world_joint[:3, 3] - exact.T_world_joint[:3, 3]
    assert 0 < np.linalg.norm(shift) < 0.05
    demo = initial_mp_demo(noisy, world=suites.of(noisy))
    # the planned hand starts the grasp path where the estimate puts the handle: shifted by the error
    grasp0 = np.asarray(drawer_demo.report["stages"]["grasp_path"]["start_position"])
    assert np.allclose(np.asarray(demo.report["stages"]["grasp_path"]["start_position"]) - grasp0, shift, atol=1e-9)


def test_the_mlp_takes_the_same_state_and_action(drawer):
    from planboot.experiments.ppb import collect_demos, run_ppb

    task = dataclasses.replace(drawer, policy="mlp")
    demos = collect_demos(task, log=lambda *a: None)
    assert demos.obs.shape[1] == 5 and demos.actions.shape[1] == 4  # [x, y, z, g, q_O] -> [v, ġ]
    res = run_ppb(task, "planner", 0, 1, demos)
    assert [r.iteration for r in res] == [0, 1] and all(np.isfinite(r.normalized_return) for r in res)


# ------------------------------------------------------------------ scenes of the suite's own randomisation


@pytest.fixture(scope="module")
def door_varied():
    return load_task("metaworld-door-open", ["variation.suite=true"])


def test_suite_variation_is_the_envs_own_randomisation_as_offsets_of_the_object(door_varied):
    from planboot.tasks import variation

    e = mw.make_suite_env("door-open-v3", 0, 0)
    try:
        e.reset()
        u = e.unwrapped
        space, rv = u._random_reset_space, np.array(u._last_rand_vec)
    finally:
        e.close()
    assert door_varied.object.base_position == pytest.approx(rv, abs=0)  # the variant's object
    assert np.array(door_varied.variation.object_position) == pytest.approx(
        np.c_[space.low - rv, space.high - rv], abs=1e-15
    )
    assert variation.feature_names(door_varied.variation) == ["object_position.x", "object_position.y"]  # z is fixed


def test_a_drawn_scene_is_where_the_suite_puts_it_in_the_env_and_in_the_planners_model(door_varied):
    from planboot.tasks import variation

    ctx = variation.evaluation_contexts(door_varied.variation, 2, 0)[1]
    offset = np.array(ctx["object_position"])
    scene = variation.task_at(door_varied, ctx)
    with suites.make_env(door_varied) as env:
        env.reset(options={"context": ctx})
        placed = np.array(env.engine.u.obj_init_pos)
        assert placed == pytest.approx(np.array(door_varied.object.base_position) + offset, abs=1e-12)
        env.reset()  # the nominal scene again
        assert np.array(env.engine.u.obj_init_pos) == pytest.approx(door_varied.object.base_position, abs=1e-12)
    world = suites.of(door_varied)
    moved = world.object_model(scene).T_world_joint[:3, 3] - world.object_model(door_varied).T_world_joint[:3, 3]
    assert moved == pytest.approx(offset, abs=1e-9)  # the door's hinge moves with the suite's placement


def test_a_plan_in_a_drawn_scene_opens_the_drawer_there_and_not_in_the_nominal_scene():
    from planboot.tasks import variation

    task = load_task("metaworld-drawer-open", ["variation.suite=true"])
    ctx = {"object_position": [0.08, 0.0, 0.0]}  # 7 cm to the side of variant 0's drawer
    scene = variation.task_at(task, ctx)
    demo = initial_mp_demo(scene, world=suites.of(scene))
    with suites.make_env(task) as env:
        there = demo_transitions(env, demo, task.sim.tracking_gain)  # no context in its report: the nominal scene
        demo.report["context"] = ctx
        moved = demo_transitions(env, demo, task.sim.tracking_gain)
    assert progress(float(moved.q_object[-1]), scene) > 0.8
    assert progress(float(there.q_object[-1]), task) < 0.2  # the hand closes on air beside the nominal drawer


@pytest.mark.parametrize(
    "name, sets, words",
    [
        ("metaworld-drawer-open", ["variation.object_yaw=[0.0, 0.1]"], "variation.object_yaw: a Meta-World task's"),
        ("drawer", ["variation.suite=true"], "variation.suite: got true; task 'drawer''s suite draws no scenes"),
    ],
)
def test_scene_keys_of_the_wrong_kind_are_one_line(name, sets, words):
    with pytest.raises(TaskError) as e:
        load_task(name, sets)
    assert words in str(e.value) and "\n" not in str(e.value)


# ------------------------------------------------------------------ the expert arm (--init expert)


def test_the_expert_arm_fits_the_scripted_policys_recording_and_reports_its_ceiling(drawer, tmp_path):
    import json

    from planboot.experiments.runner import make_experiment, run_experiment
    from planboot.planning.demo import DemoSet

    exp = make_experiment(drawer, ["expert", "random"], seeds=1, iterations=1, rollouts=2)
    run_experiment(exp, out=tmp_path / "run", executor="serial", log=lambda *a: None)
    ds = DemoSet.load(tmp_path / "run" / "demos_expert")
    recorded = mw.record_expert(drawer)
    assert np.array_equal(ds.demos[0].q, recorded.q) and np.array_equal(ds.demos[0].qd, recorded.qd)
    assert ds.report["expert"]["source"] == "metaworld.policies: SawyerDrawerOpenV3Policy"
    assert ds.report["expert"]["recorded_success"] == [True]
    assert ds.report["expert"]["ceiling"][0]["success"] is True
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    arm = summary["metaworld-drawer-open/expert"]
    assert arm["method"] == "expert → LWR → PI²-CMA"
    assert arm["bootstrap"]["expert"] == ds.report["expert"]
    assert arm["final_success_rate"] == 1.0 and summary["metaworld-drawer-open/random"]["final_success_rate"] == 0.0


def test_the_expert_of_a_varied_task_is_recorded_in_each_training_scene():
    from planboot.experiments.demo_prep import expert_demos
    from planboot.experiments.ppb import training_contexts

    task = load_task("metaworld-window-open", ["variation.suite=true", "demos.contexts=2"])
    ds = expert_demos(task, log=lambda *a: None)
    contexts = training_contexts(task)
    assert [d.report["context"] for d in ds.demos] == contexts and ds.report["contexts"] == contexts
    assert [e["context_index"] for e in ds.report["executed"]] == [0, 1]
    assert ds.report["expert"]["recorded_success"] == [True, True]
    assert all(e["executed_progress"] > 0.9 for e in ds.report["executed"])  # each replayed in its own scene
    # the hand went where that scene's window is: the recordings differ by the scene's offset
    dx = contexts[1]["object_position"][0] - contexts[0]["object_position"][0]
    assert abs(dx) > 0.01
    moved = ds.demos[1].q[:, 0].max() - ds.demos[0].q[:, 0].max()
    assert moved == pytest.approx(dx, abs=0.02)
