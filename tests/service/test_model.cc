#include "tests/service/test_model.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <random>

#include "engine/model_file.h"
#include "engine/random_model.h"

namespace pn4d::service::testing {

std::string WriteRandomModel(const std::string& preset, bool bidirectional, uint64_t seed) {
  ModelConfig config;
  Status st = LoadPreset(preset, &config);
  EXPECT_TRUE(st.ok()) << st.ToString();
  config.set_direction(bidirectional ? proto::DIRECTION_BIDIRECTIONAL : proto::DIRECTION_CAUSAL);
  const std::string dir = ::testing::TempDir();
  const std::string path = dir + "/pn4d_test_" + std::to_string(getpid()) + "_" + preset + "_" +
                           (bidirectional ? "bi" : "causal") + "_" + std::to_string(seed) + ".pn4d";
  st = WriteModelFile(path, RandomModelFile(config, seed));
  EXPECT_TRUE(st.ok()) << st.ToString();
  return path;
}

std::unique_ptr<Model> LoadModel(const std::string& path) {
  std::unique_ptr<Model> m;
  const Status st = Model::Load(path, &m);
  EXPECT_TRUE(st.ok()) << st.ToString();
  return m;
}

std::unique_ptr<Model> RandomModelAtRate(const std::string& preset, uint64_t seed,
                                         double frame_rate_hz) {
  ModelConfig config;
  Status st = LoadPreset(preset, &config);
  EXPECT_TRUE(st.ok()) << st.ToString();
  proto::ModelFile file = RandomModelFile(config, seed);
  file.mutable_metadata()->set_frame_rate_hz(frame_rate_hz);
  std::unique_ptr<Model> model;
  st = Model::FromModelFile(file, &model);
  EXPECT_TRUE(st.ok()) << st.ToString();
  return model;
}

std::vector<float> RandomPoints(uint32_t seed, int n) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  std::vector<float> xyz(3 * static_cast<size_t>(n));
  for (float& v : xyz) v = u(rng);
  return xyz;
}

}  // namespace pn4d::service::testing
