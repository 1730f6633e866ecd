// Small helpers every report writer in pn4d shares: one percentile rule for
// every latency figure, JSON string quoting, printf-style number formatting.
// Pure functions, thread-safe.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace pn4d {

// The one percentile rule of pn4d (every latency table, the service's
// telemetry, the load generator's histogram): nearest rank. The q-quantile
// of n sorted values is the one at 1-based rank ceil(q * n), clamped to
// [1, n], so it is always a value that was measured; q = 0.5 is the lower
// median for an even n, q = 1 the maximum. A 1e-7 tolerance keeps a rank
// that is whole in decimal whole in binary (0.99 * 100 is 99.00000000000001).
// n >= 1; q is clamped to [0, 1].
uint64_t NearestRank(uint64_t n, double q);

// The nearest-rank q-quantile of `values` (sorts its copy); 0 when empty.
double NearestRankPercentile(std::vector<double> values, double q);

// `s` as a JSON string literal: quoted, with '"', '\\' and control
// characters escaped.
std::string JsonString(const std::string& s);

// One number through a printf format with one conversion ("%.2f").
std::string FormatNumber(const char* format, double value);

}  // namespace pn4d
