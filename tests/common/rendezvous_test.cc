// Rendezvous hashing against its definition by brute force (the replica of
// highest weight owns a stream), and the two properties a fleet relies on:
// balance, and that a leave or join moves only the streams it must.
#include "common/rendezvous.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <map>
#include <random>

// Last: it defines malloc and friends, which the headers above declare (it
// interposes them for this binary; the per-frame rank's test counts them).
#include "bench/malloc_counter.h"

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

// Balanced assignment (fleet.assignment ASSIGNMENT_BALANCED).

std::vector<std::string> Streams(int n) {
  std::vector<std::string> s;
  for (int i = 0; i < n; ++i) s.push_back(Stream(i));
  return s;
}

std::vector<std::string> WithOverrides(std::vector<std::string> replicas,
                                       const std::vector<std::string>& streams) {
  const std::vector<std::string> o = BalancedOverrides(replicas, streams);
  replicas.insert(replicas.end(), o.begin(), o.end());
  return replicas;
}

std::map<std::string, int> Loads(const std::vector<std::string>& set,
                                 const std::vector<std::string>& streams) {
  std::map<std::string, int> load;
  for (const auto& r : ReplicasOf(set)) load[r] = 0;
  for (const auto& s : streams) ++load[AssignmentOrder(s, set)[0]];
  return load;
}

// The greedy rule written out again, from its definition: streams in the
// order of their hash, each to its most preferred replica under the cap.
std::map<std::string, std::string> BruteForceBalanced(const std::vector<std::string>& replicas,
                                                      std::vector<std::string> streams) {
  std::sort(streams.begin(), streams.end(), [](const std::string& a, const std::string& b) {
    const uint64_t wa = RendezvousWeight(a, "\x03order"), wb = RendezvousWeight(b, "\x03order");
    return wa != wb ? wa < wb : a < b;
  });
  const size_t floor = streams.size() / replicas.size();
  std::map<std::string, size_t> load;
  std::map<std::string, std::string> owner;
  for (const auto& s : streams) {
    size_t over = 0;  // replicas at floor + 1 so far
    for (const auto& [r, n] : load) over += n > floor;
    for (const auto& r : RendezvousOrder(s, replicas)) {
      if (load[r] < floor || (load[r] == floor && over < streams.size() % replicas.size())) {
        ++load[r];
        owner[s] = r;
        break;
      }
    }
  }
  return owner;
}

TEST(BalancedAssignmentTest, TwelveStreamsOverThreeReplicasSplitFourFourFour) {
  // The fleet issue's sharing test: rendezvous alone splits these 2/5/5.
  const std::vector<std::string> replicas = {"r0", "r1", "r2"};
  const auto streams = Streams(12);
  std::map<std::string, int> plain;
  for (const auto& s : streams) ++plain[RendezvousOrder(s, replicas)[0]];
  EXPECT_EQ(std::max({plain["r0"], plain["r1"], plain["r2"]}), 5);
  EXPECT_EQ(std::min({plain["r0"], plain["r1"], plain["r2"]}), 2);
  const auto load = Loads(WithOverrides(replicas, streams), streams);
  for (const auto& [r, n] : load) EXPECT_EQ(n, 4) << r;
}

TEST(BalancedAssignmentTest, MatchesTheRuleByBruteForceAndBoundsEveryLoad) {
  std::mt19937 rng(7);
  for (int trial = 0; trial < 300; ++trial) {
    const int n = 1 + static_cast<int>(rng() % 8);
    const int count = static_cast<int>(rng() % 120);
    std::vector<std::string> replicas = Replicas(n);
    std::vector<std::string> streams;
    for (int i = 0; i < count; ++i)
      streams.push_back(std::string("s").append(std::to_string(rng() % 100000)));
    std::sort(streams.begin(), streams.end());
    streams.erase(std::unique(streams.begin(), streams.end()), streams.end());
    const auto set = WithOverrides(replicas, streams);
    const auto want = BruteForceBalanced(replicas, streams);
    const size_t floor = streams.size() / n;
    for (const auto& s : streams) {
      ASSERT_EQ(AssignmentOrder(s, set)[0], want.at(s)) << s << " trial " << trial;
    }
    size_t over = 0;
    for (const auto& [r, load] : Loads(set, streams)) {
      EXPECT_GE(static_cast<size_t>(load), floor) << r << " trial " << trial;
      EXPECT_LE(static_cast<size_t>(load), floor + 1) << r << " trial " << trial;
      over += static_cast<size_t>(load) > floor;
    }
    EXPECT_EQ(over, streams.size() % n) << " trial " << trial;
  }
}

TEST(BalancedAssignmentTest, MaxOverMinIsAtMostTwoFromOneStreamPerReplica) {
  for (int n : {2, 3, 4, 8, 16}) {
    for (int count = n; count <= 300; count += 7) {
      const auto streams = Streams(count);
      const auto load = Loads(WithOverrides(Replicas(n), streams), streams);
      int lo = count, hi = 0;
      for (const auto& [r, k] : load) {
        lo = std::min(lo, k);
        hi = std::max(hi, k);
      }
      EXPECT_LE(hi, 2 * lo) << count << " streams over " << n;
    }
  }
}

TEST(BalancedAssignmentTest, EveryReplicaComputesTheSameEntriesWhateverTheListOrder) {
  auto replicas = Replicas(5);
  auto streams = Streams(97);
  const auto want = BalancedOverrides(replicas, streams);
  std::mt19937 rng(3);
  for (int i = 0; i < 5; ++i) {
    std::shuffle(replicas.begin(), replicas.end(), rng);
    std::shuffle(streams.begin(), streams.end(), rng);
    EXPECT_EQ(BalancedOverrides(replicas, streams), want);
  }
}

TEST(BalancedAssignmentTest, AnOverrideLeadsAndTheRestKeepTheirRendezvousOrder) {
  const auto replicas = Replicas(4);
  const auto streams = Streams(40);
  const auto set = WithOverrides(replicas, streams);
  EXPECT_EQ(ReplicasOf(set), replicas);
  int overridden = 0;
  for (const auto& s : streams) {
    const auto plain = RendezvousOrder(s, replicas);
    const auto order = AssignmentOrder(s, set);
    ASSERT_EQ(order.size(), plain.size());
    if (order[0] != plain[0]) {
      ++overridden;
      EXPECT_EQ(OverrideOf(s, set), order[0]);
    } else {
      EXPECT_TRUE(OverrideOf(s, set).empty()) << s;
    }
    std::vector<std::string> rest = plain;
    rest.erase(std::find(rest.begin(), rest.end(), order[0]));
    EXPECT_EQ(std::vector<std::string>(order.begin() + 1, order.end()), rest) << s;
    for (size_t k = 0; k < order.size(); ++k) {
      EXPECT_EQ(AssignmentRank(s, order[k], set), static_cast<int>(k));
    }
  }
  EXPECT_GT(overridden, 0);
  EXPECT_EQ(AssignmentRank("robot-1", "not-a-member", set), -1);
  // No overrides: the set means what it always meant.
  for (const auto& s : streams)
    EXPECT_EQ(AssignmentOrder(s, replicas), RendezvousOrder(s, replicas));
}

TEST(BalancedAssignmentTest, AnOverrideForAReplicaNotInTheSetIsIgnored) {
  const auto replicas = Replicas(3);
  const auto streams = Streams(30);
  auto set = WithOverrides(replicas, streams);
  std::string moved, to;
  for (const auto& s : streams) {
    if (!OverrideOf(s, set).empty()) {
      moved = s;
      to = std::string(OverrideOf(s, set));
      break;
    }
  }
  ASSERT_FALSE(moved.empty());
  set.erase(std::find(set.begin(), set.end(), to));
  EXPECT_TRUE(OverrideOf(moved, set).empty());
  EXPECT_EQ(AssignmentOrder(moved, set), RendezvousOrder(moved, ReplicasOf(set)));
}

// The frames' filter and the replica's own check rank every frame: no
// allocation there, with overrides or without.
TEST(BalancedAssignmentTest, TheRankOfAFrameAllocatesNothing) {
  const auto replicas = Replicas(8);
  const auto streams = Streams(256);
  std::vector<std::string> set = replicas;
  for (const auto& e : BalancedOverrides(replicas, streams)) set.push_back(e);
  int64_t ranks = 0;
  const uint64_t before = bench::thread_allocations;
  for (const auto& s : streams) {
    ranks += AssignmentRank(s, replicas[3], set);
    ranks += AssignmentRank(s, replicas[3], replicas);
    ranks += static_cast<int64_t>(OverrideOf(s, set).size());
  }
  EXPECT_EQ(bench::thread_allocations - before, 0u);
  EXPECT_GT(ranks, 0);
}

TEST(BalancedAssignmentTest, EntriesFitADdsFilterParameter) {
  const auto streams = Streams(1000);
  const auto entries = BalancedOverrides(Replicas(16), streams);
  EXPECT_GT(entries.size(), 1u);
  size_t pairs = 0;
  for (const auto& e : entries) {
    EXPECT_TRUE(IsAssignmentEntry(e));
    EXPECT_LE(e.size(), kAssignmentChunk);
    pairs += static_cast<size_t>(std::count(e.begin(), e.end(), '\x1f'));
  }
  size_t moved = 0;
  const auto set = WithOverrides(Replicas(16), streams);
  for (const auto& s : streams)
    moved += AssignmentOrder(s, set)[0] != RendezvousOrder(s, Replicas(16))[0];
  EXPECT_EQ(pairs, moved);
  // "robot-1" is a prefix of "robot-10": an override of one is not the other's.
  const auto want = BruteForceBalanced(Replicas(16), streams);
  for (const auto& s : streams) EXPECT_EQ(AssignmentOrder(s, set)[0], want.at(s)) << s;
}

}  // namespace
}  // namespace pn4d
