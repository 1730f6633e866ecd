// The weight average against a hand-worked recurrence.
#include <ATen/ATen.h>
#include <gtest/gtest.h>

#include "train/weight_average.h"

namespace pn4d::train {
namespace {

ParamStore TwoTensors(float w, float bn) {
  ParamStore s(std::vector<TensorSpec>{{"layer.weight", {2, 3}}, {"layer.bn.running_mean", {3}}});
  at::NoGradGuard no_grad;
  s.Mutable("layer.weight").fill_(w);
  s.Mutable("layer.bn.running_mean").fill_(bn);
  return s;
}

TEST(WeightAverageTest, DecayWarmsUpThenHoldsTheSetting) {
  EXPECT_DOUBLE_EQ(WeightAverage::DecayAt(0.99, 0), 0.1);
  EXPECT_DOUBLE_EQ(WeightAverage::DecayAt(0.99, 8), 0.5);
  EXPECT_DOUBLE_EQ(WeightAverage::DecayAt(0.99, 10000), 0.99);
  EXPECT_DOUBLE_EQ(WeightAverage::DecayAt(0.0, 5), 0.0);
}

TEST(WeightAverageTest, FollowsTheRecurrenceForParametersAndBuffers) {
  ParamStore net = TwoTensors(1, -2);
  WeightAverage avg(net, 0.9);
  // Hand-worked: the average starts at the weights; each step moves it by
  // (1 - d) towards the new value.
  double w = 1, bn = -2;
  for (int64_t step = 0; step < 30; ++step) {
    const float target_w = static_cast<float>(step), target_bn = static_cast<float>(-step);
    {
      at::NoGradGuard no_grad;
      net.Mutable("layer.weight").fill_(target_w);
      net.Mutable("layer.bn.running_mean").fill_(target_bn);
    }
    avg.Update(net, step);
    const double d = WeightAverage::DecayAt(0.9, step);
    w = d * w + (1 - d) * target_w;
    bn = d * bn + (1 - d) * target_bn;
  }
  EXPECT_NEAR(avg.average().Get("layer.weight").max().item<double>(), w, 1e-4);
  EXPECT_NEAR(avg.average().Get("layer.weight").min().item<double>(), w, 1e-4);
  EXPECT_NEAR(avg.average().Get("layer.bn.running_mean").mean().item<double>(), bn, 1e-4);
  // The average lags the last weights (29) and leaves them untouched.
  EXPECT_LT(avg.average().Get("layer.weight").max().item<double>(), 28.0);
  EXPECT_GT(avg.average().Get("layer.weight").min().item<double>(), 20.0);
  EXPECT_FLOAT_EQ(net.Get("layer.weight").max().item<float>(), 29.0f);
}

TEST(WeightAverageTest, ZeroDecayIsTheLatestWeights) {
  ParamStore net = TwoTensors(3, 4);
  WeightAverage avg(net, 0.0);
  {
    at::NoGradGuard no_grad;
    net.Mutable("layer.weight").fill_(7);
  }
  avg.Update(net, 100);
  EXPECT_FLOAT_EQ(avg.average().Get("layer.weight").min().item<float>(), 7.0f);
  EXPECT_FLOAT_EQ(avg.average().Get("layer.bn.running_mean").min().item<float>(), 4.0f);
}

}  // namespace
}  // namespace pn4d::train
