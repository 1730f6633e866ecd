// The engine against the libtorch model on the same exported weights and the
// same input frames: every head, online (Step frame by frame, and the causal
// sequence Forward) and offline (bidirectional Forward), over random configs
// and every layer order. The libtorch side runs in float64 so that the error
// measured is the engine's own.
#include <ATen/ATen.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <random>

#include "engine/extractor.h"
#include "engine/model.h"
#include "tests/train/test_util.h"
#include "train/model_io.h"
#include "train/network.h"
#include "train/torch_extractor.h"

namespace pn4d::train {
namespace {

constexpr double kTolerance = 1e-4;

// max |got - ref| / max(max |ref|, 1e-6): relative to the tensor's scale.
double RelErr(const at::Tensor& ref, const Eigen::Ref<const Eigen::MatrixXf>& got) {
  at::Tensor r = ref.to(at::kDouble).contiguous().view({-1});
  EXPECT_EQ(r.numel(), got.size());
  if (r.numel() != got.size()) return 1e9;
  Eigen::MatrixXf g = got;  // column-major copy; compare in row-major order below
  at::Tensor gt =
      at::empty({static_cast<int64_t>(got.rows()), static_cast<int64_t>(got.cols())}, at::kDouble);
  for (int64_t i = 0; i < got.rows(); ++i) {
    for (int64_t j = 0; j < got.cols(); ++j) gt[i][j] = static_cast<double>(g(i, j));
  }
  const double scale = std::max(1e-6, r.abs().max().item<double>());
  return (gt.view({-1}) - r).abs().max().item<double>() / scale;
}

// Labels must agree wherever the reference's top two logits are clearly apart.
void ExpectLabelsAgree(const at::Tensor& logits /*[N, C]*/, const std::vector<int>& labels,
                       const std::string& where) {
  ASSERT_EQ(static_cast<int64_t>(labels.size()), logits.size(0)) << where;
  auto [top, idx] = logits.topk(std::min<int64_t>(2, logits.size(1)), 1);
  const double scale = 1.0 + logits.abs().max().item<double>();
  int checked = 0;
  for (int64_t p = 0; p < logits.size(0); ++p) {
    const bool clear = logits.size(1) < 2 || (top[p][0] - top[p][1]).item<double>() > 1e-3 * scale;
    if (!clear) continue;
    ++checked;
    EXPECT_EQ(labels[p], idx[p][0].item<int64_t>()) << where << " point " << p;
  }
  EXPECT_GT(checked, logits.size(0) / 2) << where << ": too few clear points to compare";
}

struct Reference {
  at::Tensor points;        // [T, N, 3] resampled
  at::Tensor feature;       // [T, d]
  at::Tensor seg;           // [T, C] probabilities
  at::Tensor rec_step;      // [T, C] online pooled probabilities
  at::Tensor rec_all;       // [C]
  at::Tensor point_feat;    // [T, N, fp]
  at::Tensor point_logits;  // [T, N, C]
};

Reference RunReference(const Network& net, const std::vector<PointCloud>& frames,
                       uint64_t stream_seed) {
  Reference r;
  Status s = ResampleFrames(frames, net.config().num_points(), stream_seed, &r.points);
  EXPECT_TRUE(s.ok()) << s.ToString();
  at::NoGradGuard no_grad;
  Network::Frames f = net.Extract(r.points.unsqueeze(0), /*training=*/false, /*with_fp=*/true);
  at::Tensor h = net.Temporal(f.features);
  r.feature = h[0];
  r.seg = at::softmax(net.ActionSegLogits(h), 2)[0];
  r.rec_step = at::softmax(net.ActionRecLogits(h, true), 2)[0];
  r.rec_all = at::softmax(net.ActionRecLogits(h, false), 1)[0];
  r.point_feat = PropagateToPoints(net.config(), net.params(), f.geometry, f.extracted, false);
  r.point_logits = net.SemSegLogits(f, h, false)[0];
  return r;
}

void ExpectFrameMatches(const Reference& r, int64_t t, const FrameOutput& out, bool causal,
                        const std::string& where) {
  EXPECT_LE(RelErr(r.feature[t], out.feature), kTolerance) << where << " feature";
  EXPECT_LE(RelErr(r.seg[t], out.action_probs), kTolerance) << where << " action_seg";
  if (causal) {
    EXPECT_LE(RelErr(r.rec_step[t], out.clip_probs), kTolerance) << where << " action_rec";
  }
  EXPECT_LE(RelErr(r.points[t], out.sampled_points), 0.0) << where << " sampled points";
  ExpectLabelsAgree(r.point_logits[t], out.point_labels, where + " sem_seg");
}

void CheckParity(const std::string& layers, proto::Direction dir, uint64_t seed) {
  std::mt19937_64 rng(seed);
  const ModelConfig config = testing::RandomConfig(rng, layers, dir);
  ASSERT_TRUE(ValidateConfig(config).ok()) << ValidateConfig(config).ToString();
  Network net(config, seed);
  testing::Randomize(&net, seed + 1);

  const std::string path =
      (std::filesystem::temp_directory_path() /
       ("pn4d_parity_" + std::to_string(getpid()) + "_" + layers + "_" +
        std::to_string(static_cast<int>(dir)) + "_" + std::to_string(seed) + ".pn4d"))
          .string();
  ExportInfo info;
  info.dataset = "random";
  info.command = "parity_test";
  info.trained = false;
  ASSERT_TRUE(ExportModel(net, info, path).ok());
  std::unique_ptr<Model> engine;
  Status s = Model::Load(path, &engine);
  std::filesystem::remove(path);
  ASSERT_TRUE(s.ok()) << s.ToString();

  net.params().To(at::kDouble);
  const int steps = std::uniform_int_distribution<int>(1, 12)(rng);
  const std::vector<PointCloud> frames = testing::RandomFrames(rng, steps, config.num_points());
  const uint64_t stream_seed = seed * 7919 + 3;
  const Reference ref = RunReference(net, frames, stream_seed);
  const bool causal = dir == proto::DIRECTION_CAUSAL;
  const std::string tag = "layers '" + layers + "' seed " + std::to_string(seed) + " T " +
                          std::to_string(steps) + (causal ? " causal" : " bidirectional");

  StepRequest req;
  req.point_labels = true;
  SequenceOutput seq;
  s = engine->Forward(frames, req, RunOptions(), &seq, stream_seed);
  ASSERT_TRUE(s.ok()) << s.ToString();
  ASSERT_EQ(static_cast<int>(seq.frames.size()), steps);
  for (int t = 0; t < steps; ++t) {
    ExpectFrameMatches(ref, t, seq.frames[t], causal, tag + " Forward frame " + std::to_string(t));
  }
  EXPECT_LE(RelErr(ref.rec_all, seq.clip_probs), kTolerance) << tag << " clip";

  // Per-point features from the engine's extractor on the same sampled points.
  for (int t = 0; t < steps; ++t) {
    Vec f;
    Extractor::Levels levels;
    engine->extractor().Forward(seq.frames[t].sampled_points, 1, &f, &levels);
    Mat fp;
    engine->extractor().PropagateToPoints(levels, 1, &fp);
    EXPECT_LE(RelErr(ref.point_feat[t], fp), kTolerance) << tag << " fp frame " << t;
  }

  if (!causal) return;
  OnlineSession session = engine->NewSession(stream_seed);
  for (int t = 0; t < steps; ++t) {
    FrameOutput out;
    s = engine->Step(&session, frames[t].data(), static_cast<int>(frames[t].rows()), req,
                     RunOptions(), &out);
    ASSERT_TRUE(s.ok()) << s.ToString();
    ExpectFrameMatches(ref, t, out, true, tag + " Step frame " + std::to_string(t));
  }
}

// The comparison can fail: a model file whose first BatchNorm variances
// are 5% off the reference's is caught.
TEST(ParityMetaTest, AChangedRunningVarianceIsDetected) {
  std::mt19937_64 rng(99);
  const ModelConfig config = testing::RandomConfig(rng, "MT", proto::DIRECTION_CAUSAL);
  Network net(config, 5);
  testing::Randomize(&net, 6);
  proto::ModelFile file = ToModelFile(net, ExportInfo());
  for (auto& t : *file.mutable_tensors()) {
    if (t.name() != "extractor.sa0.mlp0.bn.running_var") continue;
    float* v = reinterpret_cast<float*>(t.mutable_data()->data());
    for (int64_t i = 0; i < t.shape(0); ++i) v[i] *= 1.05f;  // the BN scale moves by ~2.5%
  }
  std::unique_ptr<Model> engine;
  ASSERT_TRUE(Model::FromModelFile(file, &engine).ok());
  net.params().To(at::kDouble);
  const std::vector<PointCloud> frames = testing::RandomFrames(rng, 4, config.num_points());
  const Reference ref = RunReference(net, frames, 1);
  SequenceOutput seq;
  ASSERT_TRUE(engine->Forward(frames, StepRequest(), RunOptions(), &seq, 1).ok());
  double worst = 0;
  for (int t = 0; t < 4; ++t)
    worst = std::max(worst, RelErr(ref.feature[t], seq.frames[t].feature));
  EXPECT_GT(worst, kTolerance);
}

class ParityTest : public ::testing::TestWithParam<std::tuple<std::string, proto::Direction>> {};

TEST_P(ParityTest, EngineMatchesLibtorchOnEveryHead) {
  const auto& [layers, dir] = GetParam();
  for (uint64_t seed = 1; seed <= 4; ++seed) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    CheckParity(layers, dir, seed * 101 + layers.size());
  }
}

INSTANTIATE_TEST_SUITE_P(
    LayerOrders, ParityTest,
    ::testing::Combine(::testing::Values("M", "T", "MTMT", "TTMM", "", "MMTT", "TMTM"),
                       ::testing::Values(proto::DIRECTION_CAUSAL, proto::DIRECTION_BIDIRECTIONAL)),
    [](const auto& info) {
      const std::string layers = std::get<0>(info.param);
      return (layers.empty() ? std::string("none") : layers) +
             (std::get<1>(info.param) == proto::DIRECTION_CAUSAL ? "_online" : "_offline");
    });

}  // namespace
}  // namespace pn4d::train
