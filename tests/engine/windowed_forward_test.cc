// WindowedForward against Model::Forward: one pass when the sequence fits a
// window, and for longer sequences every frame's output equal to a Forward
// over the window a brute-force rule picks for it (the window holding it
// furthest from a cut).
#include "engine/windowed_forward.h"

#include <gtest/gtest.h>

#include <limits>

#include "tests/engine/test_util.h"

namespace pn4d {
namespace {

using testing::RandomModel;
using testing::RandomSequence;
using testing::SmallConfig;

std::vector<FrameOutput> RunAll(const Model& model, const std::vector<PointCloud>& seq,
                                const WindowOptions& opt, WindowedForward** keep,
                                std::unique_ptr<WindowedForward>* holder) {
  EXPECT_TRUE(WindowedForward::Create(&model, opt, holder).ok());
  std::vector<FrameOutput> out;
  for (const PointCloud& f : seq) {
    EXPECT_TRUE((*holder)->Push(f.data(), static_cast<int>(f.rows())).ok());
    (*holder)->TakeReady(&out);  // labels arrive while frames still come
  }
  EXPECT_TRUE((*holder)->Finish().ok());
  (*holder)->TakeReady(&out);
  *keep = holder->get();
  return out;
}

TEST(WindowedForward, ASequenceThatFitsIsOnePassEqualToForward) {
  const auto model = RandomModel(SmallConfig("MTMT", 4, proto::DIRECTION_BIDIRECTIONAL));
  // More points than N: resampling matters, and must match Forward's.
  const std::vector<PointCloud> seq = RandomSequence(12, 100, 3);
  for (int window : {12, 40}) {
    WindowOptions opt;
    opt.window = window;
    opt.overlap = 4;
    opt.sample_seed = 9;
    std::unique_ptr<WindowedForward> holder;
    WindowedForward* w = nullptr;
    const std::vector<FrameOutput> got = RunAll(*model, seq, opt, &w, &holder);
    SequenceOutput ref;
    ASSERT_TRUE(model->Forward(seq, {}, {}, &ref, 9).ok());
    ASSERT_EQ(got.size(), seq.size());
    EXPECT_EQ(w->windows_run(), 1);
    for (size_t t = 0; t < seq.size(); ++t) {
      EXPECT_EQ(got[t].frame_index, static_cast<int64_t>(t));
      EXPECT_EQ(got[t].action_label, ref.frames[t].action_label);
      EXPECT_EQ(got[t].action_probs, ref.frames[t].action_probs) << t;
      EXPECT_EQ(got[t].feature, ref.frames[t].feature) << t;
    }
    // Averaged over windows (sum x frames / frames): equal to rounding.
    EXPECT_LT(testing::MaxRelDiff(w->clip_probs(), ref.clip_probs), 1e-6);
    EXPECT_EQ(w->clip_label(), ref.clip_label);
  }
}

TEST(WindowedForward, LongSequencesTakeEachFrameFromItsMostCentralWindow) {
  const auto model = RandomModel(SmallConfig("MTMT", 4, proto::DIRECTION_BIDIRECTIONAL));
  struct Case {
    int frames, window, overlap;
  };
  // Exact multiples, a short last window, no overlap, a window of one.
  for (const Case c : {Case{40, 10, 4}, Case{43, 10, 4}, Case{37, 8, 0}, Case{30, 16, 6},
                       Case{5, 1, 0}, Case{22, 12, 10}}) {
    const std::vector<PointCloud> raw = RandomSequence(c.frames, 80, c.frames);
    WindowOptions opt;
    opt.window = c.window;
    opt.overlap = c.overlap;
    opt.sample_seed = 4;
    std::unique_ptr<WindowedForward> holder;
    WindowedForward* w = nullptr;
    const std::vector<FrameOutput> got = RunAll(*model, raw, opt, &w, &holder);
    ASSERT_EQ(static_cast<int>(got.size()), c.frames);

    // The reference: frames resampled as in one pass, windows starting every
    // window - overlap frames until one reaches the end, each frame from the
    // window where its distance to an inner cut is largest.
    std::vector<PointCloud> seq(raw.size());
    for (int t = 0; t < c.frames; ++t) {
      ASSERT_TRUE(ResampleFrame(raw[t].data(), static_cast<int>(raw[t].rows()),
                                model->config().num_points(), FrameSeed(4, t), &seq[t], nullptr)
                      .ok());
    }
    const int stride = c.window - c.overlap;
    std::vector<std::pair<int, int>> windows;
    for (int s = 0;; s += stride) {
      windows.push_back({s, std::min(s + c.window, c.frames)});
      if (s + c.window >= c.frames) break;
    }
    EXPECT_EQ(w->windows_run(), static_cast<int64_t>(windows.size()))
        << c.frames << "/" << c.window << "/" << c.overlap;
    std::vector<SequenceOutput> outs(windows.size());
    for (size_t k = 0; k < windows.size(); ++k) {
      const std::vector<PointCloud> part(seq.begin() + windows[k].first,
                                         seq.begin() + windows[k].second);
      ASSERT_TRUE(model->Forward(part, {}, {}, &outs[k], 4).ok());
    }
    for (int t = 0; t < c.frames; ++t) {
      int best = -1, best_margin = -1;
      for (size_t k = 0; k < windows.size(); ++k) {
        const auto [s, e] = windows[k];
        if (t < s || t >= e) continue;
        constexpr int kFar = std::numeric_limits<int>::max();
        const int margin = std::min(s > 0 ? t - s : kFar, e < c.frames ? e - 1 - t : kFar);
        if (margin > best_margin) best = static_cast<int>(k), best_margin = margin;
      }
      ASSERT_GE(best, 0);
      const FrameOutput& ref = outs[best].frames[t - windows[best].first];
      EXPECT_EQ(got[t].frame_index, t);
      EXPECT_EQ(got[t].action_probs, ref.action_probs)
          << "frame " << t << " case " << c.frames << "/" << c.window << "/" << c.overlap;
      EXPECT_EQ(got[t].points_in, 80);
    }
  }
}

TEST(WindowedForward, RefusesBadOptionsAndEmptyFrames) {
  const auto model = RandomModel(SmallConfig("MT", 4, proto::DIRECTION_BIDIRECTIONAL));
  std::unique_ptr<WindowedForward> w;
  auto options = [](int window, int overlap) {
    WindowOptions o;
    o.window = window;
    o.overlap = overlap;
    return o;
  };
  EXPECT_FALSE(WindowedForward::Create(model.get(), options(0, 0), &w).ok());
  EXPECT_FALSE(WindowedForward::Create(model.get(), options(8, 8), &w).ok());
  const Status odd = WindowedForward::Create(model.get(), options(8, 3), &w);
  EXPECT_NE(odd.message().find("overlap of 3 frames; expected an even number in [0, window 8)"),
            std::string::npos)
      << odd.message();
  ASSERT_TRUE(WindowedForward::Create(model.get(), options(8, 2), &w).ok());
  const float nan[3] = {std::numeric_limits<float>::quiet_NaN(), 0, 0};
  const Status st = w->Push(nan, 1);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message().find("frame 0"), std::string::npos) << st.message();
  EXPECT_EQ(w->frames_pushed(), 0);
}

}  // namespace
}  // namespace pn4d
