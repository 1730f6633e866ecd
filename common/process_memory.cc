#include "common/process_memory.h"

#include <malloc.h>

#include <cstdlib>

namespace pn4d {

void KeepFreedMemory() {
  // One arena: the main heap, which obeys the trim threshold. A thread's own
  // arena is a chain of 64 MiB heaps, each unmapped as soon as it empties,
  // so frames allocated by a DDS thread and freed by a worker kept coming
  // back as fresh pages. Its lock is not taken per frame: in steady state
  // the frame path allocates nothing on any thread (the engine step, and
  // pn4d-serve's frame pool, reused samples and labels;
  // docs/design/admission.md, tests/service/pipeline_alloc_test.cc). When
  // the step still allocated ~430 blocks a frame, two threads stepping
  // behind this lock measured 0.5x glibc's default arenas on a loaded
  // machine, and 0.98-1.00x once it allocated nothing (docs/performance.md).
  // MALLOC_ARENA_MAX in the environment wins over the single arena.
  if (std::getenv("MALLOC_ARENA_MAX") == nullptr) mallopt(M_ARENA_MAX, 1);
  mallopt(M_MMAP_THRESHOLD, 32 << 20);
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
  mallopt(M_TOP_PAD, 16 << 20);
}

}  // namespace pn4d
