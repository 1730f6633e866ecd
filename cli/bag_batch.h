// Relabelling a ROS 2 bag offline, without the service: every PointCloud2
// topic of a rosbag2 sqlite3 bag (datasets/rosbag2_sqlite.h) is one stream,
// read in timestamp order and run through the offline model in overlapping
// windows (engine/windowed_forward.h), so memory is bounded by the window
// whatever the bag's length. Labels can be written to a second bag as
// pn4d_msgs/msg/FrameLabels, one per frame, on "<points topic>/labels".
//
// Ground truth, when the bag has it, is the FrameLabels topic
// "<namespace>/ground_truth" beside a points topic "<namespace>/<name>"
// (what `pn4d synth --bag` writes), matched to frames by source_stamp_ns.
//
// RelabelBag is a plain function: the Model is shared and const, everything
// else is its own.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "common/status.h"
#include "engine/model.h"
#include "engine/stamped_forward.h"

namespace pn4d::cli {

struct BagBatchOptions {
  std::string bag;                  // input bag directory or .db3
  std::string out;                  // bag of labels to create ("" = none)
  std::vector<std::string> topics;  // PointCloud2 topics to label; empty = every one
  WindowOptions window;
  // Step the model at the rate it records (its frames' header stamps), the
  // frames between interpolated (engine/stamped_forward.h); false: every frame.
  bool rate_aware = true;
  int64_t from_ns = INT64_MIN;  // message timestamps, inclusive
  int64_t to_ns = INT64_MAX;
};

struct TopicBatchResult {
  std::string topic;
  int64_t frames = 0;
  int64_t windows = 0;
  double seconds = 0;       // reading, decoding, model and writing
  std::vector<int> labels;  // per frame, in order
  std::vector<int> truth;   // per frame, -1 where the bag has none
  int clip_label = -1;
  int clip_truth = -1;
};

// `progress` (may be empty) is called after each window with the frames
// labelled so far over all topics.
Status RelabelBag(const Model& model, const BagBatchOptions& options,
                  const std::function<void(int64_t frames)>& progress,
                  std::vector<TopicBatchResult>* results);

}  // namespace pn4d::cli
