// The CDR that ROS 2 bags hold here (datasets/ros_cdr.h, written by hand)
// against Fast DDS's own serialiser of the same types (fastddsgen from
// idl/*.idl, what every DDS peer puts on the wire): byte for byte, both ways.
#include <gtest/gtest.h>

#include <random>

#include "datasets/ros_cdr.h"
#include "pn4d_labelsPubSubTypes.h"
#include "sensor_msgs_pointcloud2PubSubTypes.h"

namespace pn4d {
namespace {

template <typename PubSub, typename T>
std::vector<uint8_t> FastCdr(T msg) {
  PubSub type;
  eprosima::fastrtps::rtps::SerializedPayload_t payload(type.getSerializedSizeProvider(&msg)());
  EXPECT_TRUE(type.serialize(&msg, &payload));
  return std::vector<uint8_t>(payload.data, payload.data + payload.length);
}

template <typename PubSub, typename T>
T FromFastCdr(const std::vector<uint8_t>& bytes) {
  PubSub type;
  eprosima::fastrtps::rtps::SerializedPayload_t payload(static_cast<uint32_t>(bytes.size()));
  std::memcpy(payload.data, bytes.data(), bytes.size());
  payload.length = static_cast<uint32_t>(bytes.size());
  T msg;
  EXPECT_TRUE(type.deserialize(&payload, &msg));
  return msg;
}

TEST(RosCdrInterop, PointCloud2EqualsFastCdrByteForByte) {
  std::mt19937 rng(3);
  for (int trial = 0; trial < 20; ++trial) {
    datasets::RosPointCloud2 c;
    c.stamp_sec = static_cast<int32_t>(rng() % 100000);
    c.stamp_nanosec = rng() % 1'000'000'000;
    c.frame_id = std::string(rng() % 9, 'f');  // every string padding
    c.height = 1 + rng() % 3;
    c.width = rng() % 5;
    c.point_step = 13 + rng() % 7;
    c.row_step = c.width * c.point_step + rng() % 3;
    const char* names[] = {"x", "y", "z", "intensity", "ring"};
    for (uint32_t k = 0; k < 1 + rng() % 5; ++k) {
      c.fields.push_back({names[k], 4 * k, static_cast<uint8_t>(1 + rng() % 8), 1});
    }
    c.is_bigendian = rng() % 2;
    c.data.resize(size_t{c.row_step} * c.height);
    for (auto& b : c.data) b = static_cast<uint8_t>(rng());
    c.is_dense = rng() % 2;

    sensor_msgs::msg::dds_::PointCloud2_ d;
    d.header().stamp().sec(c.stamp_sec);
    d.header().stamp().nanosec(c.stamp_nanosec);
    d.header().frame_id(c.frame_id);
    d.height(c.height);
    d.width(c.width);
    for (const auto& f : c.fields) {
      sensor_msgs::msg::dds_::PointField_ pf;
      pf.name(f.name);
      pf.offset(f.offset);
      pf.datatype(f.datatype);
      pf.count(f.count);
      d.fields().push_back(pf);
    }
    d.is_bigendian(c.is_bigendian);
    d.point_step(c.point_step);
    d.row_step(c.row_step);
    d.data(c.data);
    d.is_dense(c.is_dense);

    const std::vector<uint8_t> ours = datasets::SerializePointCloud2(c);
    EXPECT_EQ(ours, (FastCdr<sensor_msgs::msg::dds_::PointCloud2_PubSubType>(d))) << trial;
    const auto back = FromFastCdr<sensor_msgs::msg::dds_::PointCloud2_PubSubType,
                                  sensor_msgs::msg::dds_::PointCloud2_>(ours);
    EXPECT_EQ(back, d) << trial;
  }
}

TEST(RosCdrInterop, FrameLabelsEqualFastCdrByteForByte) {
  std::mt19937 rng(5);
  for (int trial = 0; trial < 20; ++trial) {
    msg::FrameLabels d;
    d.stream_id(std::string(1 + rng() % 11, 's'));
    d.seq(rng());
    d.source_stamp_ns(-static_cast<int64_t>(rng()));
    d.episode_id(rng() % 100);
    d.status(static_cast<msg::LabelStatus>(rng() % 10));
    d.status_detail(std::string(rng() % 6, 'd'));
    d.dropped_queue_full(rng() % 3);
    d.dropped_duplicate(rng() % 3);
    d.dropped_shutdown(rng() % 3);
    d.seq_gap(rng() % 4);
    d.frame_index(rng());
    d.action_label(static_cast<int32_t>(rng() % 13) - 1);
    d.action_name(std::string(rng() % 7, 'a'));
    d.confidence(0.25f * (rng() % 4));
    d.action_probs(std::vector<float>(rng() % 5, 0.5f));
    d.clip_label(static_cast<int32_t>(rng() % 4) - 1);
    d.clip_confidence(0.125f);
    d.point_labels(std::vector<int32_t>(rng() % 6, 3));
    d.labelled_xyz(std::vector<float>(3 * (rng() % 3), 1.5f));
    d.feature(std::vector<float>(rng() % 4, -2.f));
    d.points_in(rng() % 1000);
    d.points_invalid(rng() % 10);
    d.latency().received_ns(static_cast<int64_t>(rng()));
    d.latency().decode_ns(rng());
    d.latency().queue_wait_ns(rng());
    d.latency().extract_ns(rng());
    d.latency().temporal_ns(rng());
    d.latency().step_ns(rng());
    d.latency().publish_ns(rng());
    d.served_by(std::string(rng() % 5, 'r'));
    d.stepped(rng() % 2 == 0);

    const std::vector<uint8_t> theirs = FastCdr<msg::FrameLabelsPubSubType>(d);
    datasets::RosFrameLabels ours;
    ASSERT_TRUE(datasets::DeserializeFrameLabels(theirs.data(), theirs.size(), &ours).ok());
    EXPECT_EQ(ours.stream_id, d.stream_id());
    EXPECT_EQ(ours.seq, d.seq());
    EXPECT_EQ(ours.status, static_cast<uint32_t>(d.status()));
    EXPECT_EQ(ours.action_probs, d.action_probs());
    EXPECT_EQ(ours.latency.publish_ns, d.latency().publish_ns());
    EXPECT_EQ(ours.served_by, d.served_by());
    EXPECT_EQ(ours.stepped, d.stepped());
    EXPECT_EQ(datasets::SerializeFrameLabels(ours), theirs) << trial;
  }
}

}  // namespace
}  // namespace pn4d
