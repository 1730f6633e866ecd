// BoundedRing: a fixed-capacity, lock-free multi-producer multi-consumer FIFO
// (the sequence-numbered cell ring described by Dmitry Vyukov). Its memory is
// allocated once, at construction, so a stream's queue can never grow beyond
// what the config allows. Every method is safe from any thread; TryPush and
// TryPop never block and never allocate.
#pragma once

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <new>
#include <utility>

namespace pn4d::service {

template <typename T>
class BoundedRing {
 public:
  explicit BoundedRing(size_t capacity)
      : capacity_(capacity < 1 ? 1 : capacity), cells_(new Cell[capacity_]) {
    for (size_t i = 0; i < capacity_; ++i) cells_[i].sequence.store(i, std::memory_order_relaxed);
  }
  BoundedRing(const BoundedRing&) = delete;
  BoundedRing& operator=(const BoundedRing&) = delete;

  size_t capacity() const { return capacity_; }

  // False when full; `value` is then left as it was.
  bool TryPush(T& value) {
    Cell* cell;
    uint64_t pos = enqueue_pos_.load(std::memory_order_relaxed);
    for (;;) {
      cell = &cells_[pos % capacity_];
      const uint64_t seq = cell->sequence.load(std::memory_order_acquire);
      const int64_t dif = static_cast<int64_t>(seq) - static_cast<int64_t>(pos);
      if (dif == 0) {
        if (enqueue_pos_.compare_exchange_weak(pos, pos + 1, std::memory_order_relaxed)) break;
      } else if (dif < 0) {
        return false;
      } else {
        pos = enqueue_pos_.load(std::memory_order_relaxed);
      }
    }
    cell->value = std::move(value);
    cell->sequence.store(pos + 1, std::memory_order_release);
    return true;
  }

  // False when empty (or when the only producer is still mid-push).
  bool TryPop(T* out) {
    Cell* cell;
    uint64_t pos = dequeue_pos_.load(std::memory_order_relaxed);
    for (;;) {
      cell = &cells_[pos % capacity_];
      const uint64_t seq = cell->sequence.load(std::memory_order_acquire);
      const int64_t dif = static_cast<int64_t>(seq) - static_cast<int64_t>(pos + 1);
      if (dif == 0) {
        if (dequeue_pos_.compare_exchange_weak(pos, pos + 1, std::memory_order_relaxed)) break;
      } else if (dif < 0) {
        return false;
      } else {
        pos = dequeue_pos_.load(std::memory_order_relaxed);
      }
    }
    *out = std::move(cell->value);
    cell->value = T();
    cell->sequence.store(pos + capacity_, std::memory_order_release);
    return true;
  }

  // Items pushed and not yet popped; exact when no push or pop is in flight.
  size_t SizeApprox() const {
    const uint64_t enq = enqueue_pos_.load(std::memory_order_seq_cst);
    const uint64_t deq = dequeue_pos_.load(std::memory_order_seq_cst);
    return enq > deq ? static_cast<size_t>(enq - deq) : 0;
  }

 private:
  struct Cell {
    std::atomic<uint64_t> sequence{0};
    T value{};
  };
  static constexpr size_t kLine = 64;

  const size_t capacity_;
  std::unique_ptr<Cell[]> cells_;
  alignas(kLine) std::atomic<uint64_t> enqueue_pos_{0};
  alignas(kLine) std::atomic<uint64_t> dequeue_pos_{0};
};

}  // namespace pn4d::service
