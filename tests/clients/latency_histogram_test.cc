// LatencyHistogram against exact nearest-rank percentiles of known data
// (sorted copies of the same samples), and its memory bound.
#include "clients/loadgen/latency_histogram.h"
#include "clients/loadgen/loadgen.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

namespace pn4d::clients {
namespace {

// Nearest rank: the k-th smallest with k = ceil(q n), written with integers
// (q given as parts per million) so the reference has no rounding of its own.
int64_t ExactQuantile(std::vector<int64_t> v, int64_t q_ppm) {
  std::sort(v.begin(), v.end());
  const int64_t n = static_cast<int64_t>(v.size());
  int64_t k = (q_ppm * n + 999'999) / 1'000'000;
  k = std::clamp<int64_t>(k, 1, n);
  return v[static_cast<size_t>(k - 1)];
}

void ExpectQuantilesWithinPrecision(const std::vector<int64_t>& data, int sub_bits) {
  LatencyHistogram h(sub_bits);
  for (int64_t v : data) h.Record(v);
  for (int64_t q_ppm : {0, 1, 500'000, 900'000, 990'000, 999'000, 999'900, 1'000'000}) {
    const int64_t exact = ExactQuantile(data, q_ppm);
    const int64_t got = h.ValueAtQuantile(static_cast<double>(q_ppm) / 1e6);
    EXPECT_GE(got, exact) << "q = " << q_ppm << " ppm";
    EXPECT_LE(static_cast<double>(got - exact), h.relative_precision() * static_cast<double>(exact))
        << "q = " << q_ppm << " ppm, exact " << exact << ", got " << got;
  }
  EXPECT_EQ(h.min(), *std::min_element(data.begin(), data.end()));
  EXPECT_EQ(h.max(), *std::max_element(data.begin(), data.end()));
  EXPECT_EQ(h.count(), static_cast<int64_t>(data.size()));
}

TEST(LatencyHistogram, SmallValuesAreExact) {
  LatencyHistogram h(8);
  std::vector<int64_t> data;
  for (int64_t v = 0; v < 256; ++v) {
    h.Record(v);
    data.push_back(v);
  }
  for (int64_t q_ppm = 0; q_ppm <= 1'000'000; q_ppm += 12'345) {
    EXPECT_EQ(h.ValueAtQuantile(static_cast<double>(q_ppm) / 1e6), ExactQuantile(data, q_ppm))
        << q_ppm;
  }
}

TEST(LatencyHistogram, HandWorkedBucket) {
  // sub_bits 4: values >= 16 fall in octaves split into 8 buckets; 100 has
  // msb 6, width 2^(6-3) = 8, so it lands in [96, 103].
  LatencyHistogram h(4);
  h.Record(100);
  h.Record(1000);
  EXPECT_EQ(h.ValueAtQuantile(0.5), 103);
  EXPECT_EQ(h.ValueAtQuantile(1.0), 1000);  // clamped to the exact max
  EXPECT_DOUBLE_EQ(h.mean(), 550.0);
}

TEST(LatencyHistogram, UniformData) {
  std::mt19937_64 rng(7);
  std::uniform_int_distribution<int64_t> d(1, 50'000'000);
  std::vector<int64_t> data(200'000);
  for (auto& v : data) v = d(rng);
  ExpectQuantilesWithinPrecision(data, 11);
  ExpectQuantilesWithinPrecision(data, 6);
}

TEST(LatencyHistogram, HeavyTailedData) {
  // Latency-like: a lognormal body around 2 ms with rare 100x outliers.
  std::mt19937_64 rng(11);
  std::lognormal_distribution<double> body(std::log(2e6), 0.3);
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<int64_t> data(100'000);
  for (auto& v : data) {
    v = static_cast<int64_t>(body(rng) * (u(rng) < 0.001 ? 100.0 : 1.0));
  }
  ExpectQuantilesWithinPrecision(data, 11);
}

TEST(LatencyHistogram, MergeEqualsRecordingBoth) {
  LatencyHistogram a, b, both;
  for (int64_t v = 1; v < 100'000; v += 7) {
    (v % 3 ? a : b).Record(v * 13);
    both.Record(v * 13);
  }
  a.Merge(b);
  EXPECT_EQ(a.count(), both.count());
  EXPECT_EQ(a.min(), both.min());
  EXPECT_EQ(a.max(), both.max());
  for (double q : {0.1, 0.5, 0.99, 0.999}) EXPECT_EQ(a.ValueAtQuantile(q), both.ValueAtQuantile(q));
  EXPECT_THROW(a.Merge(LatencyHistogram(9)), std::invalid_argument);
}

TEST(LatencyHistogram, MemoryIsBoundedAndOverflowCounted) {
  LatencyHistogram h(11, int64_t{1} << 30);
  const size_t buckets = h.bucket_count();
  EXPECT_LT(buckets, 25'000u);  // 2048 exact + 20 octaves x 1024
  for (int64_t i = 0; i < 1'000'000; ++i) h.Record(i * 997);
  h.Record(int64_t{1} << 40);
  h.Record(-5);
  EXPECT_EQ(h.bucket_count(), buckets);
  EXPECT_EQ(h.overflow(), 1);
  EXPECT_EQ(h.max(), int64_t{1} << 30);
  EXPECT_EQ(h.min(), 0);
}

TEST(LatencyHistogram, CdfIsMonotoneAndEndsAtOne) {
  LatencyHistogram h;
  for (int64_t v = 1000; v < 2'000'000; v += 333) h.Record(v);
  const auto cdf = h.Cdf();
  ASSERT_FALSE(cdf.empty());
  for (size_t i = 1; i < cdf.size(); ++i) {
    EXPECT_GT(cdf[i].first, cdf[i - 1].first);
    EXPECT_GT(cdf[i].second, cdf[i - 1].second);
  }
  EXPECT_DOUBLE_EQ(cdf.back().second, 1.0);
  EXPECT_EQ(cdf.back().first, h.max());
}

TEST(LatencyHistogram, RejectsBadLayout) {
  EXPECT_THROW(LatencyHistogram(2), std::invalid_argument);
  EXPECT_THROW(LatencyHistogram(11, 100), std::invalid_argument);
}

// Windows of send time (loadgen --window-s): every labelled frame in the
// window its send stamp falls in, each window's quantiles by nearest rank
// over its own frames, checked against a brute-force pass over the samples.
TEST(LatencyWindows, EachFrameInTheWindowOfItsSendAndQuantilesByRank) {
  const int64_t start = 1'000'000'000;
  std::mt19937_64 rng(7);
  std::vector<std::pair<int64_t, int64_t>> samples;
  for (int i = 0; i < 5000; ++i) {
    // 4 s of sends, with a gap in [1.5 s, 2 s) that leaves windows empty.
    int64_t send = start + static_cast<int64_t>(rng() % 4'000'000'000);
    if (send >= start + 1'500'000'000 && send < start + 2'000'000'000) continue;
    samples.emplace_back(send, static_cast<int64_t>(rng() % 50'000'000));
  }
  const std::vector<LatencyWindow> w = Windows(samples, start, 0.25);
  ASSERT_EQ(w.size(), 14u) << "16 windows of 0.25 s less the two empty ones";
  int64_t total = 0;
  for (size_t k = 0; k < w.size(); ++k) {
    if (k > 0) {
      EXPECT_GT(w[k].start_wall_ns, w[k - 1].start_wall_ns);
    }
    EXPECT_EQ((w[k].start_wall_ns - start) % 250'000'000, 0);
    std::vector<int64_t> in;
    for (const auto& [send, e2e] : samples) {
      if (send >= w[k].start_wall_ns && send < w[k].start_wall_ns + 250'000'000) in.push_back(e2e);
    }
    std::sort(in.begin(), in.end());
    ASSERT_EQ(w[k].labelled, static_cast<int64_t>(in.size()));
    const auto rank = [&](double q) {
      return in[static_cast<size_t>(std::ceil(q * static_cast<double>(in.size()))) - 1];
    };
    EXPECT_EQ(w[k].p50_ns, rank(0.5));
    EXPECT_EQ(w[k].p99_ns, rank(0.99));
    EXPECT_EQ(w[k].max_ns, in.back());
    total += w[k].labelled;
  }
  EXPECT_EQ(total, static_cast<int64_t>(samples.size()));
}

TEST(LatencyWindows, HundredFramesOfOneToHundredMs) {
  std::vector<std::pair<int64_t, int64_t>> samples;
  for (int64_t ms = 100; ms >= 1; --ms) samples.emplace_back(ms, ms * 1'000'000);
  const std::vector<LatencyWindow> w = Windows(samples, 0, 1.0);
  ASSERT_EQ(w.size(), 1u);
  EXPECT_EQ(w[0].labelled, 100);
  EXPECT_EQ(w[0].p50_ns, 50'000'000);
  EXPECT_EQ(w[0].p99_ns, 99'000'000);
  EXPECT_EQ(w[0].max_ns, 100'000'000);
  EXPECT_TRUE(Windows(samples, 0, 0).empty());
}

// The load generator's tail attribution (the slowest 1% of a step's
// frames): the bounded heap keeps exactly the frames a full sort would.
TEST(SlowestFrames, KeepsTheSameFramesAsSortingThemAll) {
  std::mt19937_64 rng(7);
  for (size_t keep : {size_t{1}, size_t{3}, size_t{50}, size_t{2000}}) {
    std::vector<FrameParts> all;
    SlowestFrames slowest;
    slowest.Reset(keep);
    for (int i = 0; i < 1000; ++i) {
      FrameParts f;
      f.non_compute_ns = static_cast<int64_t>(rng() % 5000);  // with ties
      f.ns[kTailTransportIn] = i;                             // names the frame
      all.push_back(f);
      slowest.Offer(f);
    }
    std::vector<int64_t> kept, expected;
    for (const FrameParts& f : slowest.Take()) kept.push_back(f.non_compute_ns);
    std::sort(all.begin(), all.end(), [](const FrameParts& a, const FrameParts& b) {
      return a.non_compute_ns > b.non_compute_ns;
    });
    for (size_t i = 0; i < std::min(keep, all.size()); ++i)
      expected.push_back(all[i].non_compute_ns);
    std::sort(kept.begin(), kept.end());
    std::sort(expected.begin(), expected.end());
    EXPECT_EQ(kept, expected) << "keep " << keep;
    EXPECT_TRUE(slowest.Take().empty());
  }
}

TEST(SlowestFrames, HandWorkedAttribution) {
  auto frame = [](int64_t in, int64_t queue, int64_t publish, int64_t back) {
    FrameParts f;
    f.ns = {in, queue, publish, back};
    f.non_compute_ns = in + queue + publish + back;
    return f;
  };
  // Three slow frames, one slow in each of three parts, and two fast ones.
  const std::vector<FrameParts> frames = {frame(900, 10, 0, 20), frame(10, 800, 0, 30),
                                          frame(20, 10, 0, 1000), frame(1, 1, 0, 1),
                                          frame(2, 2, 0, 2)};
  const TailAttribution t = AttributeTail(frames, 3);
  EXPECT_EQ(t.frames, 3);
  EXPECT_EQ(t.non_compute_min_ns, 840);
  EXPECT_DOUBLE_EQ(t.mean_ns[kTailTransportIn], 310);
  EXPECT_DOUBLE_EQ(t.mean_ns[kTailQueueWait], 820.0 / 3);
  EXPECT_DOUBLE_EQ(t.mean_ns[kTailPublish], 0);
  EXPECT_DOUBLE_EQ(t.mean_ns[kTailReturnPath], 350);
  EXPECT_EQ(t.largest[kTailTransportIn], 1);
  EXPECT_EQ(t.largest[kTailQueueWait], 1);
  EXPECT_EQ(t.largest[kTailPublish], 0);
  EXPECT_EQ(t.largest[kTailReturnPath], 1);
  EXPECT_EQ(AttributeTail(frames, 100).frames, 5);
  EXPECT_EQ(AttributeTail({}, 3).frames, 0);
}

}  // namespace
}  // namespace pn4d::clients
