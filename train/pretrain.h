// 4DMAP: masked autoregressive pretraining of the PointNet4D encoder.
// Whole frames are masked (ratio, strategy frame / random / tube); a masked
// frame's extractor feature is replaced by a learned mask token before the
// temporal stack; a causal, frame-wise Transformer decoder (its query at
// frame t sees the encoder outputs of frames t-W+1..t) predicts a fixed
// number of points for each masked frame, and the loss is the symmetric
// Chamfer distance (L2 or L1) to that frame's farthest-point-sampled points.
// The decoder and the mask token live in their own ParamStore ("mask_token",
// "decoder.*"): they are not part of the engine's model.
// Not thread-safe: one training loop owns it.
#pragma once

#include <ATen/core/Tensor.h>

#include <cstdint>

#include "engine/model_config.h"
#include "pn4d/proto/train_config.pb.h"
#include "train/network.h"
#include "train/params.h"

namespace pn4d::train {

class MaskedPretraining {
 public:
  MaskedPretraining(const ModelConfig& model, const proto::PretrainConfig& config, uint64_t seed);

  ParamStore& params() { return params_; }
  const ParamStore& params() const { return params_; }

  // [B, T] bool: which frames to mask, drawn from `seed` by the strategy.
  // At least one frame of every episode is masked and, when T > 1, one kept.
  at::Tensor DrawMask(int64_t batch, int64_t steps, uint64_t seed) const;

  // The Chamfer loss over the masked frames of `points` [B, T, N, 3].
  at::Tensor Loss(const Network& network, const at::Tensor& points, const at::Tensor& mask,
                  bool training) const;

  // Symmetric Chamfer distance between point sets [M, P, 3] and [M, Q, 3],
  // averaged over the M pairs (exposed for tests).
  static at::Tensor Chamfer(const at::Tensor& a, const at::Tensor& b, bool l1);

 private:
  ModelConfig decoder_config_;  // the model's attention sizes, decoder window and depth
  proto::PretrainConfig config_;
  ParamStore params_;
};

}  // namespace pn4d::train
