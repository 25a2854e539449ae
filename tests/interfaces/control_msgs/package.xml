<?xml version="1.0"?>
<!-- Written for setik's tests (tests/interfaces/README.md); the interface definitions are the
     upstream package's, at the commit pinned there. -->
<package format="3">
  <name>control_msgs</name>
  <version>0.0.0</version>
  <description>control_msgs/JointJog only: the joint jog servo command.</description>
  <maintainer email="setik@example.invalid">setik</maintainer>
  <license>Apache-2.0</license>
  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <depend>std_msgs</depend>
  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>
  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
