<?xml version="1.0"?>
<!-- ROS 2 message package matching pn4d's DDS types field for field, so a
     ROS 2 node can subscribe to pn4d-serve (run with ros_naming) directly. -->
<package format="3">
  <name>pn4d_msgs</name>
  <version>0.1.0</version>
  <description>Messages of the pn4d perception service (labels, telemetry, batch).</description>
  <maintainer email="pn4d@example.invalid">pn4d</maintainer>
  <license>Apache-2.0</license>
  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>
  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
