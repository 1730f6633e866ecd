// Building ROS 2 PointCloud2 messages from points, as a robot driver
// publishes them: packed little-endian x y z FLOAT32, one row, dense.
// Pure functions, thread-safe.
#pragma once

#include <cstdint>
#include <string>

#include "common/tensor.h"
#include "sensor_msgs_pointcloud2.h"

namespace pn4d::clients {

// `pts` (N x 3) stamped `stamp_ns`, header.frame_id `frame_id`.
sensor_msgs::msg::dds_::PointCloud2_ ToCloud(const PointCloud& pts, const std::string& frame_id,
                                             int64_t stamp_ns);

}  // namespace pn4d::clients
