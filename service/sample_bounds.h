// Bounds on the serialised samples pn4d-serve reads, derived from its
// config (pipeline.max_points, max_stream_id_length, max_point_step, the
// batch limits), and the DDS type supports that enforce them before a
// sample is deserialised (docs/design/hostile-input.md).
//
// Fast DDS hands a type support the received payload; these check its
// length first, so an oversized sample never costs its deserialised copy
// (for a PointCloud2 or a batch request, the point data again, and for a
// sequence of structs up to ~40 bytes per payload byte). An oversized
// sample is not thrown away silently: its head (the fields that say who
// sent it: stream id, seq, stamp; request and client ids) is read, with a
// bound on every string, into an otherwise empty sample, and the take loop
// learns its size from TakeRefusedSample(), so it can send a refusal and
// count it. A payload Fast CDR cannot decode (truncated, bad encapsulation,
// a bad boolean) is refused (deserialize returns false, and the sample is
// left empty) instead of letting Fast CDR's exception escape into Fast
// DDS's take; as Fast DDS may still hand such a sample over as valid data,
// TakeRefusedSample says so too.
//
// The type supports are registered under the generated types' names, so
// the wire contract (and ROS 2 compatibility) does not change. Their
// deserialize is safe from any thread; TakeRefusedSample reads the
// calling thread's last deserialisation, which is the take just made on it.
#pragma once

#include <mutex>

#include <cstdint>
#include <string>

#include "common/status.h"
#include "pn4d_batchPubSubTypes.h"
#include "pn4d_framesPubSubTypes.h"
#include "sensor_msgs_pointcloud2PubSubTypes.h"
#include "service/frame_validator.h"

namespace pn4d::service {

// The bounds a batch request is held to (batch.*, and the frame limits).
struct BatchLimits {
  FrameLimits frame;
  int max_frames = 1024;
  int64_t max_total_points = 4 * 1024 * 1024;
};

// Fixed parts of the bounds: the wire allows more, the service does not.
inline constexpr int kMaxPointChannels =
    4;  // PointFrame.channels (intensity, ring, time, one more)
inline constexpr int kMaxChannelNameBytes = 64;  // PointChannel.name
inline constexpr int kMaxPointFields = 32;       // PointCloud2.fields
inline constexpr int kMaxFieldNameBytes = 64;    // PointField.name
inline constexpr int kMaxFrameIdBytes =
    256;  // PointCloud2 frame_id; ids read off an oversized sample
inline constexpr int kMaxBatchIdBytes = 256;  // BatchRequest request_id, client_id

// The largest serialised sample (CDR, with its encapsulation) the service
// accepts per input type, in bytes; at most UINT32_MAX.
uint32_t PointFrameSampleBound(const FrameLimits& limits);
uint32_t PointCloud2SampleBound(const FrameLimits& limits);
uint32_t BatchRequestSampleBound(const BatchLimits& limits);

// What the last deserialisation on this thread refused: a sample over its
// bound (oversized(): bytes > bound, its head read), or one that did not
// decode (malformed). Reading it clears it.
struct RefusedSample {
  uint32_t bytes = 0;
  uint32_t bound = 0;
  bool malformed = false;
  bool oversized() const { return bytes > bound; }
};
RefusedSample TakeRefusedSample();

// The largest payload the frames and PointCloud2 readers receive at all:
// twice the bound, and at least kMinReceptionLimit. Those readers keep
// fixed-size payloads of this many bytes (wire::InputReaderQos), so Fast DDS
// drops a larger sample as it arrives, before allocating for it; a sample
// between the bound and this limit is received and refused with a label
// that names the sizes (docs/design/hostile-input.md, "Refused at
// reception").
uint32_t ReceptionLimit(uint32_t bound);
// Above glibc's largest mmap threshold (32 MiB on 64-bit, and what
// KeepFreedMemory sets): Fast DDS callocs each payload, and a chunk this
// large is mapped fresh, so it costs only the pages a sample writes. A
// smaller one comes from the heap, whose calloc clears (touches) it whole.
inline constexpr uint32_t kMinReceptionLimit = 33u << 20;
// The refusal, naming the sizes and the config fields the bound comes from.
Status OversizedStatus(const RefusedSample& oversized, const std::string& what,
                       const std::string& bound_from);

// Payloads refused as undecodable by any of these type supports, since the
// process started (for telemetry): each sample once, though Fast DDS may
// deserialise a keyed one twice (BoundedPointFrameType::getKey).
uint64_t MalformedSamples();

class BoundedPointFrameType : public msg::PointFramePubSubType {
 public:
  // The reader's fixed payload size (m_typeSize) is ReceptionLimit(bound).
  explicit BoundedPointFrameType(uint32_t bound_bytes);
  bool deserialize(eprosima::fastrtps::rtps::SerializedPayload_t* payload, void* data) override;
  // Thread-safe (wire/key_locked_type.h): the receive threads call it.
  bool getKey(void* data, eprosima::fastrtps::rtps::InstanceHandle_t* handle,
              bool force_md5) override;

 private:
  const uint32_t bound_;
  std::mutex key_mu_;
};

class BoundedPointCloud2Type : public sensor_msgs::msg::dds_::PointCloud2_PubSubType {
 public:
  // The reader's fixed payload size (m_typeSize) is ReceptionLimit(bound).
  explicit BoundedPointCloud2Type(uint32_t bound_bytes);
  bool deserialize(eprosima::fastrtps::rtps::SerializedPayload_t* payload, void* data) override;

 private:
  const uint32_t bound_;
};

class BoundedBatchRequestType : public msg::BatchRequestPubSubType {
 public:
  explicit BoundedBatchRequestType(uint32_t bound_bytes) : bound_(bound_bytes) {}
  bool deserialize(eprosima::fastrtps::rtps::SerializedPayload_t* payload, void* data) override;

 private:
  const uint32_t bound_;
};

}  // namespace pn4d::service
