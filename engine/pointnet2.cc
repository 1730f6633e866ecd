#include "engine/pointnet2.h"

#include <algorithm>
#include <limits>

namespace pn4d {

void PointColumns::Assign(const PointCloud& points) {
  x = points.col(0);
  y = points.col(1);
  z = points.col(2);
}

void FarthestPointSample(const PointColumns& points, int npoint, Eigen::ArrayXf* dist_buffer,
                         std::vector<int>* picked) {
  const int n = static_cast<int>(points.x.size());
  picked->assign(std::max(npoint, 0), 0);
  if (n == 0 || npoint <= 0) return;
  // Structure of arrays so that the distance update and the max vectorise;
  // the index of the max is then the first point that equals it (ties: lowest).
  const Eigen::ArrayXf& x = points.x;
  const Eigen::ArrayXf& y = points.y;
  const Eigen::ArrayXf& z = points.z;
  Eigen::ArrayXf& dist = *dist_buffer;
  dist.setConstant(n, std::numeric_limits<float>::infinity());
  int last = 0;
  for (int k = 0; k < npoint; ++k) {
    (*picked)[k] = last;
    if (k + 1 == npoint) break;
    dist = dist.min((x - x[last]).square() + (y - y[last]).square() + (z - z[last]).square());
    const float best_d = dist.maxCoeff();
    int best = 0;
    while (dist[best] != best_d) ++best;
    last = best;
  }
}

std::vector<int> FarthestPointSample(const PointCloud& points, int npoint) {
  PointColumns columns;
  columns.Assign(points);
  Eigen::ArrayXf dist;
  std::vector<int> picked;
  FarthestPointSample(columns, npoint, &dist, &picked);
  return picked;
}

void BallQuery(const PointColumns& points, const PointCloud& centroids, int c0, int m, float radius,
               int nsample, std::vector<int>* index_out) {
  const int n = static_cast<int>(points.x.size());
  const float r2 = radius * radius;
  std::vector<int>& index = *index_out;
  index.assign(static_cast<size_t>(m) * nsample, 0);
  const Eigen::ArrayXf& x = points.x;
  const Eigen::ArrayXf& y = points.y;
  const Eigen::ArrayXf& z = points.z;
  // Distances are computed a chunk at a time (vectorised), then scanned in
  // index order without branches, stopping once nsample are found.
  constexpr int kChunk = 128;
  Eigen::Array<float, kChunk, 1> d;
  int hits[kChunk];
  for (int c = 0; c < m; ++c) {
    int* out = index.data() + static_cast<size_t>(c) * nsample;
    const float cx = centroids(c0 + c, 0), cy = centroids(c0 + c, 1), cz = centroids(c0 + c, 2);
    int found = 0;
    for (int i0 = 0; i0 < n && found < nsample; i0 += kChunk) {
      const int len = std::min(kChunk, n - i0);
      d.head(len) = (x.segment(i0, len) - cx).square() + (y.segment(i0, len) - cy).square() +
                    (z.segment(i0, len) - cz).square();
      int k = 0;
      for (int j = 0; j < len; ++j) {
        hits[k] = i0 + j;
        k += d[j] < r2 ? 1 : 0;
      }
      const int take = std::min(k, nsample - found);
      std::copy(hits, hits + take, out + found);
      found += take;
    }
    if (found == 0) {
      // Nothing within the radius (every point was scanned): the nearest
      // point, the first of equals, stands in.
      int nearest = 0;
      float nearest_d = std::numeric_limits<float>::infinity();
      for (int i = 0; i < n; ++i) {
        const float di =
            (x[i] - cx) * (x[i] - cx) + (y[i] - cy) * (y[i] - cy) + (z[i] - cz) * (z[i] - cz);
        if (di < nearest_d) {
          nearest_d = di;
          nearest = i;
        }
      }
      out[found++] = nearest;
    }
    for (int k = found; k < nsample; ++k) out[k] = out[0];
  }
}

std::vector<int> BallQuery(const PointCloud& points, const PointCloud& centroids, float radius,
                           int nsample) {
  PointColumns columns;
  columns.Assign(points);
  std::vector<int> index;
  BallQuery(columns, centroids, 0, static_cast<int>(centroids.rows()), radius, nsample, &index);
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

void GatherPoints(const PointCloud& points, const std::vector<int>& index, PointCloud* out) {
  out->resize(static_cast<int>(index.size()), 3);
  for (size_t i = 0; i < index.size(); ++i) out->row(i) = points.row(index[i]);
}

PointCloud GatherPoints(const PointCloud& points, const std::vector<int>& index) {
  PointCloud out;
  GatherPoints(points, index, &out);
  return out;
}

}  // namespace pn4d
