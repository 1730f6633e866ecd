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
  RowVec cur = x, next;
  size_t m = 0, t = 0;
  for (char l : order_) {
    if (l == 'M') {
      mamba_[m].Step(cur, &s->mamba()[m], &next);
      ++m;
    } else {
      attention_[t].Step(cur, s->frames_seen(), &s->attention()[t], &next);
      ++t;
    }
    cur.swap(next);
  }
  LayerNormRow(final_norm_, cur, y);
}

}  // namespace pn4d
