// Dense building blocks on Eigen: linear layers, LayerNorm, activations.
// Weights are prepared once at load time (transposed to [in, out], BatchNorm
// folded) and read-only afterwards, so any number of threads may run them.
#pragma once

#include <cmath>
#include <string>

#include "common/tensor.h"
#include "engine/bf16.h"

namespace pn4d {

class Weights;

// y = x W^T + b, with W^T stored as `wt` ([in, out], row-major).
struct Dense {
  Mat wt;
  RowVec b;  // empty: no bias
  int in() const { return static_cast<int>(wt.rows()); }
  int out() const { return static_cast<int>(wt.cols()); }
};

// A linear layer from `<prefix>.weight` [out, in] and, if `bias`, `<prefix>.bias`.
// kBf16 rounds the weights to bf16 values (engine/bf16.h), not the bias.
Dense LoadDense(const Weights& w, const std::string& prefix, bool bias,
                Precision precision = Precision::kFp32);
// Linear + BatchNorm folded: s = gamma / sqrt(var + eps); W' = s W; b' = (b - mean) s + beta.
Dense LoadDenseFoldedBn(const Weights& w, const std::string& prefix, float bn_eps);

struct Norm {
  RowVec weight, bias;
  float eps = 1e-5f;
};
Norm LoadNorm(const Weights& w, const std::string& prefix, float eps);

// Rows of y = x W^T + b. Rows are processed in fixed blocks so that the
// result does not depend on `threads`.
void DenseForward(const Dense& d, const Mat& x, Mat* y, int threads);
// One row: y = x W^T + b.
void DenseRow(const Dense& d, const RowVec& x, RowVec* y);

void LayerNormRows(const Norm& n, const Mat& x, Mat* y);
void LayerNormRow(const Norm& n, const RowVec& x, RowVec* y);

inline float Gelu(float v) { return 0.5f * v * (1.f + std::erf(v * 0.70710678118654752f)); }
inline float Softplus(float v) { return v > 20.f ? v : std::log1p(std::exp(v)); }

// SiLU, x * sigmoid(x), over an Eigen array expression: vectorised (Eigen's
// SIMD exp). The result is an expression; evaluate it in the caller's
// statement.
template <typename Derived>
auto Silu(const Eigen::ArrayBase<Derived>& x) {
  return x / (1.f + (-x).exp());
}

template <typename Derived>
void ReluInPlace(Eigen::MatrixBase<Derived>& m) {
  m = m.cwiseMax(0.f);
}
template <typename Derived>
void GeluInPlace(Eigen::MatrixBase<Derived>& m) {
  m = m.unaryExpr([](float v) { return Gelu(v); });
}

// Numerically stable softmax of a vector.
Vec Softmax(const Eigen::Ref<const Vec>& logits);

}  // namespace pn4d
