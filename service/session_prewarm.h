// Session memory touched before the first stream arrives. A new stream's
// session (523 KB of engine state at `small`) is built on the DDS thread
// (docs/design/admission.md). In a process that has never held that many
// sessions, building one faults its pages in: 0.46 ms a session here,
// against 0.011 ms once the allocator hands back memory a freed session
// left (bench/bench_engine.cc, BM_NewSession). A fleet that connects at
// once (a restart, a rolling upgrade) then waits on its DDS thread: 64
// sessions are 29 ms. PrewarmSessionMemory builds `sessions` sessions and
// frees them, so that the allocator holds their pages, faulted in, for the
// first `sessions` streams. It relies on KeepFreedMemory's settings
// (common/process_memory.h: one arena, no trim, no mmap below 32 MiB),
// which keep freed memory mapped; without them it is wasted time.
#pragma once

#include <cstdint>

#include "engine/model.h"

namespace pn4d::service {

struct PrewarmResult {
  int sessions = 0;
  int64_t page_faults = 0;  // minor faults the building took (pages touched)
  double ms = 0;
};

PrewarmResult PrewarmSessionMemory(const Model& model, int sessions);

// Minor page faults of this process so far (getrusage).
int64_t MinorPageFaults();

}  // namespace pn4d::service
