#include "train/network.h"

#include <ATen/ATen.h>

#include "train/torch_attention.h"
#include "train/torch_mamba.h"

namespace pn4d::train {
namespace {

at::Tensor Norm(const ParamStore& p, const std::string& prefix, const at::Tensor& x, float eps) {
  return at::layer_norm(x, {x.size(-1)}, p.Get(prefix + ".weight"), p.Get(prefix + ".bias"), eps);
}

}  // namespace

Network::Network(const ModelConfig& config, uint64_t seed) : config_(config), params_(config) {
  params_.InitDefault(seed);
}

Network::Network(const ModelConfig& config, ParamStore params)
    : config_(config), params_(std::move(params)) {}

Network::Frames Network::Extract(const at::Tensor& points, bool training, bool with_fp) const {
  Frames f;
  f.batch = points.size(0);
  f.steps = points.size(1);
  at::Tensor flat = points.reshape({f.batch * f.steps, points.size(2), 3});
  f.geometry = ComputeGeometry(config_, flat, with_fp);
  f.extracted = ExtractFrames(config_, params_, f.geometry, training);
  f.features = f.extracted.feature.view({f.batch, f.steps, -1});
  return f;
}

at::Tensor Network::Temporal(const at::Tensor& input) const {
  at::Tensor x = input;
  const float eps = config_.norm_eps();
  const bool bidir = bidirectional();
  for (size_t i = 0; i < config_.layers().size(); ++i) {
    const std::string p = "temporal.layers." + std::to_string(i);
    if (config_.layers()[i] == 'M') {
      x = x + MambaMixer(config_, params_, p + ".mixer", Norm(params_, p + ".norm", x, eps), bidir);
    } else {
      x = x +
          SelfAttention(config_, params_, p + ".attn", Norm(params_, p + ".norm1", x, eps), !bidir);
      x = x + FeedForward(params_, p + ".ffn", Norm(params_, p + ".norm2", x, eps));
    }
  }
  return Norm(params_, "temporal.norm", x, eps);
}

at::Tensor Network::ActionSegLogits(const at::Tensor& h) const {
  return at::linear(h, params_.Get("heads.action_seg.weight"),
                    params_.Get("heads.action_seg.bias"));
}

at::Tensor Network::ActionRecLogits(const at::Tensor& h, bool cumulative) const {
  at::Tensor pooled;
  const bool with_max = ClipPoolsMax(config_);
  if (cumulative) {
    at::Tensor count = at::arange(1, h.size(1) + 1, h.options()).view({1, -1, 1});
    pooled = h.cumsum(1) / count;
    if (with_max) pooled = at::cat({pooled, std::get<0>(h.cummax(1))}, 2);
  } else {
    pooled = h.mean(1);
    if (with_max) pooled = at::cat({pooled, std::get<0>(h.max(1))}, 1);
  }
  return at::linear(pooled, params_.Get("heads.action_rec.weight"),
                    params_.Get("heads.action_rec.bias"));
}

at::Tensor Network::SemSegLogits(const Frames& frames, const at::Tensor& h, bool training) const {
  at::Tensor pf = PropagateToPoints(config_, params_, frames.geometry, frames.extracted, training);
  const int64_t n = pf.size(1);
  pf = pf.view({frames.batch, frames.steps, n, pf.size(2)});
  at::Tensor ht = h.unsqueeze(2).expand({frames.batch, frames.steps, n, h.size(2)});
  at::Tensor x = at::cat({pf, ht}, 3);
  x = at::relu(at::linear(x, params_.Get("heads.sem_seg.fc1.weight"),
                          params_.Get("heads.sem_seg.fc1.bias")));
  return at::linear(x, params_.Get("heads.sem_seg.fc2.weight"),
                    params_.Get("heads.sem_seg.fc2.bias"));
}

}  // namespace pn4d::train
