// pipeline.prewarm_sessions (service/session_prewarm.h): after the
// prewarm, the first n streams' sessions fault no fresh pages in; the n
// after them do. Its own binary, so that no earlier test has faulted the
// memory in already.
#include "service/session_prewarm.h"

#include <gtest/gtest.h>
#include <malloc.h>

#include <cstdio>
#include <vector>

#include "common/process_memory.h"
#include "tests/service/test_model.h"

namespace pn4d::service {
namespace {

TEST(SessionPrewarm, TheFirstSessionsReuseTheMemoryThePrewarmFaultedIn) {
  KeepFreedMemory();  // pn4d-serve's allocator settings
  const std::unique_ptr<Model> model =
      testing::LoadModel(testing::WriteRandomModel("small", false, 3));
  // What loading the model freed would otherwise serve the sessions: give
  // it back, so that the memory below is as fresh as a new process's.
  malloc_trim(0);
  const int n = 16;
  const PrewarmResult r = PrewarmSessionMemory(*model, n);
  EXPECT_EQ(r.sessions, n);
  // A `small` session holds 523 KB: 128 pages, each faulted in once.
  EXPECT_GT(r.page_faults, int64_t{n} * 100) << "pages touched by the prewarm";

  std::vector<OnlineSession> streams;
  streams.reserve(2 * n);
  const int64_t f0 = MinorPageFaults();
  for (int i = 0; i < n; ++i) streams.push_back(model->NewSession(static_cast<uint64_t>(i)));
  const int64_t first = MinorPageFaults() - f0;
  // The n streams after the prewarmed ones build on fresh memory: what the
  // first n would have cost without it.
  const int64_t f1 = MinorPageFaults();
  for (int i = 0; i < n; ++i) streams.push_back(model->NewSession(static_cast<uint64_t>(n + i)));
  const int64_t next = MinorPageFaults() - f1;
  std::printf(
      "page faults: prewarm of %d sessions %lld, the first %d streams %lld, the next %d %lld\n", n,
      static_cast<long long>(r.page_faults), n, static_cast<long long>(first), n,
      static_cast<long long>(next));
  EXPECT_LT(first, int64_t{n} * 4) << "the prewarmed sessions' page faults (fresh: " << next << ")";
  EXPECT_GT(next, int64_t{n} * 100) << "sessions past the prewarm fault their pages in";
}

TEST(SessionPrewarm, NoneIsNothing) {
  const std::unique_ptr<Model> model =
      testing::LoadModel(testing::WriteRandomModel("tiny", false, 3));
  const PrewarmResult r = PrewarmSessionMemory(*model, 0);
  EXPECT_EQ(r.sessions, 0);
  EXPECT_EQ(r.page_faults, 0);
}

}  // namespace
}  // namespace pn4d::service
