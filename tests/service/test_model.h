// Test helpers: random points, and a small random causal (or bidirectional) model written to a
// temporary file and loaded, so tests exercise the real engine without a
// trained model. Each call writes its own file; thread-compatible.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "engine/model.h"

namespace pn4d::service::testing {

// Writes a random model of preset `preset` to a file under the test's temp
// dir and returns its path; dies (gtest assertion in the caller) on error.
std::string WriteRandomModel(const std::string& preset, bool bidirectional, uint64_t seed);

std::unique_ptr<Model> LoadModel(const std::string& path);

// A random causal model of `preset` whose file records that it was trained
// at `frame_rate_hz` (rate-aware stepping), built in memory.
std::unique_ptr<Model> RandomModelAtRate(const std::string& preset, uint64_t seed,
                                         double frame_rate_hz);

// n points (3n floats) uniform in [-1, 1)^3, the same for the same seed.
std::vector<float> RandomPoints(uint32_t seed, int n);

}  // namespace pn4d::service::testing
