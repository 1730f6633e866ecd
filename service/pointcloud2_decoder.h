// Decoding ROS 2 sensor_msgs/PointCloud2 into the service's xyz frames: x, y
// and z float32 fields at any offset, any point_step, padding and extra
// fields ignored, either byte order, organised clouds (height > 1) with NaN
// for missing returns (kept: the engine drops and counts them). Every size
// is checked before a byte is read, so a malformed message is refused with a
// message naming the field, never read out of bounds. Pure; thread-safe.
#pragma once

#include <cstdint>
#include <vector>

#include "common/status.h"
#include "sensor_msgs_pointcloud2.h"

namespace pn4d::service {

// sensor_msgs/PointField datatype codes.
enum PointFieldType : uint8_t {
  kInt8 = 1,
  kUint8 = 2,
  kInt16 = 3,
  kUint16 = 4,
  kInt32 = 5,
  kUint32 = 6,
  kFloat32 = 7,
  kFloat64 = 8
};

// Appends width * height points (x y z interleaved) to `xyz`, which is
// cleared first. Refuses more than `max_points` points.
Status DecodePointCloud2(const sensor_msgs::msg::dds_::PointCloud2_& cloud, int max_points,
                         std::vector<float>* xyz);

}  // namespace pn4d::service
