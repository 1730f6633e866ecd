// FPS, ball query and 3-NN against brute-force references written from the
// definitions in docs/design/model.md.
#include "engine/pointnet2.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <numeric>

#include "tests/engine/test_util.h"

namespace pn4d {
namespace {

float D2(const PointCloud& p, int i, const PointCloud& q, int j) {
  return (p.row(i) - q.row(j)).squaredNorm();
}

// O(n * npoint * picked): recompute the distance to the picked set from scratch.
std::vector<int> BruteFps(const PointCloud& p, int npoint) {
  std::vector<int> picked = {0};
  while (static_cast<int>(picked.size()) < npoint) {
    int best = 0;
    float best_d = -1.f;
    for (int i = 0; i < p.rows(); ++i) {
      float d = std::numeric_limits<float>::infinity();
      for (int j : picked) d = std::min(d, D2(p, i, p, j));
      if (d > best_d) {
        best_d = d;
        best = i;
      }
    }
    picked.push_back(best);
  }
  picked.resize(npoint);
  return picked;
}

std::vector<int> BruteBall(const PointCloud& p, const PointCloud& c, float r, int ns) {
  std::vector<int> out;
  for (int k = 0; k < c.rows(); ++k) {
    std::vector<int> in;
    for (int i = 0; i < p.rows(); ++i) {
      if (D2(p, i, c, k) < r * r) in.push_back(i);
    }
    if (in.empty()) {  // nearest point
      int best = 0;
      for (int i = 1; i < p.rows(); ++i) {
        if (D2(p, i, c, k) < D2(p, best, c, k)) best = i;
      }
      in.push_back(best);
    }
    for (int s = 0; s < ns; ++s) out.push_back(s < static_cast<int>(in.size()) ? in[s] : in[0]);
  }
  return out;
}

TEST(FarthestPointSample, MatchesBruteForceOnRandomClouds) {
  for (int seed = 0; seed < 5; ++seed) {
    PointCloud p = testing::RandomCloud(200 + 37 * seed, seed);
    EXPECT_EQ(FarthestPointSample(p, 50), BruteFps(p, 50)) << "seed " << seed;
  }
}

TEST(FarthestPointSample, HandlesDuplicatesAndMorePicksThanPoints) {
  PointCloud p = testing::RandomCloud(10, 3);
  PointCloud dup(30, 3);
  for (int i = 0; i < 30; ++i) dup.row(i) = p.row(i % 10);  // every point three times
  std::vector<int> got = FarthestPointSample(dup, 25);
  EXPECT_EQ(got, BruteFps(dup, 25));
  // The first 10 picks cover every distinct point once.
  std::vector<int> distinct;
  for (int i = 0; i < 10; ++i) distinct.push_back(got[i] % 10);
  std::sort(distinct.begin(), distinct.end());
  std::vector<int> all(10);
  std::iota(all.begin(), all.end(), 0);
  EXPECT_EQ(distinct, all);
  // npoint > N: defined, and equal to the reference.
  EXPECT_EQ(FarthestPointSample(p, 17), BruteFps(p, 17));
}

TEST(BallQuery, MatchesBruteForce) {
  for (int seed = 0; seed < 4; ++seed) {
    PointCloud p = testing::RandomCloud(300, 10 + seed);
    PointCloud c = GatherPoints(p, FarthestPointSample(p, 40));
    for (float r : {0.05f, 0.3f, 1.0f, 5.0f}) {
      EXPECT_EQ(BallQuery(p, c, r, 16), BruteBall(p, c, r, 16)) << "seed " << seed << " r " << r;
    }
  }
}

TEST(BallQuery, ShortNeighbourhoodsArePaddedWithTheFirstNeighbour) {
  PointCloud p(3, 3);
  p << 0, 0, 0, 10, 0, 0, 0.1f, 0, 0;
  PointCloud c = p.topRows(1);
  std::vector<int> got = BallQuery(p, c, 0.5f, 5);
  EXPECT_EQ(got, (std::vector<int>{0, 2, 0, 0, 0}));
}

TEST(BallQuery, DuplicatePointsAllCount) {
  PointCloud p = PointCloud::Zero(6, 3);
  std::vector<int> got = BallQuery(p, p.topRows(1), 0.1f, 4);
  EXPECT_EQ(got, (std::vector<int>{0, 1, 2, 3}));
}

TEST(ThreeNearest, MatchesSortedDistances) {
  PointCloud src = testing::RandomCloud(50, 5);
  PointCloud tgt = testing::RandomCloud(20, 6);
  NeighborWeights nw = ThreeNearest(tgt, src);
  ASSERT_EQ(nw.k, 3);
  for (int t = 0; t < tgt.rows(); ++t) {
    std::vector<int> order(src.rows());
    std::iota(order.begin(), order.end(), 0);
    std::stable_sort(order.begin(), order.end(),
                     [&](int a, int b) { return D2(tgt, t, src, a) < D2(tgt, t, src, b); });
    float sum = 0;
    for (int k = 0; k < 3; ++k) sum += 1.f / (D2(tgt, t, src, order[k]) + 1e-8f);
    for (int k = 0; k < 3; ++k) {
      EXPECT_EQ(nw.index[t * 3 + k], order[k]);
      EXPECT_NEAR(nw.weight[t * 3 + k], (1.f / (D2(tgt, t, src, order[k]) + 1e-8f)) / sum, 1e-5);
    }
  }
}

TEST(ThreeNearest, FewerThanThreeSources) {
  PointCloud src = testing::RandomCloud(2, 1);
  PointCloud tgt = testing::RandomCloud(4, 2);
  NeighborWeights nw = ThreeNearest(tgt, src);
  EXPECT_EQ(nw.k, 2);
  for (int t = 0; t < 4; ++t) EXPECT_NEAR(nw.weight[2 * t] + nw.weight[2 * t + 1], 1.f, 1e-6);
}

}  // namespace
}  // namespace pn4d
