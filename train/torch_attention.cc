#include "train/torch_attention.h"

#include <ATen/ATen.h>

#include <cmath>
#include <limits>

namespace pn4d::train {

at::Tensor AttentionBias(const ModelConfig& c, int64_t steps, bool causal, at::ScalarType type) {
  const int64_t heads = c.attention().num_heads();
  at::Tensor pos = at::arange(steps, at::kLong);
  at::Tensor diff = pos.unsqueeze(1) - pos.unsqueeze(0);  // i - j
  at::Tensor bias = at::zeros({heads, steps, steps}, at::TensorOptions().dtype(type));
  if (c.attention().position() == proto::AttentionConfig::POSITION_ALIBI) {
    std::vector<double> slopes;
    for (int64_t h = 0; h < heads; ++h) {
      slopes.push_back(std::pow(2.0, -8.0 * static_cast<double>(h + 1) / heads));
    }
    at::Tensor slope = at::tensor(slopes, at::kDouble).to(type).view({heads, 1, 1});
    bias = -slope * diff.abs().to(type).unsqueeze(0);
  }
  if (causal) {
    const int64_t window = c.attention().window();
    at::Tensor forbidden = (diff < 0).logical_or(diff >= window);
    bias = bias.masked_fill(forbidden.unsqueeze(0), -std::numeric_limits<double>::infinity());
  }
  return bias;
}

at::Tensor SelfAttention(const ModelConfig& c, const ParamStore& params, const std::string& prefix,
                         const at::Tensor& x, bool causal) {
  const int64_t batch = x.size(0), steps = x.size(1);
  const int64_t heads = c.attention().num_heads(), hd = c.attention().head_dim();
  const int64_t inner = heads * hd;
  at::Tensor qkv = at::linear(x, params.Get(prefix + ".qkv.weight"));
  auto split = [&](int64_t part) {  // [B, H, T, hd]
    return qkv.narrow(2, part * inner, inner).view({batch, steps, heads, hd}).transpose(1, 2);
  };
  at::Tensor q = split(0), k = split(1), v = split(2);
  at::Tensor scores = at::matmul(q, k.transpose(2, 3)) / std::sqrt(static_cast<double>(hd));
  scores = scores + AttentionBias(c, steps, causal, x.scalar_type()).unsqueeze(0);
  at::Tensor o = at::matmul(at::softmax(scores, 3), v);  // [B, H, T, hd]
  o = o.transpose(1, 2).reshape({batch, steps, inner});
  at::Tensor a =
      at::linear(o, params.Get(prefix + ".out.weight"), params.Get(prefix + ".out.bias"));
  return c.attention().out_gelu() ? at::gelu(a) : a;
}

at::Tensor FeedForward(const ParamStore& params, const std::string& prefix, const at::Tensor& x) {
  at::Tensor h =
      at::gelu(at::linear(x, params.Get(prefix + ".fc1.weight"), params.Get(prefix + ".fc1.bias")));
  return at::linear(h, params.Get(prefix + ".fc2.weight"), params.Get(prefix + ".fc2.bias"));
}

}  // namespace pn4d::train
