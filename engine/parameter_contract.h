// The contract between the engine and the trainer (invariant 6,
// docs/design/invariants.md): every tensor a model of a given config carries,
// by name and shape. The engine's loader (engine/model_file.cc) checks a file
// against it and the trainer's parameter store (train/params.h) is built from
// it, so engine/{extractor,mamba,attention}.cc and their libtorch
// counterparts train/torch_{extractor,mamba,attention}.cc read the same names.
// Pure functions, thread-safe.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "engine/model_config.h"

namespace pn4d {

struct TensorSpec {
  std::string name;
  std::vector<int64_t> shape;
};

// Every tensor a model file of this config holds, in a fixed order.
// Shared-MLP layers store linear weight/bias and the BatchNorm statistics
// (folded by the loader); linear weights are [out, in].
std::vector<TensorSpec> ExpectedTensors(const ModelConfig& config);

}  // namespace pn4d
