<?xml version="1.0"?>
<!-- Hand-written for armcosim tests; see README.md. Geometry: ABB IRB 120 datasheet. -->
<robot name="irb120-like">
  <link name="world_base">
    <inertial>
      <origin xyz="0 0 0.05"/>
      <mass value="5.0"/>
      <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.03"/>
    </inertial>
  </link>
  <joint name="base_mount" type="fixed">
    <origin xyz="0.1 -0.05 0.02" rpy="0 0 0.3"/>
    <parent link="world_base"/>
    <child link="base_link"/>
  </joint>
  <link name="base_link"/>
  <joint name="joint_1" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="base_link"/>
    <child link="link_1"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.87979" upper="2.87979" effort="40" velocity="4.36332"/>
  </joint>
  <link name="link_1">
    <inertial>
      <origin xyz="0.0 0.0 0.17" rpy="0.1 0 0"/>
      <mass value="3.067"/>
      <inertia ixx="0.0142" ixy="0.0002" ixz="-0.0003" iyy="0.0144" iyz="0.0001" izz="0.0104"/>
    </inertial>
  </link>
  <joint name="joint_2" type="revolute">
    <origin xyz="0 0 0.29" rpy="0 0 0"/>
    <parent link="link_1"/>
    <child link="link_2"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.91986" upper="1.91986" effort="40" velocity="4.36332"/>
  </joint>
  <link name="link_2">
    <inertial>
      <origin xyz="0.0 -0.01 0.135" rpy="0 0.05 0"/>
      <mass value="3.909"/>
      <inertia ixx="0.0603" ixy="0.0" ixz="0.0012" iyy="0.0416" iyz="0.0003" izz="0.0259"/>
    </inertial>
  </link>
  <joint name="joint_3" type="revolute">
    <origin xyz="0 0 0.27" rpy="0 0 0"/>
    <parent link="link_2"/>
    <child link="link_3"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.91986" upper="1.22173" effort="20" velocity="4.36332"/>
  </joint>
  <link name="link_3">
    <inertial>
      <origin xyz="0.04 0.0 0.06" rpy="0 0 -0.2"/>
      <mass value="2.944"/>
      <inertia ixx="0.0084" ixy="-0.0004" ixz="0.0012" iyy="0.0126" iyz="0.0002" izz="0.0092"/>
    </inertial>
  </link>
  <joint name="joint_4" type="revolute">
    <origin xyz="0 0 0.07" rpy="0 0 0"/>
    <parent link="link_3"/>
    <child link="link_4"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.79253" upper="2.79253" effort="10" velocity="5.58505"/>
  </joint>
  <link name="link_4">
    <inertial>
      <origin xyz="0.2 0.0 0.0" rpy="0 0 0"/>
      <mass value="1.328"/>
      <inertia ixx="0.0027" ixy="0.0001" ixz="0" iyy="0.0049" iyz="0" izz="0.0047"/>
    </inertial>
  </link>
  <joint name="joint_5" type="revolute">
    <origin xyz="0.302 0 0" rpy="0 0 0"/>
    <parent link="link_4"/>
    <child link="link_5"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094395" upper="2.094395" effort="10" velocity="5.58505"/>
  </joint>
  <link name="link_5">
    <inertial>
      <origin xyz="0.01 0 0" rpy="0.3 0.2 0.1"/>
      <mass value="0.546"/>
      <inertia ixx="0.00055" ixy="0.00001" ixz="0.00002" iyy="0.00085" iyz="0.00001" izz="0.00081"/>
    </inertial>
  </link>
  <joint name="joint_6" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="link_5"/>
    <child link="link_6"/>
    <axis xyz="1 0 0"/>
    <limit lower="-6.98132" upper="6.98132" effort="5" velocity="7.33038"/>
  </joint>
  <link name="link_6">
    <inertial>
      <origin xyz="0.065 0 0"/>
      <mass value="0.137"/>
      <inertia ixx="0.00007" ixy="0" ixz="0" iyy="0.00006" iyz="0" izz="0.00006"/>
    </inertial>
  </link>
  <joint name="joint_6-flange" type="fixed">
    <origin xyz="0.072 0 0" rpy="0 0 0"/>
    <parent link="link_6"/>
    <child link="flange"/>
  </joint>
  <link name="flange"/>
  <joint name="flange-tool0" type="fixed">
    <origin xyz="0 0 0" rpy="0 1.5707963267948966 0"/>
    <parent link="flange"/>
    <child link="tool0"/>
  </joint>
  <link name="tool0">
    <inertial>
      <origin xyz="0 0 0.03"/>
      <mass value="0.2"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.0001" iyz="0" izz="0.00005"/>
    </inertial>
  </link>
</robot>
