<?xml version="1.0"?>
<!-- A cabinet with one drawer on a prismatic joint and a hook handle (planboot, drawer task).

     Frame: origin on the floor at the middle of the cabinet's front face; +x points into the
     cabinet (away from the robot), +z up. The drawer opens along -x (towards the robot); q = 0 is
     closed, q = 0.30 m is fully out.

     The handle is a bar held 15 cm in front of the drawer's front plate by two standoffs, open at the
     top: the robot's flange (11 cm across) drops into the 15 x 20 cm gap and pulls on the bar's
     inner face. `handle_grasp` marks the grasp point in the middle of the gap, 1 cm below the bar's
     centre line, with +z pointing down (the approach direction of the tool).

     Masses and inertias are those of solid boxes of the given size (birch plywood ~ 600 kg/m^3 for
     the drawer shell, steel handle). Joint damping 4 N s/m and friction 2 N are typical of a
     drawer on ball-bearing slides. -->
<robot name="drawer_cabinet">
  <material name="wood"><color rgba="0.72 0.55 0.36 1"/></material>
  <material name="light"><color rgba="0.85 0.75 0.6 1"/></material>
  <material name="steel"><color rgba="0.6 0.6 0.65 1"/></material>

  <link name="cabinet">
    <inertial>
      <origin xyz="0.2 0 0.2"/>
      <mass value="30.0"/>
      <inertia ixx="1.25" ixy="0" ixz="0" iyy="1.0" iyz="0" izz="1.02"/>
    </inertial>
    <!-- below the drawer opening -->
    <visual><origin xyz="0.2 0 0.12"/><geometry><box size="0.4 0.5 0.24"/></geometry><material name="wood"/></visual>
    <collision><origin xyz="0.2 0 0.12"/><geometry><box size="0.4 0.5 0.24"/></geometry></collision>
    <!-- top -->
    <visual><origin xyz="0.2 0 0.46"/><geometry><box size="0.4 0.5 0.08"/></geometry><material name="wood"/></visual>
    <collision><origin xyz="0.2 0 0.46"/><geometry><box size="0.4 0.5 0.08"/></geometry></collision>
    <!-- sides -->
    <visual><origin xyz="0.2 0.235 0.33"/><geometry><box size="0.4 0.03 0.18"/></geometry><material name="wood"/></visual>
    <collision><origin xyz="0.2 0.235 0.33"/><geometry><box size="0.4 0.03 0.18"/></geometry></collision>
    <visual><origin xyz="0.2 -0.235 0.33"/><geometry><box size="0.4 0.03 0.18"/></geometry><material name="wood"/></visual>
    <collision><origin xyz="0.2 -0.235 0.33"/><geometry><box size="0.4 0.03 0.18"/></geometry></collision>
    <!-- back -->
    <visual><origin xyz="0.39 0 0.33"/><geometry><box size="0.02 0.44 0.18"/></geometry><material name="wood"/></visual>
    <collision><origin xyz="0.39 0 0.33"/><geometry><box size="0.02 0.44 0.18"/></geometry></collision>
  </link>

  <joint name="drawer_slide" type="prismatic">
    <parent link="cabinet"/>
    <child link="drawer"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="-1 0 0"/>
    <limit lower="0.0" upper="0.30" effort="200" velocity="2.0"/>
    <dynamics damping="4.0" friction="2.0"/>
  </joint>

  <link name="drawer">
    <inertial>
      <origin xyz="0.17 0 0.29"/>
      <mass value="2.0"/>
      <inertia ixx="0.0342" ixy="0" ixz="0" iyy="0.0264" iyz="0" izz="0.0510"/>
    </inertial>
    <!-- front plate -->
    <visual><origin xyz="-0.01 0 0.33"/><geometry><box size="0.02 0.42 0.17"/></geometry><material name="light"/></visual>
    <collision><origin xyz="-0.01 0 0.33"/><geometry><box size="0.02 0.42 0.17"/></geometry></collision>
    <!-- tray: bottom, sides, back -->
    <visual><origin xyz="0.18 0 0.25"/><geometry><box size="0.36 0.42 0.01"/></geometry><material name="light"/></visual>
    <collision><origin xyz="0.18 0 0.25"/><geometry><box size="0.36 0.42 0.01"/></geometry></collision>
    <visual><origin xyz="0.18 0.205 0.2925"/><geometry><box size="0.36 0.01 0.075"/></geometry><material name="light"/></visual>
    <collision><origin xyz="0.18 0.205 0.2925"/><geometry><box size="0.36 0.01 0.075"/></geometry></collision>
    <visual><origin xyz="0.18 -0.205 0.2925"/><geometry><box size="0.36 0.01 0.075"/></geometry><material name="light"/></visual>
    <collision><origin xyz="0.18 -0.205 0.2925"/><geometry><box size="0.36 0.01 0.075"/></geometry></collision>
    <visual><origin xyz="0.355 0 0.2925"/><geometry><box size="0.01 0.40 0.075"/></geometry><material name="light"/></visual>
    <collision><origin xyz="0.355 0 0.2925"/><geometry><box size="0.01 0.40 0.075"/></geometry></collision>
  </link>

  <joint name="handle_mount" type="fixed">
    <parent link="drawer"/>
    <child link="handle"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <link name="handle">
    <inertial>
      <origin xyz="-0.12 0 0.33"/>
      <mass value="0.3"/>
      <inertia ixx="0.00169" ixy="0" ixz="0" iyy="0.00115" iyz="0" izz="0.00234"/>
    </inertial>
    <!-- standoffs -->
    <visual><origin xyz="-0.105 0.11 0.33"/><geometry><box size="0.17 0.02 0.06"/></geometry><material name="steel"/></visual>
    <collision><origin xyz="-0.105 0.11 0.33"/><geometry><box size="0.17 0.02 0.06"/></geometry></collision>
    <visual><origin xyz="-0.105 -0.11 0.33"/><geometry><box size="0.17 0.02 0.06"/></geometry><material name="steel"/></visual>
    <collision><origin xyz="-0.105 -0.11 0.33"/><geometry><box size="0.17 0.02 0.06"/></geometry></collision>
    <!-- bar -->
    <visual><origin xyz="-0.18 0 0.33"/><geometry><box size="0.02 0.24 0.10"/></geometry><material name="steel"/></visual>
    <collision><origin xyz="-0.18 0 0.33"/><geometry><box size="0.02 0.24 0.10"/></geometry></collision>
  </link>

  <joint name="grasp_mount" type="fixed">
    <parent link="handle"/>
    <child link="handle_grasp"/>
    <origin xyz="-0.095 0 0.32" rpy="0 3.141592653589793 0"/>
  </joint>

  <link name="handle_grasp">
    <inertial>
      <mass value="0.001"/>
      <inertia ixx="1e-7" ixy="0" ixz="0" iyy="1e-7" iyz="0" izz="1e-7"/>
    </inertial>
  </link>
</robot>
