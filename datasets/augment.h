// Training-time augmentation of an Episode, as in the HOI4D action
// segmentation reference code: with probability 1/2 mirror x about the first
// frame's centre, otherwise add Gaussian jitter (sigma 0.01, clipped to
// +-0.05); then scale about the first frame's centre by U(0.8, 1.2). Labels
// are unchanged: no Synth4D class depends on handedness, so a mirrored
// episode keeps its labels. A pure function of (options, seed, episode);
// thread-safe.
#pragma once

#include <cstdint>
#include <vector>

#include "datasets/episode.h"

namespace pn4d::datasets {

struct AugmentOptions {
  float flip_probability = 0.5f;
  float jitter_sigma = 0.01f;
  float jitter_clip = 0.05f;
  float scale_min = 0.8f;
  float scale_max = 1.2f;
  // Time warp (off while time_warp_max <= 0): the episode is replayed at a
  // speed factor drawn log-uniformly from [time_warp_min, time_warp_max]
  // (2 = twice as fast: half the frames), and within the episode the local
  // speed varies by up to exp(+-time_warp_variation) between a few knots,
  // as a person speeds up and slows down. A faster sensor is a slower
  // factor: frames repeat, each resampled to other points by the batch.
  float time_warp_min = 1.0f;
  float time_warp_max = 0.0f;
  float time_warp_variation = 0.0f;
};

// The frame indices, into an episode of `source_frames` frames, of its
// replay in `target_frames` frames with the local speed varying by up to
// exp(+-variation) (0 = a constant speed). The result is non-decreasing,
// starts at 0, ends at source_frames - 1 when target_frames > 1, and is a
// pure function of its arguments.
std::vector<int> TimeWarpIndices(int source_frames, int target_frames, float variation,
                                 uint64_t seed);

// The length, in frames, of an episode of `source_frames` frames replayed
// `speed` times as fast (at least 1).
int WarpedLength(int source_frames, float speed);

// Draws the speed factor of options' time warp (1 when it is off).
float DrawTimeWarpSpeed(const AugmentOptions& options, uint64_t seed);

// Augments every frame of `episode` in place and recomputes its centers.
// The same seed gives the same augmentation.
void AugmentEpisode(const AugmentOptions& options, uint64_t seed, Episode* episode);

}  // namespace pn4d::datasets
