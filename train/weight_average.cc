#include "train/weight_average.h"

#include <ATen/ATen.h>

#include <algorithm>

namespace pn4d::train {

WeightAverage::WeightAverage(const ParamStore& source, double decay)
    : decay_(decay), average_(source.Clone()) {}

double WeightAverage::DecayAt(double decay, int64_t step) {
  return std::min(decay, (1.0 + static_cast<double>(step)) / (10.0 + static_cast<double>(step)));
}

void WeightAverage::Update(const ParamStore& source, int64_t step) {
  at::NoGradGuard no_grad;
  const double d = DecayAt(decay_, step);
  for (const std::string& n : average_.names()) {
    average_.Mutable(n).lerp_(source.Get(n).detach(), 1.0 - d);  // d * avg + (1 - d) * w
  }
}

}  // namespace pn4d::train
