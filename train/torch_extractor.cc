#include "train/torch_extractor.h"

#include <ATen/ATen.h>
#include <ATen/Parallel.h>

#include <algorithm>
#include <cstring>

#include "engine/frame_sampler.h"
#include "engine/pointnet2.h"

namespace pn4d::train {
namespace {

constexpr double kBnMomentum = 0.1;

PointCloud ToCloud(const at::Tensor& frame) {  // [n, 3] float32 contiguous
  PointCloud p(frame.size(0), 3);
  std::memcpy(p.data(), frame.data_ptr<float>(), sizeof(float) * frame.numel());
  return p;
}

at::Tensor FromIndex(const std::vector<int>& idx) {
  return at::tensor(std::vector<int64_t>(idx.begin(), idx.end()), at::kLong);
}

// Rows of `values` [F, n, C] at `index` [F, ...] (per frame), shape [F, ..., C].
at::Tensor GatherRows(const at::Tensor& values, const at::Tensor& index) {
  const int64_t frames = values.size(0), n = values.size(1), c = values.size(2);
  at::Tensor offset = at::arange(frames, at::kLong).mul_(n);
  std::vector<int64_t> view(index.dim(), 1);
  view[0] = frames;
  at::Tensor flat = (index + offset.view(view)).reshape({-1});
  std::vector<int64_t> shape(index.sizes().begin(), index.sizes().end());
  shape.push_back(c);
  return values.reshape({frames * n, c}).index_select(0, flat).view(shape);
}

}  // namespace

Status ResampleFrames(const std::vector<PointCloud>& frames, int num_points, uint64_t stream_seed,
                      at::Tensor* out) {
  const int64_t steps = static_cast<int64_t>(frames.size());
  at::Tensor result = at::empty({steps, num_points, 3}, at::kFloat);
  for (int64_t t = 0; t < steps; ++t) {
    PointCloud sampled;
    PN4D_RETURN_IF_ERROR(ResampleFrame(frames[t].data(), static_cast<int>(frames[t].rows()),
                                       num_points, FrameSeed(stream_seed, t), &sampled, nullptr)
                             .WithContext("frame " + std::to_string(t)));
    std::memcpy(result[t].data_ptr<float>(), sampled.data(), sizeof(float) * sampled.size());
  }
  *out = result;
  return Status::Ok();
}

FrameGeometry ComputeGeometry(const ModelConfig& config, const at::Tensor& points, bool with_fp) {
  at::Tensor pts = points.to(at::kFloat).contiguous();
  const int64_t frames = pts.size(0);
  const int levels = config.sa_size() - 1;  // non-global levels
  // Per frame: every level's centroid and group indices, and FP's neighbours.
  std::vector<std::vector<std::vector<int>>> centroid(frames), group(frames), nn_idx(frames);
  std::vector<std::vector<std::vector<float>>> nn_w(frames);
  const int L = config.sa_size();
  // Neighbours per target point: min(3, points of the source level).
  std::vector<int> nn_k(config.fp_size(), 0);
  for (int k = 1; k < config.fp_size(); ++k) {
    const int source = L - k;  // index into the per-level clouds (0 = input points)
    nn_k[k] = std::min(3, source == 0 ? config.num_points() : config.sa(source - 1).npoint());
  }
  at::parallel_for(0, frames, 1, [&](int64_t begin, int64_t end) {
    for (int64_t f = begin; f < end; ++f) {
      std::vector<PointCloud> clouds = {ToCloud(pts[f])};
      for (int i = 0; i < levels; ++i) {
        const auto& sa = config.sa(i);
        std::vector<int> c = FarthestPointSample(clouds.back(), sa.npoint());
        PointCloud cent = GatherPoints(clouds.back(), c);
        group[f].push_back(BallQuery(clouds.back(), cent, sa.radius(), sa.nsample()));
        centroid[f].push_back(std::move(c));
        clouds.push_back(std::move(cent));
      }
      if (!with_fp) continue;
      for (int k = 1; k < config.fp_size(); ++k) {
        const int target = L - 2 - k;
        NeighborWeights nw = ThreeNearest(clouds[target + 1], clouds[target + 2]);
        nn_idx[f].push_back(std::move(nw.index));
        nn_w[f].push_back(std::move(nw.weight));
      }
    }
  });
  FrameGeometry g;
  g.xyz.push_back(pts);
  for (int i = 0; i < levels; ++i) {
    const auto& sa = config.sa(i);
    std::vector<at::Tensor> ci, gi;
    for (int64_t f = 0; f < frames; ++f) {
      ci.push_back(FromIndex(centroid[f][i]));
      gi.push_back(FromIndex(group[f][i]).view({sa.npoint(), sa.nsample()}));
    }
    at::Tensor c = at::stack(ci);
    g.xyz.push_back(GatherRows(g.xyz.back(), c));
    g.group.push_back(at::stack(gi));
  }
  if (with_fp) {
    for (int k = 1; k < config.fp_size(); ++k) {
      std::vector<at::Tensor> ii, ww;
      for (int64_t f = 0; f < frames; ++f) {
        const auto& w = nn_w[f][k - 1];
        const int64_t n = static_cast<int64_t>(w.size()) / nn_k[k];
        ii.push_back(FromIndex(nn_idx[f][k - 1]).view({n, nn_k[k]}));
        ww.push_back(at::tensor(w, at::kFloat).view({n, nn_k[k]}));
      }
      g.nn_index.push_back(at::stack(ii));
      g.nn_weight.push_back(at::stack(ww));
    }
  }
  return g;
}

at::Tensor SharedMlp(const ParamStore& params, const std::string& prefix, int layers,
                     at::Tensor rows, bool training, float bn_eps) {
  for (int j = 0; j < layers; ++j) {
    const std::string p = prefix + ".mlp" + std::to_string(j);
    rows = at::linear(rows, params.Get(p + ".weight"), params.Get(p + ".bias"));
    // The running statistics are buffers updated in place by batch_norm.
    rows = at::batch_norm(rows, params.Get(p + ".bn.weight"), params.Get(p + ".bn.bias"),
                          params.Get(p + ".bn.running_mean"), params.Get(p + ".bn.running_var"),
                          training, kBnMomentum, bn_eps, /*cudnn_enabled=*/false);
    rows = at::relu(rows);
  }
  return rows;
}

ExtractorOutput ExtractFrames(const ModelConfig& config, const ParamStore& params,
                              const FrameGeometry& geometry, bool training) {
  const at::ScalarType type = params.Get(params.names().front()).scalar_type();
  const int64_t frames = geometry.xyz[0].size(0);
  ExtractorOutput out;
  at::Tensor feat;  // undefined at level 0
  for (int i = 0; i < config.sa_size(); ++i) {
    const auto& sa = config.sa(i);
    const std::string prefix = "extractor.sa" + std::to_string(i);
    at::Tensor xyz = geometry.xyz[i].to(type);
    if (sa.global()) {
      at::Tensor x = feat.defined() ? at::cat({xyz, feat}, 2) : xyz;
      const int64_t n = x.size(1);
      at::Tensor y = SharedMlp(params, prefix, sa.mlp_size(), x.reshape({frames * n, x.size(2)}),
                               training, config.bn_eps());
      out.global = std::get<0>(y.view({frames, n, y.size(1)}).max(1));
      break;
    }
    const at::Tensor& idx = geometry.group[i];  // [F, m, ns]
    at::Tensor centroids = geometry.xyz[i + 1].to(type);
    at::Tensor rel = GatherRows(xyz, idx) - centroids.unsqueeze(2);
    at::Tensor x = feat.defined() ? at::cat({rel, GatherRows(feat, idx)}, 3) : rel;
    const int64_t m = x.size(1), ns = x.size(2);
    at::Tensor y = SharedMlp(params, prefix, sa.mlp_size(), x.reshape({frames * m * ns, x.size(3)}),
                             training, config.bn_eps());
    feat = std::get<0>(y.view({frames, m, ns, y.size(1)}).max(2));
    out.levels.push_back(feat);
  }
  out.feature = HasFrameProjection(config)
                    ? at::linear(out.global, params.Get("extractor.proj.weight"),
                                 params.Get("extractor.proj.bias"))
                    : out.global;
  return out;
}

at::Tensor PropagateToPoints(const ModelConfig& config, const ParamStore& params,
                             const FrameGeometry& geometry, const ExtractorOutput& extracted,
                             bool training) {
  const at::ScalarType type = extracted.global.scalar_type();
  const int L = config.sa_size();
  const int64_t frames = extracted.global.size(0);
  at::Tensor src = extracted.global.unsqueeze(1);  // [F, 1, C]
  for (int k = 0; k < config.fp_size(); ++k) {
    const int target = L - 2 - k;  // -1 = the input points
    at::Tensor skip = target >= 0 ? extracted.levels[target] : geometry.xyz[0].to(type);
    const int64_t n = skip.size(1);
    at::Tensor interp;
    if (k == 0) {
      interp = src.expand({frames, n, src.size(2)});
    } else {
      at::Tensor w = geometry.nn_weight[k - 1].to(type).unsqueeze(3);  // [F, n, k, 1]
      interp = (GatherRows(src, geometry.nn_index[k - 1]) * w).sum(2);
    }
    at::Tensor x = at::cat({interp, skip}, 2);
    at::Tensor y = SharedMlp(params, "extractor.fp" + std::to_string(k), config.fp(k).mlp_size(),
                             x.reshape({frames * n, x.size(2)}), training, config.bn_eps());
    src = y.view({frames, n, y.size(1)});
  }
  return src;
}

}  // namespace pn4d::train
