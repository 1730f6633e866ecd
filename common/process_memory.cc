#include "common/process_memory.h"

#include <malloc.h>

namespace pn4d {

void KeepFreedMemory() {
  // One arena: the main heap, which obeys the trim threshold. A thread's own
  // arena is a chain of 64 MiB heaps, each unmapped as soon as it empties,
  // so frames allocated by a DDS thread and freed by a worker kept coming
  // back as fresh pages. These processes allocate a few blocks per frame:
  // the arena lock is not contended.
  mallopt(M_ARENA_MAX, 1);
  mallopt(M_MMAP_THRESHOLD, 32 << 20);
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
  mallopt(M_TOP_PAD, 16 << 20);
}

}  // namespace pn4d
