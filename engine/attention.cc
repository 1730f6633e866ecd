#include "engine/attention.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "engine/weights.h"

namespace pn4d {

TransformerBlock::TransformerBlock(const ModelConfig& c, const Weights& w,
                                   const std::string& prefix)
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
  qkv_ = LoadDense(w, prefix + ".attn.qkv", false);
  out_ = LoadDense(w, prefix + ".attn.out", true);
  fc1_ = LoadDense(w, prefix + ".ffn.fc1", true);
  fc2_ = LoadDense(w, prefix + ".ffn.fc2", true);
  qkv_packed_ = PackedDense(qkv_);
  out_packed_ = PackedDense(out_);
  fc1_packed_ = PackedDense(fc1_);
  fc2_packed_ = PackedDense(fc2_);
}

void TransformerBlock::AttendHeads(const float* q, const std::vector<const float*>& k,
                                   const std::vector<const float*>& v,
                                   const std::vector<int64_t>& dist, RowVec* out) const {
  const int n = static_cast<int>(k.size());
  const float scale = 1.f / std::sqrt(static_cast<float>(head_dim_));
  RowVec& o = *out;
  o.setZero(inner_);
  std::vector<float> p(n);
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
    AttendHeads(qkv.row(i).data(), k, v, dist, &o);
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

void TransformerBlock::StepBatch(const Mat& x, const int64_t* t,
                                 OnlineSession::AttentionState* const* states, Mat* y) const {
  const int B = static_cast<int>(x.rows());
  // Row-wise work goes through RowVec copies, so that Eigen's reductions see
  // the same alignment at any batch size.
  auto norm_rows = [B](const Norm& n, const Mat& in, Mat* out) {
    out->resize(B, in.cols());
    for (int b = 0; b < B; ++b) {
      RowVec row = in.row(b), normed;
      LayerNormRow(n, row, &normed);
      out->row(b) = normed;
    }
  };
  Mat normed, qkv;
  norm_rows(norm1_, x, &normed);
  DenseBatch(qkv_packed_, normed, &qkv);
  Mat heads(B, inner_);
  std::vector<const float*> k, v;
  std::vector<int64_t> dist;
  for (int b = 0; b < B; ++b) {
    OnlineSession::AttentionState* st = states[b];
    const int slot = static_cast<int>(t[b] % window_);
    st->keys.row(slot) = qkv.row(b).segment(inner_, inner_);
    st->values.row(slot) = qkv.row(b).segment(2 * inner_, inner_);
    const int64_t j0 = std::max<int64_t>(0, t[b] - window_ + 1);
    k.clear();
    v.clear();
    dist.clear();
    for (int64_t j = j0; j <= t[b]; ++j) {
      const int s = static_cast<int>(j % window_);
      k.push_back(st->keys.row(s).data());
      v.push_back(st->values.row(s).data());
      dist.push_back(t[b] - j);
    }
    const RowVec q = qkv.row(b).head(inner_);
    RowVec o;
    AttendHeads(q.data(), k, v, dist, &o);
    heads.row(b) = o;
  }
  Mat attn_out;
  DenseBatch(out_packed_, heads, &attn_out);
  // Gelu is scalar (std::erf): element-wise on the whole batch is the same.
  if (out_gelu_) GeluInPlace(attn_out);
  const Mat h = x + attn_out;
  Mat n2, f1, f2;
  norm_rows(norm2_, h, &n2);
  DenseBatch(fc1_packed_, n2, &f1);
  GeluInPlace(f1);
  DenseBatch(fc2_packed_, f1, &f2);
  *y = h + f2;
}

}  // namespace pn4d
