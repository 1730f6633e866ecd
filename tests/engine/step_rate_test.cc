// Rate-aware stepping against its definition: a stream of any rate is
// stepped at about the model's rate (every frame of a slower one), no
// second holds more than the model's rate of steps (plus one), and first
// frames, resets, pauses,
// stamps that go back and missing stamps behave as documented.
#include "engine/step_rate.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <limits>
#include <random>
#include <vector>

namespace pn4d {
namespace {

constexpr int64_t kSecond = 1'000'000'000;

// Steps per second over `seconds` of a `source_hz` stream with uniform
// stamp jitter of +-jitter_fraction of its period, and the most steps in
// any one-second window.
struct Stepped {
  double rate_hz = 0;
  int max_per_second = 0;
};

Stepped StepStream(double model_hz, double source_hz, double jitter_fraction, int seconds) {
  StepRateGate gate;
  const int64_t step_period = StepRateGate::PeriodNs(model_hz);
  std::mt19937 rng(7);
  const double period = 1e9 / source_hz;
  std::uniform_real_distribution<double> jitter(-jitter_fraction * period,
                                                jitter_fraction * period);
  Stepped out;
  std::vector<int64_t> steps;
  const int frames = static_cast<int>(seconds * source_hz);
  for (int i = 0; i < frames; ++i) {
    const int64_t stamp = kSecond + static_cast<int64_t>(i * period + jitter(rng));
    if (gate.Admit(stamp, step_period)) steps.push_back(stamp);
  }
  out.rate_hz = static_cast<double>(steps.size()) / seconds;
  for (size_t a = 0, b = 0; a < steps.size(); ++a) {
    while (b < steps.size() && steps[b] < steps[a] + kSecond) ++b;
    out.max_per_second = std::max(out.max_per_second, static_cast<int>(b - a));
  }
  return out;
}

TEST(StepRateGate, StepsAtTheModelRateOrEveryFrameOfASlowerStream) {
  const double model_hz = 15;
  for (double source : {5.0, 10.0, 15.0, 20.0, 30.0, 45.0, 60.0}) {
    for (double jitter : {0.0, 0.05}) {
      const Stepped s = StepStream(model_hz, source, jitter, 20);
      const double expected = std::min(source, model_hz);
      EXPECT_NEAR(s.rate_hz, expected, 0.05 * expected) << source << " Hz, jitter " << jitter;
      EXPECT_LE(s.max_per_second, static_cast<int>(expected) + 1) << source << " Hz";
    }
  }
}

TEST(StepRateGate, OffStepsEveryFrame) {
  StepRateGate gate;
  EXPECT_EQ(StepRateGate::PeriodNs(0), 0);
  for (int i = 0; i < 100; ++i) EXPECT_TRUE(gate.Admit(kSecond + i * 1000, 0));
}

TEST(StepRateGate, FirstFramesResetsPausesAndStampsGoingBack) {
  StepRateGate gate;
  const int64_t ms = 1'000'000;
  const int64_t period = StepRateGate::PeriodNs(10);  // a step every 100 ms
  EXPECT_EQ(period, 100 * ms);
  auto admit = [&](int64_t stamp) { return gate.Admit(stamp, period); };
  EXPECT_TRUE(admit(kSecond));             // first frame
  EXPECT_FALSE(admit(kSecond + 40 * ms));  // a 25 Hz stream: skipped
  EXPECT_TRUE(admit(kSecond + 90 * ms));   // within an eighth of the period
  gate.Reset();
  EXPECT_TRUE(admit(kSecond + 100 * ms));  // after a reset
  EXPECT_FALSE(admit(kSecond + 140 * ms));
  // A pause of 5 s: the frame after it steps, and the phase restarts there.
  EXPECT_TRUE(admit(kSecond + 5140 * ms));
  EXPECT_FALSE(admit(kSecond + 5180 * ms));
  EXPECT_TRUE(admit(kSecond + 5240 * ms));
  // Stamps that go back (a restarted sensor clock) step and restart the phase.
  EXPECT_TRUE(admit(kSecond + 10 * ms));
  EXPECT_FALSE(admit(kSecond + 50 * ms));
  // No stamp: every such frame steps.
  EXPECT_TRUE(admit(0));
  EXPECT_TRUE(admit(0));
}

// Stamps come off the network: one near the largest int64 must not wrap
// the next step time (which would step every frame, or none, and is
// undefined behaviour besides).
TEST(StepRateGate, StampsNearTheLargestValueDoNotWrap) {
  StepRateGate gate;
  const int64_t period = StepRateGate::PeriodNs(10);
  const int64_t top = std::numeric_limits<int64_t>::max();
  EXPECT_TRUE(gate.Admit(top - period / 2, period));
  // A quarter period later: not due (a wrapped step time would make it so).
  EXPECT_FALSE(gate.Admit(top - period / 4, period));
  // The step time is held at the top: within an eighth of it, due.
  EXPECT_TRUE(gate.Admit(top - 1, period));
  // Then a sane stamp (a restarted clock) steps and the phase restarts.
  EXPECT_TRUE(gate.Admit(kSecond, period));
  EXPECT_FALSE(gate.Admit(kSecond + period / 2, period));
}

}  // namespace
}  // namespace pn4d
