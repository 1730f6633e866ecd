// The temporal smoothing loss against a brute-force loop over frames and
// classes, its clamp, and the direction of its gradient.
#include <ATen/ATen.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "train/smoothing.h"

namespace pn4d::train {
namespace {

double BruteForce(const at::Tensor& logits, double tau) {
  const at::Tensor lp = at::log_softmax(logits.to(at::kDouble), -1);
  const auto a = lp.accessor<double, 3>();
  double sum = 0;
  int64_t n = 0;
  for (int64_t b = 0; b < lp.size(0); ++b) {
    for (int64_t t = 1; t < lp.size(1); ++t) {
      for (int64_t c = 0; c < lp.size(2); ++c) {
        const double d = a[b][t][c] - a[b][t - 1][c];
        sum += std::min(d * d, tau * tau);
        ++n;
      }
    }
  }
  return sum / static_cast<double>(n);
}

TEST(SmoothingLossTest, IsTheTruncatedMeanSquaredLogProbabilityChange) {
  at::manual_seed(7);
  const at::Tensor logits = at::randn({3, 9, 5}) * 4.0;
  for (double tau : {0.5, 2.0, 4.0, 100.0}) {
    EXPECT_NEAR(SmoothingLoss(logits, tau).item<double>(), BruteForce(logits, tau), 1e-5)
        << "tau " << tau;
  }
  // The clamp binds: a small tau gives less than the unclamped loss.
  EXPECT_LT(SmoothingLoss(logits, 0.5).item<double>(), SmoothingLoss(logits, 100.0).item<double>());
}

TEST(SmoothingLossTest, IsZeroForAConstantPredictionAndForASingleFrame) {
  const at::Tensor row = at::randn({1, 1, 4});
  EXPECT_EQ(SmoothingLoss(row.expand({2, 6, 4}).contiguous(), 4.0).item<double>(), 0.0);
  EXPECT_EQ(SmoothingLoss(at::randn({2, 1, 4}), 4.0).item<double>(), 0.0);
}

TEST(SmoothingLossTest, PullsEachFrameTowardsItsPredecessorOnly) {
  at::manual_seed(3);
  at::Tensor logits = at::randn({1, 3, 4}).set_requires_grad(true);
  SmoothingLoss(logits, 100.0).backward();
  const at::Tensor g = logits.grad();
  // Frame 0 is only ever the detached predecessor: no gradient.
  EXPECT_EQ(g[0][0].abs().sum().item<double>(), 0.0);
  EXPECT_GT(g[0][1].abs().sum().item<double>(), 0.0);
  EXPECT_GT(g[0][2].abs().sum().item<double>(), 0.0);
  // A change past the clamp has no gradient: the boundary is not smoothed.
  // (Class 0's log-probability moves by ln 2 only, but it is saturated at
  // the second frame, so its gradient is about e^-50.)
  at::Tensor jump = at::zeros({1, 2, 2});
  jump[0][1][0] = 50.0;
  jump.set_requires_grad(true);
  SmoothingLoss(jump, 4.0).backward();
  EXPECT_LT(jump.grad().abs().sum().item<double>(), 1e-12);
}

TEST(SmoothingWeightTest, ScalesWithTheEpisodeLengthOnlyWhenAReferenceIsSet) {
  EXPECT_EQ(SmoothingWeight(0.3, 0, 64), 0.3);
  EXPECT_EQ(SmoothingWeight(0.3, 0, 256), 0.3);
  EXPECT_DOUBLE_EQ(SmoothingWeight(0.3, 128, 128), 0.3);
  EXPECT_DOUBLE_EQ(SmoothingWeight(0.3, 128, 64), 0.15);
  EXPECT_DOUBLE_EQ(SmoothingWeight(0.3, 128, 256), 0.6);
}

}  // namespace
}  // namespace pn4d::train
