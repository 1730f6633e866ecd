#include "service/sample_bounds.h"

#include <fastcdr/Cdr.h>
#include <fastcdr/FastBuffer.h>
#include <fastcdr/exceptions/Exception.h>

#include <algorithm>
#include <atomic>
#include <limits>
#include <new>

namespace pn4d::service {
namespace {

using eprosima::fastcdr::Cdr;
using eprosima::fastrtps::rtps::SerializedPayload_t;

thread_local RefusedSample last_refused;
// The sample the last refused deserialisation on this thread wrote into,
// for BoundedPointFrameType::getKey to tell Fast DDS's key pass.
thread_local const void* last_malformed_into = nullptr;
std::atomic<uint64_t> malformed_samples{0};

// CDR sizes, each with the worst-case alignment padding before it.
constexpr uint64_t kEncapsulation = 4;
constexpr uint64_t String(uint64_t max_chars) { return 3 + 4 + max_chars + 1; }
constexpr uint64_t Sequence(uint64_t elements, uint64_t element_bytes) {
  return 3 + 4 + elements * element_bytes;
}
constexpr uint64_t kU64 = 7 + 8;
constexpr uint64_t kU32 = 3 + 4;
// Slack for the booleans and what a sender's alignment adds at the end.
constexpr uint64_t kSlack = 64;

uint32_t Clamp(uint64_t bytes) {
  return static_cast<uint32_t>(std::min<uint64_t>(bytes, std::numeric_limits<uint32_t>::max()));
}

// A string field of at most `max_chars`, or nothing (left empty) when its
// length says it is longer: the head of an oversized sample is read without
// allocating more than the bound.
void ReadBoundedString(Cdr& cdr, size_t max_chars, std::string* out) {
  Cdr::state before = cdr.getState();
  uint32_t length = 0;
  cdr >> length;
  cdr.setState(before);
  if (length > max_chars + 1) return;
  cdr >> *out;
}

// Reads the head of an oversized sample with `read`; an undecodable head
// leaves what was read so far.
template <typename ReadHead>
void ReadHeadOf(SerializedPayload_t* payload, ReadHead read) {
  try {
    eprosima::fastcdr::FastBuffer buffer(reinterpret_cast<char*>(payload->data), payload->length);
    Cdr cdr(buffer, Cdr::DEFAULT_ENDIAN, Cdr::DDS_CDR);
    cdr.read_encapsulation();
    read(cdr);
  } catch (const eprosima::fastcdr::exception::Exception&) {
  }
}

// The generated deserialize catches only NotEnoughMemoryException; Fast
// CDR also throws BadParamException (a bad encapsulation, a bad boolean),
// and that would unwind through Fast DDS's take.
template <typename Sample, typename Deserialize>
bool Guarded(Sample* sample, Deserialize deserialize) {
  try {
    if (deserialize()) return true;
  } catch (const eprosima::fastcdr::exception::Exception&) {
  } catch (const std::bad_alloc&) {
  }
  *sample = Sample();
  last_refused.malformed = true;
  last_malformed_into = sample;
  malformed_samples.fetch_add(1, std::memory_order_relaxed);
  return false;
}

// Every deserialisation starts from a clean refusal, so that what the take
// loop reads describes the sample the take returned: Fast DDS drops a
// sample whose deserialisation failed and goes on to the next one in the
// same take, which must not inherit the refusal.
void BeginDeserialisation() {
  last_refused = RefusedSample();
  last_malformed_into = nullptr;
}

bool Oversized(SerializedPayload_t* payload, uint32_t bound) {
  if (payload->length <= bound) return false;
  last_refused.bytes = payload->length;
  last_refused.bound = bound;
  return true;
}

}  // namespace

uint32_t PointFrameSampleBound(const FrameLimits& l) {
  const uint64_t points = static_cast<uint64_t>(std::max(l.max_points, 0));
  const uint64_t channel = String(kMaxChannelNameBytes) + Sequence(points, 4);
  return Clamp(kEncapsulation + String(static_cast<uint64_t>(l.max_stream_id_length)) + 3 * kU64 +
               Sequence(points, 12) + Sequence(kMaxPointChannels, channel) + kSlack);
}

uint32_t PointCloud2SampleBound(const FrameLimits& l) {
  const uint64_t points = static_cast<uint64_t>(std::max(l.max_points, 0));
  const uint64_t field = String(kMaxFieldNameBytes) + kU32 + 1 + kU32;
  // data: row_step x height, row_step >= width x point_step; rows may be
  // padded, but never to more than max_point_step per point in all.
  return Clamp(kEncapsulation + 2 * kU32 + String(kMaxFrameIdBytes) + 2 * kU32 +
               Sequence(kMaxPointFields, field) + 2 * kU32 +
               Sequence(points, static_cast<uint64_t>(std::max(l.max_point_step, 0))) + kSlack);
}

uint32_t BatchRequestSampleBound(const BatchLimits& l) {
  const uint64_t frames = static_cast<uint64_t>(std::max(l.max_frames, 0));
  const uint64_t points = static_cast<uint64_t>(std::max<int64_t>(l.max_total_points, 0));
  return Clamp(kEncapsulation + 2 * String(kMaxBatchIdBytes) + Sequence(frames, kU64 + kU32) +
               12 * points + String(static_cast<uint64_t>(l.frame.max_stream_id_length)) +
               2 * kU64 + /*want_point_labels, source, range, stamps, chunk_frames*/ kU32 +
               2 * kU32 + 2 * kU64 + kU32 + kSlack);
}

uint32_t ReceptionLimit(uint32_t bound) {
  const uint64_t limit = std::max<uint64_t>(2 * static_cast<uint64_t>(bound), kMinReceptionLimit);
  // Fast DDS adds 3 bytes of alignment to the payload size.
  return Clamp(std::min<uint64_t>(limit, std::numeric_limits<uint32_t>::max() - 3u));
}

BoundedPointFrameType::BoundedPointFrameType(uint32_t bound_bytes) : bound_(bound_bytes) {
  m_typeSize = ReceptionLimit(bound_);
}

BoundedPointCloud2Type::BoundedPointCloud2Type(uint32_t bound_bytes) : bound_(bound_bytes) {
  m_typeSize = ReceptionLimit(bound_);
}

RefusedSample TakeRefusedSample() {
  RefusedSample out = last_refused;
  last_refused = RefusedSample();
  return out;
}

Status OversizedStatus(const RefusedSample& o, const std::string& what,
                       const std::string& bound_from) {
  return Status::InvalidArgument(what + " sample of " + std::to_string(o.bytes) +
                                 " bytes refused before decoding, expected at most " +
                                 std::to_string(o.bound) + " bytes (from " + bound_from + ")");
}

uint64_t MalformedSamples() { return malformed_samples.load(std::memory_order_relaxed); }

bool BoundedPointFrameType::deserialize(SerializedPayload_t* payload, void* data) {
  BeginDeserialisation();
  auto* sample = static_cast<msg::PointFrame*>(data);
  if (Oversized(payload, bound_)) {
    *sample = msg::PointFrame();
    ReadHeadOf(payload, [&](Cdr& cdr) {
      ReadBoundedString(cdr, kMaxFrameIdBytes, &sample->stream_id());
      cdr >> sample->seq() >> sample->source_stamp_ns() >> sample->episode_id();
    });
    return true;
  }
  return Guarded(sample, [&] { return msg::PointFramePubSubType::deserialize(payload, data); });
}

// A PointFrame that came without a key hash is deserialised twice by Fast
// DDS 2.9: once in the receive thread into a scratch sample, only to compute
// its key with getKey on it, then again at the take. A refusal counts once:
// the key pass's is taken back here.
bool BoundedPointFrameType::getKey(void* data, eprosima::fastrtps::rtps::InstanceHandle_t* handle,
                                   bool force_md5) {
  if (data != nullptr && data == last_malformed_into) {
    malformed_samples.fetch_sub(1, std::memory_order_relaxed);
    last_malformed_into = nullptr;
  }
  std::lock_guard<std::mutex> lock(key_mu_);
  return msg::PointFramePubSubType::getKey(data, handle, force_md5);
}

bool BoundedPointCloud2Type::deserialize(SerializedPayload_t* payload, void* data) {
  BeginDeserialisation();
  auto* cloud = static_cast<sensor_msgs::msg::dds_::PointCloud2_*>(data);
  if (Oversized(payload, bound_)) {
    *cloud = sensor_msgs::msg::dds_::PointCloud2_();
    ReadHeadOf(payload, [&](Cdr& cdr) {
      cdr >> cloud->header().stamp().sec() >> cloud->header().stamp().nanosec();
      ReadBoundedString(cdr, kMaxFrameIdBytes, &cloud->header().frame_id());
    });
    return true;
  }
  return Guarded(cloud, [&] {
    return sensor_msgs::msg::dds_::PointCloud2_PubSubType::deserialize(payload, data);
  });
}

bool BoundedBatchRequestType::deserialize(SerializedPayload_t* payload, void* data) {
  BeginDeserialisation();
  auto* request = static_cast<msg::BatchRequest*>(data);
  if (Oversized(payload, bound_)) {
    *request = msg::BatchRequest();
    ReadHeadOf(payload, [&](Cdr& cdr) {
      ReadBoundedString(cdr, kMaxBatchIdBytes, &request->request_id());
      ReadBoundedString(cdr, kMaxBatchIdBytes, &request->client_id());
    });
    return true;
  }
  return Guarded(request, [&] { return msg::BatchRequestPubSubType::deserialize(payload, data); });
}

}  // namespace pn4d::service
