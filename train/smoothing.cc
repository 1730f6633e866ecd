#include "train/smoothing.h"

#include <ATen/ATen.h>

namespace pn4d::train {

at::Tensor SmoothingLoss(const at::Tensor& logits, double tau) {
  const int64_t t = logits.size(1);
  if (t < 2) return logits.sum() * 0.0;
  const at::Tensor log_p = at::log_softmax(logits, -1);
  const at::Tensor now = log_p.slice(1, 1, t);
  const at::Tensor before = log_p.slice(1, 0, t - 1).detach();
  return (now - before).pow(2).clamp_max(tau * tau).mean();
}

double SmoothingWeight(double weight, int reference_frames, int64_t frames) {
  if (reference_frames <= 0) return weight;
  return weight * static_cast<double>(frames) / static_cast<double>(reference_frames);
}

}  // namespace pn4d::train
