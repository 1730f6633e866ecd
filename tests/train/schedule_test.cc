// The learning-rate schedule against hand-worked values.
#include <gtest/gtest.h>

#include "train/schedule.h"

namespace pn4d::train {
namespace {

TEST(ScheduleTest, WarmsUpLinearlyThenFollowsAHalfCosineToTheFloor) {
  const Schedule s{1.0, 0.1, 4, 15};
  EXPECT_DOUBLE_EQ(LearningRate(s, 0), 0.25);
  EXPECT_DOUBLE_EQ(LearningRate(s, 3), 1.0);
  EXPECT_DOUBLE_EQ(LearningRate(s, 4), 1.0);  // cosine start
  // Decay over steps 4..14 (10 intervals): step 9 is half way down.
  EXPECT_NEAR(LearningRate(s, 9), 0.55, 1e-12);
  EXPECT_NEAR(LearningRate(s, 14), 0.1, 1e-12);
  EXPECT_NEAR(LearningRate(s, 100), 0.1, 1e-12);
  for (int64_t k = 5; k < 15; ++k) EXPECT_LT(LearningRate(s, k), LearningRate(s, k - 1));
}

TEST(ScheduleTest, WithoutWarmUpStartsAtThePeak) {
  const Schedule s{2e-3, 0.0, 0, 10};
  EXPECT_DOUBLE_EQ(LearningRate(s, 0), 2e-3);
  EXPECT_NEAR(LearningRate(s, 9), 0.0, 1e-15);
}

}  // namespace
}  // namespace pn4d::train
