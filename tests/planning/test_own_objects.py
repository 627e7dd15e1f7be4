"""A user's own objects, written from the README alone: grasp links with identity frames
(``approach = "auto"``), a roll that only the other way round is feasible (``grasp_roll``), and
failures that say which problem they are and what to change. The objects are made here
(``tests/own_objects.py``), not the built-in assets."""

from __future__ import annotations

import math
import pickle

import numpy as np
import own_objects as oo
import pybullet_data
import pytest

from planboot.errors import PlanningError
from planboot.experiments.rollouts import replay_demo
from planboot.kinematics.object_model import ObjectModel
from planboot.planning.demos import initial_mp_demo
from planboot.tasks.spec import load_task

KUKA_DOWN = "home = [0.0, 0.496, 0.0, -1.083, 0.0, 1.563, 0.0]"  # flange pointing down, 0.6 m out


@pytest.fixture(scope="module")
def tmp(tmp_path_factory):
    return tmp_path_factory.mktemp("own")


@pytest.fixture(scope="module")
def door(tmp):
    return oo.write(tmp, "cupboard.urdf", oo.door_urdf())


@pytest.fixture(scope="module")
def drawer(tmp):
    return oo.write(tmp, "chest.urdf", oo.drawer_urdf())


def drawer_text(drawer, **kw) -> str:
    text = oo.task_text(drawer, joint="slide", start=0.0, goal=0.25, base_position="[0.85, 0.0, 0.0]", **kw)
    return text.replace("home = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]", KUKA_DOWN)


@pytest.fixture(scope="module")
def door_task(tmp, door):
    return load_task(oo.write(tmp, "kuka_door.toml", oo.task_text(door)))


@pytest.fixture(scope="module")
def door_demo(door_task):
    return initial_mp_demo(door_task)


def _world_approach(task, demo) -> np.ndarray:
    """The chosen approach in the world at the object's start."""
    m = ObjectModel.from_task(task)
    R = m.grasp_transforms(np.array([m.start]))[0][:3, :3]
    return R @ np.asarray(demo.report["stages"]["estimate_grasp"]["approach"])


# ------------------------------------------------------------------------------------------------
# approach = "auto" on identity frames
# ------------------------------------------------------------------------------------------------
def test_an_identity_frame_door_plans_with_auto_pushing_into_the_door(door_task, door_demo):
    assert door_task.object.approach == "auto" and door_task.object.grasp_roll == "free"
    st = door_demo.report["stages"]["estimate_grasp"]
    # the door's +x, into the door face; at the start (open at 90°) that is world +y, the way the
    # handle moves as the door shuts
    assert st["approach_label"] == "+x"
    np.testing.assert_allclose(_world_approach(door_task, door_demo), [0.0, 1.0, 0.0], atol=1e-4)  # start 1.5708
    cands = st["candidates"]
    assert [c["approach"] for c in cands] == ["+z", "base", "+x", "-x", "+y", "-y", "-z"]
    assert sum(bool(c.get("chosen")) for c in cands) == 1
    for c in cands:  # every loser says why it lost
        assert c.get("chosen") or c["lost"].split(" ")[0] in ("unreachable", "blocked", "the", "followed"), c
    # measured: 69 % of the path (reach ends as the door nears its frame), executed 68 % of the way
    assert door_demo.report["reached_fraction"] > 0.5
    assert replay_demo(door_task, door_demo)["fraction_of_goal"] > 0.5


def test_auto_gives_the_demo_its_choice_gives_when_written_into_the_task_file(tmp, door, door_demo):
    explicit = load_task(oo.write(tmp, "explicit.toml", oo.task_text(door, approach="[1.0, 0.0, 0.0]")))
    demo = initial_mp_demo(explicit)
    assert "candidates" not in demo.report["stages"]["estimate_grasp"]
    np.testing.assert_array_equal(demo.q, door_demo.q)


def test_an_identity_frame_drawer_hook_plans_with_auto_from_above(tmp, drawer):
    task = load_task(oo.write(tmp, "kuka_drawer.toml", drawer_text(drawer)))
    demo = initial_mp_demo(task)
    st = demo.report["stages"]["estimate_grasp"]
    # down into the hook's gap (world -z). Entering from below follows the whole path too, but from
    # a pre-grasp much farther from the start (the arm starts pointing down)
    assert st["approach_label"] == "-z"
    np.testing.assert_allclose(_world_approach(task, demo), [0.0, 0.0, -1.0], atol=1e-6)
    below = next(c for c in st["candidates"] if c["approach"] == "+z")
    chosen = next(c for c in st["candidates"] if c.get("chosen"))
    assert below["reached_fraction"] == chosen["reached_fraction"] == 1.0
    assert below["pregrasp_distance"] > chosen["pregrasp_distance"] and "pre-grasp" in below["lost"]
    assert demo.report["reached_fraction"] == 1.0
    assert replay_demo(task, demo)["fraction_of_goal"] > 0.8  # measured 94 %


def test_perturbed_demos_reuse_demo_0s_approach(tmp, door):
    from planboot.planning.demos import initial_mp_demos

    text = oo.task_text(door) + "\n[demos]\nn = 2\nstart_std = 0.02\ngrasp_std = 0.005\n"
    demos, failures = initial_mp_demos(load_task(oo.write(tmp, "two.toml", text)))
    assert not failures and len(demos) == 2
    assert "candidates" in demos[0].report["stages"]["estimate_grasp"]
    assert "candidates" not in demos[1].report["stages"]["estimate_grasp"]  # not chosen again
    assert demos[1].report["stages"]["estimate_grasp"]["approach_label"] == "+x"


# ------------------------------------------------------------------------------------------------
# grasp_roll
# ------------------------------------------------------------------------------------------------
def _short_wrist_xarm(tmp) -> str:
    """The xArm6 with its last joint limited to ±0.6 rad (a cable-bound wrist): the tool's roll
    about its axis is then nearly fixed by the arm's pose."""
    from pathlib import Path

    root = Path(pybullet_data.getDataPath()) / "xarm"
    text = (root / "xarm6_robot.urdf").read_text().replace("package://", f"{root.as_posix()}/")
    old = '<limit effort="20.0" lower="-6.28318530718" upper="6.28318530718" velocity="3.14"/>'
    assert text.count(old) == 1
    return oo.write(
        tmp,
        "xarm6_short_wrist.urdf",
        text.replace(old, '<limit effort="20.0" lower="-0.6" upper="0.6" velocity="3.14"/>'),
    ).as_posix()


@pytest.mark.parametrize("roll_deg", [120, 300])
def test_a_pose_feasible_only_at_the_other_roll_plans_with_free_roll(tmp, roll_deg):
    """The same door, its grasp frame rolled by 120° or by 300° about the approach: with the roll
    fixed, only 300° is reachable within the wrist's limits; with a free roll both plan, and alike."""
    robot = _short_wrist_xarm(tmp)
    door = oo.write(tmp, f"rolled{roll_deg}.urdf", oo.door_urdf(grasp_rpy=f"{math.radians(roll_deg)} 0 0"))

    def task(roll):
        text = oo.task_text(door, arm="xarm6", approach="[1.0, 0.0, 0.0]", extra_object=f'grasp_roll = "{roll}"\n')
        return load_task(
            oo.write(
                tmp, f"xarm_{roll_deg}_{roll}.toml", text.replace('urdf = "xarm/xarm6_robot.urdf"', f'urdf = "{robot}"')
            )
        )

    free = initial_mp_demo(task("free"))
    assert free.report["reached_fraction"] > 0.5  # measured 64 % at every roll
    if roll_deg == 300:
        assert initial_mp_demo(task("fixed")).report["reached_fraction"] > 0.3  # measured 38 %
    else:
        with pytest.raises(PlanningError) as err:
            initial_mp_demo(task("fixed"))
        msg = str(err.value)
        assert "unreachable: no IK solution within the joint limits" in msg
        assert 'object.grasp_roll = "free"' in msg and "\n" not in msg


# ------------------------------------------------------------------------------------------------
# Diagnostics
# ------------------------------------------------------------------------------------------------
def test_unreachable_says_how_close_it_got_and_how_far_the_arm_reaches(tmp, door):
    far = oo.task_text(door, approach="[1.0, 0.0, 0.0]", base_position="[1.9, 0.45, 0.0]")
    with pytest.raises(PlanningError) as err:
        initial_mp_demo(load_task(oo.write(tmp, "far.toml", far)))
    msg = err.value.reason
    assert msg.startswith("unreachable: no IK solution within the joint limits for the pre-grasp")
    assert "closest:" in msg and "m from the robot's base" in msg and "'lbr_iiwa_joint_2', which reaches 0.95 m" in msg
    assert msg.endswith("move the object (or robot.base_position) nearer the robot") and "\n" not in msg
    # the diagnosis is data, and a worker process hands it back whole (pickled, as executors do)
    diagnosis = err.value.diagnosis
    assert diagnosis.far and diagnosis.short.startswith("unreachable (closest: ") and diagnosis.short.endswith("° off)")
    back = pickle.loads(pickle.dumps(err.value))
    assert type(back) is PlanningError and back.diagnosis == diagnosis and str(back) == str(err.value)


def test_blocked_names_which_links_touch_which_and_by_how_much(tmp, door):
    behind = oo.task_text(door, approach="[-1.0, 0.0, 0.0]")  # from inside the door: the pre-grasp is in it
    with pytest.raises(PlanningError) as err:
        initial_mp_demo(load_task(oo.write(tmp, "behind.toml", behind)))
    msg = err.value.reason
    assert msg.startswith("blocked: ") and "but every one collides" in msg
    assert "'lbr_iiwa_link_7'" in msg and "'cupboard' link 'door'" in msg and " cm" in msg
    assert 'change object.approach (or "auto")' in msg and "\n" not in msg


def test_a_move_in_that_ends_early_says_where_and_why(tmp, drawer):
    # straight at the hook from the robot's side: 20 cm out, the flange runs into the bar on the way in
    text = drawer_text(drawer, approach="[1.0, 0.0, 0.0]", extra="[planning]\napproach_distance = 0.2\n")
    with pytest.raises(PlanningError) as err:
        initial_mp_demo(load_task(oo.write(tmp, "front.toml", text)))
    msg = err.value.reason
    assert msg.startswith("the move in ended at ") and "% of the straight 20 cm from the pre-grasp" in msg
    assert "(collision): at the next pose 'lbr_iiwa_link_7'" in msg and "'chest' link 'drawer'" in msg
    frac = float(msg.split("ended at ")[1].split("%")[0])
    assert 20 < frac < 80  # measured 46 %: where the flange meets the bar


def test_a_follow_that_ends_early_says_at_what_fraction_and_why(door_demo):
    r = door_demo.report
    assert r["stop_reason"] == "ik_failed" and r["reached_fraction"] < 1.0
    d = r["diagnosis"]
    assert d.startswith(f"the follow ended at {100 * r['reached_fraction']:.0f}% of the grasp path, at q_O = ")
    assert "(ik_failed): no IK solution within the joint limits for the next pose (closest: " in d
    assert "from its shoulder 'lbr_iiwa_joint_2'" in d and "move the object" in d and "\n" not in d
    detail = r["stages"]["robot_path"]["stop_detail"]
    assert detail["pose"] == r["stages"]["robot_path"]["reached_waypoints"] and 0 < detail["position_error"] < 0.05


def test_when_no_direction_works_auto_says_why_for_each(tmp, door):
    far = oo.task_text(door, base_position="[2.2, 0.45, 0.0]")
    with pytest.raises(PlanningError) as err:
        initial_mp_demo(load_task(oo.write(tmp, "far_auto.toml", far)))
    assert err.value.stage == "estimate_grasp"
    msg = err.value.reason
    # six: seen from the base, the grasp point lies within 10° of the door's -y, so that is not tried twice
    assert msg.startswith('approach = "auto": none of the 6 directions reaches the grasp: +z: unreachable (closest: ')
    for label in ("+x", "-x", "+y", "-y", "-z"):
        assert f"; {label}: unreachable (closest: " in msg
    assert "base:" not in msg and "\n" not in msg
    assert msg.endswith(": move the object (or robot.base_position) nearer the robot")
