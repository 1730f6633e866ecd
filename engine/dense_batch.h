// Linear layers for the online step, over a batch of rows (one per stream).
//
// The weights are packed once at load time into column panels, so that a
// batch of B rows reads every weight once (the online step is memory-bound:
// batching B streams divides that traffic by B). Every output element is
// computed by the same sequence of operations whatever B is and wherever its
// row sits in the batch: acc = 0; acc = fma(x[k], w[k][j], acc) for k in
// order; y = acc + b. So a row's result is bit-identical at any batch size,
// which is what makes Model::StepBatch equal to stepping streams one at a
// time (tests/engine/step_batch_test.cc).
// Immutable after construction; any number of threads may run DenseBatch.
#pragma once

#include "common/tensor.h"
#include "engine/bf16.h"
#include "engine/nn.h"

namespace pn4d {

class PackedDense {
 public:
  PackedDense() = default;
  // kBf16 stores the weights as bf16 (they must already be bf16 values:
  // RoundWeightsToBf16), widened to float32 in registers: the same
  // arithmetic on half the weight traffic.
  explicit PackedDense(const Dense& d, Precision precision = Precision::kFp32);

  int in() const { return in_; }
  int out() const { return out_; }

 private:
  friend void DenseBatch(const PackedDense& d, const ConstMatRef& x, MatMap y);
  int in_ = 0, out_ = 0, panels_ = 0;
  Mat panels_w_;  // panels_ * in_ rows of kPanel floats: panel p, row k = w[k][p*kPanel ...]
  Mat bias_;      // 1 x panels_ * kPanel, zero-padded; empty: no bias
  bool bf16_ = false;
  Bf16Panels bf16_panels_;  // the weights when bf16_ (panels_w_ then empty)
};

// y (rows x d.out()) = x (rows x d.in()) W^T + b. `y` must have x's rows
// and d.out() columns.
void DenseBatch(const PackedDense& d, const ConstMatRef& x, MatMap y);
// The same into a Mat, resized to x.rows() x d.out().
void DenseBatch(const PackedDense& d, const Mat& x, Mat* y);

}  // namespace pn4d
