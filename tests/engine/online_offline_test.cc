// Invariant 1 (docs/design/invariants.md): stepping a session frame by frame equals the causal
// sequence forward over the same frames, at lengths 1, 7, W and 3W, for every layer order (M only,
// T only, hybrids, none).
#include <gtest/gtest.h>

#include "tests/engine/test_util.h"

namespace pn4d {
namespace {

class OnlineEqualsCausal : public ::testing::TestWithParam<std::string> {};

TEST_P(OnlineEqualsCausal, AtLengths1_7_W_3W) {
  const int W = 5;
  for (const auto pool : {proto::CLIP_POOL_MEAN, proto::CLIP_POOL_MEAN_MAX}) {
    ModelConfig c = testing::SmallConfig(GetParam(), W);
    c.mutable_heads()->set_action_rec_pool(pool);
    auto model = testing::RandomModel(c, 11);
    ASSERT_TRUE(model);
    for (int T : {1, 7, W, 3 * W}) {
      std::vector<PointCloud> seq = testing::RandomSequence(T, 50 + T, 3);
      SequenceOutput whole;
      ASSERT_TRUE(model->Forward(seq, StepRequest{true}, RunOptions{}, &whole, 99).ok());
      OnlineSession s = model->NewSession(99);
      for (int t = 0; t < T; ++t) {
        FrameOutput step;
        ASSERT_TRUE(model
                        ->Step(&s, seq[t].data(), static_cast<int>(seq[t].rows()),
                               StepRequest{true}, RunOptions{}, &step)
                        .ok());
        const FrameOutput& ref = whole.frames[t];
        EXPECT_LT(testing::MaxRelDiff(step.feature, ref.feature), 1e-4)
            << "layers '" << GetParam() << "' T=" << T << " t=" << t;
        EXPECT_LT(testing::MaxRelDiff(step.action_probs, ref.action_probs), 1e-4);
        EXPECT_LT(testing::MaxRelDiff(step.clip_probs, ref.clip_probs), 1e-4) << "pool " << pool;
        EXPECT_EQ(step.action_label, ref.action_label);
        ASSERT_EQ(step.point_labels.size(), 64u);
        int differing = 0;
        for (size_t i = 0; i < step.point_labels.size(); ++i) {
          differing += step.point_labels[i] != ref.point_labels[i];
        }
        EXPECT_LE(differing, 1) << "per-point labels differ beyond float ties";
      }
      EXPECT_EQ(s.frames_seen(), T);
    }
  }
}

INSTANTIATE_TEST_SUITE_P(LayerOrders, OnlineEqualsCausal,
                         ::testing::Values("MTMT", "MMM", "TTT", "TTMM", "MMTT", "TMTM", ""),
                         [](const auto& info) {
                           return info.param.empty() ? std::string("none") : info.param;
                         });

TEST(OnlineStep, FarPastTheWindowStaysEqual) {
  const int W = 3;
  ModelConfig c = testing::SmallConfig("TMT", W);
  c.mutable_attention()->set_position(proto::AttentionConfig::POSITION_NONE);
  auto model = testing::RandomModel(c, 2);
  const int T = 10 * W + 1;
  std::vector<PointCloud> seq = testing::RandomSequence(T, 40, 8);
  SequenceOutput whole;
  ASSERT_TRUE(model->Forward(seq, StepRequest{}, RunOptions{}, &whole).ok());
  OnlineSession s = model->NewSession();
  for (int t = 0; t < T; ++t) {
    FrameOutput step;
    ASSERT_TRUE(model->Step(&s, seq[t].data(), 40, StepRequest{}, RunOptions{}, &step).ok());
    EXPECT_LT(testing::MaxRelDiff(step.feature, whole.frames[t].feature), 1e-4) << "t=" << t;
  }
}

TEST(OnlineStep, InvalidFrameLeavesTheSessionUntouched) {
  ModelConfig c = testing::SmallConfig("MT");
  auto model = testing::RandomModel(c);
  OnlineSession s = model->NewSession(1);
  PointCloud p = testing::RandomCloud(30, 1);
  FrameOutput out;
  ASSERT_TRUE(model->Step(&s, p.data(), 30, {}, {}, &out).ok());
  const std::string before = s.Serialize();
  PointCloud bad = PointCloud::Constant(5, 3, NAN);
  Status st = model->Step(&s, bad.data(), 5, {}, {}, &out);
  EXPECT_FALSE(st.ok());
  EXPECT_EQ(s.Serialize(), before);
}

TEST(OnlineStep, NanPointsAreCountedAndNeverReachTheState) {
  ModelConfig c = testing::SmallConfig("MT");
  auto model = testing::RandomModel(c);
  PointCloud p = testing::RandomCloud(80, 2);
  PointCloud with_nan(83, 3);
  with_nan.topRows(80) = p;
  with_nan.bottomRows(3).setConstant(NAN);
  OnlineSession a = model->NewSession(4), b = model->NewSession(4);
  FrameOutput oa, ob;
  ASSERT_TRUE(model->Step(&a, p.data(), 80, {}, {}, &oa).ok());
  ASSERT_TRUE(model->Step(&b, with_nan.data(), 83, {}, {}, &ob).ok());
  EXPECT_EQ(ob.points_invalid, 3);
  EXPECT_TRUE(ob.feature.allFinite());
  EXPECT_EQ(oa.feature, ob.feature);  // NaN rows at the end: the same valid points, same draw
}

TEST(OnlineStep, BidirectionalModelRefusesToStep) {
  ModelConfig c = testing::SmallConfig("MT", 4, proto::DIRECTION_BIDIRECTIONAL);
  auto model = testing::RandomModel(c);
  OnlineSession s = model->NewSession();
  PointCloud p = testing::RandomCloud(30, 1);
  FrameOutput out;
  EXPECT_FALSE(model->Step(&s, p.data(), 30, {}, {}, &out).ok());
}

TEST(OfflineForward, DependsOnTheFutureUnlikeCausal) {
  ModelConfig c = testing::SmallConfig("MTMT", 4, proto::DIRECTION_BIDIRECTIONAL);
  auto model = testing::RandomModel(c);
  std::vector<PointCloud> seq = testing::RandomSequence(6, 40, 1);
  SequenceOutput a, b;
  ASSERT_TRUE(model->Forward(seq, {}, {}, &a).ok());
  seq[5] = testing::RandomCloud(40, 1234);
  ASSERT_TRUE(model->Forward(seq, {}, {}, &b).ok());
  EXPECT_GT(testing::MaxRelDiff(a.frames[0].feature, b.frames[0].feature), 1e-6);
}

}  // namespace
}  // namespace pn4d

namespace pn4d {
namespace {

// Position information is relative: with one windowed attention layer, frame
// t of a long stream is computed from its window alone, exactly as if the
// window's frames were the first frames of a fresh stream.
TEST(OnlineStep, AttentionDependsOnRelativePositionOnly) {
  const int W = 4;
  ModelConfig c = testing::SmallConfig("T", W);
  auto model = testing::RandomModel(c, 6);
  const int n = c.num_points();  // exactly N points: resampling keeps them as they are
  const int T = 50;
  std::vector<PointCloud> seq = testing::RandomSequence(T, n, 12);
  OnlineSession s = model->NewSession();
  FrameOutput last;
  for (const auto& f : seq) ASSERT_TRUE(model->Step(&s, f.data(), n, {}, {}, &last).ok());
  OnlineSession fresh = model->NewSession();
  FrameOutput again;
  for (int t = T - W; t < T; ++t) {
    ASSERT_TRUE(model->Step(&fresh, seq[t].data(), n, {}, {}, &again).ok());
  }
  EXPECT_LT(testing::MaxRelDiff(last.feature, again.feature), 1e-5);
  EXPECT_EQ(last.action_label, again.action_label);
}

}  // namespace
}  // namespace pn4d
