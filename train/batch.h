// Training batches: B episodes, each cropped to a clip of T frames,
// optionally augmented, every frame resampled to the model's N points with
// its per-point labels carried along. Evaluation inputs are resampled
// exactly as the engine does (train/extractor.h ResampleFrames).
// Pure functions of their seed: thread-safe.
#pragma once

#include <ATen/core/Tensor.h>

#include <cstdint>
#include <vector>

#include "common/status.h"
#include "datasets/augment.h"
#include "datasets/episode.h"

namespace pn4d::train {

struct Batch {
  at::Tensor points;        // [B, T, N, 3] float32
  at::Tensor frame_labels;  // [B, T] int64
  at::Tensor point_labels;  // [B, T, N] int64 (undefined when the episodes carry none)
  at::Tensor clip_labels;   // [B] int64
};

struct BatchOptions {
  int num_points = 0;   // N
  int clip_frames = 0;  // T (0 or more than an episode holds: the shortest episode's length)
  bool augment = false;
  datasets::AugmentOptions augment_options;  // with augment
};

// Episodes `episodes[index[b]]`, with crop offsets, augmentation and
// subsampling drawn from `seed`. Frames with non-finite points lose them first.
Status MakeBatch(const std::vector<datasets::Episode>& episodes, const std::vector<int64_t>& index,
                 const BatchOptions& options, uint64_t seed, Batch* batch);

// An epoch's batches: the episodes of `order` (a shuffle) taken in turn,
// each into the batch being filled for its length (its crop's length with
// clip_frames), so that no episode is cut to a shorter neighbour's length;
// a batch is emitted when it holds batch_size episodes, in the order it
// fills. Equal lengths give consecutive slices of `order`. The episodes of
// the batches left unfilled are not trained on this epoch.
std::vector<std::vector<int64_t>> EpochBatches(const std::vector<datasets::Episode>& episodes,
                                               const std::vector<int64_t>& order,
                                               int64_t batch_size, int clip_frames);

// The number of batches EpochBatches makes of any order of `episodes`.
int64_t EpochBatchCount(const std::vector<datasets::Episode>& episodes,
                        const std::vector<int64_t>& labelled, int64_t batch_size, int clip_frames);

}  // namespace pn4d::train
