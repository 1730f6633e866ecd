#include "train/class_weights.h"

#include <algorithm>
#include <cmath>

namespace pn4d::train {

std::vector<double> ClassWeights(const std::vector<int64_t>& counts, double power) {
  std::vector<double> w(counts.size(), 1.0);
  const int64_t n_max = counts.empty() ? 0 : *std::max_element(counts.begin(), counts.end());
  double weighted = 0, total = 0;
  for (size_t c = 0; c < counts.size(); ++c) {
    if (counts[c] <= 0) continue;
    w[c] = std::pow(static_cast<double>(n_max) / static_cast<double>(counts[c]), power);
    weighted += w[c] * static_cast<double>(counts[c]);
    total += static_cast<double>(counts[c]);
  }
  if (weighted > 0) {
    const double scale = total / weighted;
    for (size_t c = 0; c < counts.size(); ++c) {
      if (counts[c] > 0) w[c] *= scale;
    }
  }
  return w;
}

std::vector<int64_t> CountLabels(const std::vector<datasets::Episode>& episodes,
                                 const std::vector<int64_t>& index, LabelKind kind,
                                 int num_classes) {
  std::vector<int64_t> counts(std::max(0, num_classes), 0);
  auto add = [&](int label) {
    if (label >= 0 && label < num_classes) ++counts[label];
  };
  for (int64_t i : index) {
    const datasets::Episode& e = episodes[i];
    switch (kind) {
      case LabelKind::kFrame:
        for (int label : e.action_labels) add(label);
        break;
      case LabelKind::kPoint:
        for (const std::vector<int>& frame : e.point_labels) {
          for (int label : frame) add(label);
        }
        break;
      case LabelKind::kClip:
        add(e.clip_label);
        break;
    }
  }
  return counts;
}

}  // namespace pn4d::train
