// bfloat16 (bf16) arithmetic for the engine's reduced-precision option
// (docs/design/precision.md).
//
// bf16 keeps float32's 8-bit exponent and 7 of its 23 mantissa bits, so a
// value converts by keeping the top 16 bits, rounded to nearest even. Two
// uses, both selected by Precision::kBf16 at model load:
// - weights stored as bf16 and widened to float32 in registers (the temporal
//   stack's B-row kernel, engine/dense_batch.h): the arithmetic stays
//   float32, the weight traffic halves;
// - a GEMM on bf16 activations and weights with float32 accumulation
//   (Bf16Gemm, below: AVX-512 BF16's VDPBF16PS, 32 products per
//   instruction, twice the float32 FMA rate), for the extractor's shared
//   MLPs, which are compute-bound.
// The kernels are compiled for AVX-512 F/BW/VL/BF16 whatever the build's
// -march, and run only where CpuSupportsBf16() says the CPU has them; the
// model refuses to load in bf16 elsewhere (Model::FromModelFile).
// Pure functions and immutable packed weights: safe from any thread.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "common/tensor.h"

namespace pn4d {

struct Dense;

enum class Precision {
  kFp32,  // the reference path
  kBf16,  // bf16 weights everywhere it pays, bf16 activations in the extractor's MLPs
};
const char* PrecisionName(Precision p);
// "fp32" or "bf16"; false for anything else.
bool ParsePrecision(const std::string& name, Precision* p);

// Whether this CPU has AVX-512 F, BW, VL and BF16 (checked once). The
// environment variable PN4D_DISABLE_BF16=1 makes it say no, so that what a
// CPU without them does (refuse bf16 at load) can be seen on one that has
// them.
bool CpuSupportsBf16();

// float32 -> bf16, round to nearest even; subnormals flush to (signed) zero
// and NaN stays NaN, as VCVTNEPS2BF16 does, so that weights rounded here
// equal activations rounded by the instruction.
uint16_t FloatToBf16(float v);
float Bf16ToFloat(uint16_t v);
inline float RoundToBf16(float v) { return Bf16ToFloat(FloatToBf16(v)); }
// Every weight of `d` rounded to bf16 (the bias stays float32).
void RoundWeightsToBf16(Dense* d);

// A linear layer's weights packed for Bf16Gemm: column panels of 32, each
// [in/2 pairs][32 columns][2] bf16, so that one 512-bit load is two inputs'
// weights for 32 outputs (the operand layout of VDPBF16PS).
class Bf16Weights {
 public:
  Bf16Weights() = default;
  explicit Bf16Weights(const Dense& d);  // rounds d's weights to bf16
  int in() const { return in_; }
  int out() const { return out_; }

 private:
  friend void Bf16Gemm(const Bf16Weights& w, const Mat& x, bool relu, Mat* y);
  int in_ = 0, out_ = 0, pairs_ = 0, panels_ = 0;
  std::vector<uint16_t> packed_;
  std::vector<float> bias_;  // panels_ * 32, zero-padded
};

// y (rows x w.out()) = act(bf16(x) W^T + b): x's rows rounded to bf16, the
// products summed in float32, act = ReLU when `relu`. Each output element is
// computed by the same instructions wherever its row sits, so a row's result
// does not depend on the rows around it. Requires CpuSupportsBf16().
void Bf16Gemm(const Bf16Weights& w, const Mat& x, bool relu, Mat* y);

// Weights of the B-row kernel stored as bf16: [panel][in][64 columns], with
// the float32 bias padded to the panels (engine/dense_batch.h uses it).
struct Bf16Panels {
  static constexpr int kPanel = 64;
  int in = 0, out = 0, panels = 0;
  std::vector<uint16_t> w;
  std::vector<float> bias;  // empty: no bias
};
Bf16Panels PackBf16Panels(const Dense& d);  // d's weights must already be bf16 values
// y (rows x p.out) = x W^T + b with W widened from bf16: acc = 0;
// acc = fma(x[k], w[k][j], acc) for k in order; y = acc + b, for every row
// alike (so B rows give each row's B = 1 result). Requires CpuSupportsBf16().
// `y` must have x's rows and p.out columns.
void Bf16PanelRows(const Bf16Panels& p, const ConstMatRef& x, MatMap y);

}  // namespace pn4d
