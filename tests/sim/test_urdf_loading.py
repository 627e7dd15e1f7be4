"""Loading URDFs into PyBullet: frame links without <inertial> become massless frames, and PyBullet's
C-level messages become planboot's own one-line warnings instead of reaching the terminal."""

from __future__ import annotations

import logging

import pytest

import planboot._bullet as bullet
from planboot._bullet import bullet_messages, load_urdf
from planboot._bullet import pybullet as pb
from planboot.kinematics.urdf import with_massless_frames

BODY = '<inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.1"/></inertial>'
DOOR = f"""<?xml version="1.0"?>
<robot name="door">
  <link name="frame">{BODY}<collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision></link>
  <joint name="hinge" type="revolute"><parent link="frame"/><child link="leaf"/><axis xyz="0 0 1"/>
    <limit lower="0" upper="1.5" effort="10" velocity="1"/></joint>
  <link name="leaf">{BODY}<collision><origin xyz="0.2 0 0"/><geometry><box size="0.4 0.02 0.3"/></geometry></collision></link>
  {{grasp}}
  <joint name="knob_turn" type="revolute"><parent link="leaf"/><child link="knob"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="1.5" effort="10" velocity="1"/></joint>
  <link name="knob"/>
</robot>
"""
GRASP = (
    '<joint name="grasp_mount" type="fixed"><parent link="leaf"/><child link="handle_grasp"/>'
    '<origin xyz="0.35 -0.05 0"/></joint><link name="handle_grasp"/>'
)


@pytest.fixture
def door(tmp_path):
    path = tmp_path / "door.urdf"
    path.write_text(DOOR.format(grasp=GRASP))
    return path


@pytest.fixture
def client():
    c = pb.connect(pb.DIRECT)
    yield c
    pb.disconnect(c)


@pytest.fixture(autouse=True)
def _fresh_warnings(monkeypatch):
    monkeypatch.setattr(bullet, "_WARNED", set())


def _links(client, body):
    return {
        pb.getJointInfo(body, j, physicsClientId=client)[12].decode(): j
        for j in range(pb.getNumJoints(body, physicsClientId=client))
    }


def test_a_frame_link_is_massless_and_a_movable_link_without_inertial_is_named(door, client, capfd, caplog):
    with caplog.at_level(logging.WARNING, logger="planboot"):
        body = load_urdf(door, useFixedBase=True, physicsClientId=client)
    links = _links(client, body)
    assert pb.getDynamicsInfo(body, links["handle_grasp"], physicsClientId=client)[0] == 0.0  # not PyBullet's 1 kg
    assert pb.getDynamicsInfo(body, links["knob"], physicsClientId=client)[0] == 1.0  # PyBullet's, and we say so
    out, err = capfd.readouterr()
    assert "b3Warning" not in out + err and "inertial" not in out + err  # nothing from C reaches the terminal
    messages = [r.getMessage() for r in caplog.records]
    assert len(messages) == 1, messages
    assert "\n" not in messages[0]
    assert "door.urdf" in messages[0] and "'knob'" in messages[0] and "1 kg" in messages[0]
    assert "handle_grasp" not in messages[0]
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="planboot"):
        load_urdf(door, useFixedBase=True, physicsClientId=client)
    assert not caplog.records  # said once per process, not at every load


def test_a_massless_frame_moves_the_door_exactly_as_no_frame_at_all(tmp_path):
    """Zero mass on a fixed joint is the frame merged into its parent: the same swing to the bit."""
    framed, bare = tmp_path / "framed.urdf", tmp_path / "bare.urdf"
    framed.write_text(DOOR.format(grasp=GRASP))
    bare.write_text(DOOR.format(grasp=""))
    swings = []
    for path in (framed, bare):
        c = pb.connect(pb.DIRECT)
        pb.setGravity(0, 0, -9.81, physicsClientId=c)
        body = load_urdf(path, useFixedBase=True, physicsClientId=c)
        for j in range(pb.getNumJoints(body, physicsClientId=c)):
            pb.setJointMotorControl2(body, j, pb.VELOCITY_CONTROL, force=0, physicsClientId=c)
        pb.resetJointState(body, 0, 0.5, 2.0, physicsClientId=c)
        for _ in range(240):
            pb.stepSimulation(physicsClientId=c)
        swings.append(pb.getJointState(body, 0, physicsClientId=c)[:2])
        pb.disconnect(c)
    assert swings[0] == swings[1]
    assert abs(swings[0][0] - 0.5) > 0.1  # it did swing


def test_with_massless_frames_leaves_a_complete_urdf_alone_and_keeps_meshes_findable(tmp_path):
    done = tmp_path / "done.urdf"
    done.write_text(DOOR.format(grasp="").replace('<link name="knob"/>', f'<link name="knob">{BODY}</link>'))
    fix = with_massless_frames(done)
    assert fix.path == done and fix.massless == () and fix.unmassed == ()
    meshed = tmp_path / "meshed.urdf"
    (tmp_path / "leaf.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    meshed.write_text(DOOR.format(grasp=GRASP).replace('<box size="0.4 0.02 0.3"/>', '<mesh filename="leaf.obj"/>'))
    fix = with_massless_frames(meshed, cache_dir=tmp_path / "cache")
    assert fix.massless == ("handle_grasp",) and fix.unmassed == ("knob",)
    assert fix.path.parent == tmp_path / "cache"
    assert str(tmp_path / "leaf.obj") in fix.path.read_text()  # the relative mesh path made absolute


def test_bullet_messages_pairs_a_warning_with_its_link_and_keeps_the_rest_one_line():
    text = (
        "b3Warning[examples/Importers/ImportURDFDemo/BulletUrdfImporter.cpp,126]:\nNo inertial data for link, "
        "using mass=1, localinertiadiagonal = 1,1,1, identity local inertial frame"
        "b3Warning[examples/Importers/ImportURDFDemo/BulletUrdfImporter.cpp,126]:\nknob"
        "b3Printf: something else\nwith a second line"
    )
    lines = bullet_messages(text, "/some/where/door.urdf")
    assert len(lines) == 2
    assert "door.urdf link 'knob'" in lines[0] and "1 kg" in lines[0]
    assert lines[1] == "URDF door.urdf: PyBullet says: something else with a second line"
    assert bullet_messages("", "door.urdf") == []


def test_a_urdf_pybullet_refuses_is_still_one_task_error(tmp_path, client):
    from planboot.errors import TaskError

    bad = tmp_path / "bad.urdf"
    bad.write_text(
        "<robot name='x'><link name='a'><visual><geometry><mesh filename='none.obj'/></geometry>"
        "</visual></link></robot>"
    )
    with pytest.raises(TaskError) as err:
        load_urdf(bad, key="object.urdf", useFixedBase=True, physicsClientId=client)
    assert "object.urdf" in str(err.value) and "\n" not in str(err.value)
