#include "wire/topic_names.h"

namespace pn4d::wire {
namespace {

EndpointNames Resolve(const std::string& configured, const char* default_topic,
                      const char* native_type, const char* ros_type, bool ros) {
  EndpointNames n;
  const std::string topic = configured.empty() ? default_topic : configured;
  n.topic = ros ? RosTopicName(topic) : topic;
  n.type = ros ? ros_type : native_type;
  return n;
}

EndpointNames Keyed(EndpointNames n, bool ros) {
  n.keyed = !ros;
  return n;
}

}  // namespace

std::string RosTopicName(const std::string& ros_name) {
  if (ros_name.rfind(kRosTopicPrefix, 0) == 0) return ros_name;
  size_t start = 0;
  while (start < ros_name.size() && ros_name[start] == '/') ++start;
  return kRosTopicPrefix + ros_name.substr(start);
}

std::string StreamIdFromRosTopic(const std::string& dds_topic) {
  if (dds_topic.rfind(kRosTopicPrefix, 0) == 0) return dds_topic.substr(3);
  return dds_topic;
}

ServiceNames ResolveNames(const proto::ServeTopics& t) {
  const bool ros = t.ros_naming();
  ServiceNames n;
  n.frames = Keyed(Resolve(t.frames(), "pn4d/frames", "pn4d::msg::PointFrame",
                           "pn4d_msgs::msg::dds_::PointFrame_", ros),
                   ros);
  n.labels = Keyed(Resolve(t.labels(), "pn4d/labels", "pn4d::msg::FrameLabels",
                           "pn4d_msgs::msg::dds_::FrameLabels_", ros),
                   ros);
  n.telemetry = Resolve(t.telemetry(), "pn4d/telemetry", "pn4d::msg::Telemetry",
                        "pn4d_msgs::msg::dds_::Telemetry_", ros);
  n.batch_request = Resolve(t.batch_request(), "pn4d/batch/request", "pn4d::msg::BatchRequest",
                            "pn4d_msgs::msg::dds_::BatchRequest_", ros);
  n.batch_reply = Resolve(t.batch_reply(), "pn4d/batch/reply", "pn4d::msg::BatchReply",
                          "pn4d_msgs::msg::dds_::BatchReply_", ros);
  // Keyed by replica id even under ROS naming: no ROS node reads it, and
  // membership is per instance.
  n.replicas = Resolve(t.replicas(), "pn4d/replicas", "pn4d::msg::ReplicaAnnounce",
                       "pn4d_msgs::msg::dds_::ReplicaAnnounce_", ros);
  n.replicas.keyed = true;
  n.stream_state = Resolve(t.stream_state(), "pn4d/fleet/state", "pn4d::msg::StreamState",
                           "pn4d_msgs::msg::dds_::StreamState_", ros);
  n.stream_state.keyed = true;
  return n;
}

}  // namespace pn4d::wire
