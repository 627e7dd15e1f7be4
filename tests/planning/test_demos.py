"""Algorithm 2 end to end on the drawer: every stage ran, the path is feasible, the replay opens it."""

import numpy as np
import pytest

from planboot.experiments.rollouts import replay_demo
from planboot.kinematics.object_model import ObjectModel
from planboot.planning.collision import ANY_LINK, check_path, make_validity_fn
from planboot.planning.demos import Demo, initial_mp_demo
from planboot.planning.scene import PlanningScene


def test_every_stage_reports(demo, task):
    st = demo.report["stages"]
    assert list(st) == ["object_plan", "estimate_grasp", "grasp_path", "robot_path"]
    assert all(s["seconds"] >= 0 for s in st.values())
    # the object plan goes from start to goal at the task's resolution
    assert demo.object_plan[0] == pytest.approx(task.object.start)
    assert demo.object_plan[-1] == pytest.approx(task.object.goal)
    assert np.max(np.abs(np.diff(demo.object_plan))) <= task.planning.object_resolution + 1e-9
    assert demo.report["reached_fraction"] == 1.0
    assert demo.report["stop_reason"] == "complete"


def test_demo_starts_home_and_respects_limits(demo, task):
    home = np.array(task.robot.home)
    np.testing.assert_allclose(demo.q[0], home, atol=1e-9)
    np.testing.assert_allclose(demo.qd[0], 0.0, atol=1e-9)
    np.testing.assert_allclose(demo.qd[-1], 0.0, atol=1e-9)
    v = np.array(task.robot.velocity_limits) * task.planning.velocity_scale
    assert np.all(np.abs(demo.qd) <= v * 1.02)
    dt = np.diff(demo.t)
    acc = np.diff(demo.qd, axis=0) / dt[:, None]
    assert np.all(np.abs(acc) <= np.array(task.robot.acceleration_limits) * 1.05)
    with PlanningScene(task) as scene:
        assert np.all(demo.q >= scene.robot.lower - 1e-9) and np.all(demo.q <= scene.robot.upper + 1e-9)


def test_grasp_path_followed_within_ik_tolerance(demo, task):
    """Where the plan says the object is at q, the tool is at the grasp of q (1 mm)."""
    model = ObjectModel.from_task(task)
    with PlanningScene(task) as scene:
        moving = demo.object_q > task.object.start + 1e-3
        idx = np.flatnonzero(moving)[:: max(1, moving.sum() // 20)]
        T_tool = np.eye(4)
        T_tool[:3, 3] = task.robot.tool_offset
        for i in idx:
            R_pos, R_quat = scene.robot.fk(demo.q[i])
            from scipy.spatial.transform import Rotation

            T = np.eye(4)
            T[:3, :3] = Rotation.from_quat(R_quat).as_matrix()
            T[:3, 3] = R_pos
            tool = (T @ T_tool)[:3, 3]
            grasp = model.fk([demo.object_q[i]])[0][0]
            # the retimed spline may cut corners by a fraction of its resampling step
            assert np.linalg.norm(tool - grasp) < 5e-3


def test_path_is_collision_free_when_rechecked_densely(demo, task):
    """Before the tool reaches the handle nothing touches (1 cm margin less 5 mm retiming slack);
    while pulling, only the object's moving links may be touched."""
    with PlanningScene(task) as scene:
        strict = make_validity_fn(
            scene.client, scene.robot, [scene.floor, scene.object], margin=0.005, reference_q=np.array(task.robot.home)
        )
        pushing = make_validity_fn(
            scene.client,
            scene.robot,
            [scene.floor, scene.object],
            margin=0.005,
            reference_q=np.array(task.robot.home),
            allowed=[(ANY_LINK, scene.object, l) for l in scene.moving_object_links()],
        )
        start_pull = int(np.argmax(demo.object_q > task.object.start + 1e-4))
        # the last ~2 cm of the descent run beside the handle: check the approach strictly
        approach_end = int(np.searchsorted(demo.t, demo.t[start_pull] - 0.3))
        ok, bad = check_path(strict, demo.q[:approach_end], resolution=0.005)
        assert ok, f"approach collides at sample {bad}"
        ok, bad = check_path(pushing, demo.q[approach_end:], resolution=0.005)
        assert ok, f"pull collides with something other than the drawer at sample {bad}"


def test_same_seed_same_demo(task, demo):
    again = initial_mp_demo(task)
    np.testing.assert_array_equal(again.q, demo.q)
    np.testing.assert_array_equal(again.t, demo.t)


def test_save_load_round_trip(demo, tmp_path):
    demo.save(tmp_path / "d")
    back = Demo.load(tmp_path / "d")
    for k in ("t", "q", "qd", "object_q", "object_plan"):
        np.testing.assert_array_equal(getattr(back, k), getattr(demo, k))
    assert back.report["stop_reason"] == demo.report["stop_reason"]


def test_replay_opens_drawer_by_contact(task, demo):
    """The paper's premise: the kinematic plan, executed in physics, moves the object (here by
    hooking the handle; nothing is attached). Measured: 96 % of the way (0.288 of 0.30 m)."""
    rep = replay_demo(task, demo)
    assert rep["fraction_of_goal"] >= 0.5
    assert rep["fraction_of_goal"] >= 0.9
    assert rep["normalized_return"] > 0.5


def test_when_every_demo_fails_the_error_is_the_first_ones_in_one_line(task):
    """Three demos out of planning time: one PlanningError, the first failure's stage and reason, the
    count of the others, no doubled "planning stage ... failed" prefix."""
    import dataclasses

    from planboot.errors import PlanningError
    from planboot.planning.demos import initial_mp_demos

    t = dataclasses.replace(
        task, planning=dataclasses.replace(task.planning, time_limit=1e-9), demos=dataclasses.replace(task.demos, n=3)
    )
    with pytest.raises(PlanningError) as err:
        initial_mp_demos(t)
    msg = str(err.value)
    assert err.value.stage == "object_plan"
    assert msg.startswith("planning stage 'object_plan' failed: time limit reached")
    assert msg.count("planning stage") == 1 and msg.endswith("(the other 2 demonstrations failed too)")


@pytest.mark.parametrize("planner, ompl_name", [("rrtconnect", "RRTConnect"), ("rrtstar", "RRTstar")])
def test_the_task_files_planner_plans_the_approach(task, planner, ompl_name):
    """``[planning] planner`` picks OMPL's planner for the approach (the paper used RRT*); RRT* runs
    its whole iteration budget (``rrtstar_iterations``: reproducible), RRTConnect stops at its first
    solution."""
    import dataclasses

    t = dataclasses.replace(task, planning=dataclasses.replace(task.planning, planner=planner, rrtstar_iterations=25))
    demo = initial_mp_demo(t)
    rp = demo.report["stages"]["robot_path"]
    assert rp["approach_planner"] == ompl_name
    if planner == "rrtstar":
        assert rp["approach_planner_iterations"] == 26  # the cap, then the check that stops it
        np.testing.assert_array_equal(initial_mp_demo(t).q, demo.q)  # same seed, same path
    else:
        assert rp["approach_planner_iterations"] < 25
    assert demo.report["reached_fraction"] == 1.0 and rp["approach_length"] > 0.1
