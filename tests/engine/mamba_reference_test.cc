// The Mamba block against a naive reference written from the equations in
// docs/design/model.md with plain loops over the raw tensors: the causal
// forward equals one scan; the bidirectional forward equals that scan plus a
// hand-composed scan over the reversed sequence with the backward weights.
#include <gtest/gtest.h>

#include <cmath>
#include <map>

#include "engine/mamba.h"
#include "engine/model_file.h"
#include "engine/weights.h"
#include "tests/engine/test_util.h"

namespace pn4d {
namespace {

using Raw = std::map<std::string, std::vector<float>>;

Raw RawTensors(const proto::ModelFile& f) {
  Raw r;
  for (const auto& t : f.tensors()) {
    std::vector<float> v(t.data().size() / 4);
    std::memcpy(v.data(), t.data().data(), t.data().size());
    r[t.name()] = v;
  }
  return r;
}

double Silu(double v) { return v / (1 + std::exp(-v)); }
double Softplus(double v) { return v > 20 ? v : std::log1p(std::exp(v)); }

// y[t][c] of one direction's scan over xs (T x di), in double precision.
std::vector<std::vector<double>> ReferenceScan(const Raw& w, const std::string& m,
                                               const std::string& sfx,
                                               const std::vector<std::vector<double>>& xs, int di,
                                               int ds, int dc, int r) {
  const int T = static_cast<int>(xs.size());
  const auto& cw = w.at(m + ".conv1d" + sfx + ".weight");
  const auto& cb = w.at(m + ".conv1d" + sfx + ".bias");
  const auto& xw = w.at(m + ".x_proj" + sfx + ".weight");    // [r + 2 ds, di]
  const auto& dtw = w.at(m + ".dt_proj" + sfx + ".weight");  // [di, r]
  const auto& dtb = w.at(m + ".dt_proj" + sfx + ".bias");
  const auto& alog = w.at(m + ".A" + sfx + "_log");
  const auto& dd = w.at(m + ".D" + sfx);
  std::vector<std::vector<double>> y(T, std::vector<double>(di));
  std::vector<double> h(static_cast<size_t>(di) * ds, 0.0);
  for (int t = 0; t < T; ++t) {
    std::vector<double> u(di);
    for (int c = 0; c < di; ++c) {
      double acc = cb[c];
      for (int k = 0; k < dc; ++k) {
        int src = t - dc + 1 + k;
        if (src >= 0) acc += cw[c * dc + k] * xs[src][c];
      }
      u[c] = Silu(acc);
    }
    std::vector<double> proj(r + 2 * ds, 0.0);
    for (int o = 0; o < r + 2 * ds; ++o) {
      for (int c = 0; c < di; ++c) proj[o] += xw[o * di + c] * u[c];
    }
    for (int c = 0; c < di; ++c) {
      double dt = dtb[c];
      for (int k = 0; k < r; ++k) dt += dtw[c * r + k] * proj[k];
      dt = Softplus(dt);
      double acc = 0;
      for (int s = 0; s < ds; ++s) {
        double a = -std::exp(alog[c * ds + s]);
        double& hs = h[c * ds + s];
        hs = std::exp(dt * a) * hs + dt * proj[r + s] * u[c];
        acc += hs * proj[r + ds + s];
      }
      y[t][c] = acc + dd[c] * u[c];
    }
  }
  return y;
}

// The whole block, x + out_proj(gate(y)), with y from one or both directions.
Mat ReferenceBlock(const Raw& w, const ModelConfig& c, const Mat& x, bool bidirectional) {
  const std::string p = "temporal.layers.0";
  const std::string m = p + ".mixer";
  const int T = static_cast<int>(x.rows()), d = c.d_model(), di = DInner(c);
  const int ds = c.mamba().d_state(), dc = c.mamba().d_conv(), r = DtRank(c);
  const auto& nw = w.at(p + ".norm.weight");
  const auto& nb = w.at(p + ".norm.bias");
  const auto& inw = w.at(m + ".in_proj.weight");    // [2 di, d]
  const auto& outw = w.at(m + ".out_proj.weight");  // [d, di]
  std::vector<std::vector<double>> xs(T, std::vector<double>(di)), z = xs;
  for (int t = 0; t < T; ++t) {
    double mean = 0, var = 0;
    for (int k = 0; k < d; ++k) mean += x(t, k);
    mean /= d;
    for (int k = 0; k < d; ++k) var += (x(t, k) - mean) * (x(t, k) - mean);
    var /= d;
    std::vector<double> n(d);
    for (int k = 0; k < d; ++k)
      n[k] = (x(t, k) - mean) / std::sqrt(var + c.norm_eps()) * nw[k] + nb[k];
    for (int o = 0; o < 2 * di; ++o) {
      double acc = 0;
      for (int k = 0; k < d; ++k) acc += inw[o * d + k] * n[k];
      (o < di ? xs[t][o] : z[t][o - di]) = acc;
    }
  }
  auto y = ReferenceScan(w, m, "", xs, di, ds, dc, r);
  if (bidirectional) {
    std::vector<std::vector<double>> rev(xs.rbegin(), xs.rend());
    auto yb = ReferenceScan(w, m, "_b", rev, di, ds, dc, r);
    for (int t = 0; t < T; ++t) {
      for (int ch = 0; ch < di; ++ch) y[t][ch] = 0.5 * (y[t][ch] + yb[T - 1 - t][ch]);
    }
  }
  Mat out(T, d);
  for (int t = 0; t < T; ++t) {
    for (int o = 0; o < d; ++o) {
      double acc = 0;
      for (int ch = 0; ch < di; ++ch) acc += outw[o * di + ch] * y[t][ch] * Silu(z[t][ch]);
      out(t, o) = static_cast<float>(x(t, o) + acc);
    }
  }
  return out;
}

class MambaReference : public ::testing::TestWithParam<bool> {};

TEST_P(MambaReference, BlockMatchesNaiveEquations) {
  const bool bidirectional = GetParam();
  ModelConfig c = testing::SmallConfig(
      "M", 4, bidirectional ? proto::DIRECTION_BIDIRECTIONAL : proto::DIRECTION_CAUSAL);
  proto::ModelFile file = RandomModelFile(c, 21);
  Weights weights;
  ASSERT_TRUE(ValidateModelFile(file, &weights).ok());
  MambaBlock block(c, weights, "temporal.layers.0");
  Raw raw = RawTensors(file);
  for (int T : {1, 3, 9}) {
    Mat x = Mat::Random(T, c.d_model());
    Mat got;
    block.Forward(x, bidirectional, 1, &got);
    Mat want = ReferenceBlock(raw, c, x, bidirectional);
    EXPECT_LT(testing::MaxRelDiff(got, want), 1e-5) << "T=" << T;
  }
}

INSTANTIATE_TEST_SUITE_P(Directions, MambaReference, ::testing::Values(false, true),
                         [](const auto& info) { return info.param ? "bidirectional" : "causal"; });

TEST(MambaBidirectional, ReverseBranchUsesItsOwnWeights) {
  ModelConfig c = testing::SmallConfig("M", 4, proto::DIRECTION_BIDIRECTIONAL);
  proto::ModelFile file = RandomModelFile(c, 5);
  Weights weights;
  ASSERT_TRUE(ValidateModelFile(file, &weights).ok());
  MambaBlock block(c, weights, "temporal.layers.0");
  Mat x = Mat::Random(6, c.d_model());
  Mat causal, bidir;
  block.Forward(x, false, 1, &causal);
  block.Forward(x, true, 1, &bidir);
  // The last frame sees the whole past causally; bidirectionally it also mixes the reverse scan.
  EXPECT_GT(testing::MaxRelDiff(causal, bidir), 1e-4);
}

}  // namespace
}  // namespace pn4d
