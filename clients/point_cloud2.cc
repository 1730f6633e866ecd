#include "clients/point_cloud2.h"

#include <cstring>

namespace pn4d::clients {

sensor_msgs::msg::dds_::PointCloud2_ ToCloud(const PointCloud& pts, const std::string& frame_id,
                                             int64_t stamp_ns) {
  sensor_msgs::msg::dds_::PointCloud2_ c;
  c.header().frame_id(frame_id);
  c.header().stamp().sec(static_cast<int32_t>(stamp_ns / 1'000'000'000));
  c.header().stamp().nanosec(static_cast<uint32_t>(stamp_ns % 1'000'000'000));
  c.height(1);
  c.width(static_cast<uint32_t>(pts.rows()));
  c.point_step(12);
  c.row_step(12 * c.width());
  c.is_bigendian(false);
  c.is_dense(true);
  const char* names[] = {"x", "y", "z"};
  for (int k = 0; k < 3; ++k) {
    sensor_msgs::msg::dds_::PointField_ f;
    f.name(names[k]);
    f.offset(4 * k);
    f.datatype(7);
    f.count(1);
    c.fields().push_back(f);
  }
  c.data().resize(static_cast<size_t>(pts.size()) * 4);
  std::memcpy(c.data().data(), pts.data(), c.data().size());
  return c;
}

}  // namespace pn4d::clients
