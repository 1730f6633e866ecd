// Outputs do not depend on the OpenMP thread count, nor on other sessions
// stepping concurrently on other threads.
#include <gtest/gtest.h>

#include <thread>

#include "tests/engine/test_util.h"

namespace pn4d {
namespace {

TEST(Threads, ForwardAndStepIndependentOfThreadCount) {
  ModelConfig c = testing::SmallConfig("MTMT", 4);
  c.set_num_points(600);  // several centroid blocks per level
  c.mutable_sa(0)->set_npoint(200);
  c.mutable_sa(1)->set_npoint(70);
  auto model = testing::RandomModel(c, 3);
  std::vector<PointCloud> seq = testing::RandomSequence(6, 700, 2);
  SequenceOutput one, two;
  ASSERT_TRUE(model->Forward(seq, StepRequest{true}, RunOptions{1}, &one).ok());
  ASSERT_TRUE(model->Forward(seq, StepRequest{true}, RunOptions{2}, &two).ok());
  for (size_t t = 0; t < seq.size(); ++t) {
    EXPECT_LT(testing::MaxRelDiff(one.frames[t].feature, two.frames[t].feature), 1e-5);
  }
  OnlineSession a = model->NewSession(), b = model->NewSession();
  for (const auto& f : seq) {
    FrameOutput oa, ob;
    ASSERT_TRUE(model->Step(&a, f.data(), 700, StepRequest{true}, RunOptions{1}, &oa).ok());
    ASSERT_TRUE(model->Step(&b, f.data(), 700, StepRequest{true}, RunOptions{2}, &ob).ok());
    EXPECT_LT(testing::MaxRelDiff(oa.feature, ob.feature), 1e-5);
    EXPECT_LT(testing::MaxRelDiff(oa.action_probs, ob.action_probs), 1e-5);
  }
}

TEST(Threads, ConcurrentSessionsDoNotInterfere) {
  ModelConfig c = testing::SmallConfig("MTMT", 4);
  auto model = testing::RandomModel(c, 4);
  const int streams = 6, frames = 12;
  std::vector<std::vector<PointCloud>> data;
  for (int s = 0; s < streams; ++s) data.push_back(testing::RandomSequence(frames, 70, 100 + s));
  // Reference: every stream alone, one after the other.
  std::vector<std::vector<Vec>> alone(streams);
  for (int s = 0; s < streams; ++s) {
    OnlineSession sess = model->NewSession(s);
    for (const auto& f : data[s]) {
      FrameOutput o;
      ASSERT_TRUE(model->Step(&sess, f.data(), 70, {}, {}, &o).ok());
      alone[s].push_back(o.feature);
    }
  }
  std::vector<std::vector<Vec>> together(streams);
  std::vector<std::thread> threads;
  for (int s = 0; s < streams; ++s) {
    threads.emplace_back([&, s] {
      OnlineSession sess = model->NewSession(s);
      for (const auto& f : data[s]) {
        FrameOutput o;
        if (model->Step(&sess, f.data(), 70, {}, {}, &o).ok()) together[s].push_back(o.feature);
      }
    });
  }
  for (auto& t : threads) t.join();
  for (int s = 0; s < streams; ++s) {
    ASSERT_EQ(together[s].size(), alone[s].size());
    for (int t = 0; t < frames; ++t) EXPECT_EQ(together[s][t], alone[s][t]) << s << "/" << t;
  }
}

}  // namespace
}  // namespace pn4d
