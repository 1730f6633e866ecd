// Building a service Frame from each wire form of an input frame: the native
// pn4d PointFrame and ROS 2 sensor_msgs/PointCloud2. A sample is checked
// against the limits (frame_validator, and pointcloud2_decoder for a cloud)
// before a Frame is built from it, and a refused sample is left as it came,
// so its refusal label can echo it. Points are moved or decoded straight
// into the Frame: point data is never copied on the way in.
//
// Free functions without state, safe from any thread on distinct samples.
#pragma once

#include <cstdint>
#include <string>

#include "common/status.h"
#include "pn4d_frames.h"
#include "sensor_msgs_pointcloud2.h"
#include "service/frame.h"
#include "service/frame_validator.h"

namespace pn4d::service {

// When a sample was taken off its reader. Read just before the take, so a
// frame's decode time includes deserialising its sample.
struct SampleArrival {
  int64_t wall_ns = 0;    // CLOCK_REALTIME
  int64_t steady_ns = 0;  // steady clock, for decode, queue-wait and idle times
  static SampleArrival Now();
};

// A native frame. On success the stream id and points are moved out of
// `sample` into `*frame` and the other fields copied; on refusal `sample` is
// unchanged and `*frame` is not set.
Status FrameFromPointFrame(msg::PointFrame* sample, const FrameLimits& limits,
                           const SampleArrival& arrival, FramePtr* frame);

// A cloud's header stamp in ns since the Unix epoch. A ROS 2 header has no
// seq, so the stamp is both the frame's seq and its source stamp.
int64_t PointCloud2StampNs(const sensor_msgs::msg::dds_::PointCloud2_& cloud);

// A cloud of stream `stream_id` (its header's frame id or its topic's stream,
// as configured), its points decoded into `*frame`. On refusal `*frame` is
// not set.
Status FrameFromPointCloud2(const sensor_msgs::msg::dds_::PointCloud2_& cloud,
                            const std::string& stream_id, const FrameLimits& limits,
                            const SampleArrival& arrival, FramePtr* frame);

}  // namespace pn4d::service
