// WeightAverage: an exponential moving average of a network's tensors
// (trainable parameters and BatchNorm running statistics alike), the usual
// remedy for the step-to-step noise of small batches. After optimiser step
// k (0-based) every tensor moves as avg = d * avg + (1 - d) * w with
// d = min(decay, (1 + k) / (10 + k)), so that the first steps, whose
// weights the average should not remember for long, weigh more.
// Not thread-safe: owned by one training loop.
#pragma once

#include <cstdint>

#include "train/params.h"

namespace pn4d::train {

class WeightAverage {
 public:
  // Starts at `source`'s values. `decay` in [0, 1).
  WeightAverage(const ParamStore& source, double decay);

  // The decay that Update applies after step `step`.
  static double DecayAt(double decay, int64_t step);

  // Moves the average towards `source` (the same tensors by name and shape).
  void Update(const ParamStore& source, int64_t step);

  const ParamStore& average() const { return average_; }
  ParamStore& mutable_average() { return average_; }

 private:
  double decay_;
  ParamStore average_;
};

}  // namespace pn4d::train
