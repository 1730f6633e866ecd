// Rendezvous hashing against its definition by brute force (the replica of
// highest weight owns a stream), and the two properties a fleet relies on:
// balance, and that a leave or join moves only the streams it must.
#include "common/rendezvous.h"

#include <gtest/gtest.h>

#include <map>

namespace pn4d {
namespace {

std::vector<std::string> Replicas(int n) {
  std::vector<std::string> r;
  for (int i = 0; i < n; ++i) r.push_back("pn4d-serve-" + std::to_string(i));
  return r;
}

std::string Stream(int i) { return "robot-" + std::to_string(i); }

TEST(RendezvousTest, OrderAndRankMatchBruteForceMaximum) {
  const auto replicas = Replicas(5);
  for (int s = 0; s < 200; ++s) {
    const auto order = RendezvousOrder(Stream(s), replicas);
    ASSERT_EQ(order.size(), replicas.size());
    for (size_t k = 0; k + 1 < order.size(); ++k) {
      EXPECT_GE(RendezvousWeight(Stream(s), order[k]), RendezvousWeight(Stream(s), order[k + 1]));
    }
    for (size_t k = 0; k < order.size(); ++k) {
      EXPECT_EQ(RendezvousRank(Stream(s), order[k], replicas), static_cast<int>(k));
    }
  }
  EXPECT_EQ(RendezvousRank("robot-1", "not-a-member", replicas), -1);
}

TEST(RendezvousTest, EveryReplicaComputesTheSameOwnerWhateverTheListOrder) {
  auto replicas = Replicas(4);
  auto reversed = std::vector<std::string>(replicas.rbegin(), replicas.rend());
  for (int s = 0; s < 100; ++s) {
    EXPECT_EQ(RendezvousOrder(Stream(s), replicas), RendezvousOrder(Stream(s), reversed));
  }
}

TEST(RendezvousTest, BalancedAcrossReplicas) {
  for (int n : {2, 3, 8}) {
    const auto replicas = Replicas(n);
    std::map<std::string, int> owned;
    const int streams = 3000;
    for (int s = 0; s < streams; ++s) ++owned[RendezvousOrder(Stream(s), replicas)[0]];
    ASSERT_EQ(owned.size(), static_cast<size_t>(n));
    for (const auto& [replica, count] : owned) {
      // Binomial: mean streams/n, sd sqrt(streams/n); 20% is > 4 sd here.
      EXPECT_NEAR(count, streams / n, 0.2 * streams / n) << replica << " of " << n;
    }
  }
}

TEST(RendezvousTest, ALeaveMovesOnlyTheLeaversStreamsToTheirStandby) {
  const auto before = Replicas(4);
  std::vector<std::string> after = before;
  after.erase(after.begin() + 2);
  for (int s = 0; s < 1000; ++s) {
    const auto old_order = RendezvousOrder(Stream(s), before);
    const std::string new_owner = RendezvousOrder(Stream(s), after)[0];
    if (old_order[0] != before[2]) {
      EXPECT_EQ(new_owner, old_order[0]) << Stream(s) << " moved though its owner stayed";
    } else {
      EXPECT_EQ(new_owner, old_order[1]) << Stream(s) << " did not go to its standby";
    }
  }
}

TEST(RendezvousTest, AJoinTakesStreamsOnlyForItself) {
  const auto before = Replicas(3);
  auto after = before;
  after.push_back("pn4d-serve-new");
  int moved = 0;
  for (int s = 0; s < 3000; ++s) {
    const std::string old_owner = RendezvousOrder(Stream(s), before)[0];
    const std::string new_owner = RendezvousOrder(Stream(s), after)[0];
    if (new_owner != old_owner) {
      EXPECT_EQ(new_owner, "pn4d-serve-new");
      ++moved;
    }
  }
  EXPECT_NEAR(moved, 3000 / 4, 0.2 * 3000 / 4);
}

TEST(RendezvousTest, WeightsAreStableAcrossReleases) {
  // Ownership is decided on the wire: a changed hash would split a fleet
  // running two releases. These values pin it.
  EXPECT_EQ(RendezvousWeight("robot-1", "pn4d-serve-0"), 7809185845986463041ull);
  EXPECT_EQ(RendezvousWeight("lidar/points", "a"), 5822824317515840743ull);
  EXPECT_NE(RendezvousWeight("ab", "c"), RendezvousWeight("a", "bc"));
}

}  // namespace
}  // namespace pn4d
