<?xml version="1.0"?>
<!-- A bat with a flat striking face ("paddle"), mounted on the KUKA's flange (tball.toml: robot.tool).
     Frame of the root link = the mount: +z along the handle, away from the flange.
       handle: aluminium tube, r 1.5 cm, 12 cm long, 0.20 kg
       blade:  hardwood board 2 x 5 x 16 cm (thick along x, 5 cm tall along y, 16 cm along the handle),
               0.30 kg (wood ~750 kg/m^3 would be 0.12 kg; a weighted blade, as a bat's barrel)
     paddle_face: a massless frame on the blade's +x surface, at its centre. Its +z is the face normal
     (the direction the face strikes along), its +x runs along the handle. It is the task's ee_link. -->
<robot name="paddle">
  <material name="ash"><color rgba="0.80 0.65 0.45 1"/></material>
  <material name="grey"><color rgba="0.5 0.5 0.5 1"/></material>
  <link name="paddle_handle">
    <inertial>
      <origin xyz="0 0 0.06"/>
      <mass value="0.20"/>
      <!-- thin tube about its centre: m(3r^2 + L^2)/12 across, m r^2 along -->
      <inertia ixx="2.5e-4" iyy="2.5e-4" izz="4.5e-5" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.06"/>
      <geometry><cylinder radius="0.015" length="0.12"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.06"/>
      <geometry><cylinder radius="0.015" length="0.12"/></geometry>
    </collision>
  </link>
  <joint name="paddle_blade_joint" type="fixed">
    <parent link="paddle_handle"/>
    <child link="paddle_blade"/>
    <origin xyz="0 0 0.20"/>
  </joint>
  <link name="paddle_blade">
    <contact>
      <restitution value="0.7"/>
      <lateral_friction value="0.6"/>
    </contact>
    <inertial>
      <origin xyz="0 0 0"/>
      <mass value="0.30"/>
      <!-- box m(b^2 + c^2)/12 -->
      <inertia ixx="7.0e-4" iyy="6.5e-4" izz="7.3e-5" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual>
      <geometry><box size="0.02 0.05 0.16"/></geometry>
      <material name="ash"/>
    </visual>
    <collision>
      <geometry><box size="0.02 0.05 0.16"/></geometry>
    </collision>
  </link>
  <joint name="paddle_face_joint" type="fixed">
    <parent link="paddle_blade"/>
    <child link="paddle_face"/>
    <origin xyz="0.01 0 0" rpy="3.141592653589793 -1.5707963267948966 0"/>
  </joint>
  <link name="paddle_face">
    <!-- a frame, not a body: a negligible mass so that Bullet does not default it to 1 kg -->
    <inertial><mass value="1e-4"/><inertia ixx="1e-9" iyy="1e-9" izz="1e-9" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
</robot>
