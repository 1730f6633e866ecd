# ROS 2 package (built by colcon in a ROS 2 workspace, not by pn4d's build).
cmake_minimum_required(VERSION 3.8)
project(pn4d_msgs)
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
rosidl_generate_interfaces(${PROJECT_NAME}
  msg/PointChannel.msg msg/PointFrame.msg msg/LatencyBreakdown.msg msg/FrameLabels.msg
  msg/LatencyStats.msg msg/StreamTelemetry.msg msg/Telemetry.msg msg/BatchFrame.msg
  msg/BatchRequest.msg msg/BatchFrameLabel.msg msg/BatchReply.msg)
ament_package()
