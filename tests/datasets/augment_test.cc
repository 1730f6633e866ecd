// Augmentations against their definitions: the flip mirrors x about the
// first frame's centre, jitter stays within its clip with the right spread,
// the scale is about the first frame's centre and within [0.8, 1.2].
#include "datasets/augment.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "datasets/rng.h"

namespace pn4d::datasets {
namespace {

Episode MakeEpisode() {
  Episode e;
  Rng rng(1);
  for (int f = 0; f < 4; ++f) {
    PointCloud p(200, 3);
    for (int i = 0; i < 200; ++i) {
      p.row(i) << rng.Uniform(-0.5f, 0.5f) + 0.1f * f, rng.Uniform(0, 1), rng.Uniform(0, 0.3f);
    }
    e.frames.push_back(p);
    e.action_labels.push_back(f);
  }
  e.centers = FrameCenters(e.frames);
  return e;
}

TEST(Augment, FlipMirrorsXAboutTheFirstFrameCentre) {
  AugmentOptions o;
  o.flip_probability = 1;
  o.scale_min = o.scale_max = 1;
  const Episode before = MakeEpisode();
  Episode after = before;
  AugmentEpisode(o, 5, &after);
  const float cx = before.frames[0].col(0).mean();
  for (int f = 0; f < 4; ++f) {
    for (int i = 0; i < 200; ++i) {
      EXPECT_NEAR(after.frames[f](i, 0), 2 * cx - before.frames[f](i, 0), 1e-5);
      EXPECT_NEAR(after.frames[f](i, 1), before.frames[f](i, 1), 1e-6);
      EXPECT_NEAR(after.frames[f](i, 2), before.frames[f](i, 2), 1e-6);
    }
  }
  EXPECT_EQ(after.action_labels, before.action_labels);
  EXPECT_TRUE(after.centers.isApprox(FrameCenters(after.frames)));
}

TEST(Augment, JitterIsClippedGaussian) {
  AugmentOptions o;
  o.flip_probability = 0;
  o.scale_min = o.scale_max = 1;
  const Episode before = MakeEpisode();
  Episode after = before;
  AugmentEpisode(o, 9, &after);
  double sum2 = 0;
  int count = 0;
  for (int f = 0; f < 4; ++f) {
    const PointCloud d = after.frames[f] - before.frames[f];
    for (Eigen::Index i = 0; i < d.size(); ++i) {
      const float v = d.data()[i];
      EXPECT_LE(std::abs(v), 0.05f + 1e-6f);
      sum2 += static_cast<double>(v) * v;
      ++count;
    }
  }
  EXPECT_NEAR(std::sqrt(sum2 / count), 0.01, 0.001);  // 2400 samples: a few % error
}

TEST(Augment, ScaleAboutTheFirstFrameCentre) {
  AugmentOptions o;
  o.flip_probability = 0;
  o.jitter_sigma = 0;
  const Episode before = MakeEpisode();
  const Eigen::RowVector3f c = before.frames[0].colwise().mean();
  for (uint64_t seed = 0; seed < 20; ++seed) {
    Episode after = before;
    AugmentEpisode(o, seed, &after);
    // s from any coordinate of any frame, then every point must agree.
    const float s = (after.frames[2](7, 1) - c.y()) / (before.frames[2](7, 1) - c.y());
    EXPECT_GE(s, 0.8f - 1e-4f);
    EXPECT_LE(s, 1.2f + 1e-4f);
    const PointCloud want = ((before.frames[3].rowwise() - c) * s).rowwise() + c;
    EXPECT_TRUE(after.frames[3].isApprox(want, 1e-4f)) << "seed " << seed;
  }
}

TEST(Augment, SameSeedSameResult) {
  Episode a = MakeEpisode(), b = MakeEpisode(), c = MakeEpisode();
  AugmentEpisode({}, 11, &a);
  AugmentEpisode({}, 11, &b);
  AugmentEpisode({}, 12, &c);
  EXPECT_EQ(a.frames[1], b.frames[1]);
  EXPECT_NE(a.frames[1], c.frames[1]);
}

// The warp replays the whole episode: first frame to last, never backwards,
// at the asked length; with no variation the speed is constant (equal
// steps within rounding); with variation the steps differ within the
// episode, and each step stays within the variation's bounds.
TEST(TimeWarp, CoversTheEpisodeInOrderAtTheAskedLength) {
  for (int source : {2, 64, 128, 256}) {
    for (int target : {2, 37, 64, 128, 300}) {
      for (float variation : {0.0f, 0.3f, 0.7f}) {
        const std::vector<int> idx = TimeWarpIndices(source, target, variation, 11);
        ASSERT_EQ(static_cast<int>(idx.size()), target);
        EXPECT_EQ(idx.front(), 0);
        EXPECT_EQ(idx.back(), source - 1);
        for (int j = 1; j < target; ++j) ASSERT_LE(idx[j - 1], idx[j]) << source << " " << target;
      }
    }
  }
}

TEST(TimeWarp, ConstantSpeedWithoutVariation) {
  const std::vector<int> idx = TimeWarpIndices(129, 65, 0.0f, 3);
  for (int j = 0; j < 65; ++j) EXPECT_EQ(idx[j], 2 * j);
}

TEST(TimeWarp, VariationChangesTheLocalSpeedWithinItsBound) {
  const int source = 10000, target = 1000;  // fine enough to read speeds off
  const std::vector<int> idx = TimeWarpIndices(source, target, 0.5f, 5);
  double lo = 1e9, hi = 0;
  for (int j = 50; j < target; j += 50) {
    const double speed = (idx[j] - idx[j - 50]) / 50.0;
    lo = std::min(lo, speed);
    hi = std::max(hi, speed);
  }
  // Mean speed 10; the local speed is 10 * exp(u) / mean(exp(u)), |u| <= 0.5.
  EXPECT_GT(hi / lo, 1.2);
  EXPECT_LT(hi / lo, std::exp(1.0) * 1.05);
  EXPECT_NE(TimeWarpIndices(source, target, 0.5f, 5), TimeWarpIndices(source, target, 0.5f, 6));
  EXPECT_EQ(TimeWarpIndices(source, target, 0.5f, 5), idx);
}

TEST(TimeWarp, SpeedIsDrawnWithinItsRangeAndLengthsFollow) {
  AugmentOptions o;
  EXPECT_EQ(DrawTimeWarpSpeed(o, 1), 1.0f);  // off by default
  o.time_warp_min = 0.5f;
  o.time_warp_max = 2.0f;
  int slower = 0;
  for (uint64_t seed = 0; seed < 200; ++seed) {
    const float s = DrawTimeWarpSpeed(o, seed);
    ASSERT_GE(s, 0.5f);
    ASSERT_LE(s, 2.0f);
    slower += s < 1.0f;
  }
  EXPECT_GT(slower, 60);  // log-uniform: half below 1
  EXPECT_LT(slower, 140);
  EXPECT_EQ(WarpedLength(128, 2.0f), 64);
  EXPECT_EQ(WarpedLength(128, 0.5f), 256);
  EXPECT_EQ(WarpedLength(1, 4.0f), 1);
}

}  // namespace
}  // namespace pn4d::datasets
