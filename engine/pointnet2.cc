#include "engine/pointnet2.h"

#include <algorithm>
#include <limits>

namespace pn4d {

std::vector<int> FarthestPointSample(const PointCloud& points, int npoint) {
  const int n = static_cast<int>(points.rows());
  std::vector<int> picked(std::max(npoint, 0), 0);
  if (n == 0 || npoint <= 0) return picked;
  // Structure of arrays so that the distance update vectorises.
  std::vector<float> x(n), y(n), z(n), dist(n, std::numeric_limits<float>::infinity());
  for (int i = 0; i < n; ++i) {
    x[i] = points(i, 0);
    y[i] = points(i, 1);
    z[i] = points(i, 2);
  }
  int last = 0;
  for (int k = 0; k < npoint; ++k) {
    picked[k] = last;
    if (k + 1 == npoint) break;
    const float cx = x[last], cy = y[last], cz = z[last];
    for (int i = 0; i < n; ++i) {
      const float dx = x[i] - cx, dy = y[i] - cy, dz = z[i] - cz;
      dist[i] = std::min(dist[i], dx * dx + dy * dy + dz * dz);
    }
    int best = 0;
    float best_d = dist[0];
    for (int i = 1; i < n; ++i) {
      if (dist[i] > best_d) {
        best_d = dist[i];
        best = i;
      }
    }
    last = best;
  }
  return picked;
}

std::vector<int> BallQuery(const PointCloud& points, const PointCloud& centroids, float radius,
                           int nsample) {
  const int n = static_cast<int>(points.rows());
  const int m = static_cast<int>(centroids.rows());
  const float r2 = radius * radius;
  std::vector<int> index(static_cast<size_t>(m) * nsample, 0);
  for (int c = 0; c < m; ++c) {
    int* out = index.data() + static_cast<size_t>(c) * nsample;
    const float cx = centroids(c, 0), cy = centroids(c, 1), cz = centroids(c, 2);
    int found = 0;
    int nearest = 0;
    float nearest_d = std::numeric_limits<float>::infinity();
    for (int i = 0; i < n && found < nsample; ++i) {
      const float dx = points(i, 0) - cx, dy = points(i, 1) - cy, dz = points(i, 2) - cz;
      const float d = dx * dx + dy * dy + dz * dz;
      if (d < r2) out[found++] = i;
      if (d < nearest_d) {
        nearest_d = d;
        nearest = i;
      }
    }
    if (found == 0) out[found++] = nearest;
    for (int k = found; k < nsample; ++k) out[k] = out[0];
  }
  return index;
}

NeighborWeights ThreeNearest(const PointCloud& targets, const PointCloud& sources) {
  NeighborWeights nw;
  const int m = static_cast<int>(targets.rows());
  const int n = static_cast<int>(sources.rows());
  nw.k = std::min(3, n);
  nw.index.assign(static_cast<size_t>(m) * nw.k, 0);
  nw.weight.assign(static_cast<size_t>(m) * nw.k, 0.f);
  if (nw.k == 0) return nw;
  for (int t = 0; t < m; ++t) {
    int best_i[3] = {-1, -1, -1};
    float best_d[3] = {std::numeric_limits<float>::infinity(),
                       std::numeric_limits<float>::infinity(),
                       std::numeric_limits<float>::infinity()};
    const float tx = targets(t, 0), ty = targets(t, 1), tz = targets(t, 2);
    for (int i = 0; i < n; ++i) {
      const float dx = sources(i, 0) - tx, dy = sources(i, 1) - ty, dz = sources(i, 2) - tz;
      const float d = dx * dx + dy * dy + dz * dz;
      // Strict < keeps the lower index first among equal distances.
      if (d < best_d[2] || best_i[2] < 0) {
        int slot = 2;
        while (slot > 0 && (best_i[slot - 1] < 0 || d < best_d[slot - 1])) {
          best_d[slot] = best_d[slot - 1];
          best_i[slot] = best_i[slot - 1];
          --slot;
        }
        best_d[slot] = d;
        best_i[slot] = i;
      }
    }
    float sum = 0.f;
    float w[3];
    for (int k = 0; k < nw.k; ++k) {
      w[k] = 1.f / (best_d[k] + 1e-8f);
      sum += w[k];
    }
    for (int k = 0; k < nw.k; ++k) {
      nw.index[static_cast<size_t>(t) * nw.k + k] = best_i[k];
      nw.weight[static_cast<size_t>(t) * nw.k + k] = w[k] / sum;
    }
  }
  return nw;
}

PointCloud GatherPoints(const PointCloud& points, const std::vector<int>& index) {
  PointCloud out(static_cast<int>(index.size()), 3);
  for (size_t i = 0; i < index.size(); ++i) out.row(i) = points.row(index[i]);
  return out;
}

}  // namespace pn4d
