// The sensors of Synth4D: a pinhole depth camera and a spinning multi-beam
// LiDAR, both simulated by ray casting the frame's geometry, so that hidden
// surfaces return no points; then depth noise, dropout and outliers. Internal
// to the generator. A sensor is immutable after construction; Render is
// const and may run on several threads at once with separate outputs.
#pragma once

#include <vector>

#include "datasets/episode.h"
#include "datasets/raycast.h"
#include "datasets/rng.h"
#include "datasets/synth4d.h"
#include "datasets/synth4d_scene.h"

namespace pn4d::datasets {

struct SensorFrame {
  PointCloud points;
  std::vector<int> labels;
  LidarFields lidar;  // LiDAR only
};

class DepthCamera {
 public:
  // Draws a pose looking at the workspace from the hand's side, a field of
  // view, and the episode's pixel order (which pixels fill the N points).
  DepthCamera(const Synth4DConfig& config, const Scene& scene, Rng& rng);
  void Render(const Geometry& geometry, Rng& rng, SensorFrame* out) const;

 private:
  Vec3 RayDirection(int pixel) const;
  const Synth4DConfig& config_;
  Vec3 position_;
  Mat3 rotation_;  // camera to world: columns right, down, forward
  float half_width_ = 0, half_height_ = 0;
  std::vector<int> pixel_order_;
  // The region kept, in world coordinates: the table and its surroundings.
  Vec3 crop_min_, crop_max_;
};

class Lidar {
 public:
  Lidar(const Synth4DConfig& config, const Scene& scene, Rng& rng);
  void Render(const Geometry& geometry, Rng& rng, SensorFrame* out) const;

 private:
  const Synth4DConfig& config_;
  Vec3 position_;
  float yaw_ = 0;
  std::vector<float> ring_elevation_;
};

}  // namespace pn4d::datasets
