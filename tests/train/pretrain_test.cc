// 4DMAP: the Chamfer distance against brute force, the mask strategies, and
// that a pretraining step reduces the loss and trains the mask token.
#include <ATen/ATen.h>
#include <gtest/gtest.h>

#include <random>

#include "tests/train/test_util.h"
#include "train/pretrain.h"

namespace pn4d::train {
namespace {

double BruteChamfer(const at::Tensor& a, const at::Tensor& b, bool l1) {
  double total = 0;
  for (int64_t m = 0; m < a.size(0); ++m) {
    auto directed = [&](const at::Tensor& x, const at::Tensor& y) {
      double sum = 0;
      for (int64_t i = 0; i < x.size(1); ++i) {
        double best = 1e300;
        for (int64_t j = 0; j < y.size(1); ++j) {
          double d = 0;
          for (int k = 0; k < 3; ++k) {
            const double diff = x[m][i][k].item<double>() - y[m][j][k].item<double>();
            d += diff * diff;
          }
          best = std::min(best, d);
        }
        sum += l1 ? std::sqrt(best) : best;
      }
      return sum / x.size(1);
    };
    total += 0.5 * (directed(a, b) + directed(b, a));
  }
  return total / a.size(0);
}

TEST(PretrainTest, ChamferMatchesBruteForce) {
  at::manual_seed(3);
  at::Tensor a = at::randn({3, 7, 3}, at::kDouble), b = at::randn({3, 5, 3}, at::kDouble);
  for (bool l1 : {false, true}) {
    EXPECT_NEAR(MaskedPretraining::Chamfer(a, b, l1).item<double>(), BruteChamfer(a, b, l1), 1e-5);
  }
  EXPECT_NEAR(MaskedPretraining::Chamfer(a, a, false).item<double>(), 0.0, 1e-12);
}

proto::PretrainConfig Knobs(proto::PretrainConfig::Strategy strategy, double ratio) {
  proto::PretrainConfig p;
  p.set_mask_ratio(ratio);
  p.set_strategy(strategy);
  p.set_tube_length(4);
  p.set_decoder_layers(2);
  p.set_points_per_frame(8);
  return p;
}

TEST(PretrainTest, MaskStrategiesHitTheRatio) {
  std::mt19937_64 rng(1);
  const ModelConfig c = testing::RandomConfig(rng, "MT", proto::DIRECTION_CAUSAL);
  for (double ratio : {0.25, 0.5, 0.75, 0.9}) {
    MaskedPretraining frame(c, Knobs(proto::PretrainConfig::STRATEGY_FRAME, ratio), 1);
    at::Tensor m = frame.DrawMask(16, 40, 5);
    // Exactly round(ratio * T) frames of every episode.
    EXPECT_TRUE(at::all(m.sum(1) == static_cast<int64_t>(std::llround(ratio * 40))).item<bool>())
        << ratio;
    MaskedPretraining random(c, Knobs(proto::PretrainConfig::STRATEGY_RANDOM, ratio), 1);
    EXPECT_NEAR(random.DrawMask(64, 40, 6).to(at::kDouble).mean().item<double>(), ratio, 0.05);
    MaskedPretraining tube(c, Knobs(proto::PretrainConfig::STRATEGY_TUBE, ratio), 1);
    at::Tensor t = tube.DrawMask(16, 40, 7);
    EXPECT_TRUE(at::all(t.sum(1) == static_cast<int64_t>(std::llround(ratio * 40))).item<bool>())
        << ratio;
    // Tubes are runs: far fewer mask/keep switches than independent frames.
    const double switches =
        (t.narrow(1, 1, 39) != t.narrow(1, 0, 39)).to(at::kDouble).sum().item<double>();
    EXPECT_LT(switches / 16, 0.6 * 39 * 2 * ratio * (1 - ratio) + 1) << ratio;
  }
  // Never all frames, never none.
  MaskedPretraining high(c, Knobs(proto::PretrainConfig::STRATEGY_RANDOM, 0.99), 1);
  at::Tensor h = high.DrawMask(32, 3, 9).sum(1);
  EXPECT_TRUE(at::all(h >= 1).item<bool>() && at::all(h <= 2).item<bool>());
}

TEST(PretrainTest, StepsReduceTheLossAndTrainTheMaskToken) {
  std::mt19937_64 rng(2);
  const ModelConfig c = testing::RandomConfig(rng, "MT", proto::DIRECTION_CAUSAL);
  Network net(c, 3);
  MaskedPretraining mapre(c, Knobs(proto::PretrainConfig::STRATEGY_FRAME, 0.5), 4);
  at::manual_seed(5);
  at::Tensor points = at::randn({2, 6, c.num_points(), 3}) * 0.3;
  at::Tensor mask = mapre.DrawMask(2, 6, 6);
  std::vector<at::Tensor> params = net.params().Parameters();
  for (const at::Tensor& t : mapre.params().Parameters()) params.push_back(t);
  const at::Tensor token_before = mapre.params().Get("mask_token").detach().clone();
  double first = 0, last = 0;
  for (int step = 0; step < 30; ++step) {
    at::Tensor loss = mapre.Loss(net, points, mask, true);
    if (step == 0) first = loss.item<double>();
    last = loss.item<double>();
    for (auto& p : params) {
      if (p.grad().defined()) p.grad().zero_();
    }
    loss.backward();
    at::NoGradGuard no_grad;
    for (auto& p : params) {
      if (p.grad().defined()) p.sub_(p.grad() * 0.05);
    }
  }
  EXPECT_LT(last, 0.7 * first);
  EXPECT_FALSE(at::equal(token_before, mapre.params().Get("mask_token")));
}

}  // namespace
}  // namespace pn4d::train
