<?xml version="1.0"?>
<!-- A 3-link test arm: a bounded revolute shoulder, a continuous elbow, a prismatic wrist. -->
<robot name="three_link">
  <link name="base">
    <inertial><mass value="1.0"/><origin xyz="0 0 0.05"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><geometry><mesh filename="package://three_link/meshes/base.stl"/></geometry></visual>
  </link>
  <link name="upper">
    <inertial><mass value="0.8"/><origin xyz="0.2 0 0"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
  <link name="lower">
    <inertial><mass value="0.5"/><origin xyz="0.15 0 0"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.005"/></inertial>
  </link>
  <link name="slider">
    <inertial><mass value="0.2"/><origin xyz="0.05 0 0"/>
      <inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.0005" iyz="0" izz="0.0005"/></inertial>
  </link>
  <link name="tool"/>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="upper"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.5" upper="1.5" velocity="2.0" effort="10"/>
  </joint>
  <joint name="elbow" type="continuous">
    <parent link="upper"/><child link="lower"/>
    <origin xyz="0.4 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit velocity="3.0" effort="10"/>
  </joint>
  <joint name="wrist" type="prismatic">
    <parent link="lower"/><child link="slider"/>
    <origin xyz="0.3 0 0" rpy="0.3 0 0"/><axis xyz="1 0 0"/>
    <limit lower="0.0" upper="0.1" velocity="0.5" effort="10"/>
  </joint>
  <joint name="tool_fixed" type="fixed">
    <parent link="slider"/><child link="tool"/>
    <origin xyz="0.1 0.02 0" rpy="0 0.2 0"/>
  </joint>
</robot>
