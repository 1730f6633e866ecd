// Process-wide settings that decide how fast libtorch trains on a CPU:
// intra-op threads, the BLAS library's own thread pool, and glibc's
// allocator. Measured on the 2-core dev VM (docs/design/train.md): the
// defaults left OpenBLAS spinning in sched_yield on a second pool and
// glibc returning every large activation to the kernel, so each step paid
// page faults for memory it had just freed; together they halved the
// training throughput.
#pragma once

namespace pn4d::train {

// Uses `threads` for libtorch's intra-op pool and, when the BLAS in the
// process is OpenBLAS, for its pool too (instead of one thread per core on
// top of libtorch's). Safe to call more than once.
void SetComputeThreads(int threads);

// libgomp (libtorch's OpenMP) reads OMP_WAIT_POLICY once, as it is loaded,
// before main. Its default spins idle workers, which on a 2-core machine
// take the core from OpenBLAS's own worker: 2-thread steps took 1.3x as
// long as with PASSIVE (docs/design/train.md). So when the variable is
// unset this sets it to PASSIVE and runs the program again (`argv` from
// main); it returns when the variable is already set (the user's choice, or
// the second run) or when the re-run could not start, after a warning.
void RerunWithPassiveOpenMpWait(char** argv);

// The OpenMP wait policy this process runs with ("PASSIVE", or the
// user's value, or "default" when unset), for the run log.
const char* OpenMpWaitPolicy();

// Makes libtorch allocate CPU tensors from a cache: blocks of 1 MiB and more
// are mapped once on transparent huge pages and reused by size, so a
// training step does not page-fault its activations in again. Call once,
// before the first tensor is allocated.
void UseCachingAllocator();

}  // namespace pn4d::train
