#include "service/rate_limited_log.h"

#include <spdlog/spdlog.h>

#include <chrono>

namespace pn4d::service {

const char* ProblemName(Problem p) {
  switch (p) {
    case Problem::kInvalidInput:
      return "invalid input";
    case Problem::kSessionLimit:
      return "session limit";
    case Problem::kQueueFull:
      return "queue full";
    case Problem::kDuplicateSeq:
      return "duplicate seq";
    case Problem::kSeqBackwards:
      return "seq backwards";
    case Problem::kModelError:
      return "model error";
    case Problem::kDdsSampleLost:
      return "DDS sample lost";
    case Problem::kDdsSampleRejected:
      return "DDS sample rejected";
    case Problem::kDroppedAtReception:
      return "dropped at reception";
    case Problem::kBatch:
      return "batch";
    case Problem::kPublish:
      return "publish";
    case Problem::kCount:
      break;
  }
  return "?";
}

bool RateLimitedLog::Warn(Problem kind, const std::string& message) {
  Slot& slot = slots_[static_cast<int>(kind)];
  const int64_t now = std::chrono::duration_cast<std::chrono::nanoseconds>(
                          std::chrono::steady_clock::now().time_since_epoch())
                          .count();
  int64_t next = slot.next_ns.load(std::memory_order_relaxed);
  if (now < next ||
      !slot.next_ns.compare_exchange_strong(next, now + interval_ns_, std::memory_order_relaxed)) {
    slot.suppressed.fetch_add(1, std::memory_order_relaxed);
    return false;
  }
  const uint64_t total = slot.suppressed.load(std::memory_order_relaxed);
  const uint64_t held = total - slot.suppressed_reported.exchange(total, std::memory_order_relaxed);
  if (held > 0) {
    spdlog::warn("{} ({} similar {} lines held back)", message, held, ProblemName(kind));
  } else {
    spdlog::warn("{}", message);
  }
  return true;
}

}  // namespace pn4d::service
