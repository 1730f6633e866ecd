// RateLimitedLog: at most one log line per kind of problem per interval, with
// a count of the lines it held back, so a flood of bad input cannot flood the
// log (or slow the service down writing it). Lock-free and safe from any
// thread; spdlog itself is thread-safe.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <string>

namespace pn4d::service {

enum class Problem {
  kInvalidInput,
  kSessionLimit,
  kQueueFull,
  kDuplicateSeq,
  kSeqBackwards,
  kModelError,
  kDdsSampleLost,
  kDdsSampleRejected,
  kDroppedAtReception,
  kBatch,
  kPublish,
  kCount
};

const char* ProblemName(Problem p);

class RateLimitedLog {
 public:
  explicit RateLimitedLog(int64_t interval_ns) : interval_ns_(interval_ns) {}

  // Logs `message` as a warning unless this kind was logged less than an
  // interval ago. Returns whether it logged.
  bool Warn(Problem kind, const std::string& message);

  // Lines held back so far, per kind.
  uint64_t suppressed(Problem kind) const {
    return slots_[static_cast<int>(kind)].suppressed.load(std::memory_order_relaxed);
  }

 private:
  struct Slot {
    std::atomic<int64_t> next_ns{0};
    std::atomic<uint64_t> suppressed{0};
    std::atomic<uint64_t> suppressed_reported{0};
  };
  const int64_t interval_ns_;
  std::array<Slot, static_cast<int>(Problem::kCount)> slots_;
};

}  // namespace pn4d::service
