// LatencyHistogram: counts of latency samples in fixed buckets, for every
// frame the service steps, across all streams, for Prometheus histograms
// (service/metrics_http.h). The per-stream LatencyRecorder keeps a window
// of samples for telemetry percentiles; this keeps every sample, in buckets,
// since start.
//
// Thread-safety: Record from any thread without a lock (one relaxed atomic
// add per bucket and sum); Read from any thread. A Read concurrent with
// Records may see a sum a sample ahead of the counts; the next Read agrees.
#pragma once

#include <array>
#include <atomic>
#include <cstddef>
#include <cstdint>

namespace pn4d::service {

class LatencyHistogram {
 public:
  // Upper bounds of the buckets, in ns (Prometheus `le`, inclusive); a last
  // bucket takes what is above them. From 100 µs (an engine step of a small
  // model) to 10 s (a stream stuck behind a full queue).
  static constexpr std::array<uint64_t, 16> kUpperBoundsNs = {
      100'000,       250'000,       500'000,       1'000'000,     2'500'000,   5'000'000,
      10'000'000,    25'000'000,    50'000'000,    100'000'000,   250'000'000, 500'000'000,
      1'000'000'000, 2'500'000'000, 5'000'000'000, 10'000'000'000};
  static constexpr size_t kBuckets = kUpperBoundsNs.size() + 1;

  void Record(uint64_t ns) {
    size_t b = 0;
    while (b < kUpperBoundsNs.size() && ns > kUpperBoundsNs[b]) ++b;
    counts_[b].fetch_add(1, std::memory_order_relaxed);
    sum_ns_.fetch_add(ns, std::memory_order_relaxed);
  }

  struct Snapshot {
    std::array<uint64_t, kBuckets> counts{};  // per bucket, not cumulative
    uint64_t sum_ns = 0;
  };
  Snapshot Read() const {
    Snapshot s;
    for (size_t b = 0; b < kBuckets; ++b) s.counts[b] = counts_[b].load(std::memory_order_relaxed);
    s.sum_ns = sum_ns_.load(std::memory_order_relaxed);
    return s;
  }

 private:
  std::array<std::atomic<uint64_t>, kBuckets> counts_{};
  std::atomic<uint64_t> sum_ns_{0};
};

// The stages the service exports as histograms.
struct LatencyHistograms {
  LatencyHistogram end_to_end;  // frame received -> label published
  LatencyHistogram step;        // engine: extract + temporal
  LatencyHistogram queue_wait;  // frame queued -> a worker took it
};

}  // namespace pn4d::service
