// The libtorch network's own properties: parameter names and shapes equal the
// engine's contract, every parameter is used, BatchNorm modes, causality,
// and the model-file round trip.
#include <ATen/ATen.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <random>

#include "engine/model_file.h"
#include "tests/train/test_util.h"
#include "train/model_io.h"
#include "train/network.h"

namespace pn4d::train {
namespace {

at::Tensor RandomPoints(int64_t batch, int64_t steps, int64_t n, uint64_t seed) {
  at::manual_seed(seed);
  return at::randn({batch, steps, n, 3}) * 0.5;
}

ModelConfig Config(const std::string& layers, proto::Direction dir, uint64_t seed = 3) {
  std::mt19937_64 rng(seed);
  return testing::RandomConfig(rng, layers, dir);
}

TEST(NetworkTest, TensorsHaveTheEngineNamesAndShapes) {
  for (const char* preset : {"tiny", "small"}) {
    ModelConfig c;
    ASSERT_TRUE(LoadPreset(preset, &c).ok());
    c.set_direction(proto::DIRECTION_BIDIRECTIONAL);
    Network net(c, 1);
    const std::vector<TensorSpec> expected = ExpectedTensors(c);
    ASSERT_EQ(net.params().names().size(), expected.size());
    for (size_t i = 0; i < expected.size(); ++i) {
      EXPECT_EQ(net.params().names()[i], expected[i].name);
      EXPECT_EQ(net.params().Get(expected[i].name).sizes().vec(), expected[i].shape)
          << expected[i].name;
    }
  }
}

TEST(NetworkTest, EveryParameterReceivesAGradient) {
  for (proto::Direction dir : {proto::DIRECTION_CAUSAL, proto::DIRECTION_BIDIRECTIONAL}) {
    const ModelConfig c = Config("MTTM", dir);
    Network net(c, 5);
    testing::Randomize(&net, 6);
    Network::Frames f = net.Extract(RandomPoints(2, 5, c.num_points(), 7), true, true);
    at::Tensor h = net.Temporal(f.features);
    at::Tensor loss = net.ActionSegLogits(h).pow(2).sum() +
                      net.ActionRecLogits(h, false).pow(2).sum() +
                      net.SemSegLogits(f, h, true).pow(2).mean();
    loss.backward();
    for (const std::string& n : net.params().names()) {
      const at::Tensor& t = net.params().Get(n);
      if (ParamStore::IsBuffer(n)) {
        EXPECT_FALSE(t.requires_grad()) << n;
        continue;
      }
      ASSERT_TRUE(t.grad().defined()) << n << " got no gradient";
      EXPECT_GT(t.grad().abs().sum().item<double>(), 0.0) << n << " has a zero gradient";
    }
  }
}

TEST(NetworkTest, BatchNormUsesBatchStatisticsOnlyInTraining) {
  const ModelConfig c = Config("MT", proto::DIRECTION_CAUSAL);
  Network net(c, 9);
  testing::Randomize(&net, 10);
  at::NoGradGuard no_grad;
  at::Tensor pts = RandomPoints(2, 3, c.num_points(), 11);
  // Eval: episode 0 does not depend on what else is in the batch.
  at::Tensor alone = net.Extract(pts.narrow(0, 0, 1), false, false).features;
  at::Tensor together = net.Extract(pts, false, false).features.narrow(0, 0, 1);
  EXPECT_TRUE(at::allclose(alone, together, 1e-5, 1e-6));
  // Training: batch statistics couple the episodes and move the running stats.
  const at::Tensor mean_before = net.params().Get("extractor.sa0.mlp0.bn.running_mean").clone();
  at::Tensor t_alone = net.Extract(pts.narrow(0, 0, 1), true, false).features;
  at::Tensor t_together = net.Extract(pts, true, false).features.narrow(0, 0, 1);
  EXPECT_FALSE(at::allclose(t_alone, t_together, 1e-4, 1e-5));
  EXPECT_FALSE(at::equal(mean_before, net.params().Get("extractor.sa0.mlp0.bn.running_mean")));
}

TEST(NetworkTest, CausalOutputsIgnoreTheFutureAndOfflineOnesDoNot) {
  for (proto::Direction dir : {proto::DIRECTION_CAUSAL, proto::DIRECTION_BIDIRECTIONAL}) {
    const ModelConfig c = Config("MTMT", dir, 17);
    Network net(c, 12);
    testing::Randomize(&net, 13);
    at::NoGradGuard no_grad;
    at::Tensor x = at::randn({1, 9, c.d_model()}, at::kFloat);
    at::Tensor y = x.clone();
    y.narrow(1, 6, 3).add_(at::randn({1, 3, c.d_model()}));  // change frames 6..8 only
    at::Tensor hx = net.Temporal(x), hy = net.Temporal(y);
    const bool past_same = at::allclose(hx.narrow(1, 0, 6), hy.narrow(1, 0, 6), 1e-6, 1e-7);
    EXPECT_EQ(past_same, dir == proto::DIRECTION_CAUSAL);
  }
}

TEST(NetworkTest, ModelFileRoundTripKeepsEveryTensorAndTheProvenance) {
  const ModelConfig c = Config("TM", proto::DIRECTION_CAUSAL, 21);
  Network net(c, 14);
  testing::Randomize(&net, 15);
  ExportInfo info;
  info.action_classes.resize(c.heads().action_seg_classes(), "a");
  info.dataset = "synth4d test";
  info.metrics["acc"] = 42.5;
  info.command = "pn4d-train test";
  const std::string path =
      (std::filesystem::temp_directory_path() / ("pn4d_roundtrip_" + std::to_string(getpid())))
          .string();
  ASSERT_TRUE(ExportModel(net, info, path).ok());
  std::unique_ptr<Network> loaded;
  proto::ModelFile header;
  Status s = LoadNetwork(path, &loaded, &header);
  std::filesystem::remove(path);
  ASSERT_TRUE(s.ok()) << s.ToString();
  for (const std::string& n : net.params().names()) {
    EXPECT_TRUE(at::equal(net.params().Get(n), loaded->params().Get(n))) << n;
  }
  EXPECT_EQ(header.tensors_size(), 0);
  EXPECT_EQ(header.metadata().dataset(), "synth4d test");
  EXPECT_DOUBLE_EQ(header.metadata().metrics().at("acc"), 42.5);
  EXPECT_EQ(header.metadata().command(), "pn4d-train test");
  EXPECT_TRUE(header.metadata().trained());
  EXPECT_FALSE(header.metadata().created().empty());
  EXPECT_EQ(header.action_seg_classes_size(), c.heads().action_seg_classes());
}

}  // namespace
}  // namespace pn4d::train
