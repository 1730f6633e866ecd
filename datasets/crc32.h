// CRC-32 (the IEEE 802.3 / zlib polynomial) of a byte range, for record
// checksums. A pure function; thread-safe.
#pragma once

#include <cstddef>
#include <cstdint>

namespace pn4d::datasets {

uint32_t Crc32(const void* data, size_t size);

}  // namespace pn4d::datasets
