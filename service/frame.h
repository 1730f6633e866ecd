// Frame: one decoded, validated input frame on its way through the service,
// whatever its wire form (native PointFrame or ROS 2 PointCloud2). Owned by
// exactly one place at a time: the DDS callback that made it, the stream's
// ring, the worker stepping it, then (shared, read-only) the stream's history.
//
// Frames are recycled (docs/design/admission.md, "No allocation per
// frame"): a frame that is let go returns to a process-wide pool with its
// point buffer, and the next one taken (NewFrame) reuses both, so that the
// steady-state frame path allocates nothing and takes no allocator lock.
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

// Gives a frame back to the pool instead of deleting it.
struct FrameRecycler {
  FrameRecycler() = default;
  // A frame made with std::make_unique<Frame>() is recycled alike.
  FrameRecycler(std::default_delete<Frame>) {}  // NOLINT: implicit by design
  void operator()(Frame* frame) const;
};

using FramePtr = std::unique_ptr<Frame, FrameRecycler>;
using SharedFrame = std::shared_ptr<const Frame>;

// A frame from the pool (every field at its default, the buffers' capacity
// kept) or, when the pool is empty, a new one. Any thread, lock-free.
FramePtr NewFrame();

// Shares `frame` read-only; its shared_ptr control block also comes from a
// pool, and the frame goes back to its pool when the last share goes.
SharedFrame ShareFrame(FramePtr frame);

// What the pool holds, and what it has saved (tests, telemetry).
struct FramePoolStats {
  size_t free_frames = 0;
  size_t free_bytes = 0;  // the point and id buffers the free frames keep
  uint64_t reused = 0;    // NewFrame calls served from the pool
  uint64_t made = 0;      // NewFrame calls that allocated a frame
};
FramePoolStats GetFramePoolStats();

}  // namespace pn4d::service
