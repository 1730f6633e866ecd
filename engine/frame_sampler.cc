#include "engine/frame_sampler.h"

#include <cmath>
#include <numeric>
#include <string>
#include <vector>

namespace pn4d {
namespace {

// SplitMix64: small, fast, and the same on every platform (std:: engines'
// distributions are not specified bit-for-bit across library versions).
struct SplitMix64 {
  uint64_t state;
  uint64_t Next() {
    uint64_t z = (state += 0x9e3779b97f4a7c15ull);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    return z ^ (z >> 31);
  }
  // Uniform in [0, bound) by multiply-shift (bias below 2^-32 for our sizes).
  uint32_t Below(uint32_t bound) {
    return static_cast<uint32_t>(((Next() >> 32) * static_cast<uint64_t>(bound)) >> 32);
  }
};

}  // namespace

uint64_t FrameSeed(uint64_t stream_seed, int64_t frame_index) {
  SplitMix64 g{stream_seed ^ (0x632be59bd9b4e019ull * static_cast<uint64_t>(frame_index + 1))};
  return g.Next();
}

Status ResampleFrame(const float* xyz, int num_points, int target_points, uint64_t seed,
                     PointCloud* out, ResampleInfo* info) {
  if (num_points < 1) {
    return Status::InvalidArgument("frame has " + std::to_string(num_points) +
                                   " points; expected at least 1");
  }
  // Per-thread index buffers, reused: a steady-state step allocates nothing here.
  thread_local std::vector<int> valid;
  thread_local std::vector<int> chosen;
  valid.clear();
  valid.reserve(num_points);
  for (int i = 0; i < num_points; ++i) {
    const float* p = xyz + 3 * static_cast<size_t>(i);
    if (std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2])) valid.push_back(i);
  }
  const int m = static_cast<int>(valid.size());
  if (info) {
    info->points_in = num_points;
    info->points_invalid = num_points - m;
  }
  if (m == 0) {
    return Status::InvalidArgument("frame has no finite point (" + std::to_string(num_points) +
                                   " points, all NaN or Inf)");
  }
  SplitMix64 rng{seed};
  chosen.clear();
  chosen.reserve(target_points);
  if (m >= target_points) {
    if (m == target_points) {
      chosen = valid;
    } else {
      // Partial Fisher-Yates: the first target_points slots become a uniform subset.
      for (int k = 0; k < target_points; ++k) {
        int j = k + static_cast<int>(rng.Below(static_cast<uint32_t>(m - k)));
        std::swap(valid[k], valid[j]);
        chosen.push_back(valid[k]);
      }
    }
  } else {
    chosen = valid;
    for (int k = m; k < target_points; ++k) chosen.push_back(valid[rng.Below(m)]);
  }
  out->resize(target_points, 3);
  for (int k = 0; k < target_points; ++k) {
    const float* p = xyz + 3 * static_cast<size_t>(chosen[k]);
    (*out)(k, 0) = p[0];
    (*out)(k, 1) = p[1];
    (*out)(k, 2) = p[2];
  }
  return Status::Ok();
}

}  // namespace pn4d
