#include "engine/temporal.h"

#include "engine/weights.h"

namespace pn4d {

TemporalStack::TemporalStack(const ModelConfig& c, const Weights& w, Precision precision)
    : order_(c.layers()) {
  for (size_t i = 0; i < order_.size(); ++i) {
    const std::string prefix = "temporal.layers." + std::to_string(i);
    if (order_[i] == 'M') {
      mamba_.emplace_back(c, w, prefix, precision);
    } else {
      attention_.emplace_back(c, w, prefix, precision);
    }
  }
  final_norm_ = LoadNorm(w, "temporal.norm", c.norm_eps());
}

void TemporalStack::Forward(const Mat& x, bool bidirectional, int threads, Mat* y) const {
  Mat cur = x, next;
  size_t m = 0, t = 0;
  for (char l : order_) {
    if (l == 'M') {
      mamba_[m++].Forward(cur, bidirectional, threads, &next);
    } else {
      attention_[t++].Forward(cur, /*causal=*/!bidirectional, threads, &next);
    }
    cur.swap(next);
  }
  LayerNormRows(final_norm_, cur, y);
}

void TemporalStack::Step(const RowVec& x, OnlineSession* s, RowVec* y) const {
  Mat out;
  StepBatch(x, &s, &out);
  *y = out.row(0);
}

namespace {
// StepBatch's buffers, one set per thread (each worker steps on its own
// thread): reused, and never shrunk, so that a steady-state step allocates
// nothing at any mix of batch sizes.
struct StackStepScratch {
  std::vector<OnlineSession::MambaState*> mamba_states;
  std::vector<OnlineSession::AttentionState*> attention_states;
  std::vector<int64_t> positions;
  RowBuffer cur, next;
  RowVec row, normed;
};
thread_local StackStepScratch t_step;
}  // namespace

void TemporalStack::StepBatch(const Mat& x, OnlineSession* const* sessions, Mat* y) const {
  y->resize(x.rows(), x.cols());
  StepBatch(x, sessions, MatMap(y->data(), y->rows(), y->cols()));
}

void TemporalStack::StepBatch(const ConstMatRef& x, OnlineSession* const* sessions,
                              MatMap y) const {
  StackStepScratch& s = t_step;
  const int B = static_cast<int>(x.rows());
  const int d = static_cast<int>(x.cols());
  if (static_cast<int>(s.positions.size()) < B) {
    s.mamba_states.resize(B);
    s.attention_states.resize(B);
    s.positions.resize(B);
  }
  for (int b = 0; b < B; ++b) s.positions[b] = sessions[b]->frames_seen();
  s.cur.Rows(B, d) = x;
  size_t m = 0, t = 0;
  for (char l : order_) {
    // Every layer maps d_model to d_model.
    if (l == 'M') {
      for (int b = 0; b < B; ++b) s.mamba_states[b] = &sessions[b]->mamba()[m];
      mamba_[m].StepBatch(s.cur.Rows(B, d), s.mamba_states.data(), s.next.Rows(B, d));
      ++m;
    } else {
      for (int b = 0; b < B; ++b) s.attention_states[b] = &sessions[b]->attention()[t];
      attention_[t].StepBatch(s.cur.Rows(B, d), s.positions.data(), s.attention_states.data(),
                              s.next.Rows(B, d));
      ++t;
    }
    s.cur.swap(s.next);
  }
  const MatMap cur = s.cur.Rows(B, d);
  for (int b = 0; b < B; ++b) {
    s.row = cur.row(b);
    LayerNormRow(final_norm_, s.row, &s.normed);
    y.row(b) = s.normed;
  }
}

}  // namespace pn4d
