"""Objects and task files written the way a new user writes them, for the tests of ``approach``,
``grasp_roll``, the diagnostics and the horizon warning: not the built-in assets.

Every grasp link here is a frame-only link (no ``<inertial>``) with an *identity* frame, as most URDFs
write a handle: nobody rotated it so that +z points the way the tool should come in.
"""

from __future__ import annotations

from pathlib import Path

SOLID = '<inertial><origin xyz="{c}"/><mass value="{m}"/><inertia ixx="{i}" iyy="{i}" izz="{i}" ixy="0" ixz="0" iyz="0"/></inertial>'


def _box(xyz: str, size: str) -> str:
    return (
        f'<visual><origin xyz="{xyz}"/><geometry><box size="{size}"/></geometry></visual>'
        f'<collision><origin xyz="{xyz}"/><geometry><box size="{size}"/></geometry></collision>'
    )


def door_urdf(grasp_rpy: str = "0 0 0") -> str:
    """A wall cabinet on a stand with a door hinged on its right-hand (-y) edge. Frame: origin on the
    floor below the middle of the front face, +x into the cabinet, +z up. The door opens towards -x
    about +z: q = 0 shut, q = pi/2 open at a right angle. A 20 cm bar handle near the free edge;
    ``handle_grasp`` is 2 cm in front of the bar, its frame ``grasp_rpy`` (identity by default)."""
    return f"""<?xml version="1.0"?>
<robot name="cupboard">
  <link name="cabinet">
    {SOLID.format(c="0.2 0 0.3", m=15.0, i=0.5)}
    {_box("0.2 0 0.125", "0.4 0.5 0.25")}
    {_box("0.39 0 0.4", "0.02 0.5 0.3")}
    {_box("0.2 0 0.54", "0.4 0.5 0.02")}
    {_box("0.2 0 0.26", "0.4 0.5 0.02")}
    {_box("0.2 0.24 0.4", "0.4 0.02 0.3")}
    {_box("0.2 -0.24 0.4", "0.4 0.02 0.3")}
  </link>
  <joint name="hinge" type="revolute">
    <parent link="cabinet"/><child link="door"/>
    <origin xyz="-0.016 -0.25 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="1.5708" effort="50" velocity="6"/>
    <dynamics damping="0.02" friction="0.05"/>
  </joint>
  <link name="door">
    {SOLID.format(c="0 0.25 0.4", m=1.8, i=0.03)}
    {_box("0 0.25 0.4", "0.03 0.5 0.3")}
    {_box("-0.035 0.45 0.4", "0.04 0.03 0.2")}
  </link>
  <joint name="grasp_mount" type="fixed">
    <parent link="door"/><child link="handle_grasp"/>
    <origin xyz="-0.075 0.45 0.4" rpy="{grasp_rpy}"/>
  </joint>
  <link name="handle_grasp"/>
</robot>
"""


def drawer_urdf() -> str:
    """A chest with one drawer on a prismatic joint and a hook handle open at the top: a bar 15 cm in
    front of the drawer's front on two standoffs. Frame: origin on the floor at the middle of the
    front face, +x into the chest, +z up; the drawer slides out along -x, q = 0 shut, 0.25 m out.
    ``handle_grasp`` is in the middle of the hook's gap, with an identity frame (+z up: "approach
    from below", which is wrong)."""
    return f"""<?xml version="1.0"?>
<robot name="chest">
  <link name="chest">
    {SOLID.format(c="0.2 0 0.2", m=30.0, i=1.0)}
    {_box("0.2 0 0.13", "0.4 0.5 0.26")}
    {_box("0.2 0 0.46", "0.4 0.5 0.08")}
    {_box("0.2 0.235 0.34", "0.4 0.03 0.16")}
    {_box("0.2 -0.235 0.34", "0.4 0.03 0.16")}
    {_box("0.39 0 0.34", "0.02 0.44 0.16")}
  </link>
  <joint name="slide" type="prismatic">
    <parent link="chest"/><child link="drawer"/>
    <axis xyz="-1 0 0"/>
    <limit lower="0" upper="0.25" effort="200" velocity="2"/>
    <dynamics damping="4" friction="2"/>
  </joint>
  <link name="drawer">
    {SOLID.format(c="0.15 0 0.3", m=2.0, i=0.03)}
    {_box("-0.01 0 0.34", "0.02 0.42 0.15")}
    {_box("0.18 0 0.27", "0.36 0.42 0.01")}
    {_box("-0.105 0.11 0.34", "0.17 0.02 0.06")}
    {_box("-0.105 -0.11 0.34", "0.17 0.02 0.06")}
    {_box("-0.18 0 0.34", "0.02 0.24 0.10")}
  </link>
  <joint name="grasp_mount" type="fixed">
    <parent link="drawer"/><child link="handle_grasp"/>
    <origin xyz="-0.095 0 0.33"/>
  </joint>
  <link name="handle_grasp"/>
</robot>
"""


def bar_door_urdf(bar_rpy: str = "0 0 0") -> str:
    """:func:`door_urdf`'s cupboard with a plain handle link instead of a hand-made grasp frame: the
    link ``handle`` *is* a solid bar (4 x 3 x 20 cm, on the door's front face near its free edge),
    its origin the bar's centre and its frame the identity. ``bar_rpy`` turns the bar's geometry in
    that frame (a handle modelled askew of its link's axes: its faces lie between them)."""
    return f"""<?xml version="1.0"?>
<robot name="cupboard">
  <link name="cabinet">
    {SOLID.format(c="0.2 0 0.3", m=15.0, i=0.5)}
    {_box("0.2 0 0.125", "0.4 0.5 0.25")}
    {_box("0.39 0 0.4", "0.02 0.5 0.3")}
    {_box("0.2 0 0.54", "0.4 0.5 0.02")}
    {_box("0.2 0 0.26", "0.4 0.5 0.02")}
    {_box("0.2 0.24 0.4", "0.4 0.02 0.3")}
    {_box("0.2 -0.24 0.4", "0.4 0.02 0.3")}
  </link>
  <joint name="hinge" type="revolute">
    <parent link="cabinet"/><child link="door"/>
    <origin xyz="-0.016 -0.25 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="1.5708" effort="50" velocity="6"/>
    <dynamics damping="0.02" friction="0.05"/>
  </joint>
  <link name="door">
    {SOLID.format(c="0 0.25 0.4", m=1.8, i=0.03)}
    {_box("0 0.25 0.4", "0.03 0.5 0.3")}
  </link>
  <joint name="handle_mount" type="fixed">
    <parent link="door"/><child link="handle"/>
    <origin xyz="-0.035 0.45 0.4"/>
  </joint>
  <link name="handle">
    {SOLID.format(c="0 0 0", m=0.15, i=0.0005)}
    {_box("0 0 0", "0.04 0.03 0.2").replace('xyz="0 0 0"', f'xyz="0 0 0" rpy="{bar_rpy}"')}
  </link>
</robot>
"""


def bar_drawer_urdf() -> str:
    """:func:`drawer_urdf`'s chest with a plain handle link instead of a hand-made grasp frame: the
    link ``handle`` *is* the hook's solid bar (2 x 24 x 10 cm, 15 cm in front of the drawer's front on
    two standoffs that belong to the drawer), its origin the bar's centre and its frame the
    identity."""
    return f"""<?xml version="1.0"?>
<robot name="chest">
  <link name="chest">
    {SOLID.format(c="0.2 0 0.2", m=30.0, i=1.0)}
    {_box("0.2 0 0.13", "0.4 0.5 0.26")}
    {_box("0.2 0 0.46", "0.4 0.5 0.08")}
    {_box("0.2 0.235 0.34", "0.4 0.03 0.16")}
    {_box("0.2 -0.235 0.34", "0.4 0.03 0.16")}
    {_box("0.39 0 0.34", "0.02 0.44 0.16")}
  </link>
  <joint name="slide" type="prismatic">
    <parent link="chest"/><child link="drawer"/>
    <axis xyz="-1 0 0"/>
    <limit lower="0" upper="0.25" effort="200" velocity="2"/>
    <dynamics damping="4" friction="2"/>
  </joint>
  <link name="drawer">
    {SOLID.format(c="0.15 0 0.3", m=2.0, i=0.03)}
    {_box("-0.01 0 0.34", "0.02 0.42 0.15")}
    {_box("0.18 0 0.27", "0.36 0.42 0.01")}
    {_box("-0.095 0.11 0.34", "0.15 0.02 0.06")}
    {_box("-0.095 -0.11 0.34", "0.15 0.02 0.06")}
  </link>
  <joint name="handle_mount" type="fixed">
    <parent link="drawer"/><child link="handle"/>
    <origin xyz="-0.18 0 0.34"/>
  </joint>
  <link name="handle">
    {SOLID.format(c="0 0 0", m=0.2, i=0.001)}
    {_box("0 0 0", "0.02 0.24 0.10")}
  </link>
</robot>
"""


# The arms of pybullet_data, as a task file names them: (robot table, the door's placement for it)
ARMS = {
    "kuka": (
        'urdf = "kuka_iiwa/model.urdf"\nee_link = "lbr_iiwa_link_7"\ntool_offset = [0.0, 0.0, 0.045]\n'
        "home = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]\n"
        "velocity_limits = [1.71, 1.71, 1.75, 2.27, 2.44, 3.14, 3.14]\n",
        "[1.05, 0.45, 0.0]",
    ),
    "panda": (
        'urdf = "franka_panda/panda.urdf"\nee_link = "panda_hand"\ntool_offset = [0.0, 0.0, 0.11]\n'
        "home = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]\n",
        "[0.95, 0.45, 0.0]",
    ),
    "xarm6": (
        'urdf = "xarm/xarm6_robot.urdf"\nee_link = "link6"\ntool_offset = [0.0, 0.0, 0.02]\n'
        "home = [0.0, -0.5, -0.5, 0.0, 1.0, 0.0]\n",
        "[0.85, 0.45, 0.0]",
    ),
}


def task_text(
    urdf: Path,
    *,
    arm: str = "kuka",
    joint: str = "hinge",
    start: float = 1.5708,
    goal: float = 0.0,
    base_position: str | None = None,
    approach: str = '"auto"',
    horizon: float = 5.0,
    extra_object: str = "",
    extra: str = "",
    grasp_link: str = "handle_grasp",
) -> str:
    robot, placement = ARMS[arm]
    return f"""name = "{arm}-{urdf.stem}"
policy = "dmp"
horizon = {horizon}

[robot]
{robot}
[object]
urdf = "{urdf.as_posix()}"
base_position = {base_position or placement}
joint = "{joint}"
grasp_link = "{grasp_link}"
approach = {approach}
start = {start}
goal = {goal}
{extra_object}
[sim.bullet]
joint_erp = 0.01
{extra}"""


def write(tmp: Path, name: str, text: str) -> Path:
    path = tmp / name
    path.write_text(text)
    return path


# where each arm's base stands from the bar drawer, and the coarser planning a user short of time sets
BAR_DRAWER_AT = {"kuka": "[0.85, 0.0, 0.0]", "panda": "[0.75, 0.0, 0.0]", "xarm6": "[0.7, 0.0, 0.0]"}
FAST_PLANNING = "[planning]\nobject_resolution = 0.02\nik_restarts = 3\n"


def bar_task_file(tmp: Path, arm: str, kind: str, extra: str = "") -> Path:
    """The task file of a plain solid-bar handle (the identity frame at the bar's centre, no
    hand-made grasp frame) on a door (``kind = "door"``) or a drawer, for ``arm``: issue 33's fixtures,
    shared by ``tests/experiments/test_bar_handles.py`` and ``bench/bench_grasp.py``."""
    if kind == "door":
        urdf = write(tmp, "bar_door.urdf", bar_door_urdf())
        text = task_text(urdf, arm=arm, grasp_link="handle", horizon=6.0, extra=extra)
    else:
        urdf = write(tmp, "bar_drawer.urdf", bar_drawer_urdf())
        text = task_text(
            urdf,
            arm=arm,
            grasp_link="handle",
            joint="slide",
            start=0.0,
            goal=0.25,
            base_position=BAR_DRAWER_AT[arm],
            horizon=6.0,
            extra=extra,
        )
    return write(tmp, f"{arm}_{kind}.toml", text)
