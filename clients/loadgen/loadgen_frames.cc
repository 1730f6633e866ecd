#include "clients/loadgen/loadgen_frames.h"

#include <algorithm>
#include <cstring>

#include "datasets/synth4d.h"

namespace pn4d::clients {
namespace {

sensor_msgs::msg::dds_::PointCloud2_ ToCloud(const PointCloud& pts) {
  sensor_msgs::msg::dds_::PointCloud2_ c;
  c.height(1);
  c.width(static_cast<uint32_t>(pts.rows()));
  c.point_step(12);
  c.row_step(12 * c.width());
  c.is_bigendian(false);
  c.is_dense(false);
  const char* names[] = {"x", "y", "z"};
  for (int k = 0; k < 3; ++k) {
    sensor_msgs::msg::dds_::PointField_ f;
    f.name(names[k]);
    f.offset(static_cast<uint32_t>(4 * k));
    f.datatype(7);  // FLOAT32
    f.count(1);
    c.fields().push_back(f);
  }
  c.data().resize(static_cast<size_t>(pts.size()) * 4);
  std::memcpy(c.data().data(), pts.data(), c.data().size());
  return c;
}

}  // namespace

Status LoadFramePool::Create(const LoadFramePoolOptions& opt, std::unique_ptr<LoadFramePool>* out) {
  if (opt.frames < 1) {
    return Status::InvalidArgument("load frame pool: frames " + std::to_string(opt.frames) +
                                   ", expected >= 1");
  }
  datasets::Synth4DConfig sc;
  sc.seed = opt.seed;
  sc.frames = opt.frames;
  if (opt.source == LoadSource::kLidar) {
    sc.sensor = datasets::SensorMode::kLidar;
    sc.points = 0;  // every return: the service downsamples
  } else {
    sc.points = opt.points;
  }
  std::unique_ptr<datasets::Synth4D> synth;
  PN4D_RETURN_IF_ERROR(datasets::Synth4D::Create(sc, &synth));
  datasets::Episode ep;
  PN4D_RETURN_IF_ERROR(synth->Generate(0, &ep));

  auto pool = std::unique_ptr<LoadFramePool>(new LoadFramePool());
  pool->format_ = opt.format;
  double points = 0;
  for (const PointCloud& f : ep.frames) {
    points += static_cast<double>(f.rows());
    pool->max_points_ = std::max(pool->max_points_, static_cast<int>(f.rows()));
    if (opt.format == LoadFormat::kNative) {
      msg::PointFrame m;
      m.xyz().assign(f.data(), f.data() + f.size());
      pool->native_.push_back(std::move(m));
    } else {
      pool->clouds_.push_back(ToCloud(f));
    }
  }
  pool->mean_points_ = points / static_cast<double>(ep.frames.size());
  *out = std::move(pool);
  return Status::Ok();
}

}  // namespace pn4d::clients
