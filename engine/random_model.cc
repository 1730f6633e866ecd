#include "engine/random_model.h"

#include <cmath>
#include <random>
#include <string>

#include "engine/model_file.h"
#include "engine/parameter_contract.h"

namespace pn4d {
namespace {

bool EndsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() &&
         s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

}  // namespace

proto::ModelFile RandomModelFile(const ModelConfig& config, uint64_t seed) {
  proto::ModelFile file;
  *file.mutable_config() = config;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> unit(-1.f, 1.f);
  for (const TensorSpec& spec : ExpectedTensors(config)) {
    size_t count = 1;
    for (int64_t d : spec.shape) count *= static_cast<size_t>(d);
    std::vector<float> v(count);
    const std::string& n = spec.name;
    const int64_t fan_in = spec.shape.size() > 1 ? spec.shape[1] : spec.shape[0];
    const float bound = 1.f / std::sqrt(static_cast<float>(fan_in));
    if (EndsWith(n, "_log")) {  // A_log: log(1..d_state) per row, as in Mamba
      for (size_t i = 0; i < count; ++i)
        v[i] = std::log(1.f + static_cast<float>(i % spec.shape[1]));
    } else if (EndsWith(n, ".D") || EndsWith(n, ".D_b")) {
      for (auto& x : v) x = 1.f;
    } else if (EndsWith(n, "running_var")) {
      for (auto& x : v) x = 0.5f + 0.5f * (unit(rng) + 1.f);
    } else if (EndsWith(n, "running_mean")) {
      for (auto& x : v) x = 0.1f * unit(rng);
    } else if (EndsWith(n, "bn.weight")) {
      for (auto& x : v) x = 1.f + 0.2f * unit(rng);
    } else if (n.find("norm") != std::string::npos && EndsWith(n, ".weight")) {
      for (auto& x : v) x = 1.f + 0.1f * unit(rng);
    } else if (n.find("dt_proj") != std::string::npos && EndsWith(n, ".bias")) {
      // softplus^-1 of dt drawn log-uniformly in [1e-3, 1e-1].
      for (auto& x : v) {
        float dt = std::exp(std::log(1e-3f) + (unit(rng) + 1.f) * 0.5f * std::log(100.f));
        x = dt + std::log(-std::expm1(-dt));
      }
    } else if (spec.shape.size() == 1) {
      for (auto& x : v) x = 0.1f * unit(rng);
    } else {
      for (auto& x : v) x = bound * unit(rng);
    }
    AddTensor(&file, n, spec.shape, v.data());
  }
  const auto& h = config.heads();
  for (int i = 0; i < h.action_seg_classes(); ++i)
    file.add_action_seg_classes("class_" + std::to_string(i));
  for (int i = 0; i < h.action_rec_classes(); ++i)
    file.add_action_rec_classes("clip_" + std::to_string(i));
  for (int i = 0; i < h.sem_seg_classes(); ++i)
    file.add_sem_seg_classes("part_" + std::to_string(i));
  file.mutable_metadata()->set_trained(false);
  file.mutable_metadata()->set_notes("random initialisation, seed " + std::to_string(seed));
  file.set_version(kModelFileVersion);
  file.set_end_marker(kModelFileEndMarker);
  return file;
}

}  // namespace pn4d
