// libFuzzer harness: a batch request as it arrives on the wire (CDR bytes),
// through the type support pn4d-serve registers (deserialisation with its
// size bound) and the request checks the batch endpoint runs before any
// model work.
#include <cstdint>

#include "service/batch_validator.h"
#include "service/sample_bounds.h"
#include "tests/fuzz/fuzz_input.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace pn4d::service;
  static const BatchLimits limits = [] {
    BatchLimits l;
    l.frame.max_points = 4096;
    l.max_frames = 64;
    l.max_total_points = 65536;
    return l;
  }();
  static BoundedBatchRequestType type(BatchRequestSampleBound(limits));
  eprosima::fastrtps::rtps::SerializedPayload_t payload;
  pn4d::fuzz::ToPayload(data, size, &payload);
  pn4d::msg::BatchRequest request;
  const bool decoded = type.deserialize(&payload, &request);
  const RefusedSample refused = TakeRefusedSample();
  if (!decoded) return 0;
  if (refused.oversized()) return 0;
  (void)ValidateBatchRequest(request, limits);
  return 0;
}
