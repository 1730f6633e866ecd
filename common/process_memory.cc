#include "common/process_memory.h"

#include <malloc.h>

#include <cstdlib>

namespace pn4d {

void KeepFreedMemory() {
  // One arena: the main heap, which obeys the trim threshold. A thread's own
  // arena is a chain of 64 MiB heaps, each unmapped as soon as it empties,
  // so frames allocated by a DDS thread and freed by a worker kept coming
  // back as fresh pages. The engine step, though, allocated ~430 blocks
  // per frame then (4 since issue 21's scratch buffers;
  // pn4d-bench-engine's allocs/frame), and two threads stepping behind one
  // arena lock measured 0.5x the frames/s of glibc's default arenas on a
  // loaded machine (docs/performance.md, scripts/perf-batching.sh; not
  // remeasured at 4). MALLOC_ARENA_MAX in the environment therefore wins
  // over the single arena.
  if (std::getenv("MALLOC_ARENA_MAX") == nullptr) mallopt(M_ARENA_MAX, 1);
  mallopt(M_MMAP_THRESHOLD, 32 << 20);
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
  mallopt(M_TOP_PAD, 16 << 20);
}

}  // namespace pn4d
