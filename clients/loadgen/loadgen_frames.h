// LoadFramePool: the frames the load generator cycles through, generated
// once before the run so that generation never sits on the send path —
// Synth4D depth-camera frames at P points, or Synth4D LiDAR scans (every
// return, 50k-130k points) for the service's downsampling path — prebuilt
// as native PointFrame or ROS 2 PointCloud2 messages.
//
// Thread-safety: immutable after Create; the caller copies a message out
// (or owns the one thread that stamps it) before publishing.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "common/status.h"
#include "pn4d_frames.h"
#include "sensor_msgs_pointcloud2.h"

namespace pn4d::clients {

enum class LoadSource { kSynth4D, kLidar };
enum class LoadFormat { kNative, kPointCloud2 };

struct LoadFramePoolOptions {
  LoadSource source = LoadSource::kSynth4D;
  LoadFormat format = LoadFormat::kNative;
  int points = 1024;  // Synth4D depth camera; LiDAR keeps every return
  int frames = 32;    // distinct frames, cycled by the streams
  uint64_t seed = 1;
};

class LoadFramePool {
 public:
  static Status Create(const LoadFramePoolOptions& opt, std::unique_ptr<LoadFramePool>* out);

  int size() const { return static_cast<int>(native_.size() + clouds_.size()); }
  LoadFormat format() const { return format_; }
  const msg::PointFrame& native(int i) const { return native_[static_cast<size_t>(i)]; }
  const sensor_msgs::msg::dds_::PointCloud2_& cloud(int i) const {
    return clouds_[static_cast<size_t>(i)];
  }
  double mean_points() const { return mean_points_; }
  int max_points() const { return max_points_; }
  // Serialised payload of one frame (xyz or PointCloud2 data), for the
  // report and for sizing the transport baseline.
  size_t mean_payload_bytes() const { return static_cast<size_t>(mean_points_ * 12); }

 private:
  LoadFormat format_ = LoadFormat::kNative;
  std::vector<msg::PointFrame> native_;
  std::vector<sensor_msgs::msg::dds_::PointCloud2_> clouds_;
  double mean_points_ = 0;
  int max_points_ = 0;
};

}  // namespace pn4d::clients
