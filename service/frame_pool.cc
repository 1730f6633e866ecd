// The frame pool (service/frame.h): lock-free free lists of frames and of
// the shared_ptr control blocks that share them, each bounded, so that the
// steady-state frame path neither allocates nor takes an allocator lock
// (docs/design/admission.md, "No allocation per frame").
#include <concurrentqueue/concurrentqueue.h>

#include <atomic>
#include <cstddef>
#include <new>
#include <utility>

#include "service/frame.h"

namespace pn4d::service {

namespace {

// Bounds on what the free lists keep: past them a frame or a block is
// freed. Frames in use are not counted (rings and histories bound those).
constexpr size_t kMaxFreeFrames = 4096;
constexpr size_t kMaxFreeBytes = size_t{64} << 20;
// A frame whose buffers are larger than this gives them up before it is
// kept (one huge cloud must not pin its buffer for the life of the process).
constexpr size_t kMaxKeptFrameBytes = size_t{4} << 20;
constexpr size_t kMaxFreeBlocks = 1 << 16;

size_t BufferBytes(const Frame& f) {
  return f.xyz.capacity() * sizeof(float) + f.stream_id.capacity();
}

class Pool {
 public:
  Pool() : free_(kMaxFreeFrames) {}

  FramePtr Take() {
    Frame* f = nullptr;
    if (free_.try_dequeue(f)) {
      free_count_.fetch_sub(1, std::memory_order_relaxed);
      free_bytes_.fetch_sub(BufferBytes(*f), std::memory_order_relaxed);
      reused_.fetch_add(1, std::memory_order_relaxed);
      return FramePtr(f);
    }
    made_.fetch_add(1, std::memory_order_relaxed);
    return FramePtr(new Frame());
  }

  void Give(Frame* f) {
    // Every field back to its default; the buffers keep their capacity.
    std::vector<float> xyz = std::move(f->xyz);
    std::string id = std::move(f->stream_id);
    *f = Frame();
    xyz.clear();
    id.clear();
    if (xyz.capacity() * sizeof(float) + id.capacity() > kMaxKeptFrameBytes) {
      xyz = std::vector<float>();
      id = std::string();
    }
    f->xyz = std::move(xyz);
    f->stream_id = std::move(id);
    const size_t bytes = BufferBytes(*f);
    if (free_count_.fetch_add(1, std::memory_order_relaxed) < kMaxFreeFrames) {
      if (free_bytes_.fetch_add(bytes, std::memory_order_relaxed) + bytes <= kMaxFreeBytes &&
          free_.try_enqueue(f)) {
        return;
      }
      free_bytes_.fetch_sub(bytes, std::memory_order_relaxed);
    }
    // Over a bound, or no room in the list without allocating: let it go.
    free_count_.fetch_sub(1, std::memory_order_relaxed);
    delete f;
  }

  FramePoolStats Stats() const {
    FramePoolStats s;
    s.free_frames = free_count_.load(std::memory_order_relaxed);
    s.free_bytes = free_bytes_.load(std::memory_order_relaxed);
    s.reused = reused_.load(std::memory_order_relaxed);
    s.made = made_.load(std::memory_order_relaxed);
    return s;
  }

 private:
  moodycamel::ConcurrentQueue<Frame*> free_;
  std::atomic<size_t> free_count_{0};
  std::atomic<size_t> free_bytes_{0};
  std::atomic<uint64_t> reused_{0};
  std::atomic<uint64_t> made_{0};
};

// Never destroyed: frames may be let go by threads that outlive main's
// objects (a detached teardown, static destructors).
Pool& ThePool() {
  static Pool* pool = new Pool();
  return *pool;
}

// An allocator for shared_ptr's control blocks: one free list per block
// type (there is one: a Frame with FrameRecycler), bounded, lock-free.
template <typename T>
class BlockAllocator {
 public:
  using value_type = T;
  BlockAllocator() = default;
  template <typename U>
  BlockAllocator(const BlockAllocator<U>&) {}  // NOLINT: rebinding

  T* allocate(size_t n) {
    if (n == 1) {
      void* p = nullptr;
      if (Free().try_dequeue(p)) {
        Count().fetch_sub(1, std::memory_order_relaxed);
        return static_cast<T*>(p);
      }
    }
    return static_cast<T*>(::operator new(n * sizeof(T), std::align_val_t(alignof(T))));
  }
  void deallocate(T* p, size_t n) {
    if (n == 1 && Count().fetch_add(1, std::memory_order_relaxed) < kMaxFreeBlocks &&
        Free().try_enqueue(p)) {
      return;
    }
    if (n == 1) Count().fetch_sub(1, std::memory_order_relaxed);
    ::operator delete(p, std::align_val_t(alignof(T)));
  }
  template <typename U>
  bool operator==(const BlockAllocator<U>&) const {
    return true;
  }

 private:
  static moodycamel::ConcurrentQueue<void*>& Free() {
    static auto* free = new moodycamel::ConcurrentQueue<void*>(1024);
    return *free;
  }
  static std::atomic<size_t>& Count() {
    static std::atomic<size_t> count{0};
    return count;
  }
};

}  // namespace

void FrameRecycler::operator()(Frame* frame) const {
  if (frame != nullptr) ThePool().Give(frame);
}

FramePtr NewFrame() { return ThePool().Take(); }

SharedFrame ShareFrame(FramePtr frame) {
  Frame* f = frame.release();
  return SharedFrame(f, FrameRecycler(), BlockAllocator<Frame>());
}

FramePoolStats GetFramePoolStats() { return ThePool().Stats(); }

}  // namespace pn4d::service
