// Heap allocations per frame of the service's frame path in steady state
// (issue 21; docs/design/admission.md, "No allocation per frame"), counted
// on every thread by wrapping malloc (bench/malloc_counter.h, interposed
// for this binary only). The path is the one a DDS frames reader drives: a
// reused sample (the reader's, which DDS deserialises into), the frame made
// from it (FrameFromPointFrame), Submit, a worker's step and label, the
// label handed to the sink, the frame retained in the stream's history and
// the oldest retained frame let go. The sink stands in for the DDS writer,
// whose own allocations are Fast DDS's.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <memory>
#include <ostream>
#include <string>
#include <thread>
#include <vector>

#include "common/clock.h"
#include "service/frame_from_wire.h"
#include "service/pipeline.h"
#include "service/rate_limited_log.h"
#include "tests/service/test_model.h"

// Last: it defines malloc and friends, which the headers above declare.
#include "bench/malloc_counter.h"

namespace pn4d::service {
namespace {

class CountingSink : public LabelSink {
 public:
  bool PublishLabel(const msg::FrameLabels& label) override {
    if (label.status() == msg::STATUS_OK) ok_.fetch_add(1, std::memory_order_relaxed);
    labels_.fetch_add(1, std::memory_order_relaxed);
    return true;
  }
  uint64_t labels() const { return labels_.load(); }
  uint64_t ok() const { return ok_.load(); }

 private:
  std::atomic<uint64_t> labels_{0}, ok_{0};
};

struct Counted {
  double per_frame = -1;
  uint64_t labels = 0, ok = 0, sent_warm = 0, sent = 0;
  int warm_rounds = 0;
};

// Frames of `streams` streams, round by round (each round waits for its
// labels), through a pipeline with `workers` and `max_batch`. The warm-up
// lasts at least `warm` rounds and until `quiet` rounds in a row allocated
// nothing (at most 40 times `warm`): the pool grows by a frame whenever a
// round takes one before a worker has given the last evicted one back, and
// each thread's first use of a lock-free queue makes its producer, until
// the population covers what is in flight. Then the allocations of
// `counted` rounds on every thread, per frame. With `sizes`, round r sends
// frames of sizes[r % sizes.size()] streams only (taking turns), so that
// the batches change size from round to round.
Counted AllocationsPerFrame(const Model& model, int workers, int max_batch, int streams, int warm,
                            int quiet, int counted, const std::vector<int>& sizes = {}) {
  CountingSink sink;
  RateLimitedLog log(1'000'000'000);
  PipelineOptions o;
  o.workers = workers;
  o.max_batch = max_batch;
  // Batched: one worker waits long enough for every stream of the round,
  // so that every batch has the round's frames (see the test); a round of
  // fewer streams than max_batch waits the bound out, so keep it short.
  o.batch_wait_ns = sizes.empty() ? 200'000'000 : 5'000'000;
  Pipeline p(model, o, &sink, &log);
  p.Start();
  std::vector<std::string> ids;
  std::vector<std::vector<float>> clouds;
  for (int k = 0; k < streams; ++k) {
    ids.push_back("robot-with-a-long-name-" + std::to_string(k));  // past the short-string buffer
    clouds.push_back(testing::RandomPoints(static_cast<uint32_t>(k + 1), 1024));
  }
  FrameLimits limits;
  msg::PointFrame sample;  // the reader's: DDS deserialises into it, reusing its buffers
  uint64_t round = 0, sent = 0;
  std::vector<uint64_t> seq(streams, 0);
  auto run_round = [&] {
    const int n = sizes.empty() ? streams : sizes[round % sizes.size()];
    for (int i = 0; i < n; ++i) {
      const int k = static_cast<int>((round + i) % streams);
      sample.stream_id() = ids[k];
      sample.seq(seq[k]);
      sample.source_stamp_ns(static_cast<int64_t>(seq[k]) * 100'000'000);
      ++seq[k];
      sample.xyz().assign(clouds[k].begin(), clouds[k].end());
      FramePtr frame;
      if (!FrameFromPointFrame(&sample, limits, SampleArrival::Now(), &frame).ok()) return false;
      p.Submit(std::move(frame));
    }
    ++round;
    sent += n;
    const uint64_t want = sent;
    while (sink.labels() < want) std::this_thread::sleep_for(std::chrono::microseconds(100));
    return true;
  };
  Counted c;
  int quiet_rounds = 0;
  while (static_cast<int>(round) < warm ||
         (quiet_rounds < quiet && static_cast<int>(round) < 40 * warm)) {
    const uint64_t before = bench::process_allocations.load();
    if (!run_round()) return c;
    quiet_rounds = bench::process_allocations.load() == before ? quiet_rounds + 1 : 0;
  }
  c.warm_rounds = static_cast<int>(round);
  c.sent_warm = sent;
  const uint64_t before = bench::process_allocations.load();
  for (int i = 0; i < counted; ++i) {
    if (!run_round()) return c;
  }
  c.per_frame = static_cast<double>(bench::process_allocations.load() - before) /
                static_cast<double>(sent - c.sent_warm);
  c.labels = sink.labels();
  c.ok = sink.ok();
  c.sent = sent;
  return c;
}

struct PathCase {
  int workers, max_batch;
  std::vector<int> sizes;  // streams per round, in turn (empty: every stream, every round)
};
void PrintTo(const PathCase& c, std::ostream* os) {
  *os << c.workers << " workers, max_batch " << c.max_batch << ", " << c.sizes.size()
      << " round sizes";
}

class FramePathAllocations : public ::testing::TestWithParam<PathCase> {
 protected:
  static void SetUpTestSuite() {
    model_ = testing::LoadModel(testing::WriteRandomModel("small", false, 3)).release();
  }
  static void TearDownTestSuite() { delete model_; }
  static Model* model_;
};
Model* FramePathAllocations::model_ = nullptr;

// Past the warm-up (every stream's history full, so that each frame now
// evicts one; every buffer at its size), a frame allocates nothing on any
// thread: not at intake, not in the step, not for its label, not in the
// history. A pipeline that made a frame, a label or a shared_ptr control
// block per frame fails here (it made 7 per frame before the pool).
// Batched, with one worker and as many streams as max_batch: every round
// (a long wait for company) or rounds of 4, 1, 3 and 2 streams in turn, so
// that the batch size changes at every step, as a worker's does with the
// streams that are ready (the engine's batch buffers keep their memory:
// common/tensor.h RowBuffer).
TEST_P(FramePathAllocations, SteadyStateFramesAllocateNothingOnAnyThread) {
  const PathCase c = GetParam();
  const int streams = c.max_batch > 1 ? c.max_batch : 6;
  // The history keeps 64 frames a stream: past that, each frame evicts one.
  // Rounds of fewer streams take longer to fill it.
  const int warm = c.sizes.empty() ? 80 : 160;
  constexpr int kQuiet = 30, kCounted = 60;
  const Counted n = AllocationsPerFrame(*model_, c.workers, c.max_batch, streams, warm, kQuiet,
                                        kCounted, c.sizes);
  ASSERT_GT(n.warm_rounds, 0);
  EXPECT_LT(n.warm_rounds, 40 * warm) << "the warm-up never settled";
  EXPECT_EQ(n.labels, n.sent);
  EXPECT_EQ(n.ok, n.labels);
  // Steady state is 0: 87 of 90 repeated runs here (half of them beside
  // two CPU hogs) counted exactly 0. The others counted 1 or 2 in 240-360
  // frames: a lock-free queue or the pool growing by a block or a frame
  // for good, once the timing needs one more than it ever did. The bound
  // leaves room for that under a loaded CI; anything allocated per frame,
  // or in one frame of 30, fails.
  EXPECT_LT(n.per_frame, 1.0 / 30) << c.workers << " workers, max_batch " << c.max_batch
                                   << ", after " << n.warm_rounds << " rounds of warm-up";
}

INSTANTIATE_TEST_SUITE_P(Paths, FramePathAllocations,
                         ::testing::Values(PathCase{2, 1, {}}, PathCase{1, 4, {}},
                                           PathCase{1, 4, {4, 1, 3, 2}}),
                         [](const ::testing::TestParamInfo<PathCase>& info) {
                           return std::to_string(info.param.workers) + "_workers_max_batch_" +
                                  std::to_string(info.param.max_batch) +
                                  (info.param.sizes.empty() ? "" : "_changing_sizes");
                         });

// A frame let go comes back cleared, with its buffers; a shared one when
// its last share goes; a huge cloud's buffer is not kept.
TEST(FramePool, FramesComeBackWithTheirBuffers) {
  // Empty the process-wide pool first, so that the next frame taken is the
  // one given back below.
  std::vector<FramePtr> held;
  while (GetFramePoolStats().free_frames > 0) held.push_back(NewFrame());
  FramePtr a = NewFrame();
  a->xyz.assign(3000, 1.0f);
  a->stream_id = "a-stream-id-longer-than-the-short-string-buffer";
  a->seq = 7;
  a->want_feature = true;
  const float* buffer = a->xyz.data();
  a.reset();
  FramePtr b = NewFrame();
  // The same frame (the pool held only it): cleared, its buffer kept.
  EXPECT_EQ(b->xyz.data(), buffer);
  EXPECT_TRUE(b->xyz.empty());
  EXPECT_GE(b->xyz.capacity(), 3000u);
  EXPECT_TRUE(b->stream_id.empty());
  EXPECT_EQ(b->seq, 0u);
  EXPECT_FALSE(b->want_feature);
  const FramePoolStats s = GetFramePoolStats();
  EXPECT_GE(s.reused, 1u);
  // A shared frame goes back when its last share goes.
  b->seq = 9;
  SharedFrame shared = ShareFrame(std::move(b));
  SharedFrame copy = shared;
  shared.reset();
  EXPECT_EQ(copy->seq, 9u);
  const size_t free_before = GetFramePoolStats().free_frames;
  copy.reset();
  EXPECT_EQ(GetFramePoolStats().free_frames, free_before + 1);
  // A huge cloud's buffer is not kept.
  FramePtr huge = NewFrame();
  huge->xyz.assign(size_t{3} << 20, 0.0f);  // 12 MiB
  huge.reset();
  while (GetFramePoolStats().free_frames > 0) held.push_back(NewFrame());
  for (const FramePtr& f : held) EXPECT_LT(f->xyz.capacity() * sizeof(float), size_t{4} << 20);
}

}  // namespace
}  // namespace pn4d::service
