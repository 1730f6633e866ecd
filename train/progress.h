// A one-line progress bar on stderr for long loops: done/total, a bar, the
// caller's figures (loss, accuracy, lr) and the time left. On a terminal it
// redraws in place; otherwise (logs, CI) it prints a line every 10%.
// Not thread-safe: one loop owns a bar.
#pragma once

#include <chrono>
#include <cstdint>
#include <string>

namespace pn4d::train {

class ProgressBar {
 public:
  ProgressBar(std::string label, int64_t total);
  // Shows `done` of total with `figures` (e.g. "loss 1.23 acc 45.6%").
  void Update(int64_t done, const std::string& figures);
  // Ends the line with the final figures.
  void Finish(const std::string& figures);

 private:
  std::string Line(int64_t done, const std::string& figures) const;
  std::string label_;
  int64_t total_;
  bool tty_;
  int last_decile_ = -1;
  std::chrono::steady_clock::time_point start_;
};

}  // namespace pn4d::train
