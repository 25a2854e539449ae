<?xml version="1.0"?>
<!--
  Kinova Jaco² 7-DOF spherical wrist (j2s7s300), kinematics only.
  Written for setik from ../shared/reference/JACO2.md (Kinova's kinova-ros numbers): joint origins,
  axes, position limits and the datasheet velocity limits (36°/s joints 1-4, 48°/s joints 5-7).
  No meshes, inertias or fingers: the solver needs only the serial chain root -> end_effector.
  Joint angle = the raw Kinova actuator angle in radians (no offsets), as the kinova driver reports.
  tests/kinematics.rs holds this file against Kinova's own description at 1000+ configurations.
-->
<robot name="j2s7s300">
  <link name="root"/>
  <link name="j2s7s300_link_base"/>
  <link name="j2s7s300_link_1"/>
  <link name="j2s7s300_link_2"/>
  <link name="j2s7s300_link_3"/>
  <link name="j2s7s300_link_4"/>
  <link name="j2s7s300_link_5"/>
  <link name="j2s7s300_link_6"/>
  <link name="j2s7s300_link_7"/>
  <link name="j2s7s300_end_effector"/>

  <joint name="j2s7s300_joint_base" type="fixed">
    <parent link="root"/>
    <child link="j2s7s300_link_base"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <joint name="j2s7s300_joint_1" type="continuous">
    <parent link="j2s7s300_link_base"/>
    <child link="j2s7s300_link_1"/>
    <origin xyz="0 0 0.15675" rpy="0 3.141592653589793 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="40" velocity="0.6283185307179586"/>
  </joint>
  <joint name="j2s7s300_joint_2" type="revolute">
    <parent link="j2s7s300_link_1"/>
    <child link="j2s7s300_link_2"/>
    <origin xyz="0 0.0016 -0.11875" rpy="-1.5707963267948966 0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit effort="80" lower="0.8203047484373349" upper="5.462880558742252" velocity="0.6283185307179586"/>
  </joint>
  <joint name="j2s7s300_joint_3" type="continuous">
    <parent link="j2s7s300_link_2"/>
    <child link="j2s7s300_link_3"/>
    <origin xyz="0 -0.205 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="40" velocity="0.6283185307179586"/>
  </joint>
  <joint name="j2s7s300_joint_4" type="revolute">
    <parent link="j2s7s300_link_3"/>
    <child link="j2s7s300_link_4"/>
    <origin xyz="0 0 -0.205" rpy="1.5707963267948966 0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit effort="40" lower="0.5235987755982988" upper="5.759586531581287" velocity="0.6283185307179586"/>
  </joint>
  <joint name="j2s7s300_joint_5" type="continuous">
    <parent link="j2s7s300_link_4"/>
    <child link="j2s7s300_link_5"/>
    <origin xyz="0 0.2073 -0.0114" rpy="-1.5707963267948966 0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit effort="20" velocity="0.8377580409572781"/>
  </joint>
  <joint name="j2s7s300_joint_6" type="revolute">
    <parent link="j2s7s300_link_5"/>
    <child link="j2s7s300_link_6"/>
    <origin xyz="0 0 -0.10375" rpy="1.5707963267948966 0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit effort="20" lower="1.1344640137963142" upper="5.148721293383272" velocity="0.8377580409572781"/>
  </joint>
  <joint name="j2s7s300_joint_7" type="continuous">
    <parent link="j2s7s300_link_6"/>
    <child link="j2s7s300_link_7"/>
    <origin xyz="0 0.10375 0" rpy="-1.5707963267948966 0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit effort="20" velocity="0.8377580409572781"/>
  </joint>
  <joint name="j2s7s300_joint_end_effector" type="fixed">
    <parent link="j2s7s300_link_7"/>
    <child link="j2s7s300_end_effector"/>
    <origin xyz="0 0 -0.16" rpy="3.141592653589793 0 1.5707963267948966"/>
  </joint>
</robot>
