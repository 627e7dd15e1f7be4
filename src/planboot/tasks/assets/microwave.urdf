<?xml version="1.0"?>
<!-- A microwave oven on a stand, with a hinged door and a handle (planboot, microwave task).

     Frame: origin on the floor below the middle of the oven's front face; +x points into the oven,
     +z up. The door hangs on a vertical hinge at the front-left edge (+y side) and opens towards -x:
     q = 0 is closed, q = pi/2 is open at a right angle (the joint's axis is -z, so positive q opens).

     The handle is a block on the door's outer face near its free edge. `handle_grasp` marks where the
     tool meets it to push the door shut: 2 cm in front of the handle's outer surface (clear of the
     planner's 1 cm collision margin), at the handle's mid-height, with +z pointing into the door (the
     tool approaches horizontally and pushes with the flange face).

     Masses and inertias are those of solid boxes: a 12 kg oven body (fixed), a 1.8 kg door
     (glass and steel), a 0.15 kg handle. Hinge damping 0.02 N m s/rad and friction 0.05 N m: a
     well-oiled hinge, so a push with enough speed closes the door on its own. -->
<robot name="microwave">
  <material name="body"><color rgba="0.85 0.85 0.88 1"/></material>
  <material name="dark"><color rgba="0.15 0.15 0.18 1"/></material>
  <material name="glass"><color rgba="0.2 0.25 0.3 1"/></material>
  <material name="steel"><color rgba="0.6 0.6 0.65 1"/></material>

  <link name="base">
    <inertial>
      <origin xyz="0.2 0 0.3"/>
      <mass value="12.0"/>
      <inertia ixx="0.5" ixy="0" ixz="0" iyy="0.4" iyz="0" izz="0.4"/>
    </inertial>
    <!-- stand -->
    <visual><origin xyz="0.2 0 0.125"/><geometry><box size="0.4 0.5 0.25"/></geometry><material name="dark"/></visual>
    <collision><origin xyz="0.2 0 0.125"/><geometry><box size="0.4 0.5 0.25"/></geometry></collision>
    <!-- oven body: back, top, bottom, sides (a cavity behind the door) -->
    <visual><origin xyz="0.39 0 0.4"/><geometry><box size="0.02 0.5 0.3"/></geometry><material name="body"/></visual>
    <collision><origin xyz="0.39 0 0.4"/><geometry><box size="0.02 0.5 0.3"/></geometry></collision>
    <visual><origin xyz="0.2 0 0.54"/><geometry><box size="0.4 0.5 0.02"/></geometry><material name="body"/></visual>
    <collision><origin xyz="0.2 0 0.54"/><geometry><box size="0.4 0.5 0.02"/></geometry></collision>
    <visual><origin xyz="0.2 0 0.26"/><geometry><box size="0.4 0.5 0.02"/></geometry><material name="body"/></visual>
    <collision><origin xyz="0.2 0 0.26"/><geometry><box size="0.4 0.5 0.02"/></geometry></collision>
    <visual><origin xyz="0.2 0.24 0.4"/><geometry><box size="0.4 0.02 0.3"/></geometry><material name="body"/></visual>
    <collision><origin xyz="0.2 0.24 0.4"/><geometry><box size="0.4 0.02 0.3"/></geometry></collision>
    <visual><origin xyz="0.2 -0.24 0.4"/><geometry><box size="0.4 0.02 0.3"/></geometry><material name="body"/></visual>
    <collision><origin xyz="0.2 -0.24 0.4"/><geometry><box size="0.4 0.02 0.3"/></geometry></collision>
  </link>

  <joint name="door_hinge" type="revolute">
    <parent link="base"/>
    <child link="door"/>
    <origin xyz="-0.016 0.25 0" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="0.0" upper="1.5708" effort="50" velocity="6.0"/>
    <dynamics damping="0.02" friction="0.05"/>
  </joint>

  <link name="door">
    <inertial>
      <origin xyz="0 -0.25 0.4"/>
      <mass value="1.8"/>
      <!-- box 0.03 x 0.5 x 0.3 about its centre -->
      <inertia ixx="0.051" ixy="0" ixz="0" iyy="0.0136" iyz="0" izz="0.0376"/>
    </inertial>
    <visual><origin xyz="0 -0.25 0.4"/><geometry><box size="0.03 0.5 0.3"/></geometry><material name="glass"/></visual>
    <collision><origin xyz="0 -0.25 0.4"/><geometry><box size="0.03 0.5 0.3"/></geometry></collision>
  </link>

  <joint name="handle_mount" type="fixed">
    <parent link="door"/>
    <child link="handle"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <link name="handle">
    <inertial>
      <origin xyz="-0.035 -0.45 0.4"/>
      <mass value="0.15"/>
      <inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.0005" iyz="0" izz="0.00003"/>
    </inertial>
    <visual><origin xyz="-0.035 -0.45 0.4"/><geometry><box size="0.04 0.03 0.2"/></geometry><material name="steel"/></visual>
    <collision><origin xyz="-0.035 -0.45 0.4"/><geometry><box size="0.04 0.03 0.2"/></geometry></collision>
  </link>

  <joint name="grasp_mount" type="fixed">
    <parent link="handle"/>
    <child link="handle_grasp"/>
    <origin xyz="-0.075 -0.45 0.40" rpy="0 1.5707963267948966 0"/>
  </joint>

  <link name="handle_grasp">
    <inertial>
      <mass value="0.001"/>
      <inertia ixx="1e-7" ixy="0" ixz="0" iyy="1e-7" iyz="0" izz="1e-7"/>
    </inertial>
  </link>
</robot>
