// SessionTable: the service's streams, by id, as an immutable map published
// through an atomic pointer (read-copy-update; docs/design/admission.md).
// Readers find a stream without a lock; a writer copies the map, changes the
// copy and publishes it; the old map is freed once no reader can still hold
// it (service/read_epoch.h).
//
// Thread-safety: Read and size from any thread, Read only inside an
// EpochReadSection (the map it returns stays valid until the section ends).
// Current, Publish and Reclaim only with the writer lock (LockWriters) held.
// A session removed from the map stays alive until every map that held it
// is freed, so a reader may use a Session* it found for the rest of its
// section.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include "service/session.h"

namespace pn4d::service {

class SessionTable {
 public:
  using Map = std::unordered_map<std::string, std::shared_ptr<Session>>;

  SessionTable();
  // No reader may be inside a section that read this table.
  ~SessionTable();
  SessionTable(const SessionTable&) = delete;
  SessionTable& operator=(const SessionTable&) = delete;

  const Map& Read() const { return *current_.load(std::memory_order_seq_cst); }
  size_t size() const { return size_.load(std::memory_order_relaxed); }

  // Writers (creation, removal) take this; readers never do.
  std::unique_lock<std::mutex> LockWriters() { return std::unique_lock<std::mutex>(writer_mu_); }

  // Writer lock held: the map as the last Publish left it.
  const Map& Current() const { return *current_.load(std::memory_order_relaxed); }
  // Writer lock held: makes `next` the table, retires the old map and frees
  // those retired maps that no reader can hold any more.
  void Publish(Map next);
  // Writer lock held: frees what can be freed. Publish does it too; the
  // idle scan calls it so that a quiet table does not keep retired maps.
  void Reclaim();
  // Writer lock not held, not inside a section: waits until no reader can
  // hold any retired map, and frees them all (shutdown).
  void WaitForReaders();

  // Retired maps not yet freed (tests).
  size_t retired_maps();

 private:
  std::mutex writer_mu_;
  std::atomic<const Map*> current_;
  std::atomic<size_t> size_{0};
  std::vector<std::pair<uint64_t, std::unique_ptr<const Map>>> retired_;  // writer lock
};

}  // namespace pn4d::service
