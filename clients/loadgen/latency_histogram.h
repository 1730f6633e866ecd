// LatencyHistogram: an HDR-style histogram of non-negative integer values
// (nanoseconds, in the load generator) with bounded memory and a bounded
// relative error, so percentiles of millions of samples cost a fixed few
// hundred KB instead of a sorted vector of everything.
//
// Values below 2^sub_bits are counted exactly; above, each power-of-two range
// [2^k, 2^(k+1)) is split into 2^(sub_bits-1) equal buckets, so a reported
// value is never below the exact one and exceeds it by less than
// relative_precision() of it. Values above max_value are clamped to it and
// counted in overflow(). Count, min, max and mean are exact.
//
// Thread-safety: none; one thread records (the load generator guards each
// histogram with its own mutex). Const methods may run concurrently.
#pragma once

#include <cstddef>
#include <cstdint>
#include <utility>
#include <vector>

namespace pn4d::clients {

class LatencyHistogram {
 public:
  // sub_bits in [4, 16]; max_value >= 2^sub_bits (default ~73 minutes in ns).
  explicit LatencyHistogram(int sub_bits = 11, int64_t max_value = int64_t{1} << 42);

  void Record(int64_t value);  // negative values count as 0
  // Adds `other`'s counts; both must have the same sub_bits and max_value.
  void Merge(const LatencyHistogram& other);
  void Reset();

  int64_t count() const { return count_; }
  int64_t min() const { return count_ ? min_ : 0; }
  int64_t max() const { return count_ ? max_ : 0; }
  double mean() const { return count_ ? sum_ / static_cast<double>(count_) : 0.0; }
  int64_t overflow() const { return overflow_; }
  // Upper bound on (reported - exact) / exact for any quantile.
  double relative_precision() const;
  size_t bucket_count() const { return counts_.size(); }

  // The nearest-rank quantile (the value of rank ceil(q * count), q in
  // [0, 1]) rounded up to its bucket's highest value and clamped to max().
  int64_t ValueAtQuantile(double q) const;
  // (value, fraction of samples <= value) at each non-empty bucket's
  // highest value, ascending: the empirical CDF for plotting.
  std::vector<std::pair<int64_t, double>> Cdf() const;

 private:
  size_t IndexOf(int64_t value) const;
  int64_t HighestInBucket(size_t index) const;

  int sub_bits_;
  int64_t max_value_;
  std::vector<uint64_t> counts_;
  int64_t count_ = 0, min_ = 0, max_ = 0, overflow_ = 0;
  double sum_ = 0;
};

}  // namespace pn4d::clients
