// Random initialisation of a whole model file, for tests, benchmarks and
// `pn4d init-model`: weights drawn like a freshly built network (uniform
// +-1/sqrt(fan_in)), BatchNorm statistics randomised so that folding is
// exercised, Mamba's A_log/D/dt as in Mamba's own initialisation.
// Deterministic for a seed; thread-safe.
#pragma once

#include <cstdint>

#include "engine/model_config.h"
#include "pn4d/proto/model_file.pb.h"

namespace pn4d {

// A complete, valid model file for `config` (trained = false in metadata),
// with class names "class_<i>".
proto::ModelFile RandomModelFile(const ModelConfig& config, uint64_t seed);

}  // namespace pn4d
