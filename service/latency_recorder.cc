#include "service/latency_recorder.h"

#include <algorithm>
#include <cmath>

#include "common/format.h"

namespace pn4d::service {

void LatencyRecorder::DrainNew(std::vector<uint64_t>* out) {
  const uint64_t n = written_.load(std::memory_order_acquire);
  uint64_t from = read_;
  if (n - from > kCapacity) from = n - kCapacity;
  for (uint64_t i = from; i < n; ++i) {
    out->push_back(samples_[i % kCapacity].load(std::memory_order_relaxed));
  }
  read_ = n;
}

LatencySummary Summarize(std::vector<uint64_t>* ns) {
  LatencySummary s;
  if (ns->empty()) return s;
  std::sort(ns->begin(), ns->end());
  const size_t n = ns->size();
  auto us_at = [&](double q) { return static_cast<float>((*ns)[NearestRank(n, q) - 1]) / 1000.0f; };
  s.samples = static_cast<uint32_t>(n);
  s.p50_us = us_at(0.50);
  s.p90_us = us_at(0.90);
  s.p99_us = us_at(0.99);
  s.max_us = static_cast<float>(ns->back()) / 1000.0f;
  return s;
}

}  // namespace pn4d::service
