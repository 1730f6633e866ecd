// The bf16 option (engine/bf16.h, docs/design/precision.md) against
// independent references:
// - rounding: against the hardware's own conversion (VCVTNEPS2BF16) and
//   against the definition (the nearer of the two neighbouring bf16 values,
//   ties to even);
// - the bf16 GEMM: against a double-precision product of the same rounded
//   operands, within float32 accumulation's error bound;
// - the bf16-stored B-row kernel: bit-identical to a scalar std::fma loop
//   over the widened weights;
// - a whole model: bf16 stepping equals the bf16 causal forward (invariant
//   1), stays close to float32, and a CPU without BF16 is refused.
#include <gtest/gtest.h>
#include <immintrin.h>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <random>

#include "engine/bf16.h"
#include "engine/dense_batch.h"
#include "engine/model.h"
#include "engine/nn.h"
#include "tests/engine/test_util.h"

// The portable build's false positive on target-attributed intrinsics
// (engine/bf16.cc says more).
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif

namespace pn4d {
namespace {

uint32_t Bits(float v) {
  uint32_t u;
  std::memcpy(&u, &v, sizeof u);
  return u;
}
float FromBits(uint32_t u) {
  float v;
  std::memcpy(&v, &u, sizeof v);
  return v;
}

__attribute__((target("avx512f,avx512bw,avx512vl,avx512bf16"))) void HardwareBf16(const float* in,
                                                                                  uint16_t* out) {
  const __m256bh v = _mm512_cvtneps_pbh(_mm512_loadu_ps(in));
  _mm256_storeu_si256(reinterpret_cast<__m256i*>(out), (__m256i)v);
}

TEST(Bf16Rounding, EqualsTheHardwareConversion) {
  if (!CpuSupportsBf16()) GTEST_SKIP() << "this CPU has no AVX-512 BF16";
  std::mt19937 rng(11);
  std::vector<float> values = {0.f,
                               -0.f,
                               1.f,
                               FromBits(0x3f808000u),  // a tie, even below: stays
                               FromBits(0x3f818000u),  // a tie, odd below: rounds up
                               FromBits(0x7f7fffffu),  // largest float: rounds to infinity
                               INFINITY,
                               -INFINITY,
                               FromBits(0x00000001u),  // subnormals
                               FromBits(0x807fffffu),
                               FromBits(0x00800000u)};  // smallest normal
  for (int i = 0; i < 200000; ++i) values.push_back(FromBits(rng()));
  while (values.size() % 16) values.push_back(1.f);
  std::vector<uint16_t> hw(values.size());
  for (size_t i = 0; i < values.size(); i += 16) HardwareBf16(&values[i], &hw[i]);
  int nan_seen = 0;
  for (size_t i = 0; i < values.size(); ++i) {
    const uint16_t mine = FloatToBf16(values[i]);
    if (std::isnan(values[i])) {
      ++nan_seen;
      EXPECT_TRUE(std::isnan(Bf16ToFloat(mine))) << std::hex << Bits(values[i]);
      EXPECT_TRUE(std::isnan(Bf16ToFloat(hw[i])));
      continue;
    }
    ASSERT_EQ(mine, hw[i]) << "input bits 0x" << std::hex << Bits(values[i]);
  }
  EXPECT_GT(nan_seen, 0);  // random bit patterns include NaNs
}

TEST(Bf16Rounding, IsTheNearestBf16TiesToEven) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(-1000.f, 1000.f);
  for (int i = 0; i < 100000; ++i) {
    const float v = i < 50000 ? u(rng) : FromBits((rng() & 0x3fffffffu) | 0x00800000u);
    const uint32_t below = Bits(v) & 0xffff0000u;  // truncation, towards zero
    const float lo = FromBits(below), hi = FromBits(below + 0x10000u);
    const double dlo = std::abs(double(v) - lo), dhi = std::abs(double(hi) - v);
    const float expect = dlo < dhi ? lo : dhi < dlo ? hi : ((below >> 16) & 1 ? hi : lo);
    ASSERT_EQ(Bits(RoundToBf16(v)), Bits(expect)) << "input bits 0x" << std::hex << Bits(v);
  }
}

Dense RandomDense(int in, int out, bool bias, uint64_t seed) {
  std::mt19937 rng(static_cast<uint32_t>(seed));
  std::normal_distribution<float> n(0.f, 1.f / std::sqrt(static_cast<float>(in)));
  Dense d;
  d.wt = Mat::NullaryExpr(in, out, [&] { return n(rng); });
  if (bias) d.b = RowVec::NullaryExpr(out, [&] { return n(rng); });
  return d;
}

Mat RandomRows(int rows, int cols, uint64_t seed) {
  std::mt19937 rng(static_cast<uint32_t>(seed));
  std::normal_distribution<float> n(0.f, 1.f);
  return Mat::NullaryExpr(rows, cols, [&] { return n(rng); });
}

TEST(Bf16Gemm, MatchesADoubleProductOfTheRoundedOperands) {
  if (!CpuSupportsBf16()) GTEST_SKIP() << "this CPU has no AVX-512 BF16";
  struct Shape {
    int rows, in, out;
  };
  // The small preset's layers (32x32, 32x64, 64x64, 64x128, 131x128, ...),
  // odd widths, outputs that fill no panel, row counts around the group size.
  const Shape shapes[] = {{1024, 32, 32}, {1024, 32, 64}, {64, 131, 128}, {64, 256, 256}, {7, 3, 5},
                          {9, 17, 33},    {8, 8, 16},     {13, 64, 70},   {1, 1, 1}};
  uint64_t seed = 1;
  for (const Shape& sh : shapes) {
    for (bool relu : {false, true}) {
      const Dense d = RandomDense(sh.in, sh.out, /*bias=*/sh.in % 2 == 0, seed++);
      const Mat x = RandomRows(sh.rows, sh.in, seed++);
      Mat y;
      Bf16Gemm(Bf16Weights(d), x, relu, &y);
      ASSERT_EQ(y.rows(), sh.rows);
      ASSERT_EQ(y.cols(), sh.out);
      for (int r = 0; r < sh.rows; ++r) {
        for (int j = 0; j < sh.out; ++j) {
          double ref = d.b.size() ? d.b[j] : 0.0, abs_sum = std::abs(ref);
          for (int k = 0; k < sh.in; ++k) {
            const double p = double(RoundToBf16(x(r, k))) * RoundToBf16(d.wt(k, j));
            ref += p;
            abs_sum += std::abs(p);
          }
          if (relu) ref = std::max(ref, 0.0);
          // float32 accumulation of `in` exact products: |error| <= in * u * sum|p|.
          const double bound = (sh.in + 2) * 6e-8 * abs_sum + 1e-30;
          ASSERT_LE(std::abs(y(r, j) - ref), bound)
              << "rows " << sh.rows << " in " << sh.in << " out " << sh.out << " at (" << r << ", "
              << j << ")";
        }
      }
    }
  }
}

TEST(Bf16Gemm, ARowsResultDoesNotDependOnTheRowsAroundIt) {
  if (!CpuSupportsBf16()) GTEST_SKIP() << "this CPU has no AVX-512 BF16";
  const Dense d = RandomDense(64, 128, true, 3);
  const Bf16Weights w(d);
  const Mat x = RandomRows(1024, 64, 4);
  Mat all, one;
  Bf16Gemm(w, x, true, &all);
  for (int r : {0, 5, 7, 8, 1023}) {
    Bf16Gemm(w, Mat(x.row(r)), true, &one);
    EXPECT_EQ(std::memcmp(one.data(), all.row(r).data(), sizeof(float) * 128), 0) << "row " << r;
  }
}

TEST(Bf16PanelRows, EqualsAScalarFmaLoopOverTheWidenedWeights) {
  if (!CpuSupportsBf16()) GTEST_SKIP() << "this CPU has no AVX-512 BF16";
  struct Shape {
    int in, out;
    bool bias;
  };
  const Shape shapes[] = {
      {256, 1024, false}, {512, 256, false}, {48, 12, true}, {7, 65, true}, {1, 1, true}};
  uint64_t seed = 20;
  for (const Shape& sh : shapes) {
    Dense d = RandomDense(sh.in, sh.out, sh.bias, seed++);
    RoundWeightsToBf16(&d);
    const PackedDense packed(d, Precision::kBf16);
    for (int rows : {1, 2, 6, 7, 13}) {
      const Mat x = RandomRows(rows, sh.in, seed++);
      Mat y;
      DenseBatch(packed, x, &y);
      for (int r = 0; r < rows; ++r) {
        for (int j = 0; j < sh.out; ++j) {
          float acc = 0.f;
          for (int k = 0; k < sh.in; ++k) acc = std::fma(x(r, k), d.wt(k, j), acc);
          if (sh.bias) acc += d.b[j];
          ASSERT_EQ(Bits(y(r, j)), Bits(acc)) << "in " << sh.in << " out " << sh.out << " rows "
                                              << rows << " at (" << r << ", " << j << ")";
        }
      }
    }
  }
}

TEST(Bf16Model, SteppingEqualsTheCausalForward) {
  if (!CpuSupportsBf16()) GTEST_SKIP() << "this CPU has no AVX-512 BF16";
  auto model =
      testing::RandomModel(testing::SmallConfig("MTMT", 4), 9, LoadOptions{Precision::kBf16});
  ASSERT_EQ(model->precision(), Precision::kBf16);
  const int n = model->config().num_points();
  const std::vector<PointCloud> seq = testing::RandomSequence(13, n, 3);
  SequenceOutput whole;
  ASSERT_TRUE(model->Forward(seq, StepRequest{}, RunOptions{}, &whole, 5).ok());
  OnlineSession s = model->NewSession(5);
  for (size_t t = 0; t < seq.size(); ++t) {
    FrameOutput step;
    ASSERT_TRUE(model->Step(&s, seq[t].data(), n, StepRequest{}, RunOptions{}, &step).ok());
    EXPECT_LT(testing::MaxRelDiff(step.feature, whole.frames[t].feature), 1e-4) << "t=" << t;
    EXPECT_LT(testing::MaxRelDiff(step.action_probs, whole.frames[t].action_probs), 1e-4);
  }
}

TEST(Bf16Model, StaysCloseToFloat32) {
  if (!CpuSupportsBf16()) GTEST_SKIP() << "this CPU has no AVX-512 BF16";
  ModelConfig c;
  ASSERT_TRUE(LoadPreset("small", &c).ok());
  auto fp32 = testing::RandomModel(c, 4);
  auto bf16 = testing::RandomModel(c, 4, LoadOptions{Precision::kBf16});
  const int n = c.num_points();
  const std::vector<PointCloud> seq = testing::RandomSequence(20, n, 8);
  OnlineSession a = fp32->NewSession(1), b = bf16->NewSession(1);
  double worst = 0.0;
  for (const PointCloud& f : seq) {
    FrameOutput oa, ob;
    ASSERT_TRUE(fp32->Step(&a, f.data(), n, {}, RunOptions{}, &oa).ok());
    ASSERT_TRUE(bf16->Step(&b, f.data(), n, {}, RunOptions{}, &ob).ok());
    worst = std::max(worst, testing::MaxRelDiff(oa.feature, ob.feature));
    // Not the same bits: the weights and the MLPs' activations are rounded.
    EXPECT_FALSE(oa.feature == ob.feature);
  }
  // bf16 keeps 8 significant bits (relative error 2^-9 per value); through
  // the extractor and 10 layers the feature moves by a few percent at most.
  // A kernel that read the wrong weights would move it by O(1).
  EXPECT_LT(worst, 0.05);
}

TEST(Bf16Model, ACpuWithoutBf16IsRefusedWithTheReason) {
  setenv("PN4D_DISABLE_BF16", "1", 1);
  std::unique_ptr<Model> m;
  Status s = Model::FromModelFile(RandomModelFile(testing::SmallConfig("MT"), 1), &m,
                                  LoadOptions{Precision::kBf16});
  unsetenv("PN4D_DISABLE_BF16");
  EXPECT_EQ(s.code(), Status::Code::kUnsupported);
  EXPECT_NE(s.message().find("avx512_bf16"), std::string::npos) << s.ToString();
  EXPECT_NE(s.message().find("use precision fp32"), std::string::npos) << s.ToString();
  EXPECT_EQ(m, nullptr);
  // float32 loads anywhere.
  EXPECT_TRUE(Model::FromModelFile(RandomModelFile(testing::SmallConfig("MT"), 1), &m).ok());
}

TEST(Bf16Model, TheFingerprintTellsThePrecisionsApart) {
  if (!CpuSupportsBf16()) GTEST_SKIP() << "this CPU has no AVX-512 BF16";
  const ModelConfig c = testing::SmallConfig("MT");
  auto fp32 = testing::RandomModel(c, 2);
  auto fp32_again = testing::RandomModel(c, 3);
  auto bf16 = testing::RandomModel(c, 2, LoadOptions{Precision::kBf16});
  EXPECT_EQ(fp32->fingerprint(), ConfigFingerprint(c));  // fp32 replicas: as before
  EXPECT_EQ(fp32->fingerprint(), fp32_again->fingerprint());
  EXPECT_NE(fp32->fingerprint(), bf16->fingerprint());
}

TEST(Precision, NamesParseBack) {
  for (Precision p : {Precision::kFp32, Precision::kBf16}) {
    Precision back;
    ASSERT_TRUE(ParsePrecision(PrecisionName(p), &back));
    EXPECT_EQ(back, p);
  }
  Precision p;
  EXPECT_FALSE(ParsePrecision("int8", &p));
}

}  // namespace
}  // namespace pn4d
