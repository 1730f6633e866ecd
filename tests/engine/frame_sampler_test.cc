#include "engine/frame_sampler.h"

#include <gtest/gtest.h>

#include <cmath>
#include <set>

#include "tests/engine/test_util.h"

namespace pn4d {
namespace {

std::set<std::tuple<float, float, float>> AsSet(const PointCloud& p) {
  std::set<std::tuple<float, float, float>> s;
  for (int i = 0; i < p.rows(); ++i) s.insert({p(i, 0), p(i, 1), p(i, 2)});
  return s;
}

TEST(ResampleFrame, DropsAndCountsNonFinitePoints) {
  PointCloud p = testing::RandomCloud(10, 1);
  p(2, 0) = NAN;
  p(5, 2) = INFINITY;
  p(7, 1) = -INFINITY;
  PointCloud out;
  ResampleInfo info;
  ASSERT_TRUE(ResampleFrame(p.data(), 10, 7, 3, &out, &info).ok());
  EXPECT_EQ(info.points_in, 10);
  EXPECT_EQ(info.points_invalid, 3);
  EXPECT_TRUE(out.allFinite());
  EXPECT_EQ(out.rows(), 7);
}

TEST(ResampleFrame, RejectsAFrameWithNoFinitePoint) {
  PointCloud p = PointCloud::Constant(4, 3, NAN);
  PointCloud out = PointCloud::Zero(2, 3);
  Status s = ResampleFrame(p.data(), 4, 8, 0, &out, nullptr);
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("no finite point"), std::string::npos) << s.message();
  EXPECT_EQ(out.rows(), 2);  // untouched
  EXPECT_FALSE(ResampleFrame(p.data(), 0, 8, 0, &out, nullptr).ok());
}

TEST(ResampleFrame, DownsamplesToADistinctSubsetDeterministically) {
  PointCloud p = testing::RandomCloud(5000, 2);
  PointCloud a, b, c;
  ASSERT_TRUE(ResampleFrame(p.data(), 5000, 256, 42, &a, nullptr).ok());
  ASSERT_TRUE(ResampleFrame(p.data(), 5000, 256, 42, &b, nullptr).ok());
  ASSERT_TRUE(ResampleFrame(p.data(), 5000, 256, 43, &c, nullptr).ok());
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
  auto all = AsSet(p);
  auto sub = AsSet(a);
  EXPECT_EQ(sub.size(), 256u);  // no repetition when downsampling
  for (const auto& q : sub) EXPECT_TRUE(all.count(q));
}

TEST(ResampleFrame, UpsamplesWithRepetitionKeepingEveryPoint) {
  PointCloud p = testing::RandomCloud(3, 4);
  PointCloud out;
  ASSERT_TRUE(ResampleFrame(p.data(), 3, 10, 9, &out, nullptr).ok());
  EXPECT_EQ(out.rows(), 10);
  EXPECT_EQ(out.topRows(3), p);  // the originals first, in order
  EXPECT_EQ(AsSet(out), AsSet(p));
}

TEST(ResampleFrame, ExactCountKeepsOrder) {
  PointCloud p = testing::RandomCloud(16, 5);
  PointCloud out;
  ASSERT_TRUE(ResampleFrame(p.data(), 16, 16, 1, &out, nullptr).ok());
  EXPECT_EQ(out, p);
}

TEST(FrameSeed, DiffersPerFrameAndStream) {
  EXPECT_NE(FrameSeed(1, 0), FrameSeed(1, 1));
  EXPECT_NE(FrameSeed(1, 0), FrameSeed(2, 0));
  EXPECT_EQ(FrameSeed(5, 9), FrameSeed(5, 9));
}

}  // namespace
}  // namespace pn4d
