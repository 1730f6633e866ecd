// One Transformer block of the temporal stack: x + Attn(LN1(x)), then
// x + FFN(LN2(x)). Attention is multi-head with a relative (ALiBi) bias or
// none; entry points: full attention (offline), causal attention limited to
// a window of W frames, and an online step over a ring-buffer KV cache of W
// frames. Immutable after construction; safe from many threads at once.
#pragma once

#include <string>
#include <vector>

#include "engine/model_config.h"
#include "engine/nn.h"
#include "engine/session_state.h"

namespace pn4d {

class Weights;

class TransformerBlock {
 public:
  TransformerBlock(const ModelConfig& config, const Weights& weights, const std::string& prefix);

  // x: T x d_model frames in order; causal = windowed causal attention.
  void Forward(const Mat& x, bool causal, int threads, Mat* y) const;
  // Frame `t` (0-based) of a stream; the ring holds the previous frames' keys
  // and values.
  void Step(const RowVec& x, int64_t t, OnlineSession::AttentionState* state, RowVec* y) const;

  int window() const { return window_; }

 private:
  // Attention output for query row `q` against keys/values `k`, `v` at
  // relative distances `dist[j]` (>= 0), then the output projection.
  void Attend(const float* q, const std::vector<const float*>& k,
              const std::vector<const float*>& v, const std::vector<int64_t>& dist,
              RowVec* out) const;
  void FinishRow(const RowVec& x, const RowVec& attn_out, RowVec* y) const;

  int heads_, head_dim_, inner_, window_;
  bool out_gelu_;
  std::vector<float> slopes_;  // per head; zeros without ALiBi
  Norm norm1_, norm2_;
  Dense qkv_, out_, fc1_, fc2_;
};

}  // namespace pn4d
