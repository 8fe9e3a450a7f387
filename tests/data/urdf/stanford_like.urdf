<?xml version="1.0"?>
<!-- Hand-written for armcosim tests; see README.md. An RRP arm with a prismatic boom
     (Stanford arm layout) and a spherical wrist. -->
<robot name="stanford_like">
  <link name="base"/>
  <joint name="j1" type="revolute">
    <origin xyz="0 0 0.412" rpy="0 0 0"/>
    <parent link="base"/>
    <child link="l1"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0" upper="3.0" effort="200" velocity="1.5"/>
  </joint>
  <link name="l1">
    <inertial>
      <origin xyz="0 0.02 -0.1"/>
      <mass value="9.29"/>
      <inertia ixx="0.276" ixy="0" ixz="0" iyy="0.255" iyz="0.01" izz="0.071"/>
    </inertial>
  </link>
  <joint name="j2" type="revolute">
    <origin xyz="0 0.154 0" rpy="0 0 0"/>
    <parent link="l1"/>
    <child link="l2"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.7" upper="1.7" effort="200" velocity="1.5"/>
  </joint>
  <link name="l2">
    <inertial>
      <origin xyz="0.0 0.0 0.03"/>
      <mass value="5.01"/>
      <inertia ixx="0.108" ixy="0" ixz="0" iyy="0.018" iyz="0" izz="0.1"/>
    </inertial>
  </link>
  <joint name="boom" type="prismatic">
    <origin xyz="0.1 0 0" rpy="0 0 0"/>
    <parent link="l2"/>
    <child link="l3"/>
    <axis xyz="1 0 0"/>
    <limit lower="0.0" upper="0.6" effort="500" velocity="0.5"/>
  </joint>
  <link name="l3">
    <inertial>
      <origin xyz="-0.2 0.0 0.0" rpy="0 0 0.05"/>
      <mass value="4.25"/>
      <inertia ixx="0.005" ixy="0.0001" ixz="0" iyy="2.51" iyz="0" izz="2.51"/>
    </inertial>
  </link>
  <joint name="j4" type="revolute">
    <origin xyz="0.3 0 0" rpy="0 0 0"/>
    <parent link="l3"/>
    <child link="l4"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.0" upper="3.0" effort="20" velocity="3.0"/>
  </joint>
  <link name="l4">
    <inertial>
      <origin xyz="-0.02 0.0 0.0"/>
      <mass value="1.08"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.002"/>
    </inertial>
  </link>
  <joint name="j5" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="l4"/>
    <child link="l5"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.6" upper="1.6" effort="20" velocity="3.0"/>
  </joint>
  <link name="l5">
    <inertial>
      <origin xyz="0.01 0 0"/>
      <mass value="0.63"/>
      <inertia ixx="0.003" ixy="0" ixz="0" iyy="0.003" iyz="0" izz="0.0004"/>
    </inertial>
  </link>
  <joint name="j6" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="l5"/>
    <child link="l6"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.0" upper="3.0" effort="20" velocity="3.0"/>
  </joint>
  <link name="l6">
    <inertial>
      <origin xyz="0.2 0 0"/>
      <mass value="0.51"/>
      <inertia ixx="0.0003" ixy="0" ixz="0" iyy="0.0039" iyz="0" izz="0.0039"/>
    </inertial>
  </link>
  <joint name="tool_mount" type="fixed">
    <origin xyz="0.263 0 0" rpy="0 1.5707963267948966 0"/>
    <parent link="l6"/>
    <child link="tool0"/>
  </joint>
  <link name="tool0"/>
</robot>
