// Small random models and clouds for engine tests.
#pragma once

#include <gtest/gtest.h>

#include <memory>
#include <random>
#include <string>

#include "engine/model.h"
#include "engine/model_config.h"
#include "engine/random_model.h"

namespace pn4d::testing {

// A small config exercising every part: two SA levels + global, FP, three heads.
inline ModelConfig SmallConfig(const std::string& layers, int window = 4,
                               proto::Direction dir = proto::DIRECTION_CAUSAL) {
  ModelConfig c;
  std::string text = R"(
    name: "test"
    num_points: 64
    sa { npoint: 16 radius: 0.4 nsample: 8 mlp: [8, 16] }
    sa { npoint: 8 radius: 0.8 nsample: 4 mlp: [16, 24] }
    sa { global: true mlp: [24, 40] }
    fp { mlp: [24] }
    fp { mlp: [16] }
    fp { mlp: [16, 12] }
    d_model: 32
    mamba { d_state: 4 d_conv: 4 expand: 2 }
    attention { num_heads: 2 head_dim: 8 ffn_dim: 48 out_gelu: true }
    heads { action_seg_classes: 5 action_rec_classes: 3 sem_seg_classes: 4 sem_seg_hidden: 16 }
  )";
  Status s = ParseConfigText(text, "test config", &c);
  EXPECT_TRUE(s.ok()) << s.ToString();
  c.set_layers(layers);
  c.mutable_attention()->set_window(window);
  c.set_direction(dir);
  EXPECT_TRUE(ValidateConfig(c).ok()) << ValidateConfig(c).ToString();
  return c;
}

inline std::unique_ptr<Model> RandomModel(const ModelConfig& c, uint64_t seed = 7,
                                          const LoadOptions& options = {}) {
  std::unique_ptr<Model> m;
  Status s = Model::FromModelFile(RandomModelFile(c, seed), &m, options);
  EXPECT_TRUE(s.ok()) << s.ToString();
  return m;
}

inline PointCloud RandomCloud(int n, uint64_t seed, float scale = 1.f) {
  std::mt19937 rng(static_cast<uint32_t>(seed));
  std::uniform_real_distribution<float> u(-scale, scale);
  PointCloud p(n, 3);
  for (int i = 0; i < n; ++i) {
    for (int k = 0; k < 3; ++k) p(i, k) = u(rng);
  }
  return p;
}

// A moving cloud: frame t is a random cloud shifted along x, so that frames differ.
inline std::vector<PointCloud> RandomSequence(int frames, int points, uint64_t seed) {
  std::vector<PointCloud> seq;
  for (int t = 0; t < frames; ++t) {
    PointCloud p = RandomCloud(points, seed * 1000 + t);
    p.col(0).array() += 0.05f * t;
    seq.push_back(p);
  }
  return seq;
}

inline double MaxRelDiff(const Eigen::Ref<const Eigen::MatrixXf>& a,
                         const Eigen::Ref<const Eigen::MatrixXf>& b) {
  double scale = std::max<double>(1e-6, std::max(a.cwiseAbs().maxCoeff(), b.cwiseAbs().maxCoeff()));
  return (a - b).cwiseAbs().maxCoeff() / scale;
}

}  // namespace pn4d::testing
