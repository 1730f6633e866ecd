// Class weights of the cross-entropy against hand-worked values, and the
// label counts they come from.
#include <gtest/gtest.h>

#include <cmath>

#include "train/class_weights.h"

namespace pn4d::train {
namespace {

TEST(ClassWeightsTest, InverseRootFrequencyWithAMeanSampleWeightOfOne) {
  const std::vector<int64_t> counts = {300, 100, 0, 25};
  const std::vector<double> w = ClassWeights(counts, 0.5);
  ASSERT_EQ(w.size(), 4u);
  // Before scaling: 1, sqrt(3), (absent), sqrt(12); the scale makes
  // sum(n_c w_c) / sum(n_c) = 1.
  const double scale = 425.0 / (300.0 + 100.0 * std::sqrt(3.0) + 25.0 * std::sqrt(12.0));
  EXPECT_NEAR(w[0], scale, 1e-12);
  EXPECT_NEAR(w[1], scale * std::sqrt(3.0), 1e-12);
  EXPECT_DOUBLE_EQ(w[2], 1.0);  // no sample: any weight is the same loss
  EXPECT_NEAR(w[3], scale * std::sqrt(12.0), 1e-12);
  EXPECT_NEAR((300 * w[0] + 100 * w[1] + 25 * w[3]) / 425.0, 1.0, 1e-12);
}

TEST(ClassWeightsTest, PowerZeroIsUnweightedAndPowerOneIsInverseFrequency) {
  for (double v : ClassWeights({5, 50, 500}, 0.0)) EXPECT_DOUBLE_EQ(v, 1.0);
  const std::vector<double> w = ClassWeights({5, 50, 500}, 1.0);
  EXPECT_NEAR(w[0] / w[2], 100.0, 1e-9);
  EXPECT_NEAR(w[1] / w[2], 10.0, 1e-9);
  EXPECT_TRUE(ClassWeights({}, 0.5).empty());
  for (double v : ClassWeights({0, 0}, 0.5)) EXPECT_DOUBLE_EQ(v, 1.0);
}

TEST(ClassWeightsTest, CountsTheChosenEpisodesLabelsOfTheTasksKind) {
  std::vector<datasets::Episode> episodes(3);
  episodes[0].action_labels = {0, 0, 1, 2};
  episodes[0].point_labels = {{0, 1}, {1, 1}, {2, 2}, {0, 0}};
  episodes[0].clip_label = 1;
  episodes[1].action_labels = {2, 2, 2, 2};  // not chosen
  episodes[1].clip_label = 0;
  episodes[2].action_labels = {1, 1, 5, -1};  // 5 and -1 are outside [0, 3)
  episodes[2].clip_label = -1;
  const std::vector<int64_t> chosen = {0, 2};
  EXPECT_EQ(CountLabels(episodes, chosen, LabelKind::kFrame, 3), (std::vector<int64_t>{2, 3, 1}));
  EXPECT_EQ(CountLabels(episodes, chosen, LabelKind::kPoint, 3), (std::vector<int64_t>{3, 3, 2}));
  EXPECT_EQ(CountLabels(episodes, chosen, LabelKind::kClip, 2), (std::vector<int64_t>{0, 1}));
}

}  // namespace
}  // namespace pn4d::train
