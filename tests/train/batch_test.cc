// Training batches carry the run's augmentation options through to
// datasets::AugmentEpisode.
#include <gtest/gtest.h>

#include <ATen/ATen.h>

#include "train/batch.h"

namespace pn4d::train {
namespace {

datasets::Episode SmallEpisode() {
  datasets::Episode e;
  for (int t = 0; t < 3; ++t) {
    PointCloud f(8, 3);
    for (int p = 0; p < 8; ++p) f.row(p) << 0.1f * p + 0.01f * t, 0.05f * p, 1.0f + 0.02f * t;
    e.frames.push_back(f);
    e.action_labels.push_back(t);
  }
  e.centers = datasets::FrameCenters(e.frames);
  e.clip_label = 0;
  return e;
}

TEST(BatchTest, TheAugmentOptionsReachTheEpisode) {
  const std::vector<datasets::Episode> episodes = {SmallEpisode()};
  BatchOptions identity;
  identity.num_points = 8;
  identity.augment = true;
  identity.augment_options.flip_probability = 0;
  identity.augment_options.jitter_sigma = 0;
  identity.augment_options.scale_min = identity.augment_options.scale_max = 1;
  BatchOptions mirror = identity;
  mirror.augment_options.flip_probability = 1;
  Batch a, b;
  ASSERT_TRUE(MakeBatch(episodes, {0}, identity, 7, &a).ok());
  ASSERT_TRUE(MakeBatch(episodes, {0}, mirror, 7, &b).ok());
  // Identity options (no jitter, scale 1) keep every point as it was; the
  // defaults would move them by centimetres (rounding of the scale about
  // the centre aside).
  for (int t = 0; t < 3; ++t) {
    for (int p = 0; p < 8; ++p) {
      for (int k = 0; k < 3; ++k) {
        EXPECT_NEAR(a.points[0][t][p][k].item<float>(), episodes[0].frames[t](p, k), 1e-6);
      }
    }
  }
  // Same seed, same subsample: identity keeps the points, the mirror flips x
  // about the first frame's centre and keeps y and z.
  const float cx = datasets::FrameCenters({episodes[0].frames[0]})(0, 0);
  const at::Tensor xa = a.points.select(-1, 0), xb = b.points.select(-1, 0);
  EXPECT_TRUE(at::allclose(xb, 2 * cx - xa, 1e-5, 1e-6));
  EXPECT_TRUE(at::equal(a.points.slice(-1, 1), b.points.slice(-1, 1)));
  EXPECT_FALSE(at::allclose(xa, xb));
}

}  // namespace
}  // namespace pn4d::train
