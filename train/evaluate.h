// Scoring a model on a split with the dataset metrics (datasets/metrics.h):
// the libtorch network in eval mode (per-epoch validation), or the engine on
// an exported model file (what export reports, so the shipped figures are
// the engine's own). Each episode is one whole sequence, resampled as the
// engine resamples (stream seed 0).
// Functions are thread-compatible (the network is only read).
#pragma once

#include <vector>

#include "common/status.h"
#include "datasets/episode.h"
#include "datasets/metrics.h"
#include "engine/model.h"
#include "pn4d/proto/train_config.pb.h"
#include "train/network.h"

namespace pn4d::train {

struct EvalResult {
  datasets::MetricsReport report;
  double loss = 0;  // mean cross-entropy of the task's head
};

Status EvaluateNetwork(const Network& network, const std::vector<datasets::Episode>& episodes,
                       proto::TrainConfig::Task task, EvalResult* result);

Status EvaluateEngine(const Model& model, const std::vector<datasets::Episode>& episodes,
                      proto::TrainConfig::Task task, int threads, datasets::MetricsReport* report);

// The figure that selects checkpoints for `task` (higher is better).
double SelectionMetric(const datasets::MetricsReport& report, proto::TrainConfig::Task task);
const char* SelectionMetricName(proto::TrainConfig::Task task);

}  // namespace pn4d::train
