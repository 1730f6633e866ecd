// libFuzzer harness: a native pn4d PointFrame sample as it arrives on the
// wire (CDR bytes), through what reads it in pn4d-serve: the fleet
// filter's key peek (on the raw payload), the type support with its size
// bound, and the frame validator.
#include <cstdint>
#include <string_view>

#include "service/frame_from_wire.h"
#include "service/sample_bounds.h"
#include "tests/fuzz/fuzz_input.h"
#include "wire/fleet_filter.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace pn4d::service;
  static const FrameLimits limits = [] {
    FrameLimits l;
    l.max_points = 4096;
    return l;
  }();
  static BoundedPointFrameType type(PointFrameSampleBound(limits));
  eprosima::fastrtps::rtps::SerializedPayload_t payload;
  pn4d::fuzz::ToPayload(data, size, &payload);
  std::string_view key;
  for (int i = 0; i < 3; ++i) (void)pn4d::wire::LeadingCdrStringAt(payload, i, &key);
  pn4d::msg::PointFrame sample;
  const bool decoded = type.deserialize(&payload, &sample);
  const RefusedSample refused = TakeRefusedSample();
  if (!decoded) return 0;
  if (refused.oversized()) {
    (void)ValidateStreamId(sample.stream_id(), limits);
    return 0;
  }
  FramePtr frame;
  (void)FrameFromPointFrame(&sample, limits, SampleArrival::Now(), &frame);
  return 0;
}
