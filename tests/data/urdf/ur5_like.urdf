<?xml version="1.0"?>
<!-- Hand-written for armcosim tests; see README.md. UR5 geometry (Universal Robots' DH
     table); its wrist axes do not meet in a point, so armcosim refuses it. -->
<robot name="ur5_like">
  <link name="base_link"/>
  <joint name="shoulder_pan_joint" type="revolute">
    <origin xyz="0 0 0.089159" rpy="0 0 0"/>
    <parent link="base_link"/><child link="shoulder_link"/>
    <axis xyz="0 0 1"/><limit lower="-6.28" upper="6.28" effort="150" velocity="3.15"/>
  </joint>
  <link name="shoulder_link"/>
  <joint name="shoulder_lift_joint" type="revolute">
    <origin xyz="0 0.13585 0" rpy="0 1.5707963267948966 0"/>
    <parent link="shoulder_link"/><child link="upper_arm_link"/>
    <axis xyz="0 1 0"/><limit lower="-6.28" upper="6.28" effort="150" velocity="3.15"/>
  </joint>
  <link name="upper_arm_link"/>
  <joint name="elbow_joint" type="revolute">
    <origin xyz="0 -0.1197 0.425" rpy="0 0 0"/>
    <parent link="upper_arm_link"/><child link="forearm_link"/>
    <axis xyz="0 1 0"/><limit lower="-3.14" upper="3.14" effort="150" velocity="3.15"/>
  </joint>
  <link name="forearm_link"/>
  <joint name="wrist_1_joint" type="revolute">
    <origin xyz="0 0 0.39225" rpy="0 1.5707963267948966 0"/>
    <parent link="forearm_link"/><child link="wrist_1_link"/>
    <axis xyz="0 1 0"/><limit lower="-6.28" upper="6.28" effort="28" velocity="3.2"/>
  </joint>
  <link name="wrist_1_link"/>
  <joint name="wrist_2_joint" type="revolute">
    <origin xyz="0 0.093 0" rpy="0 0 0"/>
    <parent link="wrist_1_link"/><child link="wrist_2_link"/>
    <axis xyz="0 0 1"/><limit lower="-6.28" upper="6.28" effort="28" velocity="3.2"/>
  </joint>
  <link name="wrist_2_link"/>
  <joint name="wrist_3_joint" type="revolute">
    <origin xyz="0 0 0.09465" rpy="0 0 0"/>
    <parent link="wrist_2_link"/><child link="wrist_3_link"/>
    <axis xyz="0 1 0"/><limit lower="-6.28" upper="6.28" effort="28" velocity="3.2"/>
  </joint>
  <link name="wrist_3_link"/>
  <joint name="ee_fixed_joint" type="fixed">
    <origin xyz="0 0.0823 0" rpy="0 0 1.5707963267948966"/>
    <parent link="wrist_3_link"/><child link="ee_link"/>
  </joint>
  <link name="ee_link"/>
</robot>
