// Counts this thread's heap allocations, for benchmarks that report
// allocations per frame (pn4d-bench-engine's allocs_per_frame). Including
// this header in a binary's one translation unit interposes malloc, calloc,
// realloc, posix_memalign, aligned_alloc, memalign and free for the whole
// process,
// forwarding to the next definition (glibc's) found by dlsym(RTLD_NEXT).
// Eigen allocates with malloc, so operator new alone would miss most of the
// engine's allocations. Benchmarks only: the interposer adds a thread-local
// increment per call.
#pragma once

#include <dlfcn.h>

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <cstring>

namespace pn4d::bench {

inline thread_local uint64_t thread_allocations = 0;
// Every thread's, for code whose allocations happen on threads it does not
// own (the service's workers and DDS threads).
inline std::atomic<uint64_t> process_allocations{0};

namespace malloc_counter {
using MallocFn = void* (*)(size_t);
using CallocFn = void* (*)(size_t, size_t);
using ReallocFn = void* (*)(void*, size_t);
using MemalignFn = void* (*)(size_t, size_t);
using PosixMemalignFn = int (*)(void**, size_t, size_t);
using FreeFn = void (*)(void*);
inline MallocFn next_malloc = nullptr;
inline CallocFn next_calloc = nullptr;
inline ReallocFn next_realloc = nullptr;
inline MemalignFn next_memalign = nullptr;
inline MemalignFn next_aligned_alloc = nullptr;
inline PosixMemalignFn next_posix_memalign = nullptr;
inline FreeFn next_free = nullptr;
// dlsym may calloc before next_calloc is known: serve that from here.
alignas(64) inline char bootstrap[4096];
inline size_t bootstrap_used = 0;
inline bool resolving = false;

inline void Resolve() {
  if (next_malloc || resolving) return;
  resolving = true;
  next_calloc = reinterpret_cast<CallocFn>(dlsym(RTLD_NEXT, "calloc"));
  next_malloc = reinterpret_cast<MallocFn>(dlsym(RTLD_NEXT, "malloc"));
  next_realloc = reinterpret_cast<ReallocFn>(dlsym(RTLD_NEXT, "realloc"));
  next_memalign = reinterpret_cast<MemalignFn>(dlsym(RTLD_NEXT, "memalign"));
  next_aligned_alloc = reinterpret_cast<MemalignFn>(dlsym(RTLD_NEXT, "aligned_alloc"));
  next_posix_memalign = reinterpret_cast<PosixMemalignFn>(dlsym(RTLD_NEXT, "posix_memalign"));
  next_free = reinterpret_cast<FreeFn>(dlsym(RTLD_NEXT, "free"));
  resolving = false;
}
}  // namespace malloc_counter

}  // namespace pn4d::bench

extern "C" {
void* malloc(size_t n) {
  namespace mc = pn4d::bench::malloc_counter;
  mc::Resolve();
  ++pn4d::bench::thread_allocations;
  pn4d::bench::process_allocations.fetch_add(1, std::memory_order_relaxed);
  return mc::next_malloc(n);
}
void free(void* p) {
  namespace mc = pn4d::bench::malloc_counter;
  if (p >= static_cast<void*>(mc::bootstrap) &&
      p < static_cast<void*>(mc::bootstrap + sizeof(mc::bootstrap))) {
    return;  // from the bootstrap buffer: never freed
  }
  mc::Resolve();
  mc::next_free(p);
}
void* calloc(size_t count, size_t size) {
  namespace mc = pn4d::bench::malloc_counter;
  if (!mc::next_calloc) {
    mc::Resolve();
    if (!mc::next_calloc) {
      const size_t bytes = (count * size + 63) & ~size_t{63};
      void* p = mc::bootstrap + mc::bootstrap_used;
      mc::bootstrap_used += bytes;
      std::memset(p, 0, bytes);
      return p;
    }
  }
  ++pn4d::bench::thread_allocations;
  pn4d::bench::process_allocations.fetch_add(1, std::memory_order_relaxed);
  return mc::next_calloc(count, size);
}
void* realloc(void* p, size_t n) {
  namespace mc = pn4d::bench::malloc_counter;
  mc::Resolve();
  ++pn4d::bench::thread_allocations;
  pn4d::bench::process_allocations.fetch_add(1, std::memory_order_relaxed);
  return mc::next_realloc(p, n);
}
void* memalign(size_t alignment, size_t n) {
  namespace mc = pn4d::bench::malloc_counter;
  mc::Resolve();
  ++pn4d::bench::thread_allocations;
  pn4d::bench::process_allocations.fetch_add(1, std::memory_order_relaxed);
  return mc::next_memalign(alignment, n);
}
void* aligned_alloc(size_t alignment, size_t n) {
  namespace mc = pn4d::bench::malloc_counter;
  mc::Resolve();
  ++pn4d::bench::thread_allocations;
  pn4d::bench::process_allocations.fetch_add(1, std::memory_order_relaxed);
  return mc::next_aligned_alloc(alignment, n);
}
int posix_memalign(void** out, size_t alignment, size_t n) {
  namespace mc = pn4d::bench::malloc_counter;
  mc::Resolve();
  ++pn4d::bench::thread_allocations;
  pn4d::bench::process_allocations.fetch_add(1, std::memory_order_relaxed);
  return mc::next_posix_memalign(out, alignment, n);
}
}
