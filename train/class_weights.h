// Per-class weights for the cross-entropy of imbalanced labels:
// w_c = (n_max / n_c)^power, scaled so that the count-weighted mean weight
// is 1 (an average sample keeps weight 1, so the loss scale and learning rate
// stay comparable with an unweighted run). A class with no sample gets 1.
// Pure functions: thread-safe.
#pragma once

#include <cstdint>
#include <vector>

#include "datasets/episode.h"

namespace pn4d::train {

std::vector<double> ClassWeights(const std::vector<int64_t>& counts, double power);

// Which labels of an episode a task learns.
enum class LabelKind { kFrame, kPoint, kClip };

// Label counts of the episodes `index` of `episodes`, per class in
// [0, num_classes); labels outside that range (none, -1) are not counted.
std::vector<int64_t> CountLabels(const std::vector<datasets::Episode>& episodes,
                                 const std::vector<int64_t>& index, LabelKind kind,
                                 int num_classes);

}  // namespace pn4d::train
