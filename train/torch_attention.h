// Multi-head self-attention over frames, as in docs/design/model.md, in
// libtorch: ALiBi (or no) position bias, causal windowed or full, optional
// GELU after the output projection; and the block's feed-forward network.
// Free functions over a ParamStore: thread-compatible.
#pragma once

#include <ATen/core/Tensor.h>

#include <string>

#include "engine/model_config.h"
#include "train/params.h"

namespace pn4d::train {

// `x`: [B, T, d_model], already layer-normed; `prefix` e.g.
// "temporal.layers.1.attn". `causal`: query i sees j in [i - W + 1, i];
// otherwise every frame. Returns [B, T, d_model] (without the residual).
at::Tensor SelfAttention(const ModelConfig& config, const ParamStore& params,
                         const std::string& prefix, const at::Tensor& x, bool causal);

// fc2(GELU(fc1(x))), `prefix` e.g. "temporal.layers.1.ffn".
at::Tensor FeedForward(const ParamStore& params, const std::string& prefix, const at::Tensor& x);

// The additive score bias [heads, T, T]: ALiBi (or 0) where allowed, -inf
// where the mask forbids. Exposed for the tests.
at::Tensor AttentionBias(const ModelConfig& config, int64_t steps, bool causal,
                         at::ScalarType type);

}  // namespace pn4d::train
