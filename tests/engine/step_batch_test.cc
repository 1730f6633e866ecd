// Model::StepBatch against stepping the same streams one at a time with
// Model::Step: every output and every session's state must be bit-identical
// (engine/dense_batch.h says why they can be), at B = 1, 2, 7 and 64, with
// the sessions at different positions in their streams (some before the KV
// window is full, some far past it).
#include <gtest/gtest.h>

#include <cstring>
#include <limits>

#include "engine/model.h"
#include "tests/engine/test_util.h"

namespace pn4d {
namespace {

bool SameBits(const Vec& a, const Vec& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), sizeof(float) * a.size()) == 0;
}

void ExpectSameOutput(const FrameOutput& a, const FrameOutput& b, const std::string& where) {
  EXPECT_EQ(a.frame_index, b.frame_index) << where;
  EXPECT_TRUE(SameBits(a.feature, b.feature))
      << where << ": feature differs by up to " << testing::MaxRelDiff(a.feature, b.feature);
  EXPECT_TRUE(SameBits(a.action_probs, b.action_probs)) << where;
  EXPECT_TRUE(SameBits(a.clip_probs, b.clip_probs)) << where;
  EXPECT_EQ(a.action_label, b.action_label) << where;
  EXPECT_EQ(a.clip_label, b.clip_label) << where;
  EXPECT_EQ(a.point_labels, b.point_labels) << where;
  EXPECT_EQ(a.points_in, b.points_in) << where;
}

// B streams; stream b has already seen (b * 5) % 23 frames (window 6), then
// three rounds step every stream once, batched on one side and one at a
// time on the other.
void CheckBatch(const Model& model, int B, int threads) {
  const int window = model.config().attention().window();
  const int n = model.config().num_points();
  std::vector<OnlineSession> one(B), batched(B);
  int past_window = 0;
  for (int b = 0; b < B; ++b) {
    one[b] = model.NewSession(100 + b);
    const int position = (b * 5) % 23;
    past_window += position > window;
    std::vector<PointCloud> warm = testing::RandomSequence(position, n, 7 * b + 1);
    FrameOutput out;
    for (const PointCloud& f : warm) {
      ASSERT_TRUE(model.Step(&one[b], f.data(), n, StepRequest{}, RunOptions{}, &out).ok());
    }
    batched[b] = one[b];
  }
  if (B >= 7) {
    ASSERT_GT(past_window, 0) << "the test should cover streams past the window";
  }
  for (int round = 0; round < 3; ++round) {
    std::vector<PointCloud> clouds;
    for (int b = 0; b < B; ++b) clouds.push_back(testing::RandomCloud(n, 1000 * round + b));
    std::vector<FrameOutput> ref(B), got(B);
    for (int b = 0; b < B; ++b) {
      // Point labels on some streams only: a batch mixes requests.
      const StepRequest req{b % 3 == 1};
      ASSERT_TRUE(model.Step(&one[b], clouds[b].data(), n, req, RunOptions{}, &ref[b]).ok());
    }
    std::vector<BatchedFrame> frames(B);
    for (int b = 0; b < B; ++b) {
      frames[b] = BatchedFrame{&batched[b], clouds[b].data(), n, StepRequest{b % 3 == 1},
                               &got[b],     Status::Ok()};
    }
    ASSERT_TRUE(model.StepBatch(frames, RunOptions{threads}).ok());
    for (int b = 0; b < B; ++b) {
      const std::string where = "B=" + std::to_string(B) + " round " + std::to_string(round) +
                                " stream " + std::to_string(b);
      ASSERT_TRUE(frames[b].status.ok()) << where << ": " << frames[b].status.ToString();
      ExpectSameOutput(got[b], ref[b], where);
      EXPECT_EQ(batched[b].Serialize(), one[b].Serialize()) << where << ": session state differs";
    }
  }
}

class StepBatchTest : public ::testing::TestWithParam<int> {
 protected:
  static void SetUpTestSuite() {
    model_ = testing::RandomModel(testing::SmallConfig("MTMTT", 6), 21).release();
  }
  static void TearDownTestSuite() {
    delete model_;
    model_ = nullptr;
  }
  static const Model* model_;
};
const Model* StepBatchTest::model_ = nullptr;

TEST_P(StepBatchTest, BitIdenticalToSteppingOneAtATime) { CheckBatch(*model_, GetParam(), 1); }

TEST_P(StepBatchTest, BitIdenticalWithParallelExtraction) { CheckBatch(*model_, GetParam(), 2); }

INSTANTIATE_TEST_SUITE_P(BatchSizes, StepBatchTest, ::testing::Values(1, 2, 7, 64));

// The shipped real-time preset's widths (d_model 256, 1024-wide in_proj):
// several full weight panels, a batch that is not a multiple of the row group.
TEST(StepBatch, SmallPresetBitIdentical) {
  ModelConfig c;
  ASSERT_TRUE(LoadPreset("small", &c).ok());
  c.mutable_attention()->set_window(6);
  auto model = testing::RandomModel(c, 3);
  CheckBatch(*model, 7, 1);
}

// The same property for a bf16 model (docs/design/precision.md): the bf16
// kernels compute every row by the same instructions wherever it sits.
class StepBatchBf16Test : public ::testing::TestWithParam<int> {
 protected:
  static void SetUpTestSuite() {
    if (!CpuSupportsBf16()) return;
    model_ =
        testing::RandomModel(testing::SmallConfig("MTMTT", 6), 21, LoadOptions{Precision::kBf16})
            .release();
  }
  static void TearDownTestSuite() {
    delete model_;
    model_ = nullptr;
  }
  static const Model* model_;
};
const Model* StepBatchBf16Test::model_ = nullptr;

TEST_P(StepBatchBf16Test, BitIdenticalToSteppingOneAtATime) {
  if (!model_) GTEST_SKIP() << "this CPU has no AVX-512 BF16";
  CheckBatch(*model_, GetParam(), 1);
}

TEST_P(StepBatchBf16Test, BitIdenticalWithParallelExtraction) {
  if (!model_) GTEST_SKIP() << "this CPU has no AVX-512 BF16";
  CheckBatch(*model_, GetParam(), 2);
}

INSTANTIATE_TEST_SUITE_P(BatchSizes, StepBatchBf16Test, ::testing::Values(1, 2, 7, 64));

TEST(StepBatch, SmallPresetBitIdenticalInBf16) {
  if (!CpuSupportsBf16()) GTEST_SKIP() << "this CPU has no AVX-512 BF16";
  ModelConfig c;
  ASSERT_TRUE(LoadPreset("small", &c).ok());
  c.mutable_attention()->set_window(6);
  auto model = testing::RandomModel(c, 3, LoadOptions{Precision::kBf16});
  CheckBatch(*model, 7, 1);
}

TEST(StepBatch, AFrameWithoutFinitePointsFailsAloneAndLeavesItsSession) {
  auto model = testing::RandomModel(testing::SmallConfig("MT", 4), 5);
  const int n = model->config().num_points();
  OnlineSession a = model->NewSession(1), b = model->NewSession(2);
  PointCloud good = testing::RandomCloud(n, 9);
  PointCloud bad = PointCloud::Constant(n, 3, std::numeric_limits<float>::quiet_NaN());
  const std::string b_before = b.Serialize();
  FrameOutput out_a, out_b;
  std::vector<BatchedFrame> frames = {{&a, good.data(), n, {}, &out_a, Status::Ok()},
                                      {&b, bad.data(), n, {}, &out_b, Status::Ok()}};
  ASSERT_TRUE(model->StepBatch(frames, RunOptions{}).ok());
  EXPECT_TRUE(frames[0].status.ok());
  EXPECT_EQ(frames[1].status.code(), Status::Code::kInvalidArgument);
  EXPECT_EQ(a.frames_seen(), 1);
  EXPECT_EQ(b.Serialize(), b_before);
  // The good frame's output is what a lone Step gives.
  OnlineSession alone = model->NewSession(1);
  FrameOutput ref;
  ASSERT_TRUE(model->Step(&alone, good.data(), n, {}, RunOptions{}, &ref).ok());
  ExpectSameOutput(out_a, ref, "with a failing neighbour");
}

TEST(StepBatch, RefusesASessionTwice) {
  auto model = testing::RandomModel(testing::SmallConfig("MT", 4), 5);
  const int n = model->config().num_points();
  OnlineSession a = model->NewSession(1);
  PointCloud f = testing::RandomCloud(n, 9);
  FrameOutput o1, o2;
  std::vector<BatchedFrame> frames = {{&a, f.data(), n, {}, &o1, Status::Ok()},
                                      {&a, f.data(), n, {}, &o2, Status::Ok()}};
  Status s = model->StepBatch(frames, RunOptions{});
  EXPECT_EQ(s.code(), Status::Code::kInvalidArgument);
  EXPECT_NE(s.message().find("twice"), std::string::npos);
  EXPECT_EQ(a.frames_seen(), 0);
}

}  // namespace
}  // namespace pn4d
