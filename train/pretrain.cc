#include "train/pretrain.h"

#include <ATen/ATen.h>

#include <algorithm>
#include <numeric>
#include <random>

#include "engine/pointnet2.h"
#include "train/torch_attention.h"

namespace pn4d::train {
namespace {

std::vector<TensorSpec> DecoderSpecs(const ModelConfig& decoder, int points_per_frame) {
  std::vector<TensorSpec> specs = {{"mask_token", {decoder.d_model()}}};
  for (const TensorSpec& s : ExpectedTensors(decoder)) {
    if (s.name.rfind("temporal.", 0) != 0) continue;
    specs.push_back({"decoder." + s.name.substr(9), s.shape});
  }
  specs.push_back({"decoder.head.weight", {3LL * points_per_frame, decoder.d_model()}});
  specs.push_back({"decoder.head.bias", {3LL * points_per_frame}});
  return specs;
}

at::Tensor Norm(const ParamStore& p, const std::string& prefix, const at::Tensor& x, float eps) {
  return at::layer_norm(x, {x.size(-1)}, p.Get(prefix + ".weight"), p.Get(prefix + ".bias"), eps);
}

}  // namespace

MaskedPretraining::MaskedPretraining(const ModelConfig& model, const proto::PretrainConfig& config,
                                     uint64_t seed)
    : decoder_config_(model), config_(config) {
  decoder_config_.set_layers(std::string(config.decoder_layers(), 'T'));
  auto* a = decoder_config_.mutable_attention();
  if (a->num_heads() < 1 || a->head_dim() < 1 || a->ffn_dim() < 1) {
    // A model without attention layers still needs a decoder: 4 heads over d_model.
    a->set_num_heads(4);
    a->set_head_dim(std::max(1, model.d_model() / 4));
    a->set_ffn_dim(2 * model.d_model());
  }
  if (config.decoder_window() > 0) a->set_window(config.decoder_window());
  if (a->window() < 1) a->set_window(16);
  decoder_config_.set_direction(proto::DIRECTION_CAUSAL);
  params_ = ParamStore(DecoderSpecs(decoder_config_, config.points_per_frame()));
  params_.InitDefault(seed);
  at::NoGradGuard no_grad;
  params_.Mutable("mask_token").normal_(0.0, 0.02);
}

at::Tensor MaskedPretraining::DrawMask(int64_t batch, int64_t steps, uint64_t seed) const {
  std::mt19937_64 rng(seed);
  at::Tensor mask = at::zeros({batch, steps}, at::kBool);
  const double ratio = config_.mask_ratio();
  const int64_t target =
      std::clamp<int64_t>(std::llround(ratio * steps), 1, std::max<int64_t>(1, steps - 1));
  for (int64_t b = 0; b < batch; ++b) {
    std::vector<char> m(steps, 0);
    switch (config_.strategy()) {
      case proto::PretrainConfig::STRATEGY_RANDOM: {
        std::bernoulli_distribution coin(ratio);
        for (auto& v : m) v = coin(rng);
        break;
      }
      case proto::PretrainConfig::STRATEGY_TUBE: {
        const int64_t run = config_.tube_length();
        int64_t masked = 0;
        std::uniform_int_distribution<int64_t> start(0, std::max<int64_t>(0, steps - 1));
        for (int tries = 0; masked < target && tries < 1000; ++tries) {
          const int64_t s = start(rng);
          for (int64_t t = s; t < std::min(steps, s + run) && masked < target; ++t) {
            if (!m[t]) {
              m[t] = 1;
              ++masked;
            }
          }
        }
        break;
      }
      default: {
        std::vector<int64_t> order(steps);
        std::iota(order.begin(), order.end(), 0);
        std::shuffle(order.begin(), order.end(), rng);
        for (int64_t i = 0; i < target; ++i) m[order[i]] = 1;
        break;
      }
    }
    const int64_t count = std::count(m.begin(), m.end(), 1);
    if (count == 0) m[std::uniform_int_distribution<int64_t>(0, steps - 1)(rng)] = 1;
    if (steps > 1 && count == steps)
      m[std::uniform_int_distribution<int64_t>(0, steps - 1)(rng)] = 0;
    for (int64_t t = 0; t < steps; ++t) mask[b][t] = static_cast<bool>(m[t]);
  }
  return mask;
}

at::Tensor MaskedPretraining::Chamfer(const at::Tensor& a, const at::Tensor& b, bool l1) {
  // Squared distances [M, P, Q] without cdist's sqrt, so L2 stays smooth at 0.
  at::Tensor d = (a.unsqueeze(2) - b.unsqueeze(1)).pow(2).sum(3);
  at::Tensor ab = std::get<0>(d.min(2));  // [M, P]
  at::Tensor ba = std::get<0>(d.min(1));  // [M, Q]
  if (l1) {
    ab = (ab + 1e-12).sqrt();
    ba = (ba + 1e-12).sqrt();
  }
  return (ab.mean(1) + ba.mean(1)).mean() * 0.5;
}

at::Tensor MaskedPretraining::Loss(const Network& net, const at::Tensor& points,
                                   const at::Tensor& mask, bool training) const {
  const int64_t batch = points.size(0), steps = points.size(1), n = points.size(2);
  Network::Frames f = net.Extract(points, training, false);
  const at::Tensor token = params_.Get("mask_token").to(f.features.scalar_type());
  at::Tensor x = at::where(mask.unsqueeze(2), token.view({1, 1, -1}), f.features);
  at::Tensor y = net.Temporal(x);
  const float eps = decoder_config_.norm_eps();
  for (int i = 0; i < config_.decoder_layers(); ++i) {
    const std::string p = "decoder.layers." + std::to_string(i);
    y = y + SelfAttention(decoder_config_, params_, p + ".attn",
                          Norm(params_, p + ".norm1", y, eps), true);
    y = y + FeedForward(params_, p + ".ffn", Norm(params_, p + ".norm2", y, eps));
  }
  y = Norm(params_, "decoder.norm", y, eps);
  const int64_t p_count = config_.points_per_frame();
  at::Tensor pred =
      at::linear(y, params_.Get("decoder.head.weight"), params_.Get("decoder.head.bias"))
          .view({batch, steps, p_count, 3});
  // Targets: each masked frame's points thinned by farthest point sampling.
  at::Tensor flat_mask = mask.reshape({-1});
  at::Tensor picked = flat_mask.nonzero().view({-1});
  at::Tensor frames = points.reshape({batch * steps, n, 3}).index_select(0, picked).contiguous();
  std::vector<at::Tensor> targets;
  const int keep = static_cast<int>(std::min<int64_t>(p_count, n));
  for (int64_t i = 0; i < frames.size(0); ++i) {
    at::Tensor fr = frames[i].to(at::kFloat).contiguous();
    PointCloud cloud = Eigen::Map<const PointCloud>(fr.data_ptr<float>(), n, 3);
    std::vector<int> idx = FarthestPointSample(cloud, keep);
    targets.push_back(
        frames[i].index_select(0, at::tensor(std::vector<int64_t>(idx.begin(), idx.end()))));
  }
  at::Tensor target = at::stack(targets).to(pred.scalar_type());
  at::Tensor chosen = pred.reshape({batch * steps, p_count, 3}).index_select(0, picked);
  return Chamfer(chosen, target, config_.loss() == proto::PretrainConfig::LOSS_CHAMFER_L1);
}

}  // namespace pn4d::train
