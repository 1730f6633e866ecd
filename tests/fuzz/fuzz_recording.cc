// libFuzzer harness: a recording's bytes through the recording reader
// (header, then every record: length, checksum, payload, per-point fields).
// A mutated payload almost never keeps its CRC-32, so the harness first
// rewrites each complete record's checksum (unless the input's last byte
// is odd): the parser behind the checksum is fuzzed too, and the checksum
// refusal still is.
#include <cstdint>
#include <memory>
#include <vector>

#include "datasets/crc32.h"
#include "datasets/recording.h"
#include "tests/fuzz/fuzz_input.h"

namespace {

uint32_t GetU32(const uint8_t* p) {
  return static_cast<uint32_t>(p[0]) | static_cast<uint32_t>(p[1]) << 8 |
         static_cast<uint32_t>(p[2]) << 16 | static_cast<uint32_t>(p[3]) << 24;
}

void FixChecksums(std::vector<uint8_t>* bytes) {
  size_t pos = 16;  // the file header
  while (pos + 8 <= bytes->size()) {
    const uint32_t size = GetU32(bytes->data() + pos);
    if (size > bytes->size() - pos - 8) return;
    const uint32_t crc = pn4d::datasets::Crc32(bytes->data() + pos + 8, size);
    for (int i = 0; i < 4; ++i) (*bytes)[pos + 4 + i] = static_cast<uint8_t>(crc >> (8 * i));
    pos += 8 + size;
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static pn4d::fuzz::ScratchFile scratch("rec");
  std::vector<uint8_t> bytes(data, data + size);
  if (size > 0 && data[size - 1] % 2 == 0) FixChecksums(&bytes);
  std::unique_ptr<pn4d::datasets::RecordingReader> reader;
  if (!pn4d::datasets::RecordingReader::Open(scratch.Write(bytes.data(), bytes.size()), &reader)
           .ok()) {
    return 0;
  }
  pn4d::datasets::RecordedFrame frame;
  bool end = false;
  while (reader->Next(&frame, &end).ok() && !end) {
  }
  return 0;
}
