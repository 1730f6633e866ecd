// The Mamba-1 selective SSM mixer of docs/design/model.md in libtorch, over
// whole sequences (training and reference use): causal, or bidirectional
// (a second scan on the reversed sequence, outputs averaged). The scan is a
// plain loop over time, which is fast enough at the trainer's sizes.
// A free function over a ParamStore: thread-compatible.
#pragma once

#include <ATen/core/Tensor.h>

#include <string>

#include "engine/model_config.h"
#include "train/params.h"

namespace pn4d::train {

// `x`: [B, T, d_model], already layer-normed. `prefix`: e.g.
// "temporal.layers.0.mixer". Returns the mixer output [B, T, d_model]
// (without the residual).
at::Tensor MambaMixer(const ModelConfig& config, const ParamStore& params,
                      const std::string& prefix, const at::Tensor& x, bool bidirectional);

}  // namespace pn4d::train
