// Cleans and resamples one incoming frame to the model's N points: drops
// points with a NaN or Inf coordinate (counted), then keeps, subsamples
// (random subset, deterministic for the seed) or tops up with repetition.
// Cost is O(n) in the input size, so 130k-point LiDAR frames stay cheap.
// Pure functions: safe from any thread.
#pragma once

#include <cstdint>

#include "common/status.h"
#include "common/tensor.h"

namespace pn4d {

struct ResampleInfo {
  int points_in = 0;
  int points_invalid = 0;
};

// `xyz` holds `num_points` rows of x, y, z. Fails (InvalidArgument) when no
// point is finite; `out` is then untouched.
Status ResampleFrame(const float* xyz, int num_points, int target_points, uint64_t seed,
                     PointCloud* out, ResampleInfo* info);

// The resampling seed of frame `frame_index` of a stream seeded `stream_seed`.
uint64_t FrameSeed(uint64_t stream_seed, int64_t frame_index);

}  // namespace pn4d
