// One Transformer block of the temporal stack: x + Attn(LN1(x)), then
// x + FFN(LN2(x)). Attention is multi-head with a relative (ALiBi) bias or
// none; entry points: full attention (offline), causal attention limited to
// a window of W frames, and an online step of a batch of streams, each over
// its ring-buffer KV cache of W frames (each row's result does not depend on
// the batch, see engine/dense_batch.h). Immutable after construction; safe
// from many threads at once.
#pragma once

#include <string>
#include <vector>

#include "engine/dense_batch.h"
#include "engine/model_config.h"
#include "engine/nn.h"
#include "engine/session_state.h"

namespace pn4d {

class Weights;

class TransformerBlock {
 public:
  // kBf16: as MambaBlock's.
  TransformerBlock(const ModelConfig& config, const Weights& weights, const std::string& prefix,
                   Precision precision = Precision::kFp32);

  // x: T x d_model frames in order; causal = windowed causal attention.
  void Forward(const Mat& x, bool causal, int threads, Mat* y) const;
  // Row b of x (B x d_model) is frame t[b] (0-based) of the stream whose
  // ring, states[b], holds its previous frames' keys and values; the B
  // states are distinct. y: B x d_model.
  void StepBatch(const ConstMatRef& x, const int64_t* t,
                 OnlineSession::AttentionState* const* states, MatMap y) const;

  int window() const { return window_; }

 private:
  // The heads' attention output for query row `q` against keys/values `k`,
  // `v` at relative distances `dist[j]` (>= 0), before the output projection.
  // `scores` is the caller's buffer for one head's attention weights.
  void AttendHeads(const float* q, const std::vector<const float*>& k,
                   const std::vector<const float*>& v, const std::vector<int64_t>& dist,
                   std::vector<float>* scores, RowVec* out) const;

  int heads_, head_dim_, inner_, window_;
  bool out_gelu_;
  std::vector<float> slopes_;  // per head; zeros without ALiBi
  Norm norm1_, norm2_;
  Dense qkv_, out_, fc1_, fc2_;
  PackedDense qkv_packed_, out_packed_, fc1_packed_, fc2_packed_;  // for StepBatch
};

}  // namespace pn4d
