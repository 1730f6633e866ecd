#include "engine/step_rate.h"

#include <cmath>
#include <limits>

namespace pn4d {
namespace {

// a + b for b >= 0, held at the largest stamp: a stream's stamps come off
// the network, and one near INT64_MAX must not wrap the next step time.
int64_t AddSaturating(int64_t a, int64_t b) {
  return a > std::numeric_limits<int64_t>::max() - b ? std::numeric_limits<int64_t>::max() : a + b;
}

}  // namespace

int64_t StepRateGate::PeriodNs(double rate_hz) {
  return rate_hz > 0 ? static_cast<int64_t>(std::llround(1e9 / rate_hz)) : 0;
}

bool StepRateGate::Admit(int64_t stamp_ns, int64_t period_ns) {
  if (period_ns <= 0) return true;
  if (stamp_ns <= 0) {
    primed_ = false;
    return true;
  }
  if (!primed_ || stamp_ns < last_stamp_ns_) {
    primed_ = true;
    last_stamp_ns_ = stamp_ns;
    next_ns_ = AddSaturating(stamp_ns, period_ns);
    return true;
  }
  last_stamp_ns_ = stamp_ns;
  if (stamp_ns < next_ns_ - period_ns / 8) return false;
  next_ns_ = AddSaturating(next_ns_, period_ns);
  if (next_ns_ <= stamp_ns) next_ns_ = AddSaturating(stamp_ns, period_ns);  // after a pause
  return true;
}

}  // namespace pn4d
