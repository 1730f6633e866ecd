// Network: PointNet4D in libtorch for training — the per-frame PointNet++
// extractor, the hybrid Mamba/Transformer temporal stack and the heads of
// docs/design/model.md, over batches of B episodes x T frames, with its
// parameters in a ParamStore named and shaped as the engine expects. The
// direction in the config picks the online form (causal Mamba, windowed
// causal attention) or the offline form (bidirectional Mamba, full attention).
// Not thread-safe: one training loop owns a Network.
#pragma once

#include <ATen/core/Tensor.h>

#include <cstdint>

#include "engine/model_config.h"
#include "train/params.h"
#include "train/torch_extractor.h"

namespace pn4d::train {

class Network {
 public:
  // A freshly initialised network (ParamStore::InitDefault(seed)).
  Network(const ModelConfig& config, uint64_t seed);
  // A network over existing tensors (a loaded model file or checkpoint).
  Network(const ModelConfig& config, ParamStore params);

  const ModelConfig& config() const { return config_; }
  ParamStore& params() { return params_; }
  const ParamStore& params() const { return params_; }
  bool bidirectional() const { return config_.direction() == proto::DIRECTION_BIDIRECTIONAL; }

  // The per-frame stage of a batch. `points`: [B, T, N, 3] float32.
  struct Frames {
    int64_t batch = 0, steps = 0;
    FrameGeometry geometry;
    ExtractorOutput extracted;  // over the B*T frames, episode-major
    at::Tensor features;        // [B, T, d_model]
  };
  Frames Extract(const at::Tensor& points, bool training, bool with_fp) const;

  // The hybrid stack and the final norm: [B, T, d_model] -> [B, T, d_model].
  at::Tensor Temporal(const at::Tensor& x) const;

  // Heads on the final features `h` [B, T, d_model] (logits, no softmax).
  at::Tensor ActionSegLogits(const at::Tensor& h) const;  // [B, T, C]
  // `cumulative`: the online pool over frames 0..t, [B, T, C]; otherwise
  // the pool over the whole sequence, [B, C]. The pool is the mean, or the
  // mean and the element-wise max concatenated (heads.action_rec_pool).
  at::Tensor ActionRecLogits(const at::Tensor& h, bool cumulative) const;
  // Per-point logits [B, T, N, C] from the frames' feature propagation.
  at::Tensor SemSegLogits(const Frames& frames, const at::Tensor& h, bool training) const;

 private:
  ModelConfig config_;
  ParamStore params_;
};

}  // namespace pn4d::train
