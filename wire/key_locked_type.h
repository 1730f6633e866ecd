// A generated keyed type support whose getKey may be called from several
// threads at once. Fast DDS 2.9 calls a type support's getKey from every
// thread that writes a keyed sample (the service's workers all publish
// labels) and, for a sample that came without a key hash, from each
// receive thread; fastddsgen 2.3's generated getKey serialises the key into
// a buffer and an MD5 state that are members of the type support, so two
// calls at once can give a sample another instance's handle. Found by TSan
// (scripts/sanitize.sh tsan): two pn4d-serve workers in
// FrameLabelsPubSubType::getKey. The lock is held for the key's
// serialisation and hash only; DataWriter::write takes the writer's own
// mutex right after.
#pragma once

#include <fastdds/rtps/common/InstanceHandle.h>

#include <mutex>

namespace pn4d::wire {

template <typename Generated>
class KeyLockedType : public Generated {
 public:
  bool getKey(void* data, eprosima::fastrtps::rtps::InstanceHandle_t* handle,
              bool force_md5) override {
    std::lock_guard<std::mutex> lock(key_mu_);
    return Generated::getKey(data, handle, force_md5);
  }

 private:
  std::mutex key_mu_;
};

}  // namespace pn4d::wire
