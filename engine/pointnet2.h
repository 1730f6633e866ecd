// PointNet++ index operations: farthest point sampling, ball query and
// three-nearest-neighbour search. They return indices only (no gradient is
// needed through them), so the trainer calls these same functions and the
// engine and the trainer group exactly the same points.
// Pure functions: safe from any thread.
#pragma once

#include <vector>

#include "common/tensor.h"

namespace pn4d {

// Indices of `npoint` points chosen by farthest point sampling, starting at
// index 0; each next pick maximises the squared distance to the picked set
// (ties: lowest index). Defined for duplicates and npoint > points.rows().
std::vector<int> FarthestPointSample(const PointCloud& points, int npoint);

// For each centroid, the first `nsample` indices (in index order) of points
// with squared distance < radius^2, padded with the first found. A centroid
// with no point in its ball (only possible if it is not one of `points`) gets
// its nearest point. Row-major result: centroids.rows() x nsample.
std::vector<int> BallQuery(const PointCloud& points, const PointCloud& centroids, float radius,
                           int nsample);

// For each target point, up to 3 nearest source points by squared distance
// (ties: lower index) and normalised inverse-distance weights 1/(d^2 + 1e-8).
// Results are targets.rows() x k with k = min(3, sources.rows()).
struct NeighborWeights {
  int k = 0;
  std::vector<int> index;
  std::vector<float> weight;
};
NeighborWeights ThreeNearest(const PointCloud& targets, const PointCloud& sources);

// Rows of `points` at `index`.
PointCloud GatherPoints(const PointCloud& points, const std::vector<int>& index);

// The same operations into the caller's buffers, for a step that allocates
// nothing once its buffers have their sizes. Same arithmetic, same results.
// `PointColumns` holds a cloud's x, y and z as separate arrays (the layout
// the distance loops vectorise on), computed once and shared by the queries.
struct PointColumns {
  Eigen::ArrayXf x, y, z;
  void Assign(const PointCloud& points);
};
void FarthestPointSample(const PointColumns& points, int npoint, Eigen::ArrayXf* dist,
                         std::vector<int>* picked);
// Centroids `c0 .. c0 + nc - 1` of `centroids`.
void BallQuery(const PointColumns& points, const PointCloud& centroids, int c0, int nc,
               float radius, int nsample, std::vector<int>* index);
void GatherPoints(const PointCloud& points, const std::vector<int>& index, PointCloud* out);

}  // namespace pn4d
