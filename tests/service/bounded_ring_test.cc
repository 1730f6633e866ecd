#include "service/bounded_ring.h"

#include <gtest/gtest.h>

#include <atomic>
#include <memory>
#include <thread>
#include <vector>

namespace pn4d::service {
namespace {

TEST(BoundedRing, FifoUpToCapacity) {
  BoundedRing<int> ring(3);
  for (int i = 0; i < 3; ++i) {
    int v = i;
    EXPECT_TRUE(ring.TryPush(v));
  }
  int extra = 99;
  EXPECT_FALSE(ring.TryPush(extra));
  EXPECT_EQ(extra, 99);  // a refused value is left with the caller
  EXPECT_EQ(ring.SizeApprox(), 3u);
  for (int i = 0; i < 3; ++i) {
    int v = -1;
    ASSERT_TRUE(ring.TryPop(&v));
    EXPECT_EQ(v, i);
  }
  int v;
  EXPECT_FALSE(ring.TryPop(&v));
  EXPECT_EQ(ring.SizeApprox(), 0u);
}

TEST(BoundedRing, WrapsAroundManyTimesWithNonPowerOfTwoCapacity) {
  BoundedRing<std::unique_ptr<int>> ring(5);
  int next_in = 0, next_out = 0;
  for (int round = 0; round < 1000; ++round) {
    for (int k = 0; k < (round % 5) + 1; ++k) {
      auto p = std::make_unique<int>(next_in);
      if (ring.TryPush(p)) ++next_in;
    }
    for (int k = 0; k < (round % 3) + 1; ++k) {
      std::unique_ptr<int> p;
      if (!ring.TryPop(&p)) break;
      ASSERT_EQ(*p, next_out++);
    }
  }
  EXPECT_EQ(ring.SizeApprox(), static_cast<size_t>(next_in - next_out));
}

// Many producers and consumers: every pushed item is popped exactly once.
TEST(BoundedRing, ConcurrentItemsArriveExactlyOnce) {
  constexpr int kProducers = 3, kConsumers = 3, kPerProducer = 20000;
  BoundedRing<int> ring(16);
  std::vector<std::atomic<int>> seen(kProducers * kPerProducer);
  std::atomic<int> popped{0};
  std::vector<std::thread> threads;
  for (int p = 0; p < kProducers; ++p) {
    threads.emplace_back([&, p] {
      for (int i = 0; i < kPerProducer; ++i) {
        int v = p * kPerProducer + i;
        while (!ring.TryPush(v)) std::this_thread::yield();
      }
    });
  }
  for (int c = 0; c < kConsumers; ++c) {
    threads.emplace_back([&] {
      int v;
      while (popped.load() < kProducers * kPerProducer) {
        if (ring.TryPop(&v)) {
          seen[v].fetch_add(1);
          popped.fetch_add(1);
        } else {
          std::this_thread::yield();
        }
      }
    });
  }
  for (auto& t : threads) t.join();
  for (size_t i = 0; i < seen.size(); ++i) ASSERT_EQ(seen[i].load(), 1) << "item " << i;
}

// Per producer, items come out in the order that producer pushed them.
TEST(BoundedRing, SingleProducerOrderSurvivesConcurrentConsumer) {
  BoundedRing<int> ring(4);
  constexpr int kItems = 50000;
  std::thread producer([&] {
    for (int i = 0; i < kItems; ++i) {
      int v = i;
      while (!ring.TryPush(v)) std::this_thread::yield();
    }
  });
  int expected = 0;
  while (expected < kItems) {
    int v;
    if (ring.TryPop(&v)) {
      ASSERT_EQ(v, expected);
      ++expected;
    }
  }
  producer.join();
}

}  // namespace
}  // namespace pn4d::service
