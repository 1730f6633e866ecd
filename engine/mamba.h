// One Mamba-1 block of the temporal stack: x + Mamba(LN(x)), with the
// selective SSM of docs/design/model.md. Three entry points: a causal
// sequence forward, a bidirectional sequence forward (offline models), and a
// recurrent step over the conv and SSM states of a batch of streams (O(1)
// per frame; each row's result does not depend on the batch, see
// engine/dense_batch.h).
// Immutable after construction; safe to run from many threads at once.
#pragma once

#include <string>

#include "engine/dense_batch.h"
#include "engine/model_config.h"
#include "engine/nn.h"
#include "engine/session_state.h"

namespace pn4d {

class Weights;

class MambaBlock {
 public:
  // kBf16: the projections' weights rounded to bf16, and stored as bf16 for
  // StepBatch (engine/bf16.h); Forward runs the same rounded weights.
  MambaBlock(const ModelConfig& config, const Weights& weights, const std::string& prefix,
             Precision precision = Precision::kFp32);

  // x: T x d_model frames in order. bidirectional requires a model with the
  // backward-branch weights.
  void Forward(const Mat& x, bool bidirectional, int threads, Mat* y) const;
  // Row b of x (B x d_model) is the next frame of the stream whose state is
  // states[b]; the B states are distinct. y: B x d_model.
  void StepBatch(const ConstMatRef& x, OnlineSession::MambaState* const* states, MatMap y) const;

  // One direction's SSM branch over xs (T x d_inner, after in_proj), without
  // gating: exposed so tests can compose a bidirectional pass by hand.
  void Branch(const Mat& xs, bool backward_weights, Mat* y) const;
  // LN + in_proj: xs and z (each T x d_inner).
  void Project(const Mat& x, int threads, Mat* xs, Mat* z) const;
  // Gate with SiLU(z), out_proj and the residual.
  void Finish(const Mat& x, const Mat& y, const Mat& z, int threads, Mat* out) const;

  bool has_backward() const { return has_backward_; }

 private:
  struct Direction {
    Mat conv_w;     // d_inner x d_conv
    RowVec conv_b;  // d_inner
    Dense x_proj;   // d_inner -> dt_rank + 2 d_state
    Dense dt_proj;  // dt_rank -> d_inner
    PackedDense x_proj_packed, dt_proj_packed;
    Mat a;     // -exp(A_log), d_inner x d_state
    RowVec d;  // d_inner
  };
  Direction LoadDirection(const Weights& w, const std::string& m, const std::string& sfx,
                          Precision precision) const;

  int d_inner_, d_state_, d_conv_, dt_rank_;
  Norm norm_;
  Dense in_proj_, out_proj_;
  PackedDense in_proj_packed_, out_proj_packed_;  // the same weights, for StepBatch
  Direction fwd_, bwd_;
  bool has_backward_ = false;
};

}  // namespace pn4d
