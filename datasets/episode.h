// Episode: one recorded or generated 4D sequence — T point cloud frames with
// their labels — as every dataset reader, writer and generator in pn4d hands
// it over. An Episode is a plain value with no hidden state; it is not
// synchronised, so share it between threads only read-only.
//
// Units are metres. Synth4D episodes are in the world frame of their scene
// (z up, the table centre near the origin); HOI4D episodes are in whatever
// frame the file holds.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "common/status.h"
#include "common/tensor.h"

namespace pn4d::datasets {

// The extra per-point fields of a LiDAR-like frame, one entry per point.
struct LidarFields {
  std::vector<float> intensity;  // return strength in [0, 1]
  std::vector<uint16_t> ring;    // laser index, 0 = lowest beam
  std::vector<float> time;       // seconds since the start of the sweep
};

// The class names behind the integer labels of a dataset. An empty list means
// the source did not name its classes (a bare HOI4D file).
struct ClassNames {
  std::vector<std::string> action;  // per-frame labels (action segmentation)
  std::vector<std::string> clip;    // per-episode labels (action recognition / task)
  std::vector<std::string> point;   // per-point labels (semantic segmentation)
};

struct Episode {
  int64_t id = 0;                  // stable across runs: the episode index for Synth4D
  std::vector<PointCloud> frames;  // T frames, each N x 3
  PointCloud centers;              // T x 3, HOI4D's `center`: the centroid of each frame
  std::vector<int> action_labels;  // T per-frame labels
  std::vector<std::vector<int>> point_labels;  // T x N, or empty when the source has none
  int clip_label = -1;                         // the task label, -1 when the source has none
  std::vector<LidarFields> lidar;              // T, or empty unless the frames came from a LiDAR

  int num_frames() const { return static_cast<int>(frames.size()); }
  bool has_point_labels() const { return !point_labels.empty(); }

  // Checks that every per-frame array has T entries, each per-point array
  // matches its frame's point count, and labels lie in [0, count) of the
  // given names (a list that is empty is not checked). The message names the
  // field and the frame index.
  Status Validate(const ClassNames& classes) const;
};

// The centroid of each frame, as HOI4D stores it in `center`.
PointCloud FrameCenters(const std::vector<PointCloud>& frames);

}  // namespace pn4d::datasets
