// The hybrid temporal stack: Mamba (M) and Transformer (T) blocks in the
// order of the config string, then the final LayerNorm. Sequence forward
// (causal or bidirectional) and the online step of a batch of streams, each
// over its OnlineSession; a stream's result does not depend on the batch it
// is stepped in (engine/dense_batch.h).
// Immutable after construction; safe from many threads at once.
#pragma once

#include <memory>
#include <vector>

#include "engine/attention.h"
#include "engine/mamba.h"
#include "engine/model_config.h"
#include "engine/nn.h"
#include "engine/session_state.h"

namespace pn4d {

class Weights;

class TemporalStack {
 public:
  // kBf16: every block's linear layers in bf16 weights (engine/bf16.h).
  TemporalStack(const ModelConfig& config, const Weights& weights,
                Precision precision = Precision::kFp32);

  // x: T x d_model frame features; y: T x d_model temporal features.
  void Forward(const Mat& x, bool bidirectional, int threads, Mat* y) const;
  // One frame: advances every layer's state in `session` (not its frame count).
  void Step(const RowVec& x, OnlineSession* session, RowVec* y) const;
  // Row b of x (B x d_model) is the next frame of sessions[b], whose layer
  // states it advances (not their frame counts). The B sessions are distinct.
  // y: B x d_model.
  void StepBatch(const ConstMatRef& x, OnlineSession* const* sessions, MatMap y) const;
  // The same into a Mat, resized to B x d_model.
  void StepBatch(const Mat& x, OnlineSession* const* sessions, Mat* y) const;

  size_t num_layers() const { return order_.size(); }

 private:
  std::string order_;
  std::vector<MambaBlock> mamba_;
  std::vector<TransformerBlock> attention_;
  Norm final_norm_;
};

}  // namespace pn4d
