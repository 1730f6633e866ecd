// How a long-running pn4d process keeps the memory it frees. glibc by
// default maps every block over a moving threshold (128 KiB at start) with
// a fresh mmap and trims the heap behind it, so a process that allocates
// and frees a 1.5 MB LiDAR frame (or a training step's activations) pays a
// kernel page fault per 4 KiB on every use: ~370 faults per LiDAR frame,
// about 3.4 ms at the 9 us a fault measured on the dev VM. Called at the
// top of main() by pn4d-serve, pn4d (its clients and load generator) and
// pn4d-train.
#pragma once

namespace pn4d {

// Serves blocks up to 32 MiB (glibc's largest threshold) from one heap and
// keeps up to 1 GiB of freed heap mapped. One malloc arena unless
// MALLOC_ARENA_MAX is set in the environment (then glibc's tunable holds).
// Call before other threads start.
void KeepFreedMemory();

}  // namespace pn4d
