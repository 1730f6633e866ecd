// The PointNet++ extractor of docs/design/model.md in libtorch, batched over
// frames. Sampling and grouping indices come from the engine's own
// FarthestPointSample / BallQuery / ThreeNearest (no gradient is needed
// through indices), so trainer and engine group exactly the same points;
// gathers, shared MLPs, BatchNorm, pooling and feature propagation are
// differentiable libtorch.
// Free functions over a ParamStore: thread-compatible (one caller per store).
#pragma once

#include <ATen/core/Tensor.h>

#include <cstdint>
#include <vector>

#include "common/status.h"
#include "common/tensor.h"
#include "engine/model_config.h"
#include "train/params.h"

namespace pn4d::train {

// Indices for F frames, computed once per batch of resampled frames.
struct FrameGeometry {
  std::vector<at::Tensor> xyz;        // xyz[0] = points [F, N, 3]; xyz[i+1] = centroids of sa[i]
  std::vector<at::Tensor> group;      // group[i]: [F, npoint_i, nsample_i] int64 into xyz[i]
  std::vector<at::Tensor> nn_index;   // per fp k >= 1: [F, n_target, k] int64 (k = min(3, n_src))
  std::vector<at::Tensor> nn_weight;  // per fp k >= 1: [F, n_target, k], normalised
};

// Frames t = 0..T-1 of one stream resampled to the config's N points as the
// engine does (ResampleFrame with FrameSeed(stream_seed, t)): [T, N, 3]
// float32. The message names the frame that has no finite point.
Status ResampleFrames(const std::vector<PointCloud>& frames, int num_points, uint64_t stream_seed,
                      at::Tensor* out);

// `points`: [F, N, 3] float32 (already resampled to num_points).
// `with_fp`: also the 3-NN tables feature propagation needs.
FrameGeometry ComputeGeometry(const ModelConfig& config, const at::Tensor& points, bool with_fp);

struct ExtractorOutput {
  at::Tensor feature;              // [F, d_model]
  at::Tensor global;               // [F, GlobalFeatureDim] (before the projection)
  std::vector<at::Tensor> levels;  // levels[i] = output of sa[i] (non-global), [F, npoint_i, C]
};

// Runs the SA levels. `training`: BatchNorm uses the batch statistics over
// all grouped rows of all F frames and updates the running statistics;
// otherwise the running statistics. Computes in the store's dtype.
ExtractorOutput ExtractFrames(const ModelConfig& config, const ParamStore& params,
                              const FrameGeometry& geometry, bool training);

// Feature propagation onto the N input points: [F, N, FpOutDim].
at::Tensor PropagateToPoints(const ModelConfig& config, const ParamStore& params,
                             const FrameGeometry& geometry, const ExtractorOutput& extracted,
                             bool training);

// `rows` [R, C] through the shared MLP `prefix`.mlp0.. (linear, BN, ReLU).
at::Tensor SharedMlp(const ParamStore& params, const std::string& prefix, int layers,
                     at::Tensor rows, bool training, float bn_eps);

}  // namespace pn4d::train
