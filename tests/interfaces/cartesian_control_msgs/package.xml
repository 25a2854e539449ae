<?xml version="1.0"?>
<!-- Written for setik's tests (tests/interfaces/README.md); the interface definitions are the
     upstream package's, at the commit pinned there. -->
<package format="3">
  <name>cartesian_control_msgs</name>
  <version>0.0.0</version>
  <description>Cartesian trajectory execution interface (FollowCartesianTrajectory), as setik serves it.</description>
  <maintainer email="setik@example.invalid">setik</maintainer>
  <license>Apache-2.0</license>
  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <depend>action_msgs</depend>
  <depend>builtin_interfaces</depend>
  <depend>geometry_msgs</depend>
  <depend>std_msgs</depend>
  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>
  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
