#include "service/pointcloud2_decoder.h"

#include <bit>
#include <cstring>
#include <string>

namespace pn4d::service {
namespace {

const char* TypeName(uint8_t t) {
  static const char* kNames[] = {"?",     "INT8",   "UINT8",   "INT16",  "UINT16",
                                 "INT32", "UINT32", "FLOAT32", "FLOAT64"};
  return t <= 8 ? kNames[t] : "unknown";
}

Status FindField(const sensor_msgs::msg::dds_::PointCloud2_& cloud, const char* name,
                 uint32_t* offset) {
  for (const auto& f : cloud.fields()) {
    if (f.name() != name) continue;
    if (f.datatype() != kFloat32) {
      return Status::Unsupported(std::string("PointCloud2 field '") + name + "' is " +
                                 TypeName(f.datatype()) + " (datatype " +
                                 std::to_string(f.datatype()) + "), expected FLOAT32 (7)");
    }
    if (f.count() < 1) {
      return Status::InvalidArgument(std::string("PointCloud2 field '") + name +
                                     "' has count 0, expected at least 1");
    }
    if (static_cast<uint64_t>(f.offset()) + 4 > cloud.point_step()) {
      return Status::InvalidArgument(std::string("PointCloud2 field '") + name + "' at offset " +
                                     std::to_string(f.offset()) + " does not fit in point_step " +
                                     std::to_string(cloud.point_step()));
    }
    *offset = f.offset();
    return Status::Ok();
  }
  std::string present;
  for (const auto& f : cloud.fields()) present += (present.empty() ? "" : ",") + f.name();
  return Status::InvalidArgument(std::string("PointCloud2 has no field '") + name +
                                 "' (fields: " + (present.empty() ? "none" : present) + ")");
}

float ReadFloat(const uint8_t* p, bool swap) {
  uint32_t bits;
  std::memcpy(&bits, p, 4);
  if (swap) bits = __builtin_bswap32(bits);
  float v;
  std::memcpy(&v, &bits, 4);
  return v;
}

}  // namespace

Status DecodePointCloud2(const sensor_msgs::msg::dds_::PointCloud2_& cloud, int max_points,
                         std::vector<float>* xyz) {
  xyz->clear();
  const uint64_t width = cloud.width();
  const uint64_t height = cloud.height();
  const uint64_t points = width * height;  // both < 2^32: no overflow in 64 bits
  if (points == 0) {
    return Status::InvalidArgument("PointCloud2 is empty (width " + std::to_string(width) +
                                   " x height " + std::to_string(height) + ")");
  }
  if (points > static_cast<uint64_t>(max_points)) {
    return Status::InvalidArgument("PointCloud2 has width " + std::to_string(width) + " x height " +
                                   std::to_string(height) + " = " + std::to_string(points) +
                                   " points, expected at most " + std::to_string(max_points) +
                                   " (pipeline.max_points)");
  }
  uint32_t off[3];
  PN4D_RETURN_IF_ERROR(FindField(cloud, "x", &off[0]));
  PN4D_RETURN_IF_ERROR(FindField(cloud, "y", &off[1]));
  PN4D_RETURN_IF_ERROR(FindField(cloud, "z", &off[2]));
  const uint64_t point_step = cloud.point_step();
  const uint64_t row_step = cloud.row_step();
  if (row_step < width * point_step) {
    return Status::InvalidArgument("PointCloud2 row_step " + std::to_string(row_step) +
                                   " < width " + std::to_string(width) + " x point_step " +
                                   std::to_string(point_step));
  }
  if (cloud.data().size() != row_step * height) {
    return Status::InvalidArgument("PointCloud2 data has " + std::to_string(cloud.data().size()) +
                                   " bytes, expected row_step " + std::to_string(row_step) +
                                   " x height " + std::to_string(height) + " = " +
                                   std::to_string(row_step * height));
  }
  const bool swap = cloud.is_bigendian() != (std::endian::native == std::endian::big);
  xyz->resize(points * 3);
  const uint8_t* data = cloud.data().data();
  float* out = xyz->data();
  for (uint64_t r = 0; r < height; ++r) {
    const uint8_t* row = data + r * row_step;
    for (uint64_t c = 0; c < width; ++c) {
      const uint8_t* p = row + c * point_step;
      *out++ = ReadFloat(p + off[0], swap);
      *out++ = ReadFloat(p + off[1], swap);
      *out++ = ReadFloat(p + off[2], swap);
    }
  }
  return Status::Ok();
}

}  // namespace pn4d::service
