#include "service/latency_recorder.h"

#include <gtest/gtest.h>

namespace pn4d::service {
namespace {

TEST(LatencySummary, NearestRankOnHandWorkedSamples) {
  // 1..100 microseconds: nearest-rank p50 = 50, p90 = 90, p99 = 99, max = 100.
  std::vector<uint64_t> ns;
  for (int i = 100; i >= 1; --i) ns.push_back(static_cast<uint64_t>(i) * 1000);
  const LatencySummary s = Summarize(&ns);
  EXPECT_EQ(s.samples, 100u);
  EXPECT_FLOAT_EQ(s.p50_us, 50);
  EXPECT_FLOAT_EQ(s.p90_us, 90);
  EXPECT_FLOAT_EQ(s.p99_us, 99);
  EXPECT_FLOAT_EQ(s.max_us, 100);
}

TEST(LatencySummary, SmallAndEmpty) {
  std::vector<uint64_t> none;
  EXPECT_EQ(Summarize(&none).samples, 0u);
  std::vector<uint64_t> three = {3000, 1000, 2000};
  const LatencySummary s = Summarize(&three);
  EXPECT_FLOAT_EQ(s.p50_us, 2);  // ceil(1.5) = rank 2
  EXPECT_FLOAT_EQ(s.p90_us, 3);  // ceil(2.7) = rank 3
  EXPECT_FLOAT_EQ(s.max_us, 3);
}

TEST(LatencyRecorder, DrainsOnlyNewSamplesAndKeepsTheNewestWhenLapped) {
  LatencyRecorder r;
  for (uint64_t i = 0; i < 10; ++i) r.Record(i);
  std::vector<uint64_t> out;
  r.DrainNew(&out);
  ASSERT_EQ(out.size(), 10u);
  EXPECT_EQ(out.front(), 0u);
  out.clear();
  r.DrainNew(&out);
  EXPECT_TRUE(out.empty());
  const uint64_t n = LatencyRecorder::kCapacity + 50;
  for (uint64_t i = 0; i < n; ++i) r.Record(1000 + i);
  r.DrainNew(&out);
  ASSERT_EQ(out.size(), LatencyRecorder::kCapacity);
  EXPECT_EQ(out.front(), 1000 + n - LatencyRecorder::kCapacity);
  EXPECT_EQ(out.back(), 1000 + n - 1);
}

}  // namespace
}  // namespace pn4d::service
