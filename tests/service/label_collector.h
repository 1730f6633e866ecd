// Test helper: every label a subscriber received, by stream, with a wait
// for a count. Thread-safe (the client's listener adds, the test reads).
#pragma once

#include <chrono>
#include <condition_variable>
#include <map>
#include <mutex>
#include <string>
#include <vector>

#include "pn4d_labels.h"

namespace pn4d::service::testing {

class LabelCollector {
 public:
  void Add(const msg::FrameLabels& l) {
    std::lock_guard lock(mu_);
    by_stream_[l.stream_id()].push_back(l);
    cv_.notify_all();
  }
  // Waits until stream `id` has at least `n` labels.
  bool Wait(const std::string& id, size_t n, int timeout_ms = 20000) {
    std::unique_lock lock(mu_);
    return cv_.wait_for(lock, std::chrono::milliseconds(timeout_ms),
                        [&] { return by_stream_[id].size() >= n; });
  }
  std::vector<msg::FrameLabels> Of(const std::string& id) {
    std::lock_guard lock(mu_);
    return by_stream_[id];
  }
  size_t Streams() {
    std::lock_guard lock(mu_);
    return by_stream_.size();
  }

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  std::map<std::string, std::vector<msg::FrameLabels>> by_stream_;
};

}  // namespace pn4d::service::testing
