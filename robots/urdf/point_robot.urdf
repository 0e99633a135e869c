<?xml version="1.0"?>
<!-- Point robot of the sphere world: prismatic x and y joints, the tool at the point. -->
<robot name="point">
  <material name="point_red"><color rgba="0.85 0.1 0.1 1.0"/></material>

  <link name="world_link"/>

  <joint name="joint_x" type="prismatic">
    <parent link="world_link"/>
    <child link="slider_x"/>
    <axis xyz="1 0 0"/>
    <limit lower="-12" upper="12" effort="100" velocity="5"/>
  </joint>
  <link name="slider_x">
    <inertial><mass value="0.1"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
  </link>

  <joint name="joint_y" type="prismatic">
    <parent link="slider_x"/>
    <child link="body"/>
    <axis xyz="0 1 0"/>
    <limit lower="-12" upper="12" effort="100" velocity="5"/>
  </joint>
  <link name="body">
    <inertial><mass value="1.0"/><inertia ixx="1e-3" ixy="0" ixz="0" iyy="1e-3" iyz="0" izz="1e-3"/></inertial>
    <visual>
      <geometry><sphere radius="0.15"/></geometry>
      <material name="point_red"/>
    </visual>
  </link>

  <joint name="tool_joint" type="fixed">
    <parent link="body"/>
    <child link="tool"/>
    <origin xyz="0 0 0"/>
  </joint>
  <!-- The tool point is the robot's one collision body: a zero-radius sphere, so that its
       whole-body distances are the tool's distances. -->
  <link name="tool">
    <collision>
      <geometry><sphere radius="0"/></geometry>
    </collision>
  </link>
</robot>
