#include "train/progress.h"

#include <unistd.h>

#include <cstdio>

namespace pn4d::train {

ProgressBar::ProgressBar(std::string label, int64_t total)
    : label_(std::move(label)),
      total_(total > 0 ? total : 1),
      tty_(isatty(STDERR_FILENO) != 0),
      start_(std::chrono::steady_clock::now()) {}

std::string ProgressBar::Line(int64_t done, const std::string& figures) const {
  constexpr int kWidth = 24;
  const int filled = static_cast<int>(kWidth * done / total_);
  std::string bar(filled, '#');
  bar.resize(kWidth, '.');
  const double elapsed =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  const double left = done > 0 ? elapsed * static_cast<double>(total_ - done) / done : 0.0;
  char times[64];
  std::snprintf(times, sizeof(times), "%.0fs, %.0fs left", elapsed, left);
  return label_ + " [" + bar + "] " + std::to_string(done) + "/" + std::to_string(total_) + " " +
         figures + " (" + times + ")";
}

void ProgressBar::Update(int64_t done, const std::string& figures) {
  if (tty_) {
    std::fprintf(stderr, "\r\033[K%s", Line(done, figures).c_str());
    std::fflush(stderr);
    return;
  }
  const int decile = static_cast<int>(10 * done / total_);
  if (decile != last_decile_ && decile < 10) {
    last_decile_ = decile;
    std::fprintf(stderr, "%s\n", Line(done, figures).c_str());
  }
}

void ProgressBar::Finish(const std::string& figures) {
  const std::string line = Line(total_, figures);
  if (tty_) {
    std::fprintf(stderr, "\r\033[K%s\n", line.c_str());
  } else {
    std::fprintf(stderr, "%s\n", line.c_str());
  }
}

}  // namespace pn4d::train
