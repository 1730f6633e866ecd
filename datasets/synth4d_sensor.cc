#include "datasets/synth4d_sensor.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "datasets/synth4d_classes.h"

namespace pn4d::datasets {
namespace {

constexpr float kPi = 3.14159265358979f;
constexpr float kDegree = kPi / 180.0f;
constexpr float kCameraMinRange = 0.15f;
constexpr float kCameraMaxRange = 2.5f;
constexpr float kLidarMinRange = 0.3f;
constexpr float kLidarMaxRange = 30.0f;
constexpr float kLidarSweepSeconds = 0.1f;  // 10 Hz spin

void AppendPoint(SensorFrame* out, int index, const Vec3& p, int label) {
  out->points.row(index) = p.transpose();
  out->labels[static_cast<size_t>(index)] = label;
}

// Repeats the first `have` points cyclically to fill `want` rows, the way
// PointNet-style loaders pad short clouds.
void PadFrame(int have, int want, SensorFrame* out) {
  for (int i = have; i < want; ++i) {
    const int src = have == 0 ? 0 : i % have;
    out->points.row(i) = have == 0 ? Eigen::RowVector3f::Zero() : out->points.row(src).eval();
    out->labels[static_cast<size_t>(i)] = have == 0 ? kBackground : out->labels[src];
    if (!out->lidar.intensity.empty()) {
      out->lidar.intensity[i] = have == 0 ? 0 : out->lidar.intensity[src];
      out->lidar.ring[i] = have == 0 ? 0 : out->lidar.ring[src];
      out->lidar.time[i] = have == 0 ? 0 : out->lidar.time[src];
    }
  }
}

}  // namespace

DepthCamera::DepthCamera(const Synth4DConfig& config, const Scene& scene, Rng& rng)
    : config_(config) {
  (void)scene;
  const Vec3 target(rng.Uniform(-0.05f, 0.05f), rng.Uniform(-0.02f, 0.05f), 0.05f);
  const float azimuth = rng.Uniform(-100.0f, 100.0f) * kDegree;
  const float elevation = rng.Uniform(40.0f, 70.0f) * kDegree;
  const float distance = rng.Uniform(0.45f, 0.7f);
  const Vec3 back(std::sin(azimuth), -std::cos(azimuth), 0);
  position_ =
      target + distance * (std::cos(elevation) * back + std::sin(elevation) * Vec3::UnitZ());
  const Vec3 forward = (target - position_).normalized();
  Vec3 right = forward.cross(Vec3::UnitZ()).normalized();
  Vec3 down = forward.cross(right);
  const float roll = rng.Uniform(-3.0f, 3.0f) * kDegree;
  const Mat3 roll_m = Eigen::AngleAxisf(roll, forward).toRotationMatrix();
  right = roll_m * right;
  down = roll_m * down;
  rotation_.col(0) = right;
  rotation_.col(1) = down;
  rotation_.col(2) = forward;
  const float hfov = rng.Uniform(48.0f, 60.0f) * kDegree;
  half_width_ = std::tan(hfov / 2);
  half_height_ = half_width_ * static_cast<float>(config.image_height) /
                 static_cast<float>(config.image_width);

  const int pixels = config.image_width * config.image_height;
  pixel_order_.resize(static_cast<size_t>(pixels));
  std::iota(pixel_order_.begin(), pixel_order_.end(), 0);
  for (int i = pixels - 1; i > 0; --i) {
    std::swap(pixel_order_[i], pixel_order_[rng.Below(static_cast<uint64_t>(i) + 1)]);
  }
  // Around the workspace, as a perception stack crops to its region of
  // interest: the floor and far walls would only dilute the N points.
  crop_min_ = Vec3(-0.6f, -0.6f, -0.25f);
  crop_max_ = Vec3(0.6f, 0.8f, 0.8f);
}

Vec3 DepthCamera::RayDirection(int pixel) const {
  const int u = pixel % config_.image_width, v = pixel / config_.image_width;
  const float x =
      ((static_cast<float>(u) + 0.5f) / static_cast<float>(config_.image_width) * 2 - 1) *
      half_width_;
  const float y =
      ((static_cast<float>(v) + 0.5f) / static_cast<float>(config_.image_height) * 2 - 1) *
      half_height_;
  return (rotation_ * Vec3(x, y, 1)).normalized();
}

void DepthCamera::Render(const Geometry& geometry, Rng& rng, SensorFrame* out) const {
  const int want = config_.points;
  out->points.resize(want, 3);
  out->labels.assign(static_cast<size_t>(want), 0);
  out->lidar = {};
  int have = 0;
  for (const int pixel : pixel_order_) {
    if (have == want) break;
    if (config_.dropout > 0 && rng.Bernoulli(config_.dropout)) continue;
    const Vec3 dir = RayDirection(pixel);
    const Hit hit = geometry.Cast(position_, dir, kCameraMinRange, kCameraMaxRange);
    if (!hit.valid()) continue;
    float range = hit.t;
    // Structured-light / stereo depth error grows with the square of range.
    if (config_.depth_noise_m > 0) range += config_.depth_noise_m * range * range * rng.Normal();
    Vec3 p = position_ + range * dir;
    if ((p.array() < crop_min_.array()).any() || (p.array() > crop_max_.array()).any()) continue;
    int label = hit.label;
    if (config_.outliers > 0 && rng.Bernoulli(config_.outliers)) {
      // A flying pixel: a spurious return somewhere in front of the surface.
      p = position_ + rng.Uniform(kCameraMinRange, hit.t) * dir;
      label = kBackground;
    }
    AppendPoint(out, have++, p, label);
  }
  PadFrame(have, want, out);
}

Lidar::Lidar(const Synth4DConfig& config, const Scene& scene, Rng& rng) : config_(config) {
  position_ =
      Vec3(rng.Uniform(-0.8f, 0.8f), std::max(scene.room_front_y + 0.3f, -rng.Uniform(1.2f, 1.8f)),
           scene.floor_z + rng.Uniform(0.9f, 1.3f));
  yaw_ = rng.Uniform(-kPi, kPi);
  ring_elevation_.resize(static_cast<size_t>(config.lidar_rings));
  for (int r = 0; r < config.lidar_rings; ++r) {
    const float f = config.lidar_rings == 1
                        ? 0.5f
                        : static_cast<float>(r) / static_cast<float>(config.lidar_rings - 1);
    ring_elevation_[static_cast<size_t>(r)] = (-25.0f + 40.0f * f) * kDegree;
  }
}

void Lidar::Render(const Geometry& geometry, Rng& rng, SensorFrame* out) const {
  const int steps = config_.lidar_azimuth_steps, rings = config_.lidar_rings;
  const int max_points = steps * rings;
  SensorFrame all;
  all.points.resize(max_points, 3);
  all.labels.assign(static_cast<size_t>(max_points), 0);
  all.lidar.intensity.resize(static_cast<size_t>(max_points));
  all.lidar.ring.resize(static_cast<size_t>(max_points));
  all.lidar.time.resize(static_cast<size_t>(max_points));
  const float noise = std::max(0.005f, 5 * config_.depth_noise_m);
  int have = 0;
  for (int j = 0; j < steps; ++j) {
    const float az = yaw_ + 2 * kPi * static_cast<float>(j) / static_cast<float>(steps);
    const float ca = std::cos(az), sa = std::sin(az);
    for (int r = 0; r < rings; ++r) {
      if (config_.dropout > 0 && rng.Bernoulli(config_.dropout)) continue;
      const float el = ring_elevation_[static_cast<size_t>(r)];
      const Vec3 dir(std::cos(el) * ca, std::cos(el) * sa, std::sin(el));
      const Hit hit = geometry.Cast(position_, dir, kLidarMinRange, kLidarMaxRange);
      if (!hit.valid()) continue;
      float range = hit.t + (config_.depth_noise_m > 0 ? noise * rng.Normal() : 0.0f);
      int label = hit.label;
      if (config_.outliers > 0 && rng.Bernoulli(config_.outliers)) {
        range = rng.Uniform(kLidarMinRange, hit.t);
        label = kBackground;
      }
      AppendPoint(&all, have, position_ + range * dir, label);
      const float incidence = std::abs(hit.normal.dot(dir));
      all.lidar.intensity[have] = std::clamp(
          hit.reflectivity * (0.3f + 0.7f * incidence) + 0.02f * rng.Normal(), 0.0f, 1.0f);
      all.lidar.ring[have] = static_cast<uint16_t>(r);
      all.lidar.time[have] = kLidarSweepSeconds * static_cast<float>(j) / static_cast<float>(steps);
      ++have;
    }
  }
  const int want = config_.points > 0 ? config_.points : have;
  if (want >= have) {
    all.points.conservativeResize(std::max(want, have), 3);
    all.labels.resize(static_cast<size_t>(std::max(want, have)));
    for (auto* v : {&all.lidar.intensity, &all.lidar.time}) v->resize(static_cast<size_t>(want));
    all.lidar.ring.resize(static_cast<size_t>(want));
    PadFrame(have, want, &all);
    *out = std::move(all);
    return;
  }
  // Subsample without replacement, keeping the sweep order.
  std::vector<int> keep(static_cast<size_t>(have));
  std::iota(keep.begin(), keep.end(), 0);
  for (int i = 0; i < want; ++i) {
    std::swap(keep[i], keep[i + rng.Below(static_cast<uint64_t>(have - i))]);
  }
  keep.resize(static_cast<size_t>(want));
  std::sort(keep.begin(), keep.end());
  out->points.resize(want, 3);
  out->labels.resize(static_cast<size_t>(want));
  out->lidar.intensity.resize(static_cast<size_t>(want));
  out->lidar.ring.resize(static_cast<size_t>(want));
  out->lidar.time.resize(static_cast<size_t>(want));
  for (int i = 0; i < want; ++i) {
    const int k = keep[static_cast<size_t>(i)];
    out->points.row(i) = all.points.row(k);
    out->labels[i] = all.labels[k];
    out->lidar.intensity[i] = all.lidar.intensity[k];
    out->lidar.ring[i] = all.lidar.ring[k];
    out->lidar.time[i] = all.lidar.time[k];
  }
}

}  // namespace pn4d::datasets
