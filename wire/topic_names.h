// The names of pn4d's DDS topics and registered types, in one place: native
// names ("pn4d/labels", "pn4d::msg::FrameLabels") or, with ROS 2 naming, the
// names a ROS 2 node uses ("rt/pn4d/labels", "pn4d_msgs::msg::dds_::FrameLabels_").
// docs/topics.md documents the same table. Pure functions, thread-safe.
#pragma once

#include <string>

#include "pn4d/proto/wire_config.pb.h"

namespace pn4d::wire {

inline constexpr char kPointCloud2TypeName[] = "sensor_msgs::msg::dds_::PointCloud2_";
inline constexpr char kRosTopicPrefix[] = "rt/";

struct EndpointNames {
  std::string topic;
  std::string type;
  // Whether the type is registered with its IDL key (stream_id). Under ROS 2
  // naming it is not: rosidl types have no keys, and Cyclone (rmw_cyclonedds)
  // will not match a keyed writer with an unkeyed reader.
  bool keyed = false;
};

struct ServiceNames {
  EndpointNames frames;
  EndpointNames labels;
  EndpointNames telemetry;
  EndpointNames batch_request;
  EndpointNames batch_reply;
  EndpointNames replicas;      // fleet membership (docs/design/fleet.md)
  EndpointNames stream_state;  // fleet state hand-over
};

// Fills unset topic names with their defaults and applies ROS 2 naming.
ServiceNames ResolveNames(const proto::ServeTopics& topics);

// "lidar/points" or "/lidar/points" -> "rt/lidar/points"; a name already
// carrying the prefix is kept.
std::string RosTopicName(const std::string& ros_name);

// The ROS topic name a stream id is taken from: "rt/lidar/points" -> "lidar/points".
std::string StreamIdFromRosTopic(const std::string& dds_topic);

}  // namespace pn4d::wire
