// Snapshot -> restore -> continue is bit-identical to never stopping.
#include <gtest/gtest.h>

#include "tests/engine/test_util.h"

namespace pn4d {
namespace {

class SnapshotOfPool : public ::testing::TestWithParam<proto::ClipPool> {};

TEST_P(SnapshotOfPool, RestoreAndContinueIsBitIdentical) {
  const int W = 4;
  ModelConfig c = testing::SmallConfig("MTMT", W);
  c.mutable_heads()->set_action_rec_pool(GetParam());
  auto model = testing::RandomModel(c, 8);
  std::vector<PointCloud> seq = testing::RandomSequence(3 * W + 2, 60, 5);
  OnlineSession straight = model->NewSession(17);
  std::vector<FrameOutput> want;
  for (const auto& f : seq) {
    FrameOutput o;
    ASSERT_TRUE(model->Step(&straight, f.data(), 60, StepRequest{true}, {}, &o).ok());
    want.push_back(o);
  }
  for (int cut : {0, 1, W, W + 3}) {
    OnlineSession first = model->NewSession(17);
    for (int t = 0; t < cut; ++t) {
      FrameOutput o;
      ASSERT_TRUE(model->Step(&first, seq[t].data(), 60, StepRequest{true}, {}, &o).ok());
    }
    const std::string snap = first.Serialize();
    OnlineSession restored = model->NewSession(0);
    ASSERT_TRUE(restored.Deserialize(snap).ok());
    EXPECT_EQ(restored.frames_seen(), cut);
    for (size_t t = cut; t < seq.size(); ++t) {
      FrameOutput o;
      ASSERT_TRUE(model->Step(&restored, seq[t].data(), 60, StepRequest{true}, {}, &o).ok());
      EXPECT_EQ(o.feature, want[t].feature) << "cut " << cut << " t " << t;
      EXPECT_EQ(o.action_probs, want[t].action_probs);
      EXPECT_EQ(o.clip_probs, want[t].clip_probs);
      EXPECT_EQ(o.point_labels, want[t].point_labels);
    }
  }
}

// The clip max is state too: a snapshot without it would restore a head
// that forgot the frames before the cut.
INSTANTIATE_TEST_SUITE_P(ClipPools, SnapshotOfPool,
                         ::testing::Values(proto::CLIP_POOL_MEAN, proto::CLIP_POOL_MEAN_MAX),
                         [](const auto& info) {
                           return info.param == proto::CLIP_POOL_MEAN ? "mean" : "mean_max";
                         });

TEST(Snapshot, ResetEqualsAFreshSession) {
  ModelConfig c = testing::SmallConfig("MT");
  auto model = testing::RandomModel(c);
  OnlineSession s = model->NewSession(3);
  PointCloud p = testing::RandomCloud(30, 1);
  FrameOutput o;
  ASSERT_TRUE(model->Step(&s, p.data(), 30, {}, {}, &o).ok());
  s.Reset();
  EXPECT_EQ(s.Serialize(), model->NewSession(3).Serialize());
}

TEST(Snapshot, RejectsCorruptOrForeignSnapshots) {
  auto a = testing::RandomModel(testing::SmallConfig("MT"));
  auto b = testing::RandomModel(testing::SmallConfig("MTM"));
  OnlineSession sa = a->NewSession(), sb = b->NewSession();
  const std::string snap = sa.Serialize();
  Status s = sb.Deserialize(snap);
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("another architecture"), std::string::npos) << s.message();
  EXPECT_FALSE(sa.Deserialize(snap.substr(0, snap.size() - 3)).ok());
  EXPECT_FALSE(sa.Deserialize("garbage").ok());
  EXPECT_TRUE(sa.Deserialize(snap).ok());
}

}  // namespace
}  // namespace pn4d
