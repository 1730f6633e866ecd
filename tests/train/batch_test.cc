// Training batches carry the run's augmentation options through to
// datasets::AugmentEpisode.
#include <gtest/gtest.h>

#include <ATen/ATen.h>

#include <set>
#include <vector>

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

datasets::Episode EpisodeOfLength(int frames, int64_t id) {
  datasets::Episode e;
  for (int t = 0; t < frames; ++t) {
    PointCloud f(8, 3);
    for (int p = 0; p < 8; ++p) f.row(p) << 0.1f * p, 0.05f * p, static_cast<float>(t);
    e.frames.push_back(f);
    e.action_labels.push_back(t % 3);
  }
  e.centers = datasets::FrameCenters(e.frames);
  e.id = id;
  return e;
}

// A batch never mixes lengths, every full batch is emitted in the order it
// fills, equal lengths give consecutive slices, and the count matches.
TEST(BatchTest, EpochBatchesGroupEpisodesByLength) {
  std::vector<datasets::Episode> episodes;
  const int lengths[] = {4, 6, 4, 4, 6, 8, 6, 4, 8};
  for (int i = 0; i < 9; ++i) episodes.push_back(EpisodeOfLength(lengths[i], i));
  const std::vector<int64_t> order = {8, 0, 1, 2, 3, 4, 5, 6, 7};
  const auto batches = EpochBatches(episodes, order, 2, 0);
  const std::vector<std::vector<int64_t>> expected = {{0, 2}, {1, 4}, {8, 5}, {3, 7}};
  EXPECT_EQ(batches, expected);
  EXPECT_EQ(EpochBatchCount(episodes, order, 2, 0), 4);
  // Cropped to 4 frames, every episode has one length: consecutive slices.
  const auto cropped = EpochBatches(episodes, order, 2, 4);
  const std::vector<std::vector<int64_t>> slices = {{8, 0}, {1, 2}, {3, 4}, {5, 6}};
  EXPECT_EQ(cropped, slices);
  EXPECT_EQ(EpochBatchCount(episodes, order, 2, 4), 4);
}

// With the time warp on, a batch's frames come from its episode in order,
// first to last, at the warped length, with their labels.
TEST(BatchTest, TheTimeWarpReplaysWholeEpisodesWithTheirLabels) {
  const std::vector<datasets::Episode> episodes = {EpisodeOfLength(40, 0), EpisodeOfLength(40, 1)};
  BatchOptions o;
  o.num_points = 8;
  o.augment = true;
  o.augment_options.flip_probability = 0;
  o.augment_options.jitter_sigma = 0;
  o.augment_options.scale_min = o.augment_options.scale_max = 1;
  o.augment_options.time_warp_min = 0.5f;
  o.augment_options.time_warp_max = 2.0f;
  o.augment_options.time_warp_variation = 0.3f;
  std::set<int64_t> lengths;
  for (uint64_t seed = 0; seed < 8; ++seed) {
    Batch b;
    ASSERT_TRUE(MakeBatch(episodes, {0, 1}, o, seed, &b).ok());
    const int64_t steps = b.points.size(1);
    lengths.insert(steps);
    ASSERT_GE(steps, 16);
    ASSERT_LE(steps, 80);
    EXPECT_EQ(steps % 16, 0);  // lengths come in steps of 16 frames
    for (int64_t e = 0; e < 2; ++e) {
      // Frame t of the episode has z = t for every point.
      float previous = -1;
      for (int64_t t = 0; t < steps; ++t) {
        const float z = b.points[e][t][0][2].item<float>();
        ASSERT_GE(z, previous);
        EXPECT_EQ(b.frame_labels[e][t].item<int64_t>(), static_cast<int64_t>(z) % 3);
        previous = z;
      }
      EXPECT_EQ(b.points[e][0][0][2].item<float>(), 0.0f);
      EXPECT_EQ(b.points[e][steps - 1][0][2].item<float>(), 39.0f);
    }
  }
  EXPECT_GT(lengths.size(), 2u);  // the speed changes from batch to batch
}

}  // namespace
}  // namespace pn4d::train
