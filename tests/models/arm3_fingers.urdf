<?xml version="1.0"?>
<!-- A 3-joint arm written for the tests: revolute joints with effort limits (and a continuous one), a fixed
     hand with two finger slides, the second a mimic of the first, and a tool frame. No meshes. Made-up numbers. -->
<robot name="arm3_fingers">
  <link name="base"/>
  <link name="l1">
    <inertial><origin xyz="0 0 0.1"/><mass value="3"/><inertia ixx="0.02" iyy="0.02" izz="0.008" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="l2">
    <inertial><origin xyz="0.15 0 0" rpy="0 0 0.3"/><mass value="2"/><inertia ixx="0.002" iyy="0.015" izz="0.015" ixy="0.0005" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="l3">
    <inertial><origin xyz="0.1 0.01 0"/><mass value="1"/><inertia ixx="0.001" iyy="0.006" izz="0.006" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="hand">
    <inertial><origin xyz="0 0 0.02"/><mass value="0.4"/><inertia ixx="5e-4" iyy="3e-4" izz="5e-4" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="finger_left">
    <inertial><origin xyz="0 0.01 0.02"/><mass value="0.02"/><inertia ixx="2e-6" iyy="2e-6" izz="1e-6" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="finger_right">
    <inertial><origin xyz="0 -0.01 0.02"/><mass value="0.02"/><inertia ixx="2e-6" iyy="2e-6" izz="1e-6" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="tcp"/>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="l1"/><origin xyz="0 0 0.05"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="60" velocity="2"/>
  </joint>
  <joint name="j2" type="revolute">
    <parent link="l1"/><child link="l2"/><origin xyz="0 0 0.2" rpy="1.5707963 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" effort="40" velocity="2"/>
  </joint>
  <joint name="j3" type="continuous">
    <parent link="l2"/><child link="l3"/><origin xyz="0.3 0 0"/><axis xyz="0 0 1"/>
    <limit effort="15" velocity="3"/>
  </joint>
  <joint name="hand_fix" type="fixed">
    <parent link="l3"/><child link="hand"/><origin xyz="0.2 0 0" rpy="0 1.5707963 0"/>
  </joint>
  <joint name="finger_joint1" type="prismatic">
    <parent link="hand"/><child link="finger_left"/><origin xyz="0 0 0.03"/><axis xyz="0 1 0"/>
    <limit lower="0" upper="0.04" effort="20" velocity="0.2"/>
  </joint>
  <joint name="finger_joint2" type="prismatic">
    <parent link="hand"/><child link="finger_right"/><origin xyz="0 0 0.03"/><axis xyz="0 -1 0"/>
    <limit lower="0" upper="0.04" effort="20" velocity="0.2"/>
    <mimic joint="finger_joint1"/>
  </joint>
  <joint name="tcp_fix" type="fixed">
    <parent link="hand"/><child link="tcp"/><origin xyz="0 0 0.1"/>
  </joint>
</robot>
