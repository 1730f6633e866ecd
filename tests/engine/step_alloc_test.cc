// Heap allocations of the online step in steady state, counted by wrapping
// malloc (bench/malloc_counter.h, interposed for this binary only). Each
// case warms its sessions past the attention window first, so that every
// buffer the step keeps has reached its size, then counts the allocations
// of further steps on this thread and fails above the stated bound.
#include <gtest/gtest.h>

#include <algorithm>
#include <vector>

#include "engine/model.h"
#include "engine/temporal.h"
#include "tests/engine/test_util.h"

// Last: it defines malloc and friends, which the headers above declare.
#include "bench/malloc_counter.h"

namespace pn4d {
namespace {

constexpr int kWarmFrames = 12;  // past the window (6) twice
constexpr int kCountedFrames = 20;

ModelConfig SmallPreset(int window) {
  ModelConfig c;
  EXPECT_TRUE(LoadPreset("small", &c).ok());
  c.mutable_attention()->set_window(window);
  return c;
}

// Allocations per frame of TemporalStack::StepBatch over B streams.
double TemporalAllocationsPerFrame(const Model& model, int B) {
  std::vector<OnlineSession> sessions;
  for (int b = 0; b < B; ++b) sessions.push_back(model.NewSession(b));
  std::vector<OnlineSession*> ptrs;
  for (auto& s : sessions) ptrs.push_back(&s);
  const Mat x = Mat::Random(B, model.config().d_model());
  Mat y;
  uint64_t counted = 0;
  for (int f = 0; f < kWarmFrames + kCountedFrames; ++f) {
    const uint64_t before = bench::thread_allocations;
    model.temporal().StepBatch(x, ptrs.data(), &y);
    if (f >= kWarmFrames) counted += bench::thread_allocations - before;
    for (auto* s : ptrs) s->advance();
  }
  return static_cast<double>(counted) / (kCountedFrames * B);
}

// Allocations per frame of Model::StepBatch (resample, extractor, temporal
// stack, heads) over B streams, reusing the outputs as a worker does.
double StepAllocationsPerFrame(const Model& model, int B, int threads) {
  const int n = model.config().num_points();
  std::vector<OnlineSession> sessions;
  for (int b = 0; b < B; ++b) sessions.push_back(model.NewSession(b));
  std::vector<PointCloud> clouds;
  for (int i = 0; i < 4; ++i) clouds.push_back(testing::RandomCloud(n, 100 + i));
  std::vector<FrameOutput> outs(B);
  std::vector<BatchedFrame> batch(B);
  uint64_t counted = 0;
  for (int f = 0; f < kWarmFrames + kCountedFrames; ++f) {
    for (int b = 0; b < B; ++b) {
      const PointCloud& c = clouds[(f + b) % clouds.size()];
      batch[b] = BatchedFrame{&sessions[b], c.data(), n, StepRequest{}, &outs[b], Status::Ok()};
    }
    const uint64_t before = bench::thread_allocations;
    EXPECT_TRUE(model.StepBatch(batch, RunOptions{threads}).ok());
    if (f >= kWarmFrames) counted += bench::thread_allocations - before;
  }
  return static_cast<double>(counted) / (kCountedFrames * B);
}

// Allocations per frame of Model::StepBatch when the batch size changes
// from step to step, as a worker's does with the streams that are ready:
// every size in `sizes` (of up to `sizes`' largest sessions) is seen in the
// warm-up, then the same cycle is counted.
double VaryingBatchAllocationsPerFrame(const Model& model, const std::vector<int>& sizes) {
  const int n = model.config().num_points();
  const int max_b = *std::max_element(sizes.begin(), sizes.end());
  std::vector<OnlineSession> sessions;
  for (int b = 0; b < max_b; ++b) sessions.push_back(model.NewSession(b));
  const PointCloud cloud = testing::RandomCloud(n, 100);
  std::vector<FrameOutput> outs(max_b);
  std::vector<BatchedFrame> batch;
  uint64_t counted = 0, frames = 0;
  const int rounds = kWarmFrames + kCountedFrames;
  for (int r = 0; r < rounds; ++r) {
    for (size_t i = 0; i < sizes.size(); ++i) {
      const int B = sizes[i];
      batch.clear();
      for (int b = 0; b < B; ++b) {
        const int s = static_cast<int>((b + i + r) % max_b);  // different sessions each time
        batch.push_back(
            BatchedFrame{&sessions[s], cloud.data(), n, StepRequest{}, &outs[s], Status::Ok()});
      }
      const uint64_t before = bench::thread_allocations;
      EXPECT_TRUE(model.StepBatch(batch, RunOptions{1}).ok());
      if (r >= kWarmFrames) {
        counted += bench::thread_allocations - before;
        frames += B;
      }
    }
  }
  return static_cast<double>(counted) / static_cast<double>(frames);
}

TEST(StepAllocations, TemporalStackStepAllocatesNothing) {
  auto model = testing::RandomModel(SmallPreset(6));
  for (int B : {1, 4}) {
    const double per_frame = TemporalAllocationsPerFrame(*model, B);
    std::printf("temporal stack, B = %d: %.2f allocations per frame\n", B, per_frame);
    EXPECT_EQ(per_frame, 0.0) << "B = " << B;
  }
}

// The whole step allocates nothing either, in both precisions. The last
// ones were libgomp's team for a one-thread `omp parallel` region (three
// per frame: engine/parallel_for.h) and Eigen's heap-allocated packing
// buffer for the extractor's global-level products (one per frame in fp32:
// EIGEN_STACK_ALLOCATION_LIMIT in common/CMakeLists.txt). The bound fails
// on any allocation per frame.
constexpr double kMaxStepAllocationsPerFrame = 0;

TEST(StepAllocations, ModelStepAllocatesNothing) {
  auto model = testing::RandomModel(SmallPreset(6));
  for (int B : {1, 4}) {
    const double per_frame = StepAllocationsPerFrame(*model, B, 1);
    std::printf("Model::StepBatch, B = %d, 1 thread: %.2f allocations per frame\n", B, per_frame);
    EXPECT_LE(per_frame, kMaxStepAllocationsPerFrame) << "B = " << B;
  }
}

// A worker's batch size changes with the streams that are ready: buffers
// sized per batch must not be given back and taken again at each change.
TEST(StepAllocations, AChangingBatchSizeAllocatesNothing) {
  const std::vector<int> sizes = {1, 4, 2, 8, 3, 8, 1, 5};
  for (Precision p : {Precision::kFp32, Precision::kBf16}) {
    if (p == Precision::kBf16 && !CpuSupportsBf16()) continue;
    auto model = testing::RandomModel(SmallPreset(6), 7, LoadOptions{p});
    const double per_frame = VaryingBatchAllocationsPerFrame(*model, sizes);
    std::printf("%s, batch sizes 1..8 changing every step: %.2f allocations per frame\n",
                p == Precision::kBf16 ? "bf16" : "fp32", per_frame);
    EXPECT_LE(per_frame, kMaxStepAllocationsPerFrame);
  }
}

// In bf16 (docs/design/precision.md) the extractor's MLPs are bf16 GEMMs
// with per-thread buffers instead of Eigen's: nothing is allocated either.
TEST(StepAllocations, Bf16StepAllocatesNothing) {
  if (!CpuSupportsBf16()) GTEST_SKIP() << "this CPU has no AVX-512 BF16";
  auto model = testing::RandomModel(SmallPreset(6), 7, LoadOptions{Precision::kBf16});
  for (int B : {1, 4}) {
    const double temporal = TemporalAllocationsPerFrame(*model, B);
    const double step = StepAllocationsPerFrame(*model, B, 1);
    std::printf("bf16, B = %d: temporal stack %.2f, Model::StepBatch %.2f allocations per frame\n",
                B, temporal, step);
    EXPECT_EQ(temporal, 0.0) << "B = " << B;
    EXPECT_LE(step, kMaxStepAllocationsPerFrame) << "B = " << B;
  }
}

}  // namespace
}  // namespace pn4d
