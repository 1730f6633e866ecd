#include "engine/mamba.h"

#include <cmath>

#include "engine/weights.h"

namespace pn4d {

MambaBlock::MambaBlock(const ModelConfig& c, const Weights& w, const std::string& prefix)
    : d_inner_(DInner(c)),
      d_state_(c.mamba().d_state()),
      d_conv_(c.mamba().d_conv()),
      dt_rank_(DtRank(c)) {
  norm_ = LoadNorm(w, prefix + ".norm", c.norm_eps());
  const std::string m = prefix + ".mixer";
  in_proj_ = LoadDense(w, m + ".in_proj", false);
  out_proj_ = LoadDense(w, m + ".out_proj", false);
  in_proj_packed_ = PackedDense(in_proj_);
  out_proj_packed_ = PackedDense(out_proj_);
  fwd_ = LoadDirection(w, m, "");
  has_backward_ = w.Has(m + ".A_b_log");
  if (has_backward_) bwd_ = LoadDirection(w, m, "_b");
}

MambaBlock::Direction MambaBlock::LoadDirection(const Weights& w, const std::string& m,
                                                const std::string& sfx) const {
  Direction d;
  d.conv_w = w.Matrix(m + ".conv1d" + sfx + ".weight");
  d.conv_b = w.Row(m + ".conv1d" + sfx + ".bias");
  d.x_proj = LoadDense(w, m + ".x_proj" + sfx, false);
  d.dt_proj = LoadDense(w, m + ".dt_proj" + sfx, true);
  d.x_proj_packed = PackedDense(d.x_proj);
  d.dt_proj_packed = PackedDense(d.dt_proj);
  d.a = -w.Matrix(m + ".A" + sfx + "_log").array().exp().matrix();
  d.d = w.Row(m + ".D" + sfx);
  return d;
}

void MambaBlock::Project(const Mat& x, int threads, Mat* xs, Mat* z) const {
  Mat normed, xz;
  LayerNormRows(norm_, x, &normed);
  DenseForward(in_proj_, normed, &xz, threads);
  *xs = xz.leftCols(d_inner_);
  *z = xz.rightCols(d_inner_);
}

void MambaBlock::Branch(const Mat& xs, bool backward_weights, Mat* y) const {
  const Direction& dir = backward_weights ? bwd_ : fwd_;
  const int T = static_cast<int>(xs.rows());
  const int K = d_conv_;
  // Causal depthwise conv + SiLU.
  Mat u(T, d_inner_);
  for (int t = 0; t < T; ++t) {
    RowVec acc = dir.conv_b;
    for (int k = 0; k < K; ++k) {
      const int src = t - K + 1 + k;
      if (src >= 0) acc.array() += dir.conv_w.col(k).transpose().array() * xs.row(src).array();
    }
    u.row(t) = Silu(acc.array()).matrix();
  }
  Mat dbc, dt;
  DenseForward(dir.x_proj, u, &dbc, 1);
  DenseForward(dir.dt_proj, Mat(dbc.leftCols(dt_rank_)), &dt, 1);
  dt = dt.unaryExpr([](float v) { return Softplus(v); });
  // Selective scan, vectorised over channels and states (Eigen's exp is SIMD).
  y->resize(T, d_inner_);
  Eigen::Array<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> h =
      Eigen::Array<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>::Zero(d_inner_,
                                                                                 d_state_);
  for (int t = 0; t < T; ++t) {
    const Eigen::ArrayXf dtc = dt.row(t).transpose().array();
    const Eigen::ArrayXf ut = u.row(t).transpose().array();
    const Eigen::RowVectorXf b = dbc.row(t).segment(dt_rank_, d_state_);
    const Eigen::VectorXf cc = dbc.row(t).segment(dt_rank_ + d_state_, d_state_).transpose();
    h = (dir.a.array().colwise() * dtc).exp() * h + ((dtc * ut).matrix() * b).array();
    y->row(t) = (h.matrix() * cc).transpose() + (dir.d.array() * ut.transpose()).matrix();
  }
}

void MambaBlock::Finish(const Mat& x, const Mat& y, const Mat& z, int threads, Mat* out) const {
  Mat gated = y.array() * Silu(z.array());
  DenseForward(out_proj_, gated, out, threads);
  *out += x;
}

void MambaBlock::Forward(const Mat& x, bool bidirectional, int threads, Mat* y) const {
  Mat xs, z, yf;
  Project(x, threads, &xs, &z);
  Branch(xs, false, &yf);
  if (bidirectional) {
    Mat rev = xs.colwise().reverse();
    Mat yb;
    Branch(rev, true, &yb);
    yf = 0.5f * (yf + Mat(yb.colwise().reverse()));
  }
  Finish(x, yf, z, threads, y);
}

void MambaBlock::StepBatch(const Mat& x, OnlineSession::MambaState* const* states, Mat* y) const {
  const int B = static_cast<int>(x.rows());
  const int K = d_conv_;
  // Row-wise work goes through RowVec copies, so that Eigen's reductions and
  // vectorised transcendentals see the same alignment at any batch size.
  Mat normed(B, x.cols());
  for (int b = 0; b < B; ++b) {
    RowVec row = x.row(b), out;
    LayerNormRow(norm_, row, &out);
    normed.row(b) = out;
  }
  Mat xz;
  DenseBatch(in_proj_packed_, normed, &xz);
  Mat u(B, d_inner_);
  for (int b = 0; b < B; ++b) {
    OnlineSession::MambaState* st = states[b];
    const RowVec xs = xz.row(b).head(d_inner_);
    // conv over [state (K-1, oldest first), xs].
    RowVec acc = fwd_.conv_b;
    for (int k = 0; k < K - 1; ++k) {
      acc.array() += fwd_.conv_w.col(k).transpose().array() * st->conv.col(k).transpose().array();
    }
    acc.array() += fwd_.conv_w.col(K - 1).transpose().array() * xs.array();
    if (K > 1) {
      for (int k = 0; k + 1 < K - 1; ++k) st->conv.col(k) = st->conv.col(k + 1);
      st->conv.col(K - 2) = xs.transpose();
    }
    const RowVec ub = Silu(acc.array()).matrix();
    u.row(b) = ub;
  }
  Mat dbc, dt;
  DenseBatch(fwd_.x_proj_packed, u, &dbc);
  DenseBatch(fwd_.dt_proj_packed, Mat(dbc.leftCols(dt_rank_)), &dt);
  Mat gated(B, d_inner_);
  Mat decay(d_inner_, d_state_);
  for (int b = 0; b < B; ++b) {
    const RowVec dbc_b = dbc.row(b), dt_b = dt.row(b), z_b = xz.row(b).tail(d_inner_);
    // Softplus, vectorised (Eigen's SIMD exp and log1p); where exp(v)
    // overflows, v > 20 and the select takes v.
    const Eigen::ArrayXf dt_in = dt_b.transpose().array();
    const Eigen::ArrayXf dtc = (dt_in > 20.f).select(dt_in, dt_in.exp().log1p());
    const Eigen::ArrayXf ut = u.row(b).transpose().array();
    Eigen::Map<Eigen::Array<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> h(
        states[b]->ssm.data(), d_inner_, d_state_);
    // exp(A dt), a row at a time and then over the whole contiguous array:
    // Eigen does not vectorise a column broadcast into a row-major array
    // (it would call the scalar expf d_inner * d_state times).
    for (int i = 0; i < d_inner_; ++i) decay.row(i) = fwd_.a.row(i) * dtc[i];
    decay = decay.array().exp().matrix();
    h = decay.array() * h + ((dtc * ut).matrix() * dbc_b.segment(dt_rank_, d_state_)).array();
    const Eigen::VectorXf cc = dbc_b.segment(dt_rank_ + d_state_, d_state_).transpose();
    const Eigen::ArrayXf z = z_b.transpose().array();
    const Eigen::ArrayXf gate = Silu(z);
    const RowVec out =
        (((h.matrix() * cc).array() + fwd_.d.transpose().array() * ut) * gate).matrix().transpose();
    gated.row(b) = out;
  }
  DenseBatch(out_proj_packed_, gated, y);
  *y += x;
}

}  // namespace pn4d
