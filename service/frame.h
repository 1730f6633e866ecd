// Frame: one decoded, validated input frame on its way through the service,
// whatever its wire form (native PointFrame or ROS 2 PointCloud2). Owned by
// exactly one place at a time: the DDS callback that made it, the stream's
// ring, the worker stepping it, then (shared, read-only) the stream's history.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace pn4d::service {

enum class FrameSource { kNative, kPointCloud2 };

struct Frame {
  std::string stream_id;
  uint64_t seq = 0;
  int64_t source_stamp_ns = 0;
  uint64_t episode_id = 0;
  std::vector<float> xyz;  // 3 * points, NaN/Inf allowed (the engine drops them)
  bool want_point_labels = false;
  bool want_feature = false;
  FrameSource source = FrameSource::kNative;
  // PointCloud2 has no sequence number; its seq is the header stamp, so seq
  // jumps are not gaps.
  bool seq_is_stamp = false;
  int64_t received_wall_ns = 0;    // CLOCK_REALTIME when decoding began
  int64_t received_steady_ns = 0;  // steady clock, for queue-wait and idle times
  uint64_t decode_ns = 0;

  int points() const { return static_cast<int>(xyz.size() / 3); }
  // Heap bytes this frame holds, the unit of the history budget.
  size_t Bytes() const {
    return sizeof(Frame) + xyz.capacity() * sizeof(float) + stream_id.capacity();
  }
};

using FramePtr = std::unique_ptr<Frame>;
using SharedFrame = std::shared_ptr<const Frame>;

}  // namespace pn4d::service
