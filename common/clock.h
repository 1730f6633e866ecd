// The two clocks of the service, in nanoseconds: steady (for durations and
// latency stages, never jumps) and wall (for stamps that cross processes).
// Thread-safe.
#pragma once

#include <chrono>
#include <cstdint>

namespace pn4d {

inline int64_t SteadyNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

inline int64_t WallNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

}  // namespace pn4d
