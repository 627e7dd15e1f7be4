"""EstimateGrasp from the part itself (``object.grasp_point = "surface"``): the part's surface and the
tool's shape from PyBullet's distance queries, the pushed face, the straddle and its finger check,
the direction set of ``approach = "auto"``, and the failures that say why. The parts are the plain
solid-bar handle links of ``tests/own_objects.py`` (identity frame at the bar's centre)."""

from __future__ import annotations

import numpy as np
import own_objects as oo
import pytest

from planboot.errors import PlanningError
from planboot.kinematics.object_model import ObjectModel
from planboot.planning.grasp import (
    BACKOFF,
    Surface,
    approach_candidates,
    around,
    estimate_grasp,
    grasp_surface,
    motion_direction,
    sphere_directions,
    surface_grasp,
)
from planboot.planning.model import make_planner_model
from planboot.planning.part import ToolShape
from planboot.tasks.spec import load_task

X, Y, Z = np.eye(3)


@pytest.fixture(scope="module")
def tmp(tmp_path_factory):
    return tmp_path_factory.mktemp("surface")


def bar_task(tmp, name, urdf_text, arm="kuka", **kw):
    urdf = oo.write(tmp, f"{name}.urdf", urdf_text)
    return load_task(oo.write(tmp, f"{name}.toml", oo.task_text(urdf, arm=arm, grasp_link="handle", **kw)))


@pytest.fixture(scope="module")
def door(tmp):
    return bar_task(tmp, "bar_door", oo.bar_door_urdf())


@pytest.fixture(scope="module")
def door_scene(door):
    scene = make_planner_model(door)
    yield scene
    scene.close()


def test_the_bar_is_measured_from_its_collision_geometry(door_scene):
    part = door_scene.grasp_part()
    point, normal = part.through(np.zeros(3), X)  # the line along +x through the centre enters at -x
    np.testing.assert_allclose(point, [-0.02, 0.0, 0.0], atol=1e-4)
    np.testing.assert_allclose(normal, -X, atol=1e-6)
    assert part.width(np.zeros(3), Y) == pytest.approx(0.03, abs=2e-4)  # the bar is 4 x 3 x 20 cm
    assert part.width(np.zeros(3), Z) == pytest.approx(0.20, abs=2e-4)
    assert part.through([0.0, 0.5, 0.0], X) is None  # a line beside the bar misses it


def test_the_tools_are_measured_too(door_scene, tmp):
    kuka = door_scene.tool_shape()
    assert kuka.round and not kuka.straddles and kuka.opening is None
    assert kuka.radius == pytest.approx(0.053, abs=0.002)  # link 7's housing, 0 to 5 cm behind the flange face
    panda_scene = make_planner_model(bar_task(tmp, "panda_door", oo.bar_door_urdf(), arm="panda"))
    try:
        hand = panda_scene.tool_shape()
    finally:
        panda_scene.close()
    # the Panda's hand: narrow across x, 20 cm across y; its fingers held shut (planboot's scenes hold
    # them at the URDF's zero), so it pushes
    assert hand.half_widths[0] == pytest.approx(0.031, abs=0.003) and hand.radius > 0.09
    assert not hand.round and hand.opening < 0.005 and not hand.straddles
    np.testing.assert_allclose(np.abs(hand.finger_axis), Y, atol=0.01)


def test_a_pushing_tool_touches_the_face_the_motion_pushes(door, door_scene):
    model = ObjectModel.from_task(door)
    np.testing.assert_allclose(motion_direction(model), [0.997, 0.077, 0.0], atol=1e-3)  # shutting: into the door
    s = grasp_surface(door_scene, door, model)
    np.testing.assert_allclose(s.face[0][0], -0.02, atol=1e-4)  # the bar's outer face
    np.testing.assert_allclose(s.face[1], -X, atol=1e-6)
    back = door.planning.collision_margin + BACKOFF
    point, R, fixed = surface_grasp(s, X)  # head on: the flange face the backoff from the bar's face
    np.testing.assert_allclose(point[0], -0.02 - back, atol=1e-4) and not fixed
    np.testing.assert_allclose(R[:, 2], X, atol=1e-12)
    point, _, _ = surface_grasp(s, -Z)  # from above: the flange's rim clears the face by the backoff
    np.testing.assert_allclose(point[0], -0.02 - back - s.tool.radius, atol=1e-4)
    slant = np.array([1.0, 0.0, -1.0]) / np.sqrt(2)
    np.testing.assert_allclose(surface_grasp(s, slant)[0][0], -0.02 - back - s.tool.radius / np.sqrt(2), atol=1e-4)
    with pytest.raises(PlanningError, match="comes through the part"):
        surface_grasp(s, -X)
    g = estimate_grasp(model, 0.1, approach=X, surface=s)  # in the joint's child frame: the bar at its mount
    np.testing.assert_allclose(g.T_local[:3, 3], [-0.035 - 0.02 - back, 0.45 + s.face[0][1], 0.4], atol=1e-4)


def test_a_narrow_head_turns_its_narrowest_side_to_the_face(door_scene, door):
    s = grasp_surface(door_scene, door, ObjectModel.from_task(door))
    widths = np.array([0.03 if k % 8 == 0 else 0.10 for k in range(16)])  # narrow along the tool's ±x
    flat = Surface(s.part, ToolShape(widths), s.backoff, s.motion, s.face)
    point, R, fixed = surface_grasp(flat, -Z)
    assert fixed
    np.testing.assert_allclose(point[0], -0.02 - s.backoff - 0.03, atol=1e-4)
    np.testing.assert_allclose(R[:, 2], -Z, atol=1e-12)
    np.testing.assert_allclose(R @ X, X, atol=1e-6)  # the tool's narrow +x side looks at the face (-n = +x)


def test_open_fingers_straddle_the_part_across_a_width_that_fits(door_scene, door):
    s = grasp_surface(door_scene, door, ObjectModel.from_task(door))
    fingers = Surface(s.part, ToolShape(np.full(16, 0.05), 0.08, Y), s.backoff, s.motion, None)
    point, R, fixed = surface_grasp(fingers, X)
    assert fixed
    np.testing.assert_allclose(point, 0.0, atol=1e-4)  # the middle of the bar
    np.testing.assert_allclose(np.abs(R @ Y), Y, atol=1e-9)  # across its 3 cm, not its 20 cm
    np.testing.assert_allclose(R[:, 2], X, atol=1e-12)
    point, R, _ = surface_grasp(fingers, -Z)  # from above: across the 3 cm again
    np.testing.assert_allclose(np.abs(R @ Y), Y, atol=1e-9)
    narrow = Surface(s.part, ToolShape(np.full(16, 0.05), 0.04, Y), s.backoff, s.motion, None)
    with pytest.raises(
        PlanningError, match=r"the fingers do not fit across the part \(opening 4\.0 cm, part 3\.0 cm\)"
    ):
        surface_grasp(narrow, X)


def test_origin_and_a_frame_only_link_keep_todays_grasp(tmp, door, door_scene):
    import dataclasses

    origin = dataclasses.replace(door, object=dataclasses.replace(door.object, grasp_point="origin"))
    assert grasp_surface(door_scene, origin, ObjectModel.from_task(origin)) is None
    frame_only = load_task(oo.write(tmp, "frame.toml", oo.task_text(oo.write(tmp, "cupboard.urdf", oo.door_urdf()))))
    scene = make_planner_model(frame_only)
    try:
        assert (
            scene.grasp_part() is None and grasp_surface(scene, frame_only, ObjectModel.from_task(frame_only)) is None
        )
    finally:
        scene.close()
    model = ObjectModel.from_task(origin)
    g = estimate_grasp(model, 0.1, approach=X)
    np.testing.assert_array_equal(g.T_local[:3, 3], model.T_joint_grasp[:3, 3])


def test_no_face_is_pushed_when_the_origin_does_not_move_or_its_line_misses_the_part(tmp):
    on_axis = oo.bar_door_urdf().replace('<origin xyz="-0.035 0.45 0.4"/>', '<origin xyz="0 0 0.4"/>')
    task = bar_task(tmp, "on_axis", on_axis)
    scene = make_planner_model(task)
    try:
        with pytest.raises(
            PlanningError, match="no face of the part is pushed by its motion: 'handle''s origin lies on"
        ):
            grasp_surface(scene, task, ObjectModel.from_task(task))
    finally:
        scene.close()
    beside = oo.bar_door_urdf().replace(
        '<collision><origin xyz="0 0 0" rpy="0 0 0"/>', '<collision><origin xyz="0 0 0.3"/>'
    )
    task = bar_task(tmp, "beside", beside)
    scene = make_planner_model(task)
    try:
        with pytest.raises(PlanningError, match="no face of the part is pushed by its motion: the line of"):
            grasp_surface(scene, task, ObjectModel.from_task(task))
    finally:
        scene.close()


def test_auto_samples_26_directions_over_the_sphere_and_the_base(door):
    dirs = sphere_directions()
    assert len(dirs) == 26 and len({label for label, _ in dirs}) == 26
    assert [label for label, _ in dirs[:6]] == ["+x", "-x", "+y", "-y", "+z", "-z"]
    v = np.array([a for _, a in dirs])
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), 1.0)
    cos = v @ v.T - 2 * np.eye(26)
    assert np.degrees(np.arccos(cos.max())) == pytest.approx(35.26, abs=0.01)  # no two closer than 35°
    labels = [label for label, _ in approach_candidates(ObjectModel.from_task(door), door.robot.base_position)]
    assert labels[:7] == ["+z", "base", "+x", "-x", "+y", "-y", "-z"] and len(labels) == 27
    for d in around(X, np.deg2rad(15.0)):
        assert np.degrees(np.arccos(d @ X)) == pytest.approx(15.0)
