// Training-time augmentation of an Episode, as in the HOI4D action
// segmentation reference code: with probability 1/2 mirror x about the first
// frame's centre, otherwise add Gaussian jitter (sigma 0.01, clipped to
// +-0.05); then scale about the first frame's centre by U(0.8, 1.2). Labels
// are unchanged: no Synth4D class depends on handedness, so a mirrored
// episode keeps its labels. A pure function of (options, seed, episode);
// thread-safe.
#pragma once

#include <cstdint>

#include "datasets/episode.h"

namespace pn4d::datasets {

struct AugmentOptions {
  float flip_probability = 0.5f;
  float jitter_sigma = 0.01f;
  float jitter_clip = 0.05f;
  float scale_min = 0.8f;
  float scale_max = 1.2f;
};

// Augments every frame of `episode` in place and recomputes its centers.
// The same seed gives the same augmentation.
void AugmentEpisode(const AugmentOptions& options, uint64_t seed, Episode* episode);

}  // namespace pn4d::datasets
