#include "service/instance_releaser.h"

#include <algorithm>
#include <chrono>

#include "common/clock.h"

namespace pn4d::service {

namespace dds = eprosima::fastdds::dds;

InstanceReleaser::InstanceReleaser(dds::DataWriter* writer,
                                   std::function<bool(const std::string&)> unregister,
                                   Options options)
    : writer_(writer),
      unregister_(std::move(unregister)),
      options_(options),
      pause_ms_(options.pause_ms) {
  thread_ = std::thread([this] { Loop(); });
}

InstanceReleaser::~InstanceReleaser() {
  {
    std::lock_guard lock(mu_);
    stop_ = true;
  }
  wake_.notify_all();
  thread_.join();
}

bool InstanceReleaser::Write(const std::string& stream_id, const std::function<bool()>& write) {
  std::unique_lock lock(mu_, std::try_to_lock);
  if (!lock.owns_lock()) {
    const int64_t asked = SteadyNs();
    lock.lock();
    const int64_t waited = SteadyNs() - asked;
    contended_.fetch_add(1, std::memory_order_relaxed);
    wait_ns_.fetch_add(waited, std::memory_order_relaxed);
    if (waited > max_wait_ns_.load(std::memory_order_relaxed))
      max_wait_ns_.store(waited, std::memory_order_relaxed);  // written under mu_
  }
  writes_.fetch_add(1, std::memory_order_relaxed);
  const int64_t start = SteadyNs();
  const bool ok = write();
  write_ns_.fetch_add(SteadyNs() - start, std::memory_order_relaxed);
  // A write that failed added nothing: a pending release stays safe.
  if (!ok) return false;
  if (!pending_.empty()) pending_.erase(stream_id);  // it came back before its release
  written_.insert(stream_id);                        // a look-up when present: no allocation
  return true;
}

void InstanceReleaser::Release(const std::string& stream_id) {
  {
    std::lock_guard lock(mu_);
    if (written_.erase(stream_id) == 0) return;  // it has no instance here
    pending_[stream_id] = Pending{round_, SteadyNs()};
  }
  wake_.notify_one();
}

InstanceReleaser::Contention InstanceReleaser::contention() const {
  Contention c;
  c.writes = writes_.load(std::memory_order_relaxed);
  c.contended = contended_.load(std::memory_order_relaxed);
  c.wait_ns = wait_ns_.load(std::memory_order_relaxed);
  c.max_wait_ns = max_wait_ns_.load(std::memory_order_relaxed);
  c.write_ns = write_ns_.load(std::memory_order_relaxed);
  return c;
}

size_t InstanceReleaser::pending() const {
  std::lock_guard lock(mu_);
  return pending_.size();
}

void InstanceReleaser::ReleaseBefore(uint64_t round) {
  for (auto it = pending_.begin(); it != pending_.end();) {
    if (it->second.round >= round) {
      ++it;
      continue;
    }
    if (unregister_(it->first)) {
      released_.fetch_add(1, std::memory_order_relaxed);
    } else {
      failed_.fetch_add(1, std::memory_order_relaxed);
    }
    it = pending_.erase(it);
  }
}

bool InstanceReleaser::PauseDue(int64_t now_ns) const {
  if (pending_.size() >= options_.pause_at_pending) return true;
  for (const auto& [id, p] : pending_) {
    if (now_ns - p.since_ns >= options_.pause_at_age_ms * 1'000'000) return true;
  }
  return false;
}

void InstanceReleaser::Loop() {
  auto duration = [](int64_t ms) {
    return eprosima::fastrtps::Duration_t(static_cast<int32_t>(ms / 1000),
                                          static_cast<uint32_t>(ms % 1000 * 1'000'000));
  };
  std::unique_lock lock(mu_);
  while (!stop_) {
    wake_.wait(lock, [this] { return stop_ || !pending_.empty(); });
    // A round's pause first: readers acknowledge meanwhile, and a stream
    // that comes straight back keeps its instance.
    wake_.wait_for(lock, std::chrono::milliseconds(options_.round_ms), [this] { return stop_; });
    if (stop_) break;
    // Every stream pending now ended, and wrote its last change, before
    // this round began; an acknowledgement of everything after that
    // covers them all.
    const uint64_t round = ++round_;
    lock.unlock();
    const bool acked =
        writer_->wait_for_acknowledgments(duration(options_.round_ms)) == ReturnCode_t::RETCODE_OK;
    lock.lock();
    if (stop_) break;
    if (acked) {
      ReleaseBefore(round);
      continue;
    }
    rounds_waited_.fetch_add(1, std::memory_order_relaxed);
    // Under a steady flow of labels there is always one unacknowledged:
    // hold the writes (this mutex) until the readers have acknowledged the
    // last, then release every pending stream. A reader too slow to answer
    // within the hold doubles the next one (up to pause_max_ms), and a hold
    // that timed out is followed by 24 times the next one's length without
    // any, so that held writes take at most 4% of the time, even with a
    // reader that never answers (until its lease ends).
    const int64_t now_ns = SteadyNs();
    if (now_ns < next_pause_ns_ || !PauseDue(now_ns)) continue;
    const uint64_t paused_round = ++round_;
    pauses_.fetch_add(1, std::memory_order_relaxed);
    if (writer_->wait_for_acknowledgments(duration(pause_ms_)) == ReturnCode_t::RETCODE_OK) {
      ReleaseBefore(paused_round);
      pause_ms_ = options_.pause_ms;
      next_pause_ns_ = 0;
    } else {
      pauses_timed_out_.fetch_add(1, std::memory_order_relaxed);
      pause_ms_ = std::min(2 * pause_ms_, options_.pause_max_ms);
      next_pause_ns_ = SteadyNs() + 24 * pause_ms_ * 1'000'000;
    }
  }
}

}  // namespace pn4d::service
