// The learning-rate schedule of a run: linear warm-up from 0 to the peak
// over the warm-up epochs, then a half cosine from the peak down to min_lr at
// the last step. Pure function: thread-safe.
#pragma once

#include <cstdint>

namespace pn4d::train {

struct Schedule {
  double peak = 1e-3;
  double floor = 0;
  int64_t warmup_steps = 0;
  int64_t total_steps = 1;
};

// The rate for 0-based `step`; steps past the end stay at the floor.
double LearningRate(const Schedule& schedule, int64_t step);

}  // namespace pn4d::train
