<?xml version="1.0"?>
<!-- Planar two-link arm of the sphere world: two revolute joints about z, links of 5 m. -->
<robot name="two_link">
  <material name="link_blue"><color rgba="0.12 0.35 0.85 1.0"/></material>
  <material name="link_orange"><color rgba="0.95 0.45 0.1 1.0"/></material>

  <link name="base_link"/>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="100" velocity="2"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="2.5 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="2.08" iyz="0" izz="2.08"/>
    </inertial>
    <visual>
      <geometry><mesh filename="meshes/link1.stl"/></geometry>
      <material name="link_blue"/>
    </visual>
    <collision name="link1">
      <geometry><mesh filename="meshes/link1.stl"/></geometry>
    </collision>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="5 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="100" velocity="2"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="2.5 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="2.08" iyz="0" izz="2.08"/>
    </inertial>
    <visual>
      <geometry><mesh filename="meshes/link2_shaft.stl"/></geometry>
      <material name="link_orange"/>
    </visual>
    <visual>
      <geometry><mesh filename="meshes/link2_palm.stl"/></geometry>
      <material name="link_orange"/>
    </visual>
    <visual>
      <geometry><mesh filename="meshes/link2_jaw_lower.stl"/></geometry>
      <material name="link_orange"/>
    </visual>
    <visual>
      <geometry><mesh filename="meshes/link2_jaw_upper.stl"/></geometry>
      <material name="link_orange"/>
    </visual>
    <collision name="link2_shaft">
      <geometry><mesh filename="meshes/link2_shaft.stl"/></geometry>
    </collision>
    <collision name="link2_palm">
      <geometry><mesh filename="meshes/link2_palm.stl"/></geometry>
    </collision>
    <collision name="link2_jaw_lower">
      <geometry><mesh filename="meshes/link2_jaw_lower.stl"/></geometry>
    </collision>
    <collision name="link2_jaw_upper">
      <geometry><mesh filename="meshes/link2_jaw_upper.stl"/></geometry>
    </collision>
  </link>

  <joint name="tool_joint" type="fixed">
    <parent link="link2"/>
    <child link="tool"/>
    <origin xyz="5 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tool"/>
</robot>
