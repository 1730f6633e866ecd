// The record of a training run in its output folder: a CSV file with one row
// per epoch (append-only, so a resumed run continues it) and PNG curves of
// the training loss and the validation metric drawn by gnuplot from it.
// Not thread-safe: one run owns its log.
#pragma once

#include <string>
#include <vector>

#include "common/status.h"

namespace pn4d::train {

class RunLog {
 public:
  // `columns`: the header, written when the file is new. `resume`: keep the
  // rows of epochs before `first_epoch` (those of a run being resumed).
  static Status Open(const std::string& dir, const std::vector<std::string>& columns, bool resume,
                     int first_epoch, RunLog* log);

  Status Append(const std::vector<double>& row);
  // Draws loss.png (column 'train_loss', and 'val_loss' if present) and
  // metric.png (column `metric`) against 'epoch'. gnuplot missing or failing
  // is reported, never fatal to training.
  Status Plot(const std::string& metric) const;
  const std::string& path() const { return path_; }

 private:
  std::string dir_, path_;
  std::vector<std::string> columns_;
};

}  // namespace pn4d::train
