#include "engine/extractor.h"

#include <algorithm>

#include "engine/pointnet2.h"
#include "engine/weights.h"

namespace pn4d {
namespace {
// Centroids grouped and run through the MLP together: big enough for an
// efficient GEMM, small enough to stay in cache. Fixed, so results do not
// depend on the thread count.
constexpr int kCentroidBlock = 32;
}  // namespace

Extractor::Extractor(const ModelConfig& c, const Weights& w) {
  for (int i = 0; i < c.sa_size(); ++i) {
    SaLevel level;
    level.npoint = c.sa(i).npoint();
    level.nsample = c.sa(i).nsample();
    level.radius = c.sa(i).radius();
    level.global = c.sa(i).global();
    for (int j = 0; j < c.sa(i).mlp_size(); ++j) {
      level.mlp.push_back(LoadDenseFoldedBn(
          w, "extractor.sa" + std::to_string(i) + ".mlp" + std::to_string(j), c.bn_eps()));
    }
    sa_.push_back(std::move(level));
  }
  has_proj_ = HasFrameProjection(c);
  if (has_proj_) proj_ = LoadDense(w, "extractor.proj", true);
  for (int k = 0; k < c.fp_size(); ++k) {
    std::vector<Dense> mlp;
    for (int j = 0; j < c.fp(k).mlp_size(); ++j) {
      mlp.push_back(LoadDenseFoldedBn(
          w, "extractor.fp" + std::to_string(k) + ".mlp" + std::to_string(j), c.bn_eps()));
    }
    fp_.push_back(std::move(mlp));
  }
}

void Extractor::RunMlp(const std::vector<Dense>& mlp, Mat* x, size_t first) const {
  Mat y;
  for (size_t j = first; j < mlp.size(); ++j) {
    const Dense& d = mlp[j];
    y.resize(x->rows(), d.out());
    y.noalias() = *x * d.wt;
    y.rowwise() += d.b;
    ReluInPlace(y);
    x->swap(y);
  }
}

void Extractor::Forward(const PointCloud& points, int threads, Vec* feature, Levels* levels) const {
  PointCloud xyz = points;
  Mat feat;  // empty at level 0
  if (levels) {
    levels->xyz.assign(1, points);
    levels->features.assign(1, Mat());
  }
  RowVec global;
  for (const SaLevel& level : sa_) {
    const int c_in = 3 + static_cast<int>(feat.cols());
    if (level.global) {
      Mat x(xyz.rows(), c_in);
      x.leftCols(3) = xyz;
      if (feat.cols()) x.rightCols(feat.cols()) = feat;
      RunMlp(level.mlp, &x);
      global = x.colwise().maxCoeff();
      break;
    }
    std::vector<int> centroid_idx = FarthestPointSample(xyz, level.npoint);
    PointCloud centroids = GatherPoints(xyz, centroid_idx);
    const int m = level.npoint, ns = level.nsample;
    std::vector<int> nbr(static_cast<size_t>(m) * ns);
    const int c_out = level.mlp.back().out();
    // The first layer is linear in its input [p_j - c, f_j], so it splits
    // into a term per point and a term per centroid:
    //   (p_j - c) Wx + f_j Wf + b = (p_j Wx + f_j Wf) - (c Wx - b).
    // Computed once per point instead of once per (centroid, neighbour)
    // pair: nsample * npoint / N times fewer FLOPs for that layer (8x at
    // the small preset), and no gathered copy of the input features.
    const Dense& first = level.mlp.front();
    Mat point_term = xyz * first.wt.topRows<3>();
    if (feat.cols()) point_term.noalias() += feat * first.wt.bottomRows(feat.cols());
    Mat centroid_term = centroids * first.wt.topRows<3>();
    if (first.b.size()) centroid_term.rowwise() -= first.b;
    Mat pooled(m, c_out);
    const int blocks = (m + kCentroidBlock - 1) / kCentroidBlock;
#pragma omp parallel for num_threads(threads) if (threads > 1) schedule(dynamic)
    for (int b = 0; b < blocks; ++b) {
      const int c0 = b * kCentroidBlock;
      const int nc = std::min(kCentroidBlock, m - c0);
      std::vector<int> idx = BallQuery(xyz, centroids.middleRows(c0, nc), level.radius, ns);
      Mat x(static_cast<int>(nc) * ns, first.out());
      for (int c = 0; c < nc; ++c) {
        for (int s = 0; s < ns; ++s) {
          const int j = idx[static_cast<size_t>(c) * ns + s];
          x.row(c * ns + s) = (point_term.row(j) - centroid_term.row(c0 + c)).cwiseMax(0.0f);
        }
      }
      RunMlp(level.mlp, &x, /*first=*/1);
      for (int c = 0; c < nc; ++c) {
        pooled.row(c0 + c) = x.middleRows(c * ns, ns).colwise().maxCoeff();
      }
    }
    xyz = std::move(centroids);
    feat = std::move(pooled);
    if (levels) {
      levels->xyz.push_back(xyz);
      levels->features.push_back(feat);
    }
  }
  if (levels) levels->global = global;
  if (has_proj_) {
    RowVec f;
    DenseRow(proj_, global, &f);
    *feature = f.transpose();
  } else {
    *feature = global.transpose();
  }
}

void Extractor::PropagateToPoints(const Levels& levels, int threads, Mat* point_features) const {
  const int L = static_cast<int>(sa_.size());
  // Source features, starting from the global vector.
  Mat src_feat = levels.global;
  for (int k = 0; k < static_cast<int>(fp_.size()); ++k) {
    const int target = L - 2 - k;  // -1 = the input points
    const PointCloud& tgt_xyz = levels.xyz[target + 1];
    const Mat& skip = target >= 0 ? levels.features[target + 1] : Mat();
    const int n = static_cast<int>(tgt_xyz.rows());
    const int skip_dim = target >= 0 ? static_cast<int>(skip.cols()) : 3;
    Mat x(n, src_feat.cols() + skip_dim);
    if (k == 0) {
      x.leftCols(src_feat.cols()).rowwise() = src_feat.row(0);
    } else {
      const PointCloud& src_xyz = levels.xyz[target + 2];
      NeighborWeights nw = ThreeNearest(tgt_xyz, src_xyz);
      for (int t = 0; t < n; ++t) {
        RowVec acc = RowVec::Zero(src_feat.cols());
        for (int q = 0; q < nw.k; ++q) {
          const size_t o = static_cast<size_t>(t) * nw.k + q;
          acc += nw.weight[o] * src_feat.row(nw.index[o]);
        }
        x.row(t).head(src_feat.cols()) = acc;
      }
    }
    if (target >= 0) {
      x.rightCols(skip_dim) = skip;
    } else {
      x.rightCols(3) = tgt_xyz;
    }
    Mat y;
    for (const Dense& d : fp_[k]) {
      DenseForward(d, x, &y, threads);
      ReluInPlace(y);
      x.swap(y);
    }
    src_feat = std::move(x);
  }
  *point_features = std::move(src_feat);
}

}  // namespace pn4d
