#include "engine/bf16.h"

#include <immintrin.h>

#include <algorithm>
#include <cstdlib>
#include <cstring>

#include "engine/nn.h"

// The kernels below are compiled for these extensions whatever the build's
// -march (a portable image build has none of them) and only called once
// CpuSupportsBf16() has said yes.
#define PN4D_BF16_TARGET __attribute__((target("avx512f,avx512bw,avx512vl,avx512bf16")))
// Without -mavx512f on the command line (the portable build), GCC 12 warns
// that the intrinsics' own `__m512 __Y = __Y` placeholder "may be used
// uninitialized" wherever one is inlined into a target-attributed function:
// a false positive inside <immintrin.h>, not about this file's variables.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif

namespace pn4d {

const char* PrecisionName(Precision p) { return p == Precision::kBf16 ? "bf16" : "fp32"; }

bool ParsePrecision(const std::string& name, Precision* p) {
  if (name == "fp32") {
    *p = Precision::kFp32;
  } else if (name == "bf16") {
    *p = Precision::kBf16;
  } else {
    return false;
  }
  return true;
}

bool CpuSupportsBf16() {
  const char* off = std::getenv("PN4D_DISABLE_BF16");
  if (off && *off && std::string(off) != "0") return false;
  static const bool supported = [] {
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
           __builtin_cpu_supports("avx512vl") && __builtin_cpu_supports("avx512bf16");
  }();
  return supported;
}

uint16_t FloatToBf16(float v) {
  uint32_t u;
  std::memcpy(&u, &v, sizeof u);
  const uint32_t exponent = u & 0x7f800000u;
  if (exponent == 0x7f800000u && (u & 0x007fffffu)) {
    return static_cast<uint16_t>((u >> 16) | 0x0040u);  // NaN: keep it, quiet
  }
  if (exponent == 0) return static_cast<uint16_t>((u >> 16) & 0x8000u);  // zero, subnormal
  // Round to nearest, ties to even (may carry into the exponent: correct,
  // up to infinity).
  u += 0x7fffu + ((u >> 16) & 1u);
  return static_cast<uint16_t>(u >> 16);
}

float Bf16ToFloat(uint16_t v) {
  const uint32_t u = static_cast<uint32_t>(v) << 16;
  float f;
  std::memcpy(&f, &u, sizeof f);
  return f;
}

void RoundWeightsToBf16(Dense* d) {
  d->wt = d->wt.unaryExpr([](float v) { return RoundToBf16(v); });
}

// --- the bf16 GEMM (extractor MLPs) -----------------------------------------

namespace {
constexpr int kGemmPanel = 32;   // output columns per panel: two 16-lane vectors
constexpr int kGemmMaxRows = 8;  // rows sharing one load of a panel's weights
}  // namespace

Bf16Weights::Bf16Weights(const Dense& d) : in_(d.in()), out_(d.out()) {
  pairs_ = (in_ + 1) / 2;
  panels_ = (out_ + kGemmPanel - 1) / kGemmPanel;
  packed_.assign(static_cast<size_t>(panels_) * pairs_ * kGemmPanel * 2, 0);
  for (int p = 0; p < panels_; ++p) {
    for (int kp = 0; kp < pairs_; ++kp) {
      uint16_t* dst = packed_.data() + (static_cast<size_t>(p) * pairs_ + kp) * kGemmPanel * 2;
      for (int c = 0; c < kGemmPanel; ++c) {
        const int j = p * kGemmPanel + c;
        if (j >= out_) break;
        for (int h = 0; h < 2; ++h) {
          const int k = 2 * kp + h;
          dst[2 * c + h] = k < in_ ? FloatToBf16(d.wt(k, j)) : 0;
        }
      }
    }
  }
  bias_.assign(static_cast<size_t>(panels_) * kGemmPanel, 0.f);
  for (int j = 0; j < d.b.size(); ++j) bias_[j] = d.b[j];
}

namespace {

// Row r of x (in floats) to bf16 pairs (2 * pairs values, the odd tail zero).
PN4D_BF16_TARGET void RowToBf16(const float* x, int in, int pairs, uint16_t* out) {
  int k = 0;
  for (; k + 16 <= in; k += 16) {
    const __m256bh v = _mm512_cvtneps_pbh(_mm512_loadu_ps(x + k));
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(out + k), (__m256i)v);
  }
  if (k < 2 * pairs) {
    const __mmask16 m = static_cast<__mmask16>((1u << (in - k)) - 1u);
    const __m256bh v = _mm512_cvtneps_pbh(_mm512_maskz_loadu_ps(m, x + k));
    const __mmask16 store = static_cast<__mmask16>((1u << (2 * pairs - k)) - 1u);
    _mm256_mask_storeu_epi16(out + k, store, (__m256i)v);
  }
}

template <int R>
PN4D_BF16_TARGET void GemmPanelRows(const uint16_t* w, const float* bias, int pairs,
                                    const uint16_t* xb, int xb_stride, bool relu, float* y,
                                    int y_stride, int cols) {
  __m512 acc[R][2];
  for (int r = 0; r < R; ++r) acc[r][0] = acc[r][1] = _mm512_setzero_ps();
  for (int kp = 0; kp < pairs; ++kp) {
    const uint16_t* wk = w + static_cast<size_t>(kp) * kGemmPanel * 2;
    const __m512bh w0 = (__m512bh)_mm512_loadu_si512(wk);
    const __m512bh w1 = (__m512bh)_mm512_loadu_si512(wk + 32);
    for (int r = 0; r < R; ++r) {
      int32_t pair;
      std::memcpy(&pair, xb + static_cast<size_t>(r) * xb_stride + 2 * kp, sizeof pair);
      const __m512bh a = (__m512bh)_mm512_set1_epi32(pair);
      acc[r][0] = _mm512_dpbf16_ps(acc[r][0], a, w0);
      acc[r][1] = _mm512_dpbf16_ps(acc[r][1], a, w1);
    }
  }
  const __m512 b0 = _mm512_loadu_ps(bias), b1 = _mm512_loadu_ps(bias + 16);
  const __m512 zero = _mm512_setzero_ps();
  const __mmask16 m0 = static_cast<__mmask16>(cols >= 16 ? 0xffffu : (1u << cols) - 1u);
  const __mmask16 m1 = static_cast<__mmask16>(cols >= 32   ? 0xffffu
                                              : cols <= 16 ? 0u
                                                           : (1u << (cols - 16)) - 1u);
  for (int r = 0; r < R; ++r) {
    __m512 v0 = _mm512_add_ps(acc[r][0], b0), v1 = _mm512_add_ps(acc[r][1], b1);
    if (relu) {
      v0 = _mm512_max_ps(v0, zero);
      v1 = _mm512_max_ps(v1, zero);
    }
    float* out = y + static_cast<size_t>(r) * y_stride;
    _mm512_mask_storeu_ps(out, m0, v0);
    _mm512_mask_storeu_ps(out + 16, m1, v1);
  }
}

using GemmFn = void (*)(const uint16_t*, const float*, int, const uint16_t*, int, bool, float*, int,
                        int);
constexpr GemmFn kGemmRows[kGemmMaxRows + 1] = {
    nullptr,          GemmPanelRows<1>, GemmPanelRows<2>, GemmPanelRows<3>, GemmPanelRows<4>,
    GemmPanelRows<5>, GemmPanelRows<6>, GemmPanelRows<7>, GemmPanelRows<8>};

// The bf16 copy of the activations, one per thread, reused.
thread_local std::vector<uint16_t> t_xb;

}  // namespace

void Bf16Gemm(const Bf16Weights& w, const Mat& x, bool relu, Mat* y) {
  const int rows = static_cast<int>(x.rows());
  const int stride = 2 * w.pairs_;
  std::vector<uint16_t>& xb = t_xb;
  if (xb.size() < static_cast<size_t>(rows) * stride) xb.resize(static_cast<size_t>(rows) * stride);
  for (int r = 0; r < rows; ++r) {
    RowToBf16(x.data() + static_cast<size_t>(r) * w.in_, w.in_, w.pairs_,
              xb.data() + static_cast<size_t>(r) * stride);
  }
  y->resize(rows, w.out_);
  // Row groups outside, panels inside: a group's bf16 rows stay in L1 while
  // every panel (a few KB of weights, in L1 or L2) passes over them.
  for (int r0 = 0; r0 < rows; r0 += kGemmMaxRows) {
    const int r = std::min(kGemmMaxRows, rows - r0);
    for (int p = 0; p < w.panels_; ++p) {
      kGemmRows[r](w.packed_.data() + static_cast<size_t>(p) * w.pairs_ * kGemmPanel * 2,
                   w.bias_.data() + static_cast<size_t>(p) * kGemmPanel, w.pairs_,
                   xb.data() + static_cast<size_t>(r0) * stride, stride, relu,
                   y->data() + static_cast<size_t>(r0) * w.out_ + p * kGemmPanel, w.out_,
                   std::min(kGemmPanel, w.out_ - p * kGemmPanel));
    }
  }
}

// --- bf16-stored weights, float32 arithmetic (the temporal B-row kernel) ----

namespace {
constexpr int kPanelRowsMax = 6;  // 6 rows x 4 accumulators + 4 weight vectors
}  // namespace

Bf16Panels PackBf16Panels(const Dense& d) {
  Bf16Panels p;
  p.in = d.in();
  p.out = d.out();
  p.panels = (p.out + Bf16Panels::kPanel - 1) / Bf16Panels::kPanel;
  p.w.assign(static_cast<size_t>(p.panels) * p.in * Bf16Panels::kPanel, 0);
  for (int q = 0; q < p.panels; ++q) {
    for (int k = 0; k < p.in; ++k) {
      uint16_t* dst = p.w.data() + (static_cast<size_t>(q) * p.in + k) * Bf16Panels::kPanel;
      for (int c = 0; c < Bf16Panels::kPanel; ++c) {
        const int j = q * Bf16Panels::kPanel + c;
        if (j < p.out) dst[c] = FloatToBf16(d.wt(k, j));
      }
    }
  }
  if (d.b.size()) {
    p.bias.assign(static_cast<size_t>(p.panels) * Bf16Panels::kPanel, 0.f);
    for (int j = 0; j < p.out; ++j) p.bias[j] = d.b[j];
  }
  return p;
}

namespace {

PN4D_BF16_TARGET inline __m512 Widen(const uint16_t* w) {
  const __m512i v = _mm512_cvtepu16_epi32(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(w)));
  return _mm512_castsi512_ps(_mm512_slli_epi32(v, 16));
}

template <int R>
PN4D_BF16_TARGET void WidenPanelRows(const uint16_t* w, const float* bias, int in, const float* x,
                                     int x_stride, float* y, int y_stride, int cols) {
  __m512 acc[R][4];
  for (int r = 0; r < R; ++r) {
    for (int q = 0; q < 4; ++q) acc[r][q] = _mm512_setzero_ps();
  }
  for (int k = 0; k < in; ++k) {
    const uint16_t* wk = w + static_cast<size_t>(k) * Bf16Panels::kPanel;
    const __m512 w0 = Widen(wk), w1 = Widen(wk + 16), w2 = Widen(wk + 32), w3 = Widen(wk + 48);
    for (int r = 0; r < R; ++r) {
      const __m512 xv = _mm512_set1_ps(x[static_cast<size_t>(r) * x_stride + k]);
      acc[r][0] = _mm512_fmadd_ps(xv, w0, acc[r][0]);
      acc[r][1] = _mm512_fmadd_ps(xv, w1, acc[r][1]);
      acc[r][2] = _mm512_fmadd_ps(xv, w2, acc[r][2]);
      acc[r][3] = _mm512_fmadd_ps(xv, w3, acc[r][3]);
    }
  }
  __mmask16 mask[4];
  for (int q = 0; q < 4; ++q) {
    const int n = std::clamp(cols - 16 * q, 0, 16);
    mask[q] = static_cast<__mmask16>(n == 16 ? 0xffffu : (1u << n) - 1u);
  }
  for (int r = 0; r < R; ++r) {
    float* out = y + static_cast<size_t>(r) * y_stride;
    for (int q = 0; q < 4; ++q) {
      __m512 v = acc[r][q];
      if (bias) v = _mm512_add_ps(v, _mm512_loadu_ps(bias + 16 * q));
      _mm512_mask_storeu_ps(out + 16 * q, mask[q], v);
    }
  }
}

using WidenFn = void (*)(const uint16_t*, const float*, int, const float*, int, float*, int, int);
constexpr WidenFn kWidenRows[kPanelRowsMax + 1] = {
    nullptr,           WidenPanelRows<1>, WidenPanelRows<2>, WidenPanelRows<3>,
    WidenPanelRows<4>, WidenPanelRows<5>, WidenPanelRows<6>};

}  // namespace

void Bf16PanelRows(const Bf16Panels& p, const ConstMatRef& x, MatMap y) {
  const int rows = static_cast<int>(x.rows());
  const int x_stride = static_cast<int>(x.outerStride());
  // Panel-major, as the float32 kernel: a panel's weights come from memory
  // once per batch.
  for (int q = 0; q < p.panels; ++q) {
    const uint16_t* w = p.w.data() + static_cast<size_t>(q) * p.in * Bf16Panels::kPanel;
    const float* bias = p.bias.empty() ? nullptr : p.bias.data() + q * Bf16Panels::kPanel;
    const int cols = std::min(Bf16Panels::kPanel, p.out - q * Bf16Panels::kPanel);
    for (int r0 = 0; r0 < rows; r0 += kPanelRowsMax) {
      const int r = std::min(kPanelRowsMax, rows - r0);
      kWidenRows[r](w, bias, p.in, x.data() + static_cast<size_t>(r0) * x_stride, x_stride,
                    y.data() + static_cast<size_t>(r0) * p.out + q * Bf16Panels::kPanel, p.out,
                    cols);
    }
  }
}

}  // namespace pn4d
