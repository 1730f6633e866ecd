// Random small PointNet4D configs, randomised networks and point sequences
// for the trainer's tests.
#pragma once

#include <ATen/core/Tensor.h>

#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include "common/tensor.h"
#include "engine/model_config.h"
#include "train/network.h"

namespace pn4d::train::testing {

// A random valid config with the given layer order and direction: 1 or 2
// SA levels below the global one, a projection or not, random Mamba and
// attention sizes (window 1..4), ALiBi or no position, all three heads.
ModelConfig RandomConfig(std::mt19937_64& rng, const std::string& layers, proto::Direction dir);

// Overwrites every tensor with random values that keep activations O(1):
// BatchNorm statistics and affine terms, LayerNorm affine terms, A_log, D
// and dt biases all randomised so that no part of the computation is an
// identity and BN folding is exercised.
void Randomize(Network* network, uint64_t seed);

// T frames with varying point counts (fewer than, equal to and more than
// `num_points`), a few NaN points, and motion over time.
std::vector<PointCloud> RandomFrames(std::mt19937_64& rng, int frames, int num_points);

}  // namespace pn4d::train::testing
