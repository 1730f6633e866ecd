#include "engine/attention.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "engine/weights.h"

namespace pn4d {

TransformerBlock::TransformerBlock(const ModelConfig& c, const Weights& w,
                                   const std::string& prefix, Precision precision)
    : heads_(c.attention().num_heads()),
      head_dim_(c.attention().head_dim()),
      inner_(AttnInner(c)),
      window_(c.attention().window()),
      out_gelu_(c.attention().out_gelu()) {
  slopes_.assign(heads_, 0.f);
  if (c.attention().position() == proto::AttentionConfig::POSITION_ALIBI) {
    for (int h = 0; h < heads_; ++h) slopes_[h] = std::pow(2.f, -8.f * (h + 1) / heads_);
  }
  norm1_ = LoadNorm(w, prefix + ".norm1", c.norm_eps());
  norm2_ = LoadNorm(w, prefix + ".norm2", c.norm_eps());
  qkv_ = LoadDense(w, prefix + ".attn.qkv", false, precision);
  out_ = LoadDense(w, prefix + ".attn.out", true, precision);
  fc1_ = LoadDense(w, prefix + ".ffn.fc1", true, precision);
  fc2_ = LoadDense(w, prefix + ".ffn.fc2", true, precision);
  qkv_packed_ = PackedDense(qkv_, precision);
  out_packed_ = PackedDense(out_, precision);
  fc1_packed_ = PackedDense(fc1_, precision);
  fc2_packed_ = PackedDense(fc2_, precision);
}

void TransformerBlock::AttendHeads(const float* q, const std::vector<const float*>& k,
                                   const std::vector<const float*>& v,
                                   const std::vector<int64_t>& dist, std::vector<float>* scores,
                                   RowVec* out) const {
  const int n = static_cast<int>(k.size());
  const float scale = 1.f / std::sqrt(static_cast<float>(head_dim_));
  RowVec& o = *out;
  o.setZero(inner_);
  std::vector<float>& p = *scores;
  p.resize(n);
  for (int h = 0; h < heads_; ++h) {
    const int off = h * head_dim_;
    Eigen::Map<const RowVec> qh(q + off, head_dim_);
    float mx = -std::numeric_limits<float>::infinity();
    for (int j = 0; j < n; ++j) {
      Eigen::Map<const RowVec> kh(k[j] + off, head_dim_);
      p[j] = qh.dot(kh) * scale - slopes_[h] * static_cast<float>(dist[j]);
      mx = std::max(mx, p[j]);
    }
    float sum = 0.f;
    for (int j = 0; j < n; ++j) {
      p[j] = std::exp(p[j] - mx);
      sum += p[j];
    }
    auto oh = o.segment(off, head_dim_);
    for (int j = 0; j < n; ++j) {
      oh += (p[j] / sum) * Eigen::Map<const RowVec>(v[j] + off, head_dim_);
    }
  }
}

void TransformerBlock::Forward(const Mat& x, bool causal, int threads, Mat* y) const {
  const int T = static_cast<int>(x.rows());
  Mat normed, qkv;
  LayerNormRows(norm1_, x, &normed);
  DenseForward(qkv_, normed, &qkv, threads);
  Mat attn(T, x.cols());
#pragma omp parallel for num_threads(threads) if (threads > 1 && T > 1) schedule(dynamic)
  for (int i = 0; i < T; ++i) {
    const int j0 = causal ? std::max(0, i - window_ + 1) : 0;
    const int j1 = causal ? i : T - 1;
    std::vector<const float*> k, v;
    std::vector<int64_t> dist;
    for (int j = j0; j <= j1; ++j) {
      k.push_back(qkv.row(j).data() + inner_);
      v.push_back(qkv.row(j).data() + 2 * inner_);
      dist.push_back(std::abs(i - j));
    }
    RowVec o, a;
    std::vector<float> scores;
    AttendHeads(qkv.row(i).data(), k, v, dist, &scores, &o);
    DenseRow(out_, o, &a);
    if (out_gelu_) GeluInPlace(a);
    attn.row(i) = a;
  }
  // FFN on all rows as GEMMs.
  Mat h = x + attn;
  Mat n2, f1, f2;
  LayerNormRows(norm2_, h, &n2);
  DenseForward(fc1_, n2, &f1, threads);
  GeluInPlace(f1);
  DenseForward(fc2_, f1, &f2, threads);
  *y = h + f2;
}

namespace {
// StepBatch's buffers, one set per thread (each worker steps on its own
// thread), reused: the batch-sized ones are RowBuffers, which keep their
// memory when the batch size changes, so that a steady-state step
// allocates nothing at any mix of batch sizes. Eigen allocates every one
// with the alignment of the temporary it replaces, so the bits of the
// results are unchanged.
struct AttentionStepScratch {
  RowBuffer normed, qkv, heads, attn_out, h, n2, f1, f2;
  RowVec row, row_normed, q, o;
  std::vector<const float*> k, v;
  std::vector<int64_t> dist;
  std::vector<float> scores;
};
thread_local AttentionStepScratch t_step;
}  // namespace

void TransformerBlock::StepBatch(const ConstMatRef& x, const int64_t* t,
                                 OnlineSession::AttentionState* const* states, MatMap y) const {
  AttentionStepScratch& s = t_step;
  const int B = static_cast<int>(x.rows());
  const int d = static_cast<int>(x.cols());
  // Row-wise work goes through RowVec copies, so that Eigen's reductions see
  // the same alignment at any batch size.
  auto norm_rows = [B, &s](const Norm& n, const ConstMatRef& in, MatMap out) {
    for (int b = 0; b < B; ++b) {
      s.row = in.row(b);
      LayerNormRow(n, s.row, &s.row_normed);
      out.row(b) = s.row_normed;
    }
  };
  MatMap normed = s.normed.Rows(B, d);
  norm_rows(norm1_, x, normed);
  MatMap qkv = s.qkv.Rows(B, qkv_packed_.out());
  DenseBatch(qkv_packed_, normed, qkv);
  MatMap heads = s.heads.Rows(B, inner_);
  for (int b = 0; b < B; ++b) {
    OnlineSession::AttentionState* st = states[b];
    const int slot = static_cast<int>(t[b] % window_);
    st->keys.row(slot) = qkv.row(b).segment(inner_, inner_);
    st->values.row(slot) = qkv.row(b).segment(2 * inner_, inner_);
    const int64_t j0 = std::max<int64_t>(0, t[b] - window_ + 1);
    s.k.clear();
    s.v.clear();
    s.dist.clear();
    for (int64_t j = j0; j <= t[b]; ++j) {
      const int slot_j = static_cast<int>(j % window_);
      s.k.push_back(st->keys.row(slot_j).data());
      s.v.push_back(st->values.row(slot_j).data());
      s.dist.push_back(t[b] - j);
    }
    s.q = qkv.row(b).head(inner_);
    AttendHeads(s.q.data(), s.k, s.v, s.dist, &s.scores, &s.o);
    heads.row(b) = s.o;
  }
  MatMap attn_out = s.attn_out.Rows(B, out_packed_.out());
  DenseBatch(out_packed_, heads, attn_out);
  // Gelu is scalar (std::erf): element-wise on the whole batch is the same.
  if (out_gelu_) GeluInPlace(attn_out);
  MatMap h = s.h.Rows(B, d);
  h = x + attn_out;
  MatMap n2 = s.n2.Rows(B, d);
  norm_rows(norm2_, h, n2);
  MatMap f1 = s.f1.Rows(B, fc1_packed_.out());
  DenseBatch(fc1_packed_, n2, f1);
  GeluInPlace(f1);
  MatMap f2 = s.f2.Rows(B, fc2_packed_.out());
  DenseBatch(fc2_packed_, f1, f2);
  y = h + f2;
}

}  // namespace pn4d
