// StampedForward against an independent reference: the stepped frames are
// those a brute-force rule picks (the StepRateGate, run over the stamps on
// its own), their outputs equal to Model::Forward over exactly those frames,
// and every frame between two steps is the two steps' vectors weighted by
// its place between their stamps.
#include "engine/stamped_forward.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "tests/engine/test_util.h"

namespace pn4d {
namespace {

using testing::RandomModel;
using testing::RandomSequence;
using testing::SmallConfig;

constexpr int64_t k15Hz = 66'666'667;  // StepRateGate::PeriodNs(15)

std::vector<FrameOutput> RunAll(const Model& model, const std::vector<PointCloud>& seq,
                                const std::vector<int64_t>& stamps, const WindowOptions& opt,
                                int64_t period, std::unique_ptr<StampedForward>* holder) {
  EXPECT_TRUE(StampedForward::Create(&model, opt, period, holder).ok());
  std::vector<FrameOutput> out;
  for (size_t t = 0; t < seq.size(); ++t) {
    const Status s = (*holder)->Push(seq[t].data(), static_cast<int>(seq[t].rows()), stamps[t]);
    EXPECT_TRUE(s.ok()) << s.ToString();
    (*holder)->TakeReady(&out);  // outputs arrive while frames still come
  }
  EXPECT_TRUE((*holder)->Finish().ok());
  (*holder)->TakeReady(&out);
  return out;
}

std::vector<int64_t> Stamps(size_t n, double rate_hz) {
  std::vector<int64_t> s;
  for (size_t t = 0; t < n; ++t) s.push_back(1'000'000'000 + std::llround(t * 1e9 / rate_hz));
  return s;
}

// Checks `got` against Forward over the frames the gate admits.
void ExpectStepsAndBetween(const Model& model, const std::vector<PointCloud>& seq,
                           const std::vector<int64_t>& stamps, int64_t period,
                           const std::vector<FrameOutput>& got) {
  StepRateGate gate;
  std::vector<size_t> steps;
  for (size_t t = 0; t < seq.size(); ++t) {
    if (gate.Admit(stamps[t], period)) steps.push_back(t);
  }
  std::vector<PointCloud> sub;
  for (size_t t : steps) sub.push_back(seq[t]);
  SequenceOutput ref;
  ASSERT_TRUE(model.Forward(sub, {}, {}, &ref, 5).ok());
  ASSERT_EQ(got.size(), seq.size());
  for (size_t t = 0; t < seq.size(); ++t) EXPECT_EQ(got[t].frame_index, static_cast<int64_t>(t));
  for (size_t k = 0; k < steps.size(); ++k) {
    const FrameOutput& g = got[steps[k]];
    EXPECT_TRUE(g.stepped) << steps[k];
    EXPECT_EQ(g.action_probs, ref.frames[k].action_probs) << steps[k];
    EXPECT_EQ(g.action_label, ref.frames[k].action_label) << steps[k];
    const size_t end = k + 1 < steps.size() ? steps[k + 1] : seq.size();
    for (size_t t = steps[k] + 1; t < end; ++t) {
      const FrameOutput& b = got[t];
      EXPECT_FALSE(b.stepped) << t;
      Vec want = ref.frames[k].action_probs;  // after the last step: its vector
      if (k + 1 < steps.size()) {
        const double w = static_cast<double>(stamps[t] - stamps[steps[k]]) /
                         static_cast<double>(stamps[steps[k + 1]] - stamps[steps[k]]);
        want = static_cast<float>(1 - w) * ref.frames[k].action_probs +
               static_cast<float>(w) * ref.frames[k + 1].action_probs;
      }
      EXPECT_LT(testing::MaxRelDiff(b.action_probs, want), 1e-6) << t;
      Eigen::Index top = 0;
      want.maxCoeff(&top);
      EXPECT_EQ(b.action_label, static_cast<int>(top)) << t;
      EXPECT_EQ(b.points_in, static_cast<int>(seq[t].rows())) << t;
    }
  }
}

TEST(StampedForward, UnstampedOrNoRateStepsEveryFrameAsForward) {
  const auto model = RandomModel(SmallConfig("MTMT", 4, proto::DIRECTION_BIDIRECTIONAL));
  const std::vector<PointCloud> seq = RandomSequence(10, 100, 3);
  WindowOptions opt;
  opt.window = 16;
  opt.overlap = 0;
  opt.sample_seed = 5;
  SequenceOutput ref;
  ASSERT_TRUE(model->Forward(seq, {}, {}, &ref, 5).ok());
  // Unstamped frames at a model rate; stamped frames with no rate.
  for (const auto& [stamps, period] :
       {std::pair{std::vector<int64_t>(seq.size(), 0), k15Hz}, std::pair{Stamps(10, 30), 0L}}) {
    std::unique_ptr<StampedForward> f;
    const auto got = RunAll(*model, seq, stamps, opt, period, &f);
    ASSERT_EQ(got.size(), seq.size());
    EXPECT_EQ(f->frames_stepped(), 10);
    for (size_t t = 0; t < seq.size(); ++t) {
      EXPECT_TRUE(got[t].stepped);
      EXPECT_EQ(got[t].action_probs, ref.frames[t].action_probs) << t;
    }
    EXPECT_EQ(f->clip_label(), ref.clip_label);
  }
}

TEST(StampedForward, AFasterStreamStepsAtTheModelRateAndInterpolatesBetween) {
  const auto model = RandomModel(SmallConfig("MTMT", 4, proto::DIRECTION_BIDIRECTIONAL));
  WindowOptions opt;
  opt.window = 64;
  opt.overlap = 0;
  opt.sample_seed = 5;
  // Twice and three times the model's rate, an odd count (a frame after the
  // last step), and a jittered rate between.
  for (double hz : {30.0, 45.0, 22.0}) {
    const std::vector<PointCloud> seq = RandomSequence(13, 100, 4);
    const std::vector<int64_t> stamps = Stamps(seq.size(), hz);
    std::unique_ptr<StampedForward> f;
    const auto got = RunAll(*model, seq, stamps, opt, k15Hz, &f);
    SCOPED_TRACE(hz);
    EXPECT_LT(f->frames_stepped(), f->frames_pushed());
    ExpectStepsAndBetween(*model, seq, stamps, k15Hz, got);
  }
}

TEST(StampedForward, ASlowerStreamStepsEveryFrame) {
  const auto model = RandomModel(SmallConfig("MTMT", 4, proto::DIRECTION_BIDIRECTIONAL));
  const std::vector<PointCloud> seq = RandomSequence(8, 100, 6);
  std::unique_ptr<StampedForward> f;
  WindowOptions opt;
  opt.sample_seed = 5;
  const auto got = RunAll(*model, seq, Stamps(seq.size(), 7.5), opt, k15Hz, &f);
  EXPECT_EQ(f->frames_stepped(), 8);
  ExpectStepsAndBetween(*model, seq, Stamps(seq.size(), 7.5), k15Hz, got);
}

TEST(StampedForward, StepsAreThoseOfWindowsOverTheSteppedFrames) {
  const auto model = RandomModel(SmallConfig("MTMT", 4, proto::DIRECTION_BIDIRECTIONAL));
  const std::vector<PointCloud> seq = RandomSequence(41, 60, 8);
  const std::vector<int64_t> stamps = Stamps(seq.size(), 30);
  WindowOptions opt;
  opt.window = 8;
  opt.overlap = 4;
  opt.sample_seed = 5;
  std::unique_ptr<StampedForward> f;
  const auto got = RunAll(*model, seq, stamps, opt, k15Hz, &f);
  ASSERT_EQ(got.size(), seq.size());
  EXPECT_GT(f->windows_run(), 1);
  std::unique_ptr<WindowedForward> w;
  ASSERT_TRUE(WindowedForward::Create(model.get(), opt, &w).ok());
  for (size_t t = 0; t < seq.size(); t += 2) {
    ASSERT_TRUE(w->Push(seq[t].data(), static_cast<int>(seq[t].rows())).ok());
  }
  ASSERT_TRUE(w->Finish().ok());
  std::vector<FrameOutput> ref;
  w->TakeReady(&ref);
  ASSERT_EQ(ref.size(), 21u);
  for (size_t k = 0; k < ref.size(); ++k) {
    EXPECT_TRUE(got[2 * k].stepped);
    EXPECT_EQ(got[2 * k].action_probs, ref[k].action_probs) << k;
    if (2 * k + 1 < got.size()) {
      EXPECT_FALSE(got[2 * k + 1].stepped);
    }
  }
  EXPECT_EQ(f->clip_probs(), w->clip_probs());
}

TEST(StampedForward, PointLabelsStepEveryFrame) {
  const auto model = RandomModel(SmallConfig("MTMT", 4, proto::DIRECTION_BIDIRECTIONAL));
  const std::vector<PointCloud> seq = RandomSequence(6, 100, 9);
  WindowOptions opt;
  opt.request.point_labels = true;
  std::unique_ptr<StampedForward> f;
  const auto got = RunAll(*model, seq, Stamps(seq.size(), 30), opt, k15Hz, &f);
  EXPECT_EQ(f->step_period_ns(), 0);
  EXPECT_EQ(f->frames_stepped(), 6);
  for (const FrameOutput& o : got) EXPECT_TRUE(o.stepped);
}

TEST(StampedForward, AFrameWithNoFinitePointIsRefusedAndLeavesThePhase) {
  const auto model = RandomModel(SmallConfig("MTMT", 4, proto::DIRECTION_BIDIRECTIONAL));
  std::vector<PointCloud> seq = RandomSequence(5, 50, 10);
  const std::vector<int64_t> stamps = Stamps(seq.size(), 30);
  WindowOptions opt;
  opt.sample_seed = 5;
  std::unique_ptr<StampedForward> f;
  ASSERT_TRUE(StampedForward::Create(model.get(), opt, k15Hz, &f).ok());
  ASSERT_TRUE(f->Push(seq[0].data(), 50, stamps[0]).ok());
  PointCloud bad = PointCloud::Constant(50, 3, std::numeric_limits<float>::quiet_NaN());
  const Status s = f->Push(bad.data(), 50, stamps[2]);
  EXPECT_EQ(s.code(), Status::Code::kInvalidArgument);
  EXPECT_NE(s.message().find("frame 1"), std::string::npos) << s.message();
  EXPECT_NE(s.message().find("none of them finite"), std::string::npos) << s.message();
  // The refused frame did not step: the next one at its stamp does.
  for (size_t t = 1; t < seq.size(); ++t) {
    ASSERT_TRUE(f->Push(seq[t].data(), 50, stamps[t]).ok());
  }
  ASSERT_TRUE(f->Finish().ok());
  EXPECT_EQ(f->frames_pushed(), 5);
  EXPECT_EQ(f->frames_stepped(), 3);  // 0, 2, 4
}

TEST(StampedForward, RefusesANegativePeriod) {
  const auto model = RandomModel(SmallConfig("MTMT", 4, proto::DIRECTION_BIDIRECTIONAL));
  std::unique_ptr<StampedForward> f;
  const Status s = StampedForward::Create(model.get(), {}, -1, &f);
  EXPECT_EQ(s.code(), Status::Code::kInvalidArgument);
  EXPECT_NE(s.message().find("expected 0"), std::string::npos) << s.message();
}

}  // namespace
}  // namespace pn4d
