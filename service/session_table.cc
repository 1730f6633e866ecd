#include "service/session_table.h"

#include "service/read_epoch.h"

namespace pn4d::service {

SessionTable::SessionTable() : current_(new Map()) {}

SessionTable::~SessionTable() { delete current_.load(); }

void SessionTable::Publish(Map next) {
  const size_t n = next.size();
  const Map* old = current_.exchange(new Map(std::move(next)), std::memory_order_seq_cst);
  size_.store(n, std::memory_order_relaxed);
  retired_.emplace_back(EpochRetireTag(), std::unique_ptr<const Map>(old));
  Reclaim();
}

void SessionTable::Reclaim() {
  // Tags grow in retirement order, so the freeable maps are a prefix.
  size_t freeable = 0;
  while (freeable < retired_.size() && EpochPassed(retired_[freeable].first)) ++freeable;
  retired_.erase(retired_.begin(), retired_.begin() + static_cast<std::ptrdiff_t>(freeable));
}

void SessionTable::WaitForReaders() {
  uint64_t newest = 0;
  {
    std::lock_guard lock(writer_mu_);
    if (retired_.empty()) return;
    newest = retired_.back().first;
  }
  EpochWaitPassed(newest);
  std::lock_guard lock(writer_mu_);
  Reclaim();
}

size_t SessionTable::retired_maps() {
  std::lock_guard lock(writer_mu_);
  return retired_.size();
}

}  // namespace pn4d::service
