#include "engine/dense_batch.h"

#include <algorithm>
#include <cassert>

namespace pn4d {
namespace {

using Packet = Eigen::internal::packet_traits<float>::type;
constexpr int kLanes = Eigen::internal::packet_traits<float>::size;
// Columns per panel: four packets, so a row's accumulators of one panel fit
// in registers beside those of up to kMaxRows - 1 other rows.
constexpr int kPacketsPerPanel = 4;
constexpr int kPanel = kPacketsPerPanel * kLanes;
constexpr int kMaxRows = 6;

// Rows [r0, r0 + R) of x against panel p. The per-element arithmetic does not
// depend on R (see the header): R only decides how many rows share a load of
// the weights.
template <int R>
void PanelRows(const float* w, const float* bias, int in, const float* x, int x_stride, float* y,
               int y_stride, int cols) {
  Packet acc[R][kPacketsPerPanel];
  for (int r = 0; r < R; ++r) {
    for (int q = 0; q < kPacketsPerPanel; ++q) acc[r][q] = Eigen::internal::pset1<Packet>(0.f);
  }
  for (int k = 0; k < in; ++k) {
    Packet wk[kPacketsPerPanel];
    for (int q = 0; q < kPacketsPerPanel; ++q) {
      wk[q] = Eigen::internal::pload<Packet>(w + static_cast<size_t>(k) * kPanel + q * kLanes);
    }
    for (int r = 0; r < R; ++r) {
      const Packet xv = Eigen::internal::pset1<Packet>(x[static_cast<size_t>(r) * x_stride + k]);
      for (int q = 0; q < kPacketsPerPanel; ++q) {
        acc[r][q] = Eigen::internal::pmadd(xv, wk[q], acc[r][q]);
      }
    }
  }
  alignas(64) float tmp[kPanel];
  for (int r = 0; r < R; ++r) {
    for (int q = 0; q < kPacketsPerPanel; ++q) {
      Packet v = acc[r][q];
      if (bias) v = Eigen::internal::padd(v, Eigen::internal::pload<Packet>(bias + q * kLanes));
      Eigen::internal::pstore(tmp + q * kLanes, v);
    }
    std::copy(tmp, tmp + cols, y + static_cast<size_t>(r) * y_stride);
  }
}

using PanelFn = void (*)(const float*, const float*, int, const float*, int, float*, int, int);
constexpr PanelFn kPanelRows[kMaxRows + 1] = {
    nullptr, PanelRows<1>, PanelRows<2>, PanelRows<3>, PanelRows<4>, PanelRows<5>, PanelRows<6>};

}  // namespace

PackedDense::PackedDense(const Dense& d, Precision precision) : in_(d.in()), out_(d.out()) {
  if (precision == Precision::kBf16) {
    bf16_ = true;
    bf16_panels_ = PackBf16Panels(d);
    return;
  }
  panels_ = (out_ + kPanel - 1) / kPanel;
  panels_w_ = Mat::Zero(static_cast<Eigen::Index>(panels_) * in_, kPanel);
  for (int p = 0; p < panels_; ++p) {
    const int cols = std::min(kPanel, out_ - p * kPanel);
    panels_w_.middleRows(static_cast<Eigen::Index>(p) * in_, in_).leftCols(cols) =
        d.wt.middleCols(p * kPanel, cols);
  }
  if (d.b.size()) {
    bias_ = Mat::Zero(1, static_cast<Eigen::Index>(panels_) * kPanel);
    bias_.leftCols(out_) = d.b;
  }
}

void DenseBatch(const PackedDense& d, const Mat& x, Mat* y) {
  y->resize(x.rows(), d.out());
  DenseBatch(d, x, MatMap(y->data(), y->rows(), y->cols()));
}

void DenseBatch(const PackedDense& d, const ConstMatRef& x, MatMap y) {
  assert(y.rows() == x.rows() && y.cols() == d.out_ && x.cols() == d.in_);
  if (d.bf16_) {
    Bf16PanelRows(d.bf16_panels_, x, y);
    return;
  }
  const int rows = static_cast<int>(x.rows());
  const int x_stride = static_cast<int>(x.outerStride());
  const int y_stride = d.out_;
  // Panel-major: a panel's weights (in x kPanel floats) come from memory
  // once and stay in cache while every row group of the batch uses them.
  for (int p = 0; p < d.panels_; ++p) {
    const float* w = d.panels_w_.data() + static_cast<size_t>(p) * d.in_ * kPanel;
    const float* bias = d.bias_.size() ? d.bias_.data() + static_cast<size_t>(p) * kPanel : nullptr;
    const int cols = std::min(kPanel, d.out_ - p * kPanel);
    for (int r0 = 0; r0 < rows; r0 += kMaxRows) {
      const int r = std::min(kMaxRows, rows - r0);
      kPanelRows[r](w, bias, d.in_, x.data() + static_cast<size_t>(r0) * x_stride, x_stride,
                    y.data() + static_cast<size_t>(r0) * y_stride + p * kPanel, y_stride, cols);
    }
  }
}

}  // namespace pn4d
