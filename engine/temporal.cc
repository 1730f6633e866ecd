#include "engine/temporal.h"

#include "engine/weights.h"

namespace pn4d {

TemporalStack::TemporalStack(const ModelConfig& c, const Weights& w) : order_(c.layers()) {
  for (size_t i = 0; i < order_.size(); ++i) {
    const std::string prefix = "temporal.layers." + std::to_string(i);
    if (order_[i] == 'M') {
      mamba_.emplace_back(c, w, prefix);
    } else {
      attention_.emplace_back(c, w, prefix);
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

void TemporalStack::StepBatch(const Mat& x, OnlineSession* const* sessions, Mat* y) const {
  const int B = static_cast<int>(x.rows());
  std::vector<OnlineSession::MambaState*> mamba_states(B);
  std::vector<OnlineSession::AttentionState*> attention_states(B);
  std::vector<int64_t> positions(B);
  for (int b = 0; b < B; ++b) positions[b] = sessions[b]->frames_seen();
  Mat cur = x, next;
  size_t m = 0, t = 0;
  for (char l : order_) {
    if (l == 'M') {
      for (int b = 0; b < B; ++b) mamba_states[b] = &sessions[b]->mamba()[m];
      mamba_[m].StepBatch(cur, mamba_states.data(), &next);
      ++m;
    } else {
      for (int b = 0; b < B; ++b) attention_states[b] = &sessions[b]->attention()[t];
      attention_[t].StepBatch(cur, positions.data(), attention_states.data(), &next);
      ++t;
    }
    cur.swap(next);
  }
  y->resize(B, cur.cols());
  for (int b = 0; b < B; ++b) {
    RowVec row = cur.row(b), normed;
    LayerNormRow(final_norm_, row, &normed);
    y->row(b) = normed;
  }
}

}  // namespace pn4d
