"""ObjectModel forward kinematics against PyBullet's link frames (the simulator is the truth)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from planboot.errors import TaskError
from planboot.kinematics.object_model import ObjectModel, pose_of, transform
from planboot.sim.bullet import World
from planboot.tasks.spec import TASK_DIR, load_task

DRAWER_TOML = TASK_DIR / "drawer.toml"
DRAWER_URDF = TASK_DIR / "assets" / "drawer.urdf"
POS_TOL = 1e-5  # m; PyBullet's link frames are float32
ROT_TOL = 1e-5  # rad


def _inertial(mass="0.5", xyz="0.03 -0.02 0.05", rpy="0.2 0.1 -0.3"):
    return (
        f'<inertial><origin xyz="{xyz}" rpy="{rpy}"/><mass value="{mass}"/>'
        '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.03"/></inertial>'
    )


# A hinged door: base -> fixed mount (with yaw) -> post -> revolute hinge (tilted origin, oblique
# axis) -> door -> fixed handle (own rpy) -> fixed grasp frame (own rpy). Inertial frames are offset
# and rotated on purpose: the grasp frame must be the URDF link frame, not the inertial one.
DOOR_URDF = f"""<?xml version="1.0"?>
<robot name="door">
  <link name="frame">{_inertial("5.0", "0.1 0.2 0.3", "0 0 0.4")}</link>
  <joint name="frame_mount" type="fixed">
    <parent link="frame"/><child link="post"/>
    <origin xyz="0.1 -0.2 0.3" rpy="0 0 0.3"/>
  </joint>
  <link name="post">{_inertial()}</link>
  <joint name="hinge" type="revolute">
    <parent link="post"/><child link="door"/>
    <origin xyz="0.05 0.02 0.4" rpy="0.1 -0.2 0.3"/>
    <axis xyz="0 0.6 0.8"/>
    <limit lower="-1.2" upper="1.5" effort="50" velocity="2.0"/>
    <dynamics damping="0.5" friction="0.1"/>
  </joint>
  <link name="door">{_inertial("3.0", "0.2 0.3 0.0", "0.3 0 0")}</link>
  <joint name="handle_mount" type="fixed">
    <parent link="door"/><child link="handle"/>
    <origin xyz="0.3 0.45 -0.1" rpy="0.4 0.5 -0.6"/>
  </joint>
  <link name="handle">{_inertial("0.2")}</link>
  <joint name="grasp_mount" type="fixed">
    <parent link="handle"/><child link="handle_grasp"/>
    <origin xyz="0.02 0.0 0.05" rpy="3.0 0.0 0.2"/>
  </joint>
  <link name="handle_grasp">{_inertial("0.001", "0 0 0", "0 0 0")}</link>
</robot>
"""


def _edit(text: str, old: str, new: str) -> str:
    assert text.count(old) == 1, old
    return text.replace(old, new)


@pytest.fixture(scope="module")
def drawer_task():
    return load_task("drawer")


@pytest.fixture(scope="module")
def drawer_world(drawer_task):
    w = World(drawer_task)
    yield w
    w.close()


@pytest.fixture(scope="module")
def door_task(tmp_path_factory):
    d = tmp_path_factory.mktemp("door")
    urdf = d / "door.urdf"
    urdf.write_text(DOOR_URDF)
    text = DRAWER_TOML.read_text()
    for old, new in [
        ('urdf = "assets/drawer.urdf"', f'urdf = "{urdf.as_posix()}"'),
        ("base_position = [0.85, 0.0, 0.0]", "base_position = [1.2, -0.3, 0.15]"),
        ("base_rpy = [0.0, 0.0, 0.0]\njoint", "base_rpy = [0.05, -0.1, 0.7]\njoint"),
        ('joint = "drawer_slide"', 'joint = "hinge"'),
        ("goal = 0.30", "goal = 1.0"),
    ]:
        text = _edit(text, old, new)
    path = d / "door.toml"
    path.write_text(text)
    return load_task(path)


@pytest.fixture(scope="module")
def door_world(door_task):
    w = World(door_task)
    yield w
    w.close()


def _compare_with_pybullet(world: World, model: ObjectModel, qs) -> None:
    for q in qs:
        world.reset(q_object=q)
        assert world.object_q() == pytest.approx(q, abs=1e-12)
        pos_pb, quat_pb = world.link_pose(world.object, world.grasp_link)
        pos, quat = model.fk(q)
        assert pos.shape == (1, 3) and quat.shape == (1, 4)
        np.testing.assert_allclose(pos[0], pos_pb, rtol=0, atol=POS_TOL, err_msg=f"q = {q}")
        angle = (Rotation.from_quat(quat_pb).inv() * Rotation.from_quat(quat[0])).magnitude()
        assert angle < ROT_TOL, f"q = {q}: orientation differs by {angle} rad"


# ------------------------------------------------------------------ drawer (prismatic)


def test_drawer_model_fields(drawer_task):
    m = ObjectModel.from_task(drawer_task)
    assert m.joint_type == "prismatic"
    np.testing.assert_array_equal(m.axis, [-1.0, 0.0, 0.0])
    assert (m.lower, m.upper, m.start, m.goal) == (0.0, 0.30, 0.0, 0.30)
    np.testing.assert_allclose(m.T_world_joint, transform([0.85, 0.0, 0.0]), atol=1e-15)
    # handle_mount (identity) then grasp_mount: 0.095 m out, 0.32 m up, flipped about y
    np.testing.assert_allclose(m.T_joint_grasp, transform([-0.095, 0.0, 0.32], [0.0, np.pi, 0.0]), atol=1e-15)


def test_drawer_fk_by_hand(drawer_task):
    m = ObjectModel.from_task(drawer_task)
    T = m.grasp_transforms([0.0, 0.25])
    assert T.shape == (2, 4, 4)
    np.testing.assert_allclose(T[0, :3, 3], [0.755, 0.0, 0.32], atol=1e-12)
    np.testing.assert_allclose(T[1, :3, 3], [0.505, 0.0, 0.32], atol=1e-12)
    # +z of the grasp frame points down (the approach direction), x flipped, y kept
    np.testing.assert_allclose(T[:, :3, :3], np.broadcast_to(np.diag([-1.0, 1.0, -1.0]), (2, 3, 3)), atol=1e-12)


def test_drawer_fk_matches_pybullet(drawer_task, drawer_world):
    m = ObjectModel.from_task(drawer_task)
    _compare_with_pybullet(drawer_world, m, np.linspace(0.0, 0.30, 11))


def test_drawer_fk_vectorised_equals_scalar(drawer_task):
    m = ObjectModel.from_task(drawer_task)
    qs = np.linspace(0.0, 0.3, 7)
    pos, quat = m.fk(qs)
    assert pos.shape == (7, 3) and quat.shape == (7, 4)
    for i, q in enumerate(qs):
        p1, q1 = m.fk(q)
        np.testing.assert_array_equal(p1[0], pos[i])
        np.testing.assert_array_equal(q1[0], quat[i])


# ------------------------------------------------------------------ door (revolute)


def test_door_model_fields(door_task):
    m = ObjectModel.from_task(door_task)
    assert m.joint_type == "revolute"
    np.testing.assert_allclose(m.axis, [0.0, 0.6, 0.8], atol=1e-15)
    assert (m.lower, m.upper, m.start, m.goal) == (-1.2, 1.5, 0.0, 1.0)
    T_expect = (
        transform([1.2, -0.3, 0.15], [0.05, -0.1, 0.7])
        @ transform([0.1, -0.2, 0.3], [0, 0, 0.3])
        @ transform([0.05, 0.02, 0.4], [0.1, -0.2, 0.3])
    )
    np.testing.assert_allclose(m.T_world_joint, T_expect, atol=1e-12)


def test_door_fk_matches_pybullet(door_task, door_world):
    m = ObjectModel.from_task(door_task)
    assert door_world.object_links["handle_grasp"] == door_world.grasp_link
    _compare_with_pybullet(door_world, m, np.linspace(-1.2, 1.5, 12))


def test_door_rotation_keeps_distance_to_axis(door_task):
    # a rotation about the hinge axis: the grasp point's projection on the axis is constant
    m = ObjectModel.from_task(door_task)
    pos, _ = m.fk(np.linspace(-1.2, 1.5, 9))
    origin = m.T_world_joint[:3, 3]
    axis_w = m.T_world_joint[:3, :3] @ m.axis
    rel = pos - origin
    along = rel @ axis_w
    radial = np.linalg.norm(rel - along[:, None] * axis_w, axis=1)
    np.testing.assert_allclose(along, along[0], atol=1e-12)
    np.testing.assert_allclose(radial, radial[0], atol=1e-12)
    assert radial[0] > 0.1  # the handle is well off the axis: a meaningful check


# ------------------------------------------------------------------ helpers and errors


def test_pose_of_and_transform_round_trip():
    T = transform([0.1, -0.2, 0.3], [0.4, -0.5, 0.6])
    pos, quat = pose_of(T)
    np.testing.assert_array_equal(pos, [0.1, -0.2, 0.3])
    np.testing.assert_allclose(Rotation.from_quat(quat).as_matrix(), T[:3, :3], atol=1e-14)
    # URDF rpy is fixed-axis: R = Rz(yaw) Ry(pitch) Rx(roll)
    R = Rotation.from_rotvec([0, 0, 0.6]) * Rotation.from_rotvec([0, -0.5, 0]) * Rotation.from_rotvec([0.4, 0, 0])
    np.testing.assert_allclose(T[:3, :3], R.as_matrix(), atol=1e-14)


def test_with_changes_copy_only(drawer_task):
    m = ObjectModel.from_task(drawer_task)
    m2 = m.with_(upper=0.2)
    assert m2.upper == 0.2 and m.upper == 0.30
    assert m2.in_limits(0.2) and not m2.in_limits(0.25) and m.in_limits(0.25)


def test_grasp_link_not_moved_by_joint(drawer_task):
    task = dataclasses.replace(drawer_task, object=dataclasses.replace(drawer_task.object, grasp_link="cabinet"))
    with pytest.raises(TaskError, match="object.grasp_link"):
        ObjectModel.from_task(task)
