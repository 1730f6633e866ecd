// ROS 2 messages as rosbag2 stores them: plain CDR (XCDR1), little endian,
// after the 4-byte encapsulation header {0x00, 0x01, 0x00, 0x00}, every
// primitive aligned to its own size counted from the end of that header.
// Two message types: sensor_msgs/msg/PointCloud2 and pn4d_msgs/msg/FrameLabels
// (idl/ros/pn4d_msgs, field for field the DDS type of idl/pn4d_labels.idl).
//
// Decoding checks every length against the bytes left before reading, so a
// hostile or truncated blob is a Corrupt status, never an overread. Both
// endiannesses are decoded (header 0x00 0x00 is big endian CDR); only little
// endian is written. Pure functions: thread-safe.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "common/status.h"
#include "common/tensor.h"

namespace pn4d::datasets {

inline constexpr char kPointCloud2Type[] = "sensor_msgs/msg/PointCloud2";
inline constexpr char kFrameLabelsType[] = "pn4d_msgs/msg/FrameLabels";

struct RosPointField {
  std::string name;
  uint32_t offset = 0;
  uint8_t datatype = 0;  // INT8=1 UINT8=2 INT16=3 UINT16=4 INT32=5 UINT32=6 FLOAT32=7 FLOAT64=8
  uint32_t count = 1;
};

// sensor_msgs/msg/PointCloud2.
struct RosPointCloud2 {
  int32_t stamp_sec = 0;
  uint32_t stamp_nanosec = 0;
  std::string frame_id;
  uint32_t height = 0;
  uint32_t width = 0;
  std::vector<RosPointField> fields;
  bool is_bigendian = false;
  uint32_t point_step = 0;
  uint32_t row_step = 0;
  std::vector<uint8_t> data;
  bool is_dense = false;

  int64_t stamp_ns() const { return int64_t{stamp_sec} * 1'000'000'000 + stamp_nanosec; }
};

// pn4d_msgs/msg/LatencyBreakdown.
struct RosLatency {
  int64_t received_ns = 0;
  uint64_t decode_ns = 0, queue_wait_ns = 0, extract_ns = 0, temporal_ns = 0, step_ns = 0,
           publish_ns = 0;
};

// pn4d_msgs/msg/FrameLabels, in its field order.
struct RosFrameLabels {
  std::string stream_id;
  uint64_t seq = 0;
  int64_t source_stamp_ns = 0;
  uint64_t episode_id = 0;
  uint32_t status = 0;
  std::string status_detail;
  uint32_t dropped_queue_full = 0, dropped_duplicate = 0, dropped_shutdown = 0;
  uint64_t seq_gap = 0;
  uint64_t frame_index = 0;
  int32_t action_label = -1;
  std::string action_name;
  float confidence = 0;
  std::vector<float> action_probs;
  int32_t clip_label = -1;
  float clip_confidence = 0;
  std::vector<int32_t> point_labels;
  std::vector<float> labelled_xyz;
  std::vector<float> feature;
  uint32_t points_in = 0, points_invalid = 0;
  RosLatency latency;
  std::string served_by;
  bool stepped = false;  // FrameLabels.stepped
};

std::vector<uint8_t> SerializePointCloud2(const RosPointCloud2& msg);
Status DeserializePointCloud2(const uint8_t* data, size_t size, RosPointCloud2* msg);

std::vector<uint8_t> SerializeFrameLabels(const RosFrameLabels& msg);
Status DeserializeFrameLabels(const uint8_t* data, size_t size, RosFrameLabels* msg);

// A dense, one-row cloud of packed FLOAT32 x y z (point_step 12), as a
// driver publishes it.
RosPointCloud2 PointCloud2FromXyz(const PointCloud& points, const std::string& frame_id,
                                  int64_t stamp_ns);

// The x y z of every point of `msg`: fields x, y, z must be FLOAT32 within
// point_step; any offsets, padding, extra fields, row padding and either
// endianness are accepted. NaN points are kept (the engine drops them).
Status XyzFromPointCloud2(const RosPointCloud2& msg, PointCloud* points);

}  // namespace pn4d::datasets
