#include "clients/loadgen/latency_histogram.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <stdexcept>
#include <string>

#include "common/format.h"

namespace pn4d::clients {

LatencyHistogram::LatencyHistogram(int sub_bits, int64_t max_value)
    : sub_bits_(sub_bits), max_value_(max_value) {
  if (sub_bits < 4 || sub_bits > 16 || max_value < (int64_t{1} << sub_bits)) {
    throw std::invalid_argument("LatencyHistogram: sub_bits " + std::to_string(sub_bits) +
                                " must be in [4, 16] and max_value " + std::to_string(max_value) +
                                " at least 2^sub_bits");
  }
  counts_.assign(IndexOf(max_value) + 1, 0);
}

// Exact region: index = value. Above it, msb = floor(log2 value) >= sub_bits
// and the top sub_bits bits of value pick one of 2^(sub_bits-1) buckets in
// that octave.
size_t LatencyHistogram::IndexOf(int64_t value) const {
  const uint64_t v = static_cast<uint64_t>(value);
  const uint64_t sub_count = uint64_t{1} << sub_bits_;
  if (v < sub_count) return static_cast<size_t>(v);
  const int msb = 63 - std::countl_zero(v);
  const int shift = msb - (sub_bits_ - 1);
  const uint64_t half = sub_count / 2;
  const uint64_t sub = v >> shift;  // in [half, sub_count)
  return static_cast<size_t>(sub_count + static_cast<uint64_t>(msb - sub_bits_) * half +
                             (sub - half));
}

int64_t LatencyHistogram::HighestInBucket(size_t index) const {
  const uint64_t sub_count = uint64_t{1} << sub_bits_;
  if (index < sub_count) return static_cast<int64_t>(index);
  const uint64_t half = sub_count / 2;
  const uint64_t rest = index - sub_count;
  const int msb = sub_bits_ + static_cast<int>(rest / half);
  const uint64_t sub = half + rest % half;
  const int shift = msb - (sub_bits_ - 1);
  return static_cast<int64_t>(((sub + 1) << shift) - 1);
}

double LatencyHistogram::relative_precision() const { return std::ldexp(1.0, -(sub_bits_ - 1)); }

void LatencyHistogram::Record(int64_t value) {
  value = std::max<int64_t>(value, 0);
  if (value > max_value_) {
    ++overflow_;
    value = max_value_;
  }
  ++counts_[IndexOf(value)];
  if (count_ == 0 || value < min_) min_ = value;
  if (count_ == 0 || value > max_) max_ = value;
  ++count_;
  sum_ += static_cast<double>(value);
}

void LatencyHistogram::Merge(const LatencyHistogram& o) {
  if (o.sub_bits_ != sub_bits_ || o.max_value_ != max_value_) {
    throw std::invalid_argument("LatencyHistogram::Merge: histograms of different layouts");
  }
  if (o.count_ == 0) return;
  for (size_t i = 0; i < counts_.size(); ++i) counts_[i] += o.counts_[i];
  min_ = count_ ? std::min(min_, o.min_) : o.min_;
  max_ = count_ ? std::max(max_, o.max_) : o.max_;
  count_ += o.count_;
  overflow_ += o.overflow_;
  sum_ += o.sum_;
}

void LatencyHistogram::Reset() {
  std::fill(counts_.begin(), counts_.end(), 0);
  count_ = min_ = max_ = overflow_ = 0;
  sum_ = 0;
}

int64_t LatencyHistogram::ValueAtQuantile(double q) const {
  if (count_ == 0) return 0;
  const uint64_t rank = NearestRank(count_, q);
  uint64_t seen = 0;
  for (size_t i = 0; i < counts_.size(); ++i) {
    seen += counts_[i];
    if (seen >= rank) return std::clamp(HighestInBucket(i), min_, max_);
  }
  return max_;
}

std::vector<std::pair<int64_t, double>> LatencyHistogram::Cdf() const {
  std::vector<std::pair<int64_t, double>> cdf;
  uint64_t seen = 0;
  for (size_t i = 0; i < counts_.size(); ++i) {
    if (counts_[i] == 0) continue;
    seen += counts_[i];
    cdf.emplace_back(std::min(HighestInBucket(i), max_),
                     static_cast<double>(seen) / static_cast<double>(count_));
  }
  return cdf;
}

}  // namespace pn4d::clients
