// The trainer's process settings (train/runtime.h): the caching CPU
// allocator reuses large blocks, keeps small ones aligned, and leaves every
// result, forward and backward, as the default allocator computes it. Its
// own binary: the allocator is process-wide once installed.
#include <ATen/ATen.h>
#include <ATen/Parallel.h>
#include <gtest/gtest.h>
#include <torch/autograd.h>

#include <cstdint>

#include "train/runtime.h"

namespace pn4d::train {
namespace {

// y = sum(relu(x W^T + b)) and its gradients, computed before the allocator
// is installed (the reference) and after.
struct Result {
  at::Tensor y, grad_w, grad_b;
};

Result ForwardBackward(int64_t rows) {
  at::manual_seed(7);
  at::Tensor x = at::randn({rows, 48});
  at::Tensor w = at::randn({96, 48}).requires_grad_(true);
  at::Tensor b = at::randn({96}).requires_grad_(true);
  at::Tensor y = at::relu(at::linear(x, w, b)).sum();
  y.backward();
  return {y.detach().clone(), w.grad().clone(), b.grad().clone()};
}

class RuntimeTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    reference_ = new Result(ForwardBackward(20000));  // ~7 MiB activations
    UseCachingAllocator();
  }
  static Result* reference_;
};
Result* RuntimeTest::reference_ = nullptr;

TEST_F(RuntimeTest, ResultsEqualTheDefaultAllocatorsForwardAndBackward) {
  for (int round = 0; round < 3; ++round) {  // the later rounds run on reused blocks
    const Result r = ForwardBackward(20000);
    EXPECT_TRUE(at::equal(r.y, reference_->y)) << "round " << round;
    EXPECT_TRUE(at::equal(r.grad_w, reference_->grad_w)) << "round " << round;
    EXPECT_TRUE(at::equal(r.grad_b, reference_->grad_b)) << "round " << round;
  }
}

TEST_F(RuntimeTest, AFreedLargeBlockServesTheNextRequestOfItsSize) {
  const void* first = nullptr;
  {
    at::Tensor a = at::empty({1 << 20}, at::kFloat);  // 4 MiB
    first = a.data_ptr();
  }
  at::Tensor b = at::empty({1 << 20}, at::kFloat);
  EXPECT_EQ(b.data_ptr(), first);
  // A block in use is never handed out twice.
  at::Tensor c = at::empty({1 << 20}, at::kFloat);
  EXPECT_NE(c.data_ptr(), b.data_ptr());
  b.fill_(1.0f);
  c.fill_(2.0f);
  EXPECT_EQ(b.sum().item<float>(), static_cast<float>(1 << 20));
}

TEST_F(RuntimeTest, SmallBlocksAreAlignedForVectorCode) {
  for (int64_t n : {1, 3, 17, 1000, 100000}) {
    at::Tensor t = at::empty({n}, at::kFloat);
    EXPECT_EQ(reinterpret_cast<uintptr_t>(t.data_ptr()) % 64, 0u) << n << " floats";
  }
  at::Tensor empty = at::empty({0}, at::kFloat);
  EXPECT_EQ(empty.numel(), 0);
}

TEST_F(RuntimeTest, ComputeThreadsSetsLibtorchsPool) {
  SetComputeThreads(2);
  EXPECT_EQ(at::get_num_threads(), 2);
  SetComputeThreads(1);
  EXPECT_EQ(at::get_num_threads(), 1);
}

}  // namespace
}  // namespace pn4d::train
