#include "engine/mamba.h"

#include <cmath>

#include "engine/weights.h"

namespace pn4d {

MambaBlock::MambaBlock(const ModelConfig& c, const Weights& w, const std::string& prefix,
                       Precision precision)
    : d_inner_(DInner(c)),
      d_state_(c.mamba().d_state()),
      d_conv_(c.mamba().d_conv()),
      dt_rank_(DtRank(c)) {
  norm_ = LoadNorm(w, prefix + ".norm", c.norm_eps());
  const std::string m = prefix + ".mixer";
  in_proj_ = LoadDense(w, m + ".in_proj", false, precision);
  out_proj_ = LoadDense(w, m + ".out_proj", false, precision);
  in_proj_packed_ = PackedDense(in_proj_, precision);
  out_proj_packed_ = PackedDense(out_proj_, precision);
  fwd_ = LoadDirection(w, m, "", precision);
  has_backward_ = w.Has(m + ".A_b_log");
  if (has_backward_) bwd_ = LoadDirection(w, m, "_b", precision);
}

MambaBlock::Direction MambaBlock::LoadDirection(const Weights& w, const std::string& m,
                                                const std::string& sfx, Precision precision) const {
  Direction d;
  d.conv_w = w.Matrix(m + ".conv1d" + sfx + ".weight");
  d.conv_b = w.Row(m + ".conv1d" + sfx + ".bias");
  d.x_proj = LoadDense(w, m + ".x_proj" + sfx, false, precision);
  d.dt_proj = LoadDense(w, m + ".dt_proj" + sfx, true, precision);
  d.x_proj_packed = PackedDense(d.x_proj, precision);
  d.dt_proj_packed = PackedDense(d.dt_proj, precision);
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

namespace {
// StepBatch's buffers, one set per thread (each worker steps on its own
// thread), reused: the batch-sized ones are RowBuffers, which keep their
// memory when the batch size changes, so that a steady-state step
// allocates nothing at any mix of batch sizes. Every buffer is heap-
// allocated by Eigen with the same alignment as the temporaries it
// replaces, so the arithmetic, and its bits, are unchanged.
struct MambaStepScratch {
  RowBuffer normed, xz, u, dbc, dt_rank_cols, dt, gated;
  Mat decay, outer;
  RowVec row, row_normed, xs, acc, ub, dbc_b, dt_b, z_b, out;
  Eigen::ArrayXf dt_in, dtc, ut, z, gate;
  Eigen::VectorXf cc, hc;
};
thread_local MambaStepScratch t_step;
}  // namespace

void MambaBlock::StepBatch(const ConstMatRef& x, OnlineSession::MambaState* const* states,
                           MatMap y) const {
  MambaStepScratch& s = t_step;
  const int B = static_cast<int>(x.rows());
  const int K = d_conv_;
  // Row-wise work goes through RowVec copies, so that Eigen's reductions and
  // vectorised transcendentals see the same alignment at any batch size.
  MatMap normed = s.normed.Rows(B, static_cast<int>(x.cols()));
  for (int b = 0; b < B; ++b) {
    s.row = x.row(b);
    LayerNormRow(norm_, s.row, &s.row_normed);
    normed.row(b) = s.row_normed;
  }
  MatMap xz = s.xz.Rows(B, in_proj_packed_.out());
  DenseBatch(in_proj_packed_, normed, xz);
  MatMap u = s.u.Rows(B, d_inner_);
  for (int b = 0; b < B; ++b) {
    OnlineSession::MambaState* st = states[b];
    s.xs = xz.row(b).head(d_inner_);
    // conv over [state (K-1, oldest first), xs].
    s.acc = fwd_.conv_b;
    for (int k = 0; k < K - 1; ++k) {
      s.acc.array() += fwd_.conv_w.col(k).transpose().array() * st->conv.col(k).transpose().array();
    }
    s.acc.array() += fwd_.conv_w.col(K - 1).transpose().array() * s.xs.array();
    if (K > 1) {
      for (int k = 0; k + 1 < K - 1; ++k) st->conv.col(k) = st->conv.col(k + 1);
      st->conv.col(K - 2) = s.xs.transpose();
    }
    s.ub = Silu(s.acc.array()).matrix();
    u.row(b) = s.ub;
  }
  MatMap dbc = s.dbc.Rows(B, fwd_.x_proj_packed.out());
  DenseBatch(fwd_.x_proj_packed, u, dbc);
  MatMap dt_rank_cols = s.dt_rank_cols.Rows(B, dt_rank_);
  dt_rank_cols = dbc.leftCols(dt_rank_);
  MatMap dt = s.dt.Rows(B, fwd_.dt_proj_packed.out());
  DenseBatch(fwd_.dt_proj_packed, dt_rank_cols, dt);
  MatMap gated = s.gated.Rows(B, d_inner_);
  s.decay.resize(d_inner_, d_state_);
  for (int b = 0; b < B; ++b) {
    s.dbc_b = dbc.row(b);
    s.dt_b = dt.row(b);
    s.z_b = xz.row(b).tail(d_inner_);
    // Softplus, vectorised (Eigen's SIMD exp and log1p); where exp(v)
    // overflows, v > 20 and the select takes v.
    s.dt_in = s.dt_b.transpose().array();
    s.dtc = (s.dt_in > 20.f).select(s.dt_in, s.dt_in.exp().log1p());
    s.ut = u.row(b).transpose().array();
    Eigen::Map<Eigen::Array<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> h(
        states[b]->ssm.data(), d_inner_, d_state_);
    // exp(A dt), a row at a time and then over the whole contiguous array:
    // Eigen does not vectorise a column broadcast into a row-major array
    // (it would call the scalar expf d_inner * d_state times).
    for (int i = 0; i < d_inner_; ++i) s.decay.row(i) = fwd_.a.row(i) * s.dtc[i];
    s.decay = s.decay.array().exp().matrix();
    // The outer product and the matrix-vector product go into buffers of
    // their own; inside a larger expression Eigen would evaluate each into
    // a fresh temporary, with the same kernels.
    s.outer.noalias() = (s.dtc * s.ut).matrix() * s.dbc_b.segment(dt_rank_, d_state_);
    h = s.decay.array() * h + s.outer.array();
    s.cc = s.dbc_b.segment(dt_rank_ + d_state_, d_state_).transpose();
    s.z = s.z_b.transpose().array();
    s.gate = Silu(s.z);
    s.hc.noalias() = h.matrix() * s.cc;
    s.out = ((s.hc.array() + fwd_.d.transpose().array() * s.ut) * s.gate).matrix().transpose();
    gated.row(b) = s.out;
  }
  DenseBatch(out_proj_packed_, gated, y);
  y += x;
}

}  // namespace pn4d
