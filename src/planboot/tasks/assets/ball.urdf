<?xml version="1.0"?>
<!-- A softball-sized ball: r 4.5 cm, 0.17 kg (a 12-inch softball: r 4.85 cm, 0.18 kg), a solid sphere's
     inertia 2/5 m r^2. Restitution 0.7 (Bullet multiplies the two bodies' coefficients: 0.49 against
     the paddle, close to a softball's 0.44-0.50 COR). The rolling friction stands for grass: a ball
     rolling on it slows at about 1 m/s^2 and stops within a couple of metres. -->
<robot name="ball">
  <link name="ball">
    <contact>
      <restitution value="0.7"/>
      <lateral_friction value="0.5"/>
      <rolling_friction value="0.004"/>
      <spinning_friction value="0.001"/>
    </contact>
    <inertial>
      <mass value="0.17"/>
      <inertia ixx="1.377e-4" iyy="1.377e-4" izz="1.377e-4" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual>
      <geometry><sphere radius="0.045"/></geometry>
      <material name="yellow"><color rgba="0.95 0.9 0.2 1"/></material>
    </visual>
    <collision>
      <geometry><sphere radius="0.045"/></geometry>
    </collision>
  </link>
</robot>
