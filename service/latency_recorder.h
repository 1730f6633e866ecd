// LatencyRecorder: the last kCapacity latency samples of one stream and one
// stage, written on the hot path without a lock and read by the telemetry
// thread once per report.
//
// Thread-safety: one writer at a time (the worker that holds the stream; the
// run queue hands the stream from worker to worker with a happens-before
// edge) and one reader (the telemetry thread). A reader that falls more than
// kCapacity samples behind sees only the newest kCapacity, which is what a
// windowed percentile wants anyway.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <vector>

namespace pn4d::service {

class LatencyRecorder {
 public:
  static constexpr size_t kCapacity = 256;

  void Record(uint64_t ns) {
    const uint64_t n = written_.load(std::memory_order_relaxed);
    samples_[n % kCapacity].store(ns, std::memory_order_relaxed);
    written_.store(n + 1, std::memory_order_release);
  }

  // Appends the samples recorded since the previous call (reader only).
  void DrainNew(std::vector<uint64_t>* out);

 private:
  std::array<std::atomic<uint64_t>, kCapacity> samples_{};
  std::atomic<uint64_t> written_{0};
  uint64_t read_ = 0;  // reader-owned cursor
};

struct LatencySummary {
  uint32_t samples = 0;
  float p50_us = 0, p90_us = 0, p99_us = 0, max_us = 0;
};

// Nearest-rank percentiles of `ns` (reordered in place); zeros when empty.
LatencySummary Summarize(std::vector<uint64_t>* ns);

}  // namespace pn4d::service
