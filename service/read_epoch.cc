#include "service/read_epoch.h"

#include <atomic>
#include <cassert>
#include <thread>

namespace pn4d::service {

namespace {

// One reader thread's slot: 0 while the thread is outside every section,
// else the global epoch it read on entering. A slot on its own cache line,
// so that readers do not share lines with each other.
struct alignas(64) ReaderSlot {
  std::atomic<uint64_t> epoch{0};
  std::atomic<bool> taken{false};
  ReaderSlot* next = nullptr;  // immutable once the slot is linked
};

// Slots are linked at the head and never unlinked or freed: a thread that
// exits gives its slot back for the next new thread, so the list is as long
// as the most threads that ever read at once.
std::atomic<ReaderSlot*> g_slots{nullptr};
std::atomic<uint64_t> g_epoch{1};

ReaderSlot* ClaimSlot() {
  for (ReaderSlot* s = g_slots.load(std::memory_order_acquire); s != nullptr; s = s->next) {
    bool expected = false;
    if (!s->taken.load(std::memory_order_relaxed) &&
        s->taken.compare_exchange_strong(expected, true, std::memory_order_acq_rel)) {
      return s;
    }
  }
  auto* s = new ReaderSlot;
  s->taken.store(true, std::memory_order_relaxed);
  ReaderSlot* head = g_slots.load(std::memory_order_relaxed);
  do {
    s->next = head;
  } while (!g_slots.compare_exchange_weak(head, s, std::memory_order_acq_rel));
  return s;
}

struct ThreadReader {
  ReaderSlot* slot = nullptr;
  int depth = 0;
  ~ThreadReader() {
    if (slot == nullptr) return;
    slot->epoch.store(0, std::memory_order_release);
    slot->taken.store(false, std::memory_order_release);
  }
};

thread_local ThreadReader t_reader;

}  // namespace

EpochReadSection::EpochReadSection() {
  ThreadReader& r = t_reader;
  if (r.depth++ > 0) return;
  if (r.slot == nullptr) r.slot = ClaimSlot();
  // seq_cst store, then the caller's seq_cst load of the published pointer:
  // a writer that scans the slots after unlinking either sees this epoch or
  // this reader sees the new pointer (docs/design/admission.md).
  r.slot->epoch.store(g_epoch.load(std::memory_order_seq_cst), std::memory_order_seq_cst);
}

EpochReadSection::~EpochReadSection() {
  ThreadReader& r = t_reader;
  if (--r.depth == 0) r.slot->epoch.store(0, std::memory_order_release);
}

uint64_t EpochRetireTag() { return g_epoch.fetch_add(1, std::memory_order_seq_cst) + 1; }

bool EpochPassed(uint64_t tag) {
  for (ReaderSlot* s = g_slots.load(std::memory_order_acquire); s != nullptr; s = s->next) {
    const uint64_t e = s->epoch.load(std::memory_order_seq_cst);
    if (e != 0 && e < tag) return false;
  }
  return true;
}

void EpochWaitPassed(uint64_t tag) {
  assert(t_reader.depth == 0);
  while (!EpochPassed(tag)) std::this_thread::yield();
}

}  // namespace pn4d::service
