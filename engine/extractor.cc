#include "engine/extractor.h"

#include <algorithm>

#include "engine/parallel_for.h"
#include "engine/pointnet2.h"
#include "engine/weights.h"

namespace pn4d {
namespace {
// Centroids grouped and run through the MLP together: big enough for an
// efficient GEMM, small enough to stay in cache. Fixed, so results do not
// depend on the thread count.
constexpr int kCentroidBlock = 32;
}  // namespace

Extractor::Extractor(const ModelConfig& c, const Weights& w, Precision precision) {
  const bool bf16 = precision == Precision::kBf16;
  for (int i = 0; i < c.sa_size(); ++i) {
    SaLevel level;
    level.npoint = c.sa(i).npoint();
    level.nsample = c.sa(i).nsample();
    level.radius = c.sa(i).radius();
    level.global = c.sa(i).global();
    for (int j = 0; j < c.sa(i).mlp_size(); ++j) {
      level.mlp.push_back(LoadDenseFoldedBn(
          w, "extractor.sa" + std::to_string(i) + ".mlp" + std::to_string(j), c.bn_eps()));
      if (bf16) level.mlp_bf16.emplace_back(level.mlp.back());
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

namespace {
// Forward's buffers, one set per thread (each worker, and each OpenMP thread
// of a multi-threaded extraction, has its own): sized by the first frame,
// then reused. A buffer per layer output (rather than two that swap) keeps
// each at one size, so a steady-state frame allocates nothing here. Eigen's
// GEMM packing buffers come from the stack below EIGEN_STACK_ALLOCATION_LIMIT
// (raised in common/CMakeLists.txt so that this preset's stay under it).
// Same arithmetic as before, same bits.
struct LevelScratch {
  PointColumns columns;
  Eigen::ArrayXf fps_dist;
  std::vector<int> centroid_idx;
  PointCloud centroids;
  Mat point_term, centroid_term, pooled;
};
struct ForwardScratch {
  std::vector<LevelScratch> levels;
  Mat global_in;
  std::vector<Mat> global_out;
  RowVec global, projected;
  Mat no_features;
};
struct BlockScratch {
  std::vector<int> idx;
  Mat x;
  std::vector<Mat> out;
};
thread_local ForwardScratch t_forward;
// One per SA level, so that each keeps that level's sizes.
thread_local std::vector<BlockScratch> t_blocks;

// The MLP's layers `first..` on `x`, each into its own buffer of `out`;
// returns the last output (`x` itself when there is no layer to run). With
// `bf16` (the same layers packed for Bf16Gemm) the layers run in bf16.
const Mat& RunMlpInto(const std::vector<Dense>& mlp, const std::vector<Bf16Weights>& bf16,
                      const Mat& x, size_t first, std::vector<Mat>* out) {
  if (out->size() < mlp.size()) out->resize(mlp.size());
  const Mat* in = &x;
  for (size_t j = first; j < mlp.size(); ++j) {
    Mat& y = (*out)[j];
    if (!bf16.empty()) {
      Bf16Gemm(bf16[j], *in, /*relu=*/true, &y);
      in = &y;
      continue;
    }
    const Dense& d = mlp[j];
    y.resize(in->rows(), d.out());
    y.noalias() = *in * d.wt;
    y.rowwise() += d.b;
    ReluInPlace(y);
    in = &y;
  }
  return *in;
}
}  // namespace

void Extractor::Forward(const PointCloud& points, int threads, Vec* feature, Levels* levels) const {
  ForwardScratch& sc = t_forward;
  if (sc.levels.size() < sa_.size()) sc.levels.resize(sa_.size());
  const PointCloud* xyz = &points;
  const Mat* feat = &sc.no_features;  // empty at level 0
  if (levels) {
    levels->xyz.assign(1, points);
    levels->features.assign(1, Mat());
  }
  for (size_t li = 0; li < sa_.size(); ++li) {
    const SaLevel& level = sa_[li];
    LevelScratch& ls = sc.levels[li];
    const int c_in = 3 + static_cast<int>(feat->cols());
    if (level.global) {
      Mat& x = sc.global_in;
      x.resize(xyz->rows(), c_in);
      x.leftCols(3) = *xyz;
      if (feat->cols()) x.rightCols(feat->cols()) = *feat;
      sc.global = RunMlpInto(level.mlp, level.mlp_bf16, x, 0, &sc.global_out).colwise().maxCoeff();
      break;
    }
    ls.columns.Assign(*xyz);
    FarthestPointSample(ls.columns, level.npoint, &ls.fps_dist, &ls.centroid_idx);
    GatherPoints(*xyz, ls.centroid_idx, &ls.centroids);
    const PointCloud& centroids = ls.centroids;
    const int m = level.npoint, ns = level.nsample;
    const int c_out = level.mlp.back().out();
    // The first layer is linear in its input [p_j - c, f_j], so it splits
    // into a term per point and a term per centroid:
    //   (p_j - c) Wx + f_j Wf + b = (p_j Wx + f_j Wf) - (c Wx - b).
    // Computed once per point instead of once per (centroid, neighbour)
    // pair: nsample * npoint / N times fewer FLOPs for that layer (8x at
    // the small preset), and no gathered copy of the input features.
    const Dense& first = level.mlp.front();
    Mat& point_term = ls.point_term;
    point_term.noalias() = *xyz * first.wt.topRows<3>();
    if (feat->cols()) point_term.noalias() += *feat * first.wt.bottomRows(feat->cols());
    Mat& centroid_term = ls.centroid_term;
    centroid_term.noalias() = centroids * first.wt.topRows<3>();
    if (first.b.size()) centroid_term.rowwise() -= first.b;
    Mat& pooled = ls.pooled;
    pooled.resize(m, c_out);
    const PointColumns& columns = ls.columns;
    const int blocks = (m + kCentroidBlock - 1) / kCentroidBlock;
    ParallelFor(blocks, threads, [&](int b) {
      if (t_blocks.size() < sa_.size()) t_blocks.resize(sa_.size());
      BlockScratch& bs = t_blocks[li];
      const int c0 = b * kCentroidBlock;
      const int nc = std::min(kCentroidBlock, m - c0);
      BallQuery(columns, centroids, c0, nc, level.radius, ns, &bs.idx);
      Mat& x = bs.x;
      x.resize(static_cast<int>(nc) * ns, first.out());
      for (int c = 0; c < nc; ++c) {
        for (int s = 0; s < ns; ++s) {
          const int j = bs.idx[static_cast<size_t>(c) * ns + s];
          x.row(c * ns + s) = (point_term.row(j) - centroid_term.row(c0 + c)).cwiseMax(0.0f);
        }
      }
      const Mat& y = RunMlpInto(level.mlp, level.mlp_bf16, x, /*first=*/1, &bs.out);
      for (int c = 0; c < nc; ++c) {
        pooled.row(c0 + c) = y.middleRows(c * ns, ns).colwise().maxCoeff();
      }
    });
    xyz = &ls.centroids;
    feat = &ls.pooled;
    if (levels) {
      levels->xyz.push_back(*xyz);
      levels->features.push_back(*feat);
    }
  }
  if (levels) levels->global = sc.global;
  if (has_proj_) {
    DenseRow(proj_, sc.global, &sc.projected);
    *feature = sc.projected.transpose();
  } else {
    *feature = sc.global.transpose();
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
