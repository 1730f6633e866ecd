// Synth4D: a procedural generator of 4D hand-object interaction episodes — a
// hand acting on objects on a table, seen by a depth camera (or a LiDAR-like
// sensor) — with per-frame action labels, per-point semantic labels and a
// per-episode task label.
//
// Generation is a pure function of (config, episode index): episode i is the
// same on every run and machine, whichever order or thread generates it, so a
// split is defined by its seed and index range alone. A Synth4D object is
// immutable after Create; Generate is const and safe to call from any number
// of threads at once.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "common/status.h"
#include "datasets/episode.h"
#include "datasets/synth4d_classes.h"

namespace pn4d::datasets {

enum class SensorMode {
  kDepthCamera,  // a pinhole depth camera, sampled to `points` points per frame
  kLidar,        // a spinning multi-beam LiDAR: 50k-130k points per frame, with LidarFields
};

struct Synth4DConfig {
  uint64_t seed = 0;
  int frames = 64;    // T, frames per episode
  double fps = 15.0;  // frame rate; action durations are drawn in seconds
  int points = 1024;  // N per frame; 0 in LiDAR mode keeps every return (variable N)
  SensorMode sensor = SensorMode::kDepthCamera;
  // Tasks to draw episodes from, by name (Synth4DTaskNames()); empty = all.
  std::vector<std::string> tasks;

  // Sensor imperfections (depth camera). Depth noise is Gaussian with this
  // standard deviation at 1 m, growing with the square of the range as in
  // structured-light and stereo sensors.
  float depth_noise_m = 0.002f;
  float dropout = 0.05f;    // fraction of valid pixels lost at random
  float outliers = 0.005f;  // fraction of points replaced by spurious returns
  // Depth camera image (rays available to sample from).
  int image_width = 160;
  int image_height = 120;
  // LiDAR geometry.
  int lidar_rings = 128;
  int lidar_azimuth_steps = 1024;

  // Checks ranges; the message names the field and the allowed range.
  Status Validate() const;
};

class Synth4D {
 public:
  static Status Create(const Synth4DConfig& config, std::unique_ptr<Synth4D>* out);

  const Synth4DConfig& config() const { return config_; }
  // The names behind the labels of every episode this generator makes.
  ClassNames classes() const;

  // Generates episode `index` (>= 0). Frames have exactly config().points
  // points (LiDAR with points == 0: every return).
  Status Generate(int64_t index, Episode* out) const;

 private:
  explicit Synth4D(const Synth4DConfig& config, std::vector<int> tasks)
      : config_(config), tasks_(std::move(tasks)) {}
  Synth4DConfig config_;
  std::vector<int> tasks_;  // Task values in use
};

}  // namespace pn4d::datasets
