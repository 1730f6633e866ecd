#include "engine/nn.h"

#include <algorithm>

#include "engine/weights.h"

namespace pn4d {
namespace {
// Rows per GEMM block. Fixed, so results are identical at any thread count.
constexpr int kRowBlock = 256;
}  // namespace

Dense LoadDense(const Weights& w, const std::string& prefix, bool bias, Precision precision) {
  Dense d;
  d.wt = w.Matrix(prefix + ".weight").transpose();
  if (bias) d.b = w.Row(prefix + ".bias");
  if (precision == Precision::kBf16) RoundWeightsToBf16(&d);
  return d;
}

Dense LoadDenseFoldedBn(const Weights& w, const std::string& prefix, float bn_eps) {
  Mat weight = w.Matrix(prefix + ".weight");
  RowVec bias = w.Row(prefix + ".bias");
  RowVec gamma = w.Row(prefix + ".bn.weight");
  RowVec beta = w.Row(prefix + ".bn.bias");
  RowVec mean = w.Row(prefix + ".bn.running_mean");
  RowVec var = w.Row(prefix + ".bn.running_var");
  RowVec scale = gamma.array() / (var.array() + bn_eps).sqrt();
  for (int r = 0; r < weight.rows(); ++r) weight.row(r) *= scale[r];
  Dense d;
  d.wt = weight.transpose();
  d.b = ((bias - mean).array() * scale.array() + beta.array()).matrix();
  return d;
}

Norm LoadNorm(const Weights& w, const std::string& prefix, float eps) {
  return Norm{w.Row(prefix + ".weight"), w.Row(prefix + ".bias"), eps};
}

void DenseForward(const Dense& d, const Mat& x, Mat* y, int threads) {
  const int rows = static_cast<int>(x.rows());
  y->resize(rows, d.out());
  const int blocks = (rows + kRowBlock - 1) / kRowBlock;
#pragma omp parallel for num_threads(threads) if (threads > 1 && blocks > 1) schedule(static)
  for (int blk = 0; blk < blocks; ++blk) {
    const int r0 = blk * kRowBlock;
    const int n = std::min(kRowBlock, rows - r0);
    auto out = y->middleRows(r0, n);
    out.noalias() = x.middleRows(r0, n) * d.wt;
    if (d.b.size()) out.rowwise() += d.b;
  }
}

void DenseRow(const Dense& d, const RowVec& x, RowVec* y) {
  y->noalias() = x * d.wt;
  if (d.b.size()) *y += d.b;
}

void LayerNormRow(const Norm& n, const RowVec& x, RowVec* y) {
  const float mean = x.mean();
  const float var = (x.array() - mean).square().mean();
  const float inv = 1.f / std::sqrt(var + n.eps);
  *y = (((x.array() - mean) * inv) * n.weight.array() + n.bias.array()).matrix();
}

void LayerNormRows(const Norm& n, const Mat& x, Mat* y) {
  y->resize(x.rows(), x.cols());
  for (int r = 0; r < x.rows(); ++r) {
    RowVec row = x.row(r), out;
    LayerNormRow(n, row, &out);
    y->row(r) = out;
  }
}

Vec Softmax(const Eigen::Ref<const Vec>& logits) {
  if (logits.size() == 0) return Vec();
  Vec e = (logits.array() - logits.maxCoeff()).exp();
  return e / e.sum();
}

}  // namespace pn4d
