// libFuzzer harness: a ROS 2 sensor_msgs/PointCloud2 sample as it arrives on
// the wire (CDR bytes), through the type support pn4d-serve registers
// (deserialisation with its size bound) and the decoder, validator and frame
// builder it then runs.
#include <cstdint>

#include "service/frame_from_wire.h"
#include "service/sample_bounds.h"
#include "tests/fuzz/fuzz_input.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace pn4d::service;
  static const FrameLimits limits = [] {
    FrameLimits l;
    l.max_points = 4096;
    return l;
  }();
  static BoundedPointCloud2Type type(PointCloud2SampleBound(limits));
  eprosima::fastrtps::rtps::SerializedPayload_t payload;
  pn4d::fuzz::ToPayload(data, size, &payload);
  sensor_msgs::msg::dds_::PointCloud2_ cloud;
  const bool decoded = type.deserialize(&payload, &cloud);
  const RefusedSample refused = TakeRefusedSample();
  if (!decoded) return 0;
  if (refused.oversized()) return 0;
  FramePtr frame;
  (void)FrameFromPointCloud2(cloud, cloud.header().frame_id(), limits, SampleArrival::Now(),
                             &frame);
  return 0;
}
