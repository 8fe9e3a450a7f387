<?xml version="1.0"?>
<!-- Hand-written for armcosim tests; see README.md. Geometry: PUMA 560 (Corke and
     Armstrong-Helouvry 1994), written in link frames that are not DH frames. -->
<robot name="puma_like">
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.3"/>
      <mass value="20"/>
      <inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="0.5"/>
    </inertial>
  </link>
  <joint name="waist" type="revolute">
    <origin xyz="0 0 0.6604" rpy="0 0 0"/>
    <parent link="base_link"/>
    <child link="column"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.7925" upper="2.7925" effort="97.6" velocity="5.0"/>
  </joint>
  <link name="column">
    <inertial>
      <origin xyz="0 0 -0.05"/>
      <mass value="1.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.35"/>
    </inertial>
  </link>
  <!-- The shoulder frame is turned so that its z is the world's -y: axis 0 0 -1 then
       turns the upper arm about +y of the world. -->
  <joint name="shoulder" type="revolute">
    <origin xyz="0 0.2435 0" rpy="1.5707963267948966 0 0"/>
    <parent link="column"/>
    <child link="upper_arm"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-0.7854" upper="3.9270" effort="186.4" velocity="2.9"/>
  </joint>
  <link name="upper_arm">
    <inertial>
      <origin xyz="0.068 0.006 -0.016" rpy="0 0 0.02"/>
      <mass value="17.4"/>
      <inertia ixx="0.13" ixy="0.001" ixz="0.002" iyy="0.524" iyz="-0.003" izz="0.539"/>
    </inertial>
  </link>
  <joint name="elbow" type="revolute">
    <origin xyz="0.4318 0 -0.0934" rpy="-1.5707963267948966 0 0"/>
    <parent link="upper_arm"/>
    <child link="forearm"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.9270" upper="0.7854" effort="89.4" velocity="3.0"/>
  </joint>
  <link name="forearm">
    <inertial>
      <origin xyz="0.0 -0.0141 0.19" rpy="0 0.1 0"/>
      <mass value="4.8"/>
      <inertia ixx="0.066" ixy="0" ixz="0.001" iyy="0.086" iyz="0" izz="0.0125"/>
    </inertial>
  </link>
  <joint name="wrist_roll" type="revolute">
    <origin xyz="0.0203 0 0.4318" rpy="0 0 0"/>
    <parent link="forearm"/>
    <child link="wrist_1"/>
    <axis xyz="0 0 1"/>
    <limit lower="-4.6426" upper="4.6426" effort="24.2" velocity="5.0"/>
  </joint>
  <link name="wrist_1">
    <inertial>
      <origin xyz="0 0 -0.019"/>
      <mass value="0.82"/>
      <inertia ixx="0.0018" ixy="0" ixz="0" iyy="0.0013" iyz="0" izz="0.0018"/>
    </inertial>
  </link>
  <joint name="wrist_pitch" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="wrist_1"/>
    <child link="wrist_2"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.7453" upper="1.7453" effort="20.1" velocity="5.0"/>
  </joint>
  <link name="wrist_2">
    <inertial>
      <origin xyz="0 0 0.01"/>
      <mass value="0.34"/>
      <inertia ixx="0.0003" ixy="0" ixz="0" iyy="0.0004" iyz="0" izz="0.0003"/>
    </inertial>
  </link>
  <joint name="wrist_twist" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0.4"/>
    <parent link="wrist_2"/>
    <child link="hand"/>
    <axis xyz="0 0 1"/>
    <limit lower="-4.6426" upper="4.6426" effort="21.3" velocity="5.0"/>
  </joint>
  <link name="hand">
    <inertial>
      <origin xyz="0 0 0.032"/>
      <mass value="0.09"/>
      <inertia ixx="0.00015" ixy="0" ixz="0" iyy="0.00015" iyz="0" izz="0.00004"/>
    </inertial>
  </link>
  <joint name="hand_flange" type="fixed">
    <origin xyz="0 0 0.05625" rpy="0 0 0"/>
    <parent link="hand"/>
    <child link="flange"/>
  </joint>
  <link name="flange"/>
</robot>
