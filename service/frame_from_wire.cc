#include "service/frame_from_wire.h"

#include <memory>
#include <utility>

#include "common/clock.h"
#include "service/pointcloud2_decoder.h"

namespace pn4d::service {

namespace {

// The fields every wire form sets alike. Called last, so that decode time
// covers building the whole frame.
void StampArrival(FrameSource source, const SampleArrival& arrival, Frame* frame) {
  frame->source = source;
  frame->received_wall_ns = arrival.wall_ns;
  frame->received_steady_ns = arrival.steady_ns;
  frame->decode_ns = static_cast<uint64_t>(SteadyNs() - arrival.steady_ns);
}

}  // namespace

SampleArrival SampleArrival::Now() {
  SampleArrival arrival;
  arrival.wall_ns = WallNs();
  arrival.steady_ns = SteadyNs();
  return arrival;
}

Status FrameFromPointFrame(msg::PointFrame* sample, const FrameLimits& limits,
                           const SampleArrival& arrival, FramePtr* frame) {
  PN4D_RETURN_IF_ERROR(ValidateStreamId(sample->stream_id(), limits));
  PN4D_RETURN_IF_ERROR(ValidatePoints(sample->xyz().data(), sample->xyz().size(), limits));
  FramePtr native = NewFrame();
  // Swapped, not moved: the sample keeps the recycled frame's (cleared)
  // buffers, which the next take deserialises into without allocating.
  native->stream_id.swap(sample->stream_id());
  native->seq = sample->seq();
  native->source_stamp_ns = sample->source_stamp_ns();
  native->episode_id = sample->episode_id();
  native->xyz.swap(sample->xyz());
  native->want_point_labels = sample->want_point_labels();
  native->want_feature = sample->want_feature();
  StampArrival(FrameSource::kNative, arrival, native.get());
  *frame = std::move(native);
  return Status::Ok();
}

int64_t PointCloud2StampNs(const sensor_msgs::msg::dds_::PointCloud2_& cloud) {
  return static_cast<int64_t>(cloud.header().stamp().sec()) * 1'000'000'000 +
         cloud.header().stamp().nanosec();
}

Status FrameFromPointCloud2(const sensor_msgs::msg::dds_::PointCloud2_& cloud,
                            const std::string& stream_id, const FrameLimits& limits,
                            const SampleArrival& arrival, FramePtr* frame) {
  PN4D_RETURN_IF_ERROR(ValidateStreamId(stream_id, limits));
  if (cloud.point_step() > static_cast<uint32_t>(limits.max_point_step)) {
    return Status::InvalidArgument("PointCloud2 point_step " + std::to_string(cloud.point_step()) +
                                   " bytes, expected at most " +
                                   std::to_string(limits.max_point_step) +
                                   " (pipeline.max_point_step)");
  }
  FramePtr decoded = NewFrame();
  PN4D_RETURN_IF_ERROR(DecodePointCloud2(cloud, limits.max_points, &decoded->xyz));
  PN4D_RETURN_IF_ERROR(ValidatePoints(decoded->xyz.data(), decoded->xyz.size(), limits));
  const int64_t stamp_ns = PointCloud2StampNs(cloud);
  decoded->stream_id = stream_id;
  decoded->seq = static_cast<uint64_t>(stamp_ns);
  decoded->seq_is_stamp = true;
  decoded->source_stamp_ns = stamp_ns;
  StampArrival(FrameSource::kPointCloud2, arrival, decoded.get());
  *frame = std::move(decoded);
  return Status::Ok();
}

}  // namespace pn4d::service
