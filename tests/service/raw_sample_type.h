// Test helper: a DDS type support that writes whatever bytes it is given as
// the serialised payload, registered under a real type name, so a test or
// the soak's hostile peer can send samples that a broken or hostile writer
// would (a bad boolean byte, an unknown encapsulation, a truncated sample).
// One RawSampleType per registration; samples are written, never read.
#pragma once

#include <cstring>
#include <fastdds/dds/topic/TopicDataType.hpp>
#include <functional>
#include <string>
#include <vector>

namespace pn4d::service::testing {

// A sample of a raw writer: the bytes sent as the serialised payload
// (encapsulation included), and the instance it is written under.
struct RawSample {
  std::vector<uint8_t> bytes;
  uint8_t instance = 0;
};

class RawSampleType : public eprosima::fastdds::dds::TopicDataType {
 public:
  RawSampleType(const std::string& name, bool keyed) {
    setName(name.c_str());
    m_typeSize = 1 << 16;
    m_isGetKeyDefined = keyed;
  }
  bool serialize(void* data, eprosima::fastrtps::rtps::SerializedPayload_t* payload) override {
    const auto* s = static_cast<RawSample*>(data);
    if (payload->max_size < s->bytes.size()) return false;
    std::memcpy(payload->data, s->bytes.data(), s->bytes.size());
    payload->length = static_cast<uint32_t>(s->bytes.size());
    payload->encapsulation = CDR_LE;
    return true;
  }
  bool deserialize(eprosima::fastrtps::rtps::SerializedPayload_t*, void*) override { return false; }
  std::function<uint32_t()> getSerializedSizeProvider(void* data) override {
    return [data] { return static_cast<uint32_t>(static_cast<RawSample*>(data)->bytes.size()); };
  }
  void* createData() override { return new RawSample(); }
  void deleteData(void* data) override { delete static_cast<RawSample*>(data); }
  bool getKey(void* data, eprosima::fastrtps::rtps::InstanceHandle_t* handle, bool) override {
    std::memset(handle->value, 0, 16);
    handle->value[0] = static_cast<RawSample*>(data)->instance;
    handle->value[15] = 1;
    return true;
  }
};

// Serialises a real sample the way its writer would; empty if it cannot.
template <typename Type, typename Sample>
std::vector<uint8_t> SerialiseSample(Sample sample) {
  Type type;
  eprosima::fastrtps::rtps::SerializedPayload_t payload(type.getSerializedSizeProvider(&sample)());
  if (!type.serialize(&sample, &payload)) return {};
  return std::vector<uint8_t>(payload.data, payload.data + payload.length);
}

}  // namespace pn4d::service::testing
