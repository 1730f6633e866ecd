// The one percentile rule against its definition by brute force: the
// smallest measured value with at least q * n values at or below it.
#include "common/format.h"

#include <gtest/gtest.h>

#include <random>

namespace pn4d {
namespace {

double BruteForceNearestRank(const std::vector<double>& values, double q) {
  // Counting in integers: "at least q * n" with q = k / 1000 exactly.
  const long k = std::lround(q * 1000);
  double best = 0;
  bool found = false;
  for (double candidate : values) {
    long at_or_below = 0;
    for (double v : values) at_or_below += v <= candidate;
    if (at_or_below * 1000 >= k * static_cast<long>(values.size()) &&
        (!found || candidate < best)) {
      best = candidate;
      found = true;
    }
  }
  return found ? best : values.front();
}

TEST(NearestRankTest, MatchesBruteForceOnRandomSamples) {
  std::mt19937 rng(7);
  for (int trial = 0; trial < 200; ++trial) {
    std::vector<double> values(1 + rng() % 300);
    for (double& v : values) v = rng() % 1000;
    for (double q : {0.001, 0.1, 0.5, 0.9, 0.99, 0.999, 1.0}) {
      ASSERT_EQ(NearestRankPercentile(values, q), BruteForceNearestRank(values, q))
          << "n " << values.size() << " q " << q;
    }
  }
}

TEST(NearestRankTest, WholeDecimalRanksStayWhole) {
  // 0.99 * 100 is 99.00000000000001 in binary: without the tolerance the
  // p99 of 1..100 would be 100, the maximum.
  std::vector<double> values;
  for (int i = 1; i <= 100; ++i) values.push_back(i);
  EXPECT_EQ(NearestRankPercentile(values, 0.99), 99);
  EXPECT_EQ(NearestRankPercentile(values, 0.5), 50);
  EXPECT_EQ(NearestRankPercentile(values, 1.0), 100);
  EXPECT_EQ(NearestRankPercentile(values, 0.0), 1);
  EXPECT_EQ(NearestRank(1, 0.99), 1u);
}

TEST(NearestRankTest, EmptyIsZero) { EXPECT_EQ(NearestRankPercentile({}, 0.5), 0); }

TEST(JsonStringTest, EscapesQuotesBackslashesAndControls) {
  EXPECT_EQ(JsonString("a\"b\\c"), "\"a\\\"b\\\\c\"");
  EXPECT_EQ(JsonString(std::string("x\ny\x01", 4)), "\"x\\u000ay\\u0001\"");
  EXPECT_EQ(JsonString(""), "\"\"");
}

TEST(FormatNumberTest, AppliesTheFormat) {
  EXPECT_EQ(FormatNumber("%.2f", 3.14159), "3.14");
  EXPECT_EQ(FormatNumber("%.1f%%", 90.15), "90.2%");
}

}  // namespace
}  // namespace pn4d
