#include "service/instance_releaser.h"

#include <chrono>
#include <vector>

namespace pn4d::service {

namespace dds = eprosima::fastdds::dds;

InstanceReleaser::InstanceReleaser(dds::DataWriter* writer,
                                   std::function<bool(const std::string&)> unregister,
                                   int64_t round_ms)
    : writer_(writer), unregister_(std::move(unregister)), round_ms_(round_ms) {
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
  std::lock_guard lock(mu_);
  if (!pending_.empty()) pending_.erase(stream_id);
  if (!write()) return false;
  if (written_.find(stream_id) == written_.end()) written_.insert(stream_id);
  return true;
}

void InstanceReleaser::Release(const std::string& stream_id) {
  {
    std::lock_guard lock(mu_);
    if (written_.erase(stream_id) == 0) return;  // it has no instance here
    pending_[stream_id] = round_;
  }
  wake_.notify_one();
}

size_t InstanceReleaser::pending() const {
  std::lock_guard lock(mu_);
  return pending_.size();
}

void InstanceReleaser::Loop() {
  const eprosima::fastrtps::Duration_t wait(0, static_cast<uint32_t>(round_ms_ * 1000000));
  std::unique_lock lock(mu_);
  while (!stop_) {
    wake_.wait(lock, [this] { return stop_ || !pending_.empty(); });
    // A round's pause first: readers acknowledge meanwhile, and a stream
    // that comes straight back keeps its instance.
    wake_.wait_for(lock, std::chrono::milliseconds(round_ms_), [this] { return stop_; });
    if (stop_) break;
    // Every stream pending now ended, and wrote its last change, before
    // this round began; an acknowledgement of everything after that
    // covers them all.
    const uint64_t round = ++round_;
    lock.unlock();
    const bool acked = writer_->wait_for_acknowledgments(wait) == ReturnCode_t::RETCODE_OK;
    lock.lock();
    if (stop_) break;
    if (!acked) {
      rounds_waited_.fetch_add(1, std::memory_order_relaxed);
      continue;
    }
    for (auto it = pending_.begin(); it != pending_.end();) {
      if (it->second >= round) {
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
}

}  // namespace pn4d::service
