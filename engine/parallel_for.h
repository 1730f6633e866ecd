// ParallelFor: an OpenMP loop over [0, n) that is not one when it would
// run on one thread.
//
// An `omp parallel` region with an `if` clause that is false still enters
// libgomp, which allocates a team for it (a 1.5 KB memalign per region, per
// call): the online step's three regions cost three heap allocations per
// frame at one thread (tests/engine/step_alloc_test.cc). With threads <= 1
// (or n <= 1) the body runs in a plain loop on the calling thread instead.
// Iterations must be independent; the result does not depend on which path
// ran them.
#pragma once

namespace pn4d {

template <typename Body>
void ParallelFor(int n, int threads, Body&& body) {
  if (threads <= 1 || n <= 1) {
    for (int i = 0; i < n; ++i) body(i);
    return;
  }
#pragma omp parallel for num_threads(threads) schedule(dynamic)
  for (int i = 0; i < n; ++i) body(i);
}

}  // namespace pn4d
