<?xml version="1.0"?>
<!-- A batting tee, fixed to the ground: a 16 cm rubber base disc and a 3 cm post whose flat top is at
     0.405 m, where the ball (r 4.5 cm, centre 0.45 m) rests. Base frame on the ground, under the post. -->
<robot name="tee">
  <material name="black"><color rgba="0.1 0.1 0.1 1"/></material>
  <link name="tee">
    <contact>
      <lateral_friction value="0.8"/>
      <restitution value="0.2"/>
    </contact>
    <inertial>
      <origin xyz="0 0 0.05"/>
      <mass value="2.0"/>
      <inertia ixx="0.02" iyy="0.02" izz="0.005" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.01"/>
      <geometry><cylinder radius="0.08" length="0.02"/></geometry>
      <material name="black"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.01"/>
      <geometry><cylinder radius="0.08" length="0.02"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0 0.2125"/>
      <geometry><cylinder radius="0.015" length="0.385"/></geometry>
      <material name="black"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.2125"/>
      <geometry><cylinder radius="0.015" length="0.385"/></geometry>
    </collision>
  </link>
</robot>
