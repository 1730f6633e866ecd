// A pn4d-train run: data, model, AdamW with warm-up + cosine, gradient
// clipping, fixed seeds, per-epoch validation with the dataset metrics,
// checkpoints with resume, a progress bar, a CSV log with PNG curves, a NaN
// guard, and at the end the engine model file scored on the test split.
// The run's folder holds config.textproto, checkpoint.pt, best.pn4d,
// log.csv, loss.png, metric.png and model.pn4d (encoder.pn4d for 4DMAP).
// Not thread-safe: one run per process.
#pragma once

#include <string>

#include "common/status.h"
#include "train/train_config.h"

namespace pn4d::train {

struct RunRequest {
  std::string config_path;
  std::string out_dir;
  bool resume = false;  // continue from out_dir/checkpoint.pt when it exists
  std::string command;  // the command line, recorded in the model file
  bool quiet = false;   // no progress bar
};

Status RunTraining(const RunRequest& request);

// Which weights of a run folder to export.
enum class ExportWeights {
  kBest,  // best.pn4d: the best validation epoch
  kLast,  // checkpoint.pt: the last finished epoch
};

// Writes `out_path` from the run folder's weights (the best validation
// epoch, or the last checkpoint) with the engine's metrics on the run's
// test split (the validation split when the run has no test split), the
// class names and the command; `notes` is appended to the file's notes.
Status ExportRun(const std::string& run_dir, const std::string& out_path,
                 const std::string& command, int threads, const std::string& notes = "",
                 ExportWeights weights = ExportWeights::kBest);

}  // namespace pn4d::train
