// Helpers shared by the libFuzzer harnesses: a fuzz input as a DDS
// serialized payload, and as a file on disk for the readers that only open
// paths (HDF5, recordings). Used from one thread.
#pragma once

#include <fastdds/rtps/common/SerializedPayload.h>
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

namespace pn4d::fuzz {

// The bytes as a received sample's payload (CDR encapsulation first), as
// Fast DDS hands it to a type's deserialize.
inline void ToPayload(const uint8_t* data, size_t size,
                      eprosima::fastrtps::rtps::SerializedPayload_t* payload) {
  payload->reserve(static_cast<uint32_t>(size == 0 ? 1 : size));
  if (size > 0) std::memcpy(payload->data, data, size);
  payload->length = static_cast<uint32_t>(size);
  payload->pos = 0;
}

// One file per process, in tmpfs when there is one, rewritten per input.
class ScratchFile {
 public:
  explicit ScratchFile(const char* stem) {
    const char* dir = std::getenv("PN4D_FUZZ_TMP");
    path_ = std::string(dir != nullptr ? dir : "/dev/shm") + "/pn4d-fuzz-" + stem + "-" +
            std::to_string(getpid());
  }
  ~ScratchFile() { std::remove(path_.c_str()); }
  const std::string& Write(const uint8_t* data, size_t size) {
    std::FILE* f = std::fopen(path_.c_str(), "wb");
    if (f == nullptr) std::abort();
    if (size > 0 && std::fwrite(data, 1, size, f) != size) std::abort();
    std::fclose(f);
    return path_;
  }

 private:
  std::string path_;
};

}  // namespace pn4d::fuzz
