// The fleet's pieces one at a time (docs/design/fleet.md), as a user of
// each relies on them: which streams a replica serves (StreamOwnership,
// against RendezvousOrder as the reference), how the frames' content filter
// reads a serialised frame and takes its parameters (wire/fleet_filter.h),
// and how a stream moves between two pipelines with its state (against one
// uninterrupted engine session). No DDS participant, except in the
// PN4D_FLEET_FILTER_IN_PARTICIPANT build of this file (fleet_filter_netns_test),
// which runs the filter class inside a real participant in a private network
// namespace.
#include <fastdds/rtps/common/SerializedPayload.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <cstring>
#include <limits>
#include <map>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "common/clock.h"
#include "common/rendezvous.h"
#include "engine/model.h"
#include "pn4d_fleetPubSubTypes.h"
#include "pn4d_framesPubSubTypes.h"
#include "service/fleet_controller.h"
#include "service/frame_validator.h"
#include "service/pipeline.h"
#include "service/stream_ownership.h"
#include "tests/service/test_model.h"
#include "wire/fleet_filter.h"

#ifdef PN4D_FLEET_FILTER_IN_PARTICIPANT
#include <fastdds/dds/core/LoanableSequence.hpp>
#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/ContentFilteredTopic.hpp>
#include <fastdds/dds/topic/IContentFilterFactory.hpp>

#include <set>

#include "tests/service/serve_process.h"
#include "wire/participant.h"
#include "wire/qos.h"
#include "wire/topic_names.h"
#endif

namespace pn4d::service {
namespace {

using eprosima::fastrtps::rtps::SerializedPayload_t;

constexpr int64_t kMs = 1'000'000;

std::vector<std::string> StreamIds(int n) {
  std::vector<std::string> ids;
  for (int i = 0; i < n; ++i) ids.push_back("robot-" + std::to_string(i) + "/lidar");
  return ids;
}

// The reference: the replica that rendezvous hashing puts first for `stream`.
std::string FirstIn(const std::string& stream, const std::vector<std::string>& set) {
  return set.empty() ? std::string() : RendezvousOrder(stream, set)[0];
}

bool Contains(const std::vector<std::string>& set, const std::string& id) {
  return std::find(set.begin(), set.end(), id) != set.end();
}

std::vector<std::string> Sorted(std::vector<std::string> v) {
  std::sort(v.begin(), v.end());
  return v;
}

// ---------------------------------------------------------------------------
// StreamOwnership

TEST(StreamOwnership, OutsideAFleetServesEveryStreamAtRankZero) {
  StreamOwnership single;
  EXPECT_FALSE(single.in_fleet());
  for (const std::string& id : StreamIds(50)) {
    EXPECT_EQ(single.Rank(id, 0), 0) << id;
    EXPECT_EQ(single.Rank(id, std::numeric_limits<int64_t>::max()), 0) << id;
    EXPECT_TRUE(single.Serves(id, 123));
    EXPECT_TRUE(single.ServesNow(id));
    StreamOwnership::PreviousOwner previous;
    EXPECT_FALSE(single.PreviousOwnerOf(id, &previous));
  }
}

TEST(StreamOwnership, InAFleetServesNothingBeforeTheFirstSet) {
  StreamOwnership replica("replica-b", 1, 200 * kMs);
  EXPECT_TRUE(replica.in_fleet());
  for (const std::string& id : StreamIds(50)) {
    EXPECT_EQ(replica.Rank(id, 1000), -1) << id;
    EXPECT_FALSE(replica.Serves(id, 1000));
    EXPECT_FALSE(replica.ServesNow(id));
    EXPECT_EQ(replica.OwnerOf(id), "");
    StreamOwnership::PreviousOwner previous;
    EXPECT_FALSE(replica.PreviousOwnerOf(id, &previous));
  }
  EXPECT_TRUE(replica.members().empty());
  EXPECT_EQ(replica.changed_ns(), 0);
  EXPECT_TRUE(replica.PreviousInGrace(1000).empty());
}

// Balanced assignment: the set carries overrides, which decide the owner;
// a change of the overrides alone is a change, with its grace and the
// previous owner named for the streams that moved.
TEST(StreamOwnership, OverridesInTheSetDecideTheOwnerAndTheirChangeMovesStreams) {
  const std::vector<std::string> replicas = {"replica-a", "replica-b", "replica-c"};
  const std::vector<std::string> ids = StreamIds(30);
  std::vector<std::string> balanced = replicas;
  for (const auto& e : BalancedOverrides(replicas, ids)) balanced.push_back(e);
  StreamOwnership b("replica-b", 1, 200 * kMs);
  const int64_t t0 = 5'000 * kMs;
  ASSERT_TRUE(b.SetMembers(replicas, t0));
  const int64_t t1 = t0 + 1'000 * kMs;
  ASSERT_TRUE(b.SetMembers(balanced, t1));
  EXPECT_EQ(b.replicas(), replicas);
  EXPECT_EQ(b.members().size(), balanced.size());
  int came = 0, went = 0;
  for (const std::string& id : ids) {
    const std::string before = FirstIn(id, replicas);
    const std::string now = AssignmentOrder(id, balanced)[0];
    EXPECT_EQ(b.OwnerOf(id), now) << id;
    EXPECT_EQ(b.ServesNow(id), now == "replica-b") << id;
    // In the grace it still serves what it served before.
    EXPECT_EQ(b.Serves(id, t1), now == "replica-b" || before == "replica-b") << id;
    EXPECT_EQ(b.Serves(id, t1 + 300 * kMs), now == "replica-b") << id;
    // Named for every stream it did not serve before (it asks only for
    // those it serves now).
    StreamOwnership::PreviousOwner previous;
    const bool moved_here = now == "replica-b" && before != "replica-b";
    EXPECT_EQ(b.PreviousOwnerOf(id, &previous), before != "replica-b") << id;
    if (moved_here) {
      EXPECT_EQ(previous.replica, before) << id;
      EXPECT_TRUE(previous.live) << id;
      ++came;
    }
    went += before == "replica-b" && now != "replica-b";
  }
  EXPECT_GT(came + went, 0) << "the test means something only if a stream moves";
  // The same set again is no change.
  EXPECT_FALSE(b.SetMembers(balanced, t1 + 2'000 * kMs));
}

TEST(StreamOwnership, ServesExactlyTheStreamsWhoseRendezvousOrderPutsItFirst) {
  StreamOwnership replica("replica-b", 1, 200 * kMs);
  const std::vector<std::string> set = {"replica-c", "replica-a", "replica-b"};
  const int64_t t0 = 5'000 * kMs;
  ASSERT_TRUE(replica.SetMembers(set, t0));
  EXPECT_EQ(replica.members(), Sorted(set));
  EXPECT_EQ(replica.changed_ns(), t0);
  // The first set moves nothing: no grace, no previous owner.
  EXPECT_TRUE(replica.PreviousInGrace(t0).empty());
  int served = 0;
  const std::vector<std::string> ids = StreamIds(600);
  for (const std::string& id : ids) {
    const bool mine = FirstIn(id, set) == "replica-b";
    served += mine;
    EXPECT_EQ(replica.Serves(id, t0), mine) << id;
    EXPECT_EQ(replica.Serves(id, t0 + 10'000 * kMs), mine) << id;
    EXPECT_EQ(replica.ServesNow(id), mine) << id;
    EXPECT_EQ(replica.Rank(id, t0), mine ? 0 : -1) << id;
    EXPECT_EQ(replica.OwnerOf(id), FirstIn(id, set)) << id;
    StreamOwnership::PreviousOwner previous;
    EXPECT_FALSE(replica.PreviousOwnerOf(id, &previous)) << id;
  }
  // About a third each: the test means something only if both kinds occur.
  EXPECT_GT(served, 100);
  EXPECT_LT(served, 300);
}

TEST(StreamOwnership, WithReplicationTwoServesTheStreamsWhereItIsFirstOrSecond) {
  StreamOwnership replica("replica-b", 2, 200 * kMs);
  const std::vector<std::string> set = {"replica-a", "replica-b", "replica-c", "replica-d"};
  ASSERT_TRUE(replica.SetMembers(set, 1));
  int ranks[2] = {0, 0};
  for (const std::string& id : StreamIds(400)) {
    const std::vector<std::string> order = RendezvousOrder(id, set);
    const int position =
        static_cast<int>(std::find(order.begin(), order.end(), "replica-b") - order.begin());
    const int want = position < 2 ? position : -1;
    EXPECT_EQ(replica.Rank(id, 1), want) << id;
    EXPECT_EQ(replica.ServesNow(id), want >= 0) << id;
    EXPECT_EQ(replica.OwnerOf(id), order[0]) << id;
    if (want >= 0) ++ranks[want];
  }
  EXPECT_GT(ranks[0], 0);
  EXPECT_GT(ranks[1], 0);
}

// A change in which replica-b both gains streams (replica-a left) and loses
// some (replica-d joined), and keeps others.
struct Change {
  std::vector<std::string> before = {"replica-a", "replica-b", "replica-c"};
  std::vector<std::string> after = {"replica-d", "replica-c", "replica-b"};
  int64_t t0 = 1'000 * kMs;
  int64_t t1 = 9'000 * kMs;
  int64_t grace = 200 * kMs;
};

TEST(StreamOwnership, DuringTheGraceServesTheOldStreamsAndTheNewAfterItOnlyTheNew) {
  const Change c;
  StreamOwnership replica("replica-b", 1, c.grace);
  ASSERT_TRUE(replica.SetMembers(c.before, c.t0));
  ASSERT_TRUE(replica.SetMembers(c.after, c.t1));
  int kept = 0, gained = 0, lost = 0;
  for (const std::string& id : StreamIds(900)) {
    const bool before = FirstIn(id, c.before) == "replica-b";
    const bool after = FirstIn(id, c.after) == "replica-b";
    kept += before && after;
    gained += !before && after;
    lost += before && !after;
    for (int64_t now : {c.t1, c.t1 + c.grace / 2, c.t1 + c.grace - 1}) {
      EXPECT_EQ(replica.Serves(id, now), before || after) << id << " at t1+" << now - c.t1;
      EXPECT_EQ(replica.Rank(id, now), before || after ? 0 : -1) << id;
    }
    for (int64_t now : {c.t1 + c.grace, c.t1 + c.grace + 1, c.t1 + 60'000 * kMs}) {
      EXPECT_EQ(replica.Serves(id, now), after) << id << " at t1+" << now - c.t1;
    }
    // ServesNow is the current set alone, grace or not.
    EXPECT_EQ(replica.ServesNow(id), after) << id;
    EXPECT_EQ(replica.OwnerOf(id), FirstIn(id, c.after)) << id;
  }
  EXPECT_GT(kept, 0);
  EXPECT_GT(gained, 0);
  EXPECT_GT(lost, 0);
}

TEST(StreamOwnership, AReplicaThatLeavesServesItsStreamsThroughTheGraceOnly) {
  // SIGTERM: the replica drops itself from its own set and keeps serving
  // through the grace (FleetController::Leave).
  const Change c;
  StreamOwnership replica("replica-b", 1, c.grace);
  ASSERT_TRUE(replica.SetMembers(c.before, c.t0));
  ASSERT_TRUE(replica.SetMembers({"replica-a", "replica-c"}, c.t1));
  for (const std::string& id : StreamIds(300)) {
    const bool before = FirstIn(id, c.before) == "replica-b";
    EXPECT_EQ(replica.Serves(id, c.t1 + c.grace - 1), before) << id;
    EXPECT_FALSE(replica.Serves(id, c.t1 + c.grace)) << id;
    EXPECT_FALSE(replica.ServesNow(id)) << id;
  }
}

TEST(StreamOwnership, PreviousOwnerOfNamesTheReplicaThatServedTheStreamBefore) {
  const Change c;
  StreamOwnership replica("replica-b", 1, c.grace);
  ASSERT_TRUE(replica.SetMembers(c.before, c.t0));
  ASSERT_TRUE(replica.SetMembers(c.after, c.t1));
  int from_live = 0, from_gone = 0, own = 0;
  for (const std::string& id : StreamIds(900)) {
    const std::string before = FirstIn(id, c.before);
    StreamOwnership::PreviousOwner previous;
    const bool found = replica.PreviousOwnerOf(id, &previous);
    if (before == "replica-b") {
      EXPECT_FALSE(found) << id;
      ++own;
      continue;
    }
    ASSERT_TRUE(found) << id;
    EXPECT_EQ(previous.replica, before) << id;
    EXPECT_EQ(previous.live, Contains(c.after, before)) << id;
    EXPECT_EQ(previous.changed_ns, c.t1) << id;
    (previous.live ? from_live : from_gone)++;
  }
  EXPECT_GT(from_live, 0);  // replica-c, still in the set
  EXPECT_GT(from_gone, 0);  // replica-a, which left
  EXPECT_GT(own, 0);
}

// A join, then a restart within the join's grace (a rolling upgrade that
// starts as a replica joins): a stream that moved to the joiner under the
// short-lived set, and whose first frame reached it only after the second
// change, still has its state at its owner before the join.
TEST(StreamOwnership, AChangeWithinTheGraceOfTheOneBeforeLooksForTheStateBeforeBoth) {
  const std::vector<std::string> two = {"r0", "r1"}, three = {"r0", "r1", "r2"},
                                 without_r0 = {"r1", "r2"};
  const int64_t grace = 200 * kMs, t0 = 1'000 * kMs, join = 5'000 * kMs;
  auto check = [&](int64_t restart, bool within, int64_t window = 0) {
    StreamOwnership r2("r2", 1, grace, window);
    ASSERT_TRUE(r2.SetMembers(two, t0));
    ASSERT_TRUE(r2.SetMembers(three, join));
    ASSERT_TRUE(r2.SetMembers(without_r0, restart, {"r0"}));
    int waited = 0;
    for (const std::string& id : StreamIds(600)) {
      if (FirstIn(id, without_r0) != "r2") continue;
      StreamOwnership::PreviousOwner previous;
      const bool found = r2.PreviousOwnerOf(id, &previous);
      const std::string at_join = FirstIn(id, three), before_join = FirstIn(id, two);
      if (at_join != "r2") {
        // It came from r0 (leaving) or r1 at the restart: as for one change.
        ASSERT_TRUE(found) << id;
        EXPECT_EQ(previous.replica, at_join) << id;
        continue;
      }
      if (!within) {
        EXPECT_FALSE(found) << id;  // the join's hand-over was done by then
        continue;
      }
      ASSERT_TRUE(found) << id;
      EXPECT_EQ(previous.replica, before_join) << id;
      EXPECT_TRUE(previous.live) << id;  // r1 live, r0 leaving cleanly
      EXPECT_EQ(previous.changed_ns, restart) << id;
      ++waited;
    }
    if (within) {
      EXPECT_GT(waited, 0);
    }
  };
  check(join + 100 * kMs, true);
  check(join + 300 * kMs, false);
  // Within the hand-over window (the longest a new owner holds a stream
  // for its state, FleetController::HoldNs), past the grace: the join's
  // states may still be on their way (seen under ASan, where the joiner's
  // frames came 500 ms late and a restart followed 440 ms after the join).
  check(join + 300 * kMs, true, 1'200 * kMs);
  check(join + 1'300 * kMs, false, 1'200 * kMs);
}

TEST(StreamOwnership, WithReplicationTwoTheStateComesFromAReplicaThatServedTheStreamBefore) {
  // replica-d joins and replica-a leaves; replica-d takes streams it now
  // ranks first or second for.
  const Change c;
  StreamOwnership replica("replica-d", 2, c.grace);
  ASSERT_TRUE(replica.SetMembers(c.before, c.t0));
  ASSERT_TRUE(replica.SetMembers(c.after, c.t1));
  int from_warm = 0, from_gone = 0;
  for (const std::string& id : StreamIds(900)) {
    if (replica.RankNow(id) < 0) continue;
    std::vector<std::string> before = RendezvousOrder(id, c.before);
    before.resize(2);
    std::vector<std::string> now = RendezvousOrder(id, c.after);
    now.resize(2);
    // Brute force: the first of its replicas now that served it before.
    std::string want;
    for (const auto& r : now) {
      if (r != "replica-d" && Contains(before, r) && want.empty()) want = r;
    }
    StreamOwnership::PreviousOwner previous;
    ASSERT_TRUE(replica.PreviousOwnerOf(id, &previous)) << id;
    if (want.empty()) {
      // Both replicas it had are gone or no longer serve it (a and the
      // other moved out): the old primary is the only one with the state.
      EXPECT_EQ(previous.replica, before[0]) << id;
      ++from_gone;
    } else {
      EXPECT_EQ(previous.replica, want) << id;
      EXPECT_TRUE(previous.live) << id;
      ++from_warm;
    }
  }
  EXPECT_GT(from_warm, 0);
  // One join and one leave at once: rendezvous keeps the order of the
  // replicas that stay, so one of a stream's two always stays with it.
  EXPECT_EQ(from_gone, 0);
}

TEST(StreamOwnership, AReplicaLeavingCleanlyCountsAsLiveForItsStreams) {
  // It disposed its announcement: out of the set, but it hands its streams
  // over, so their new owners wait for the state.
  const Change c;
  StreamOwnership replica("replica-b", 1, c.grace);
  ASSERT_TRUE(replica.SetMembers(c.before, c.t0));
  ASSERT_TRUE(replica.SetMembers({"replica-b", "replica-c"}, c.t1, {"replica-a"}));
  int from_a = 0;
  for (const std::string& id : StreamIds(300)) {
    if (FirstIn(id, c.before) != "replica-a") continue;
    StreamOwnership::PreviousOwner previous;
    ASSERT_TRUE(replica.PreviousOwnerOf(id, &previous)) << id;
    EXPECT_EQ(previous.replica, "replica-a");
    EXPECT_TRUE(previous.live) << id;
    ++from_a;
  }
  EXPECT_GT(from_a, 0);
}

// The overlap may last longer than the grace (FleetController: until the
// moving streams' new owners hear them), never shorter; a change starts
// the next with the grace again.
TEST(StreamOwnership, SetGraceEndExtendsTheOverlapNeverBelowTheGrace) {
  const std::vector<std::string> before = {"a", "b"}, after = {"a", "b", "c"};
  std::string moving;
  for (const std::string& id : StreamIds(64)) {
    if (FirstIn(id, before) == "b" && FirstIn(id, after) == "c") moving = id;
  }
  ASSERT_FALSE(moving.empty());
  StreamOwnership b("b", 1, 100 * kMs);
  b.SetMembers(before, 0);
  b.SetMembers(after, 1'000 * kMs);
  EXPECT_TRUE(b.InGrace(1'050 * kMs));
  EXPECT_FALSE(b.InGrace(1'100 * kMs));
  b.SetGraceEnd(1'500 * kMs);
  EXPECT_TRUE(b.Serves(moving, 1'400 * kMs)) << "served through the longer overlap";
  EXPECT_EQ(b.PreviousInGrace(1'400 * kMs), before);
  EXPECT_FALSE(b.Serves(moving, 1'500 * kMs));
  b.SetGraceEnd(1'020 * kMs);  // never before the grace
  EXPECT_EQ(b.grace_end_ns(), 1'100 * kMs);
  EXPECT_TRUE(b.Serves(moving, 1'050 * kMs));
  b.SetGraceEnd(1'300 * kMs);
  b.SetMembers(before, 2'000 * kMs);
  EXPECT_EQ(b.grace_end_ns(), 2'100 * kMs) << "a change starts with the grace";
}

// A join, then a restart before the join's streams were heard by the
// joiner: the streams still to hand over are served on through the
// restart's grace, at their rank under the set before the join, and the
// filter gets that set too; the others are not.
TEST(StreamOwnership, CarriedStreamsAreServedThroughTheNextGraceUnderTheSetBeforeBoth) {
  const std::vector<std::string> two = {"r0", "r1"}, three = {"r0", "r1", "r2"},
                                 without_r0 = {"r1", "r2"};
  std::vector<std::string> moved;  // r1's under two, r2's under three and after
  for (const std::string& id : StreamIds(200)) {
    if (FirstIn(id, two) == "r1" && FirstIn(id, three) == "r2") moved.push_back(id);
  }
  ASSERT_GE(moved.size(), 2u);
  StreamOwnership r1("r1", 1, 200 * kMs, 3'200 * kMs);
  r1.SetMembers(two, 0);
  r1.SetMembers(three, 10'000 * kMs);
  r1.SetGraceEnd(10'700 * kMs);  // waiting for r2 to hear them
  r1.SetMembers(without_r0, 10'400 * kMs, {"r0"});
  EXPECT_FALSE(r1.Serves(moved[0], 10'450 * kMs)) << "not carried: as before";
  EXPECT_TRUE(r1.EarlierInGrace(10'450 * kMs).empty());
  r1.SetCarried({moved[0]});
  EXPECT_TRUE(r1.Serves(moved[0], 10'450 * kMs)) << "carried through the grace";
  EXPECT_FALSE(r1.Serves(moved[1], 10'450 * kMs)) << "not carried";
  EXPECT_EQ(r1.EarlierInGrace(10'450 * kMs), two);
  EXPECT_FALSE(r1.Serves(moved[0], 10'600 * kMs)) << "past the grace";
  EXPECT_TRUE(r1.EarlierInGrace(10'600 * kMs).empty());
  // Carried only with the set before both kept (within the window).
  StreamOwnership late("r1", 1, 200 * kMs, 3'200 * kMs);
  late.SetMembers(two, 0);
  late.SetMembers(three, 10'000 * kMs);
  late.SetMembers(without_r0, 14'000 * kMs, {"r0"});
  late.SetCarried({moved[0]});
  EXPECT_FALSE(late.Serves(moved[0], 14'050 * kMs));
}

TEST(StreamOwnership, PreviousInGraceIsTheSetBeforeTheChangeDuringTheGraceOnly) {
  const Change c;
  StreamOwnership replica("replica-b", 1, c.grace);
  ASSERT_TRUE(replica.SetMembers(c.before, c.t0));
  EXPECT_TRUE(replica.PreviousInGrace(c.t0).empty());  // the first set has no "before"
  ASSERT_TRUE(replica.SetMembers(c.after, c.t1));
  EXPECT_EQ(replica.changed_ns(), c.t1);
  EXPECT_EQ(replica.PreviousInGrace(c.t1), Sorted(c.before));
  EXPECT_EQ(replica.PreviousInGrace(c.t1 + c.grace - 1), Sorted(c.before));
  EXPECT_TRUE(replica.PreviousInGrace(c.t1 + c.grace).empty());
}

TEST(StreamOwnership, SetMembersReportsOnlyARealChangeWhateverTheOrder) {
  const Change c;
  StreamOwnership replica("replica-b", 1, c.grace);
  EXPECT_TRUE(replica.SetMembers({"replica-a", "replica-b", "replica-c"}, c.t0));
  EXPECT_FALSE(replica.SetMembers({"replica-c", "replica-a", "replica-b"}, c.t0 + 10 * kMs));
  EXPECT_FALSE(replica.SetMembers({"replica-b", "replica-c", "replica-a"}, c.t0 + 20 * kMs));
  EXPECT_EQ(replica.changed_ns(), c.t0);
  EXPECT_TRUE(replica.SetMembers({"replica-b", "replica-c"}, c.t1));
  // A repeat during the grace does not restart it.
  EXPECT_FALSE(replica.SetMembers({"replica-c", "replica-b"}, c.t1 + c.grace / 2));
  EXPECT_EQ(replica.changed_ns(), c.t1);
  EXPECT_TRUE(replica.PreviousInGrace(c.t1 + c.grace).empty());
}

// ---------------------------------------------------------------------------
// wire/fleet_filter.h

SerializedPayload_t Serialise(const msg::PointFrame& frame) {
  msg::PointFramePubSubType type;
  SerializedPayload_t payload(
      type.getSerializedSizeProvider(const_cast<msg::PointFrame*>(&frame))());
  EXPECT_TRUE(type.serialize(const_cast<msg::PointFrame*>(&frame), &payload));
  return payload;
}

msg::PointFrame WireFrame(const std::string& stream_id) {
  msg::PointFrame frame;
  frame.stream_id(stream_id);
  frame.seq(42);
  frame.episode_id(3);
  frame.xyz({0.1f, 0.2f, 0.3f, -1.0f, 0.5f, 2.0f});
  msg::PointChannel intensity;
  intensity.name("intensity");
  intensity.values({1.0f, 2.0f});
  frame.channels().push_back(intensity);
  return frame;
}

// A payload from raw bytes, as a reader might receive it.
SerializedPayload_t RawPayload(const std::vector<unsigned char>& bytes) {
  SerializedPayload_t payload(static_cast<uint32_t>(bytes.size()));
  std::memcpy(payload.data, bytes.data(), bytes.size());
  payload.length = static_cast<uint32_t>(bytes.size());
  return payload;
}

TEST(FleetFilter, LeadingCdrStringIsTheStreamIdOfASerialisedPointFrame) {
  for (const std::string& id : {std::string("r"), std::string("robot-7/lidar front"),
                                std::string("abc"), std::string(255, 'x')}) {
    SerializedPayload_t payload = Serialise(WireFrame(id));
    ASSERT_GE(payload.length, 8u);
    EXPECT_EQ(payload.data[1] & 1, 1) << "Fast DDS serialises little-endian by default";
    std::string_view got;
    ASSERT_TRUE(wire::LeadingCdrString(payload, &got)) << id;
    EXPECT_EQ(got, id);
  }
}

TEST(FleetFilter, LeadingCdrStringReadsABigEndianPayload) {
  // CDR_BE encapsulation, then the length 4 (with the NUL) big-endian.
  SerializedPayload_t payload = RawPayload({0, 0, 0, 0, 0, 0, 0, 4, 'a', 'b', 'c', 0});
  std::string_view got;
  ASSERT_TRUE(wire::LeadingCdrString(payload, &got));
  EXPECT_EQ(got, "abc");
}

TEST(FleetFilter, LeadingCdrStringRefusesMalformedPayloads) {
  std::string_view got;
  SerializedPayload_t empty;
  EXPECT_FALSE(wire::LeadingCdrString(empty, &got)) << "no data";
  EXPECT_FALSE(wire::LeadingCdrString(RawPayload({0, 1, 0, 0}), &got)) << "header only";
  EXPECT_FALSE(wire::LeadingCdrString(RawPayload({0, 1, 0, 0, 4, 0, 0}), &got)) << "short length";
  EXPECT_FALSE(wire::LeadingCdrString(RawPayload({0, 1, 0, 0, 0, 0, 0, 0, 'a'}), &got))
      << "zero length";
  EXPECT_FALSE(wire::LeadingCdrString(RawPayload({0, 1, 0, 0, 5, 0, 0, 0, 'a', 'b', 'c', 0}), &got))
      << "length one past the end";
  EXPECT_FALSE(
      wire::LeadingCdrString(RawPayload({0, 1, 0, 0, 0xff, 0xff, 0xff, 0xff, 'a', 0}), &got))
      << "length 2^32 - 1";
  // A real frame cut short inside its stream id.
  SerializedPayload_t cut = Serialise(WireFrame("robot-12345"));
  cut.length = 4 + 4 + 5;
  EXPECT_FALSE(wire::LeadingCdrString(cut, &got)) << "truncated frame";
  // Exactly as long as the string says: accepted (the view points into it).
  const SerializedPayload_t exact = RawPayload({0, 1, 0, 0, 4, 0, 0, 0, 'a', 'b', 'c', 0});
  ASSERT_TRUE(wire::LeadingCdrString(exact, &got));
  EXPECT_EQ(got, "abc");
}

TEST(FleetFilter, ParametersAreTheReplicationTheMembersAndAfterABarThePreviousSet) {
  using V = std::vector<std::string>;
  EXPECT_EQ(wire::FleetFilterParameters(1, {}), V({"1"}));
  EXPECT_EQ(wire::FleetFilterParameters(1, {"a", "b"}), V({"1", "a", "b"}));
  EXPECT_EQ(wire::FleetFilterParameters(1, {"a", "b"}, {}), V({"1", "a", "b"}));
  EXPECT_EQ(wire::FleetFilterParameters(2, {"a", "c"}, {"a", "b", "c"}),
            V({"2", "a", "c", "|", "a", "b", "c"}));
  EXPECT_EQ(wire::FleetFilterParameters(1, {}, {"a"}), V({"1", "|", "a"}));
  // And the set before that, while it carries streams.
  EXPECT_EQ(wire::FleetFilterParameters(1, {"b", "c"}, {"a", "b", "c"}, {"a", "b"}),
            V({"1", "b", "c", "|", "a", "b", "c", "|", "a", "b"}));
}

#ifdef PN4D_FLEET_FILTER_IN_PARTICIPANT
// ---------------------------------------------------------------------------
// The filter class inside a participant (fleet_filter_netns_test only).

namespace dds = eprosima::fastdds::dds;
using eprosima::fastrtps::types::ReturnCode_t;

class FleetFilterClass : public ::testing::Test {
 protected:
  void SetUp() override {
    wire::ParticipantOptions po;
    po.domain_id = testing::TestDomain();
    po.name = "fleet_filter_test";
    ASSERT_TRUE(wire::CreateParticipant(po, &participant_).ok());
    ASSERT_TRUE(wire::RegisterFleetFilter(participant_).ok());
    ASSERT_TRUE(wire::RegisterFleetFilter(participant_).ok()) << "registering twice is fine";
    factory_ = participant_->lookup_content_filter_factory(wire::kFleetFilterClass);
    ASSERT_NE(factory_, nullptr);
  }
  void TearDown() override {
    if (filter_ != nullptr) factory_->delete_content_filter(wire::kFleetFilterClass, filter_);
    wire::DeleteParticipant(participant_);
  }

  // What Fast DDS does on create_contentfilteredtopic (an expression) and
  // on set_expression_parameters (none: nullptr).
  ReturnCode_t Configure(const char* expression, const std::vector<std::string>& params) {
    return Configure(expression, params, filter_);
  }
  ReturnCode_t Configure(const char* expression, const std::vector<std::string>& params,
                         dds::IContentFilter*& instance) {
    const auto n = static_cast<dds::LoanableCollection::size_type>(params.size());
    dds::LoanableSequence<const char*> seq(n);
    seq.length(n);
    for (size_t i = 0; i < params.size(); ++i) seq[i] = params[i].c_str();
    return factory_->create_content_filter(wire::kFleetFilterClass, "pn4d::msg::PointFrame",
                                           nullptr, expression, seq, instance);
  }
  bool Passes(const std::string& stream) {
    const SerializedPayload_t payload = Serialise(WireFrame(stream));
    return filter_->evaluate(payload, dds::IContentFilter::FilterSampleInfo(), {});
  }

  dds::DomainParticipant* participant_ = nullptr;
  dds::IContentFilterFactory* factory_ = nullptr;
  dds::IContentFilter* filter_ = nullptr;
};

// The state topic's filter: a replica gets the states and the notices
// addressed to it (docs/design/fleet.md, "Moving a stream with its state"), no other's.
TEST_F(FleetFilterClass, TheAddresseeFilterPassesStatesAndNoticesToItsReplicaOnly) {
  dds::IContentFilterFactory* factory =
      participant_->lookup_content_filter_factory(wire::kAddresseeFilterClass);
  ASSERT_NE(factory, nullptr);
  dds::IContentFilter* filter = nullptr;
  dds::LoanableSequence<const char*> none;
  ASSERT_EQ(factory->create_content_filter(wire::kAddresseeFilterClass, "pn4d::msg::StreamState",
                                           nullptr, "r2", none, filter),
            ReturnCode_t::RETCODE_OK);
  auto passes = [&](const std::string& to) {
    msg::StreamState state;
    state.stream_id("robot-1");
    state.from_replica("r1");
    state.to_replica(to);
    state.engine_state({1, 2, 3});
    msg::StreamStatePubSubType type;
    SerializedPayload_t payload(type.getSerializedSizeProvider(&state)());
    EXPECT_TRUE(type.serialize(&state, &payload));
    return filter->evaluate(payload, dds::IContentFilter::FilterSampleInfo(), {});
  };
  EXPECT_TRUE(passes("r2"));
  EXPECT_TRUE(passes(wire::NoticeAddressee("r2")));
  EXPECT_FALSE(passes("r1"));
  EXPECT_FALSE(passes(wire::NoticeAddressee("r1")));
  EXPECT_FALSE(passes("r22"));
  EXPECT_FALSE(passes("r"));
  EXPECT_FALSE(passes("r2x"));
  // The streams-served notices go to every replica (balanced assignment);
  // "*" as a state's addressee is nobody's.
  EXPECT_TRUE(passes(wire::NoticeAddressee(wire::kEveryReplica)));
  EXPECT_FALSE(passes(wire::kEveryReplica));
  factory->delete_content_filter(wire::kAddresseeFilterClass, filter);
}

// Balanced assignment: a set with overrides (common/rendezvous.h) passes
// each frame to its replica in AssignmentOrder, not in rendezvous order.
TEST_F(FleetFilterClass, UnderTheBalancedAssignmentPassesTheFramesOfTheOverriddenOwner) {
  const std::vector<std::string> replicas = {"replica-a", "replica-b", "replica-c"};
  const std::vector<std::string> ids = StreamIds(60);
  std::vector<std::string> set = replicas;
  const std::vector<std::string> overrides = BalancedOverrides(replicas, ids);
  ASSERT_FALSE(overrides.empty());
  set.insert(set.end(), overrides.begin(), overrides.end());
  ASSERT_EQ(Configure("replica-b", wire::FleetFilterParameters(1, set)), ReturnCode_t::RETCODE_OK);
  int moved = 0;
  for (const std::string& id : ids) {
    EXPECT_EQ(Passes(id), AssignmentOrder(id, set)[0] == "replica-b") << id;
    moved += AssignmentOrder(id, set)[0] != FirstIn(id, replicas);
  }
  EXPECT_GT(moved, 0);
  // Standbys too: replication 2 passes the first two in AssignmentOrder.
  ASSERT_EQ(Configure(nullptr, wire::FleetFilterParameters(2, set)), ReturnCode_t::RETCODE_OK);
  for (const std::string& id : ids) {
    const std::vector<std::string> order = AssignmentOrder(id, set);
    EXPECT_EQ(Passes(id), order[0] == "replica-b" || order[1] == "replica-b") << id;
  }
}

TEST_F(FleetFilterClass, PassesTheFramesOfTheStreamsTheReplicaRanksBelowTheReplication) {
  const std::vector<std::string> set = {"replica-a", "replica-b", "replica-c"};
  ASSERT_EQ(Configure("replica-b", wire::FleetFilterParameters(1, set)), ReturnCode_t::RETCODE_OK);
  for (const std::string& id : StreamIds(200)) {
    EXPECT_EQ(Passes(id), FirstIn(id, set) == "replica-b") << id;
  }
  // An update without an expression keeps the replica's id.
  ASSERT_EQ(Configure(nullptr, wire::FleetFilterParameters(2, set)), ReturnCode_t::RETCODE_OK);
  for (const std::string& id : StreamIds(200)) {
    const std::vector<std::string> order = RendezvousOrder(id, set);
    EXPECT_EQ(Passes(id), order[0] == "replica-b" || order[1] == "replica-b") << id;
  }
  // Two sets before (the one before carries streams): passes under any.
  const std::vector<std::string> two = {"replica-b", "replica-c"};
  ASSERT_EQ(Configure(nullptr, wire::FleetFilterParameters(1, two, set, {"replica-b"})),
            ReturnCode_t::RETCODE_OK);
  for (const std::string& id : StreamIds(200)) {
    EXPECT_TRUE(Passes(id)) << id << ": replica-b alone is first in the last set";
  }
  ASSERT_EQ(
      Configure(nullptr, wire::FleetFilterParameters(1, two, set, {"replica-a", "replica-d"})),
      ReturnCode_t::RETCODE_OK);
  for (const std::string& id : StreamIds(200)) {
    EXPECT_EQ(Passes(id), FirstIn(id, two) == "replica-b" || FirstIn(id, set) == "replica-b") << id;
  }
  // During a grace: passes under either set.
  const std::vector<std::string> after = {"replica-b", "replica-c", "replica-d"};
  ASSERT_EQ(Configure(nullptr, wire::FleetFilterParameters(1, after, set)),
            ReturnCode_t::RETCODE_OK);
  for (const std::string& id : StreamIds(200)) {
    EXPECT_EQ(Passes(id), FirstIn(id, after) == "replica-b" || FirstIn(id, set) == "replica-b")
        << id;
  }
  // Before the first set: nothing.
  ASSERT_EQ(Configure(nullptr, wire::FleetFilterParameters(1, {})), ReturnCode_t::RETCODE_OK);
  for (const std::string& id : StreamIds(50)) EXPECT_FALSE(Passes(id)) << id;
  // A payload it cannot read passes, for the reader's validator to refuse.
  EXPECT_TRUE(filter_->evaluate(RawPayload({0, 1, 0, 0}), {}, {}));
}

TEST_F(FleetFilterClass, RefusesBadParametersAndKeepsTheFilterItHad) {
  ASSERT_EQ(Configure("replica-a", wire::FleetFilterParameters(1, {"replica-a"})),
            ReturnCode_t::RETCODE_OK);
  const dds::IContentFilter* before = filter_;
  for (const std::vector<std::string>& bad :
       {std::vector<std::string>{}, {"0", "replica-a"}, {"x"}, {"1x", "replica-a"}, {"-1"}}) {
    EXPECT_EQ(Configure(nullptr, bad), ReturnCode_t::RETCODE_BAD_PARAMETER) << bad.size();
    EXPECT_EQ(filter_, before);
  }
  EXPECT_TRUE(Passes("robot-1"));  // still the one-replica set
  dds::IContentFilter* fresh = nullptr;
  EXPECT_EQ(Configure("", {"1"}, fresh), ReturnCode_t::RETCODE_BAD_PARAMETER) << "no replica id";
  EXPECT_EQ(fresh, nullptr);
}

TEST_F(FleetFilterClass, AContentFilteredTopicDeliversOnlyTheReplicasStreams) {
  const wire::ServiceNames names = wire::ResolveNames(proto::ServeTopics());
  ASSERT_TRUE(wire::RegisterTypes(participant_, names).ok());
  dds::Topic* topic =
      participant_->create_topic(names.frames.topic, names.frames.type, dds::TOPIC_QOS_DEFAULT);
  ASSERT_NE(topic, nullptr);
  // As DdsService opens it: empty parameters (serve nothing), then the set.
  dds::ContentFilteredTopic* filtered = participant_->create_contentfilteredtopic(
      names.frames.topic + "/replica-b", topic, "replica-b", wire::FleetFilterParameters(1, {}),
      wire::kFleetFilterClass);
  ASSERT_NE(filtered, nullptr);
  const std::vector<std::string> set = {"replica-a", "replica-b", "replica-c"};
  ASSERT_EQ(filtered->set_expression_parameters(wire::FleetFilterParameters(1, set)),
            ReturnCode_t::RETCODE_OK);
  EXPECT_EQ(filtered->set_expression_parameters({"0"}), ReturnCode_t::RETCODE_BAD_PARAMETER);

  proto::DdsQos qos;
  qos.set_reliable(true);
  qos.set_depth(4);
  dds::Publisher* publisher = participant_->create_publisher(dds::PUBLISHER_QOS_DEFAULT);
  dds::Subscriber* subscriber = participant_->create_subscriber(dds::SUBSCRIBER_QOS_DEFAULT);
  ASSERT_NE(publisher, nullptr);
  ASSERT_NE(subscriber, nullptr);
  dds::DataWriter* writer = publisher->create_datawriter(topic, wire::WriterQos(qos, 1024));
  dds::DataReader* reader = subscriber->create_datareader(filtered, wire::ReaderQos(qos, 1024));
  ASSERT_NE(writer, nullptr);
  ASSERT_NE(reader, nullptr);
  const int64_t deadline = SteadyNs() + 5'000 * kMs;
  dds::PublicationMatchedStatus matched;
  while (writer->get_publication_matched_status(matched) == ReturnCode_t::RETCODE_OK &&
         matched.current_count < 1 && SteadyNs() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  ASSERT_EQ(matched.current_count, 1);

  std::set<std::string> want;
  for (const std::string& id : StreamIds(60)) {
    msg::PointFrame frame = WireFrame(id);
    ASSERT_TRUE(writer->write(&frame));
    if (FirstIn(id, set) == "replica-b") want.insert(id);
  }
  ASSERT_FALSE(want.empty());
  ASSERT_LT(want.size(), 60u) << "a filter that passes everything would pass this test";
  std::set<std::string> got;
  int samples = 0;
  const int64_t read_deadline = SteadyNs() + 5'000 * kMs;
  // Past the wanted count, a little longer: an extra frame would show.
  int64_t settle_until = 0;
  while (SteadyNs() < read_deadline && (settle_until == 0 || SteadyNs() < settle_until)) {
    msg::PointFrame frame;
    dds::SampleInfo info;
    if (reader->take_next_sample(&frame, &info) == ReturnCode_t::RETCODE_OK) {
      if (info.valid_data) {
        ++samples;
        got.insert(frame.stream_id());
      }
      continue;
    }
    if (settle_until == 0 && got.size() >= want.size()) settle_until = SteadyNs() + 200 * kMs;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  EXPECT_EQ(got, want);
  EXPECT_EQ(samples, static_cast<int>(want.size()));
}
#endif  // PN4D_FLEET_FILTER_IN_PARTICIPANT

// ---------------------------------------------------------------------------
// Pipeline: hand-over, adoption, held streams

class CollectingSink : public LabelSink {
 public:
  bool PublishLabel(const msg::FrameLabels& label) override {
    std::lock_guard lock(mu_);
    labels_.push_back(label);
    cv_.notify_all();
    return true;
  }
  void StreamEnded(const std::string& id) override {
    std::lock_guard lock(mu_);
    ended_.push_back(id);
  }
  // Waits until `id` has `n` labels.
  bool WaitFor(const std::string& id, size_t n, int timeout_ms = 20000) {
    std::unique_lock lock(mu_);
    return cv_.wait_for(lock, std::chrono::milliseconds(timeout_ms),
                        [&] { return CountLocked(id) >= n; });
  }
  std::vector<msg::FrameLabels> Of(const std::string& id) {
    std::lock_guard lock(mu_);
    std::vector<msg::FrameLabels> out;
    for (const auto& l : labels_) {
      if (l.stream_id() == id) out.push_back(l);
    }
    return out;
  }
  std::vector<msg::FrameLabels> all() {
    std::lock_guard lock(mu_);
    return labels_;
  }
  std::vector<std::string> ended() {
    std::lock_guard lock(mu_);
    return ended_;
  }

 private:
  size_t CountLocked(const std::string& id) const {
    return static_cast<size_t>(std::count_if(labels_.begin(), labels_.end(),
                                             [&](const auto& l) { return l.stream_id() == id; }));
  }

  std::mutex mu_;
  std::condition_variable cv_;
  std::vector<msg::FrameLabels> labels_;
  std::vector<std::string> ended_;
};

// The same points for the same (stream, seq), wherever the frame goes.
FramePtr MakeFrame(const std::string& id, uint64_t seq, uint64_t episode = 0) {
  auto f = std::make_unique<Frame>();
  f->stream_id = id;
  f->seq = seq;
  f->episode_id = episode;
  f->source_stamp_ns = static_cast<int64_t>(seq) * 1000 + 7;
  f->xyz = testing::RandomPoints(
      static_cast<uint32_t>(std::hash<std::string>()(id) * 131 + seq * 7 + episode), 300);
  f->received_steady_ns = SteadyNs();
  return f;
}

std::vector<float> Probs(const msg::FrameLabels& label) { return label.action_probs(); }

class FleetPipeline : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    model_ = testing::LoadModel(testing::WriteRandomModel("tiny", false, 11)).release();
  }
  static void TearDownTestSuite() { delete model_; }

  static PipelineOptions Options(const std::string& replica) {
    PipelineOptions o;
    o.workers = 2;
    o.ring_capacity = 32;
    o.max_sessions = 8;
    o.idle_timeout_ns = 60'000 * kMs;
    o.replica_id = replica;
    return o;
  }

  // The independent reference: one engine session, seeded as the service
  // seeds it, stepped over frames [0, n) without interruption.
  static std::vector<FrameOutput> Uninterrupted(const std::string& id, uint64_t n) {
    OnlineSession session = model_->NewSession(StreamSeed(id));
    std::vector<FrameOutput> outs;
    for (uint64_t seq = 0; seq < n; ++seq) {
      FramePtr f = MakeFrame(id, seq);
      FrameOutput out;
      EXPECT_TRUE(model_->Step(&session, f->xyz.data(), f->points(), {}, {1}, &out).ok());
      outs.push_back(std::move(out));
    }
    return outs;
  }

  static void ExpectBitIdentical(const FrameOutput& want, const msg::FrameLabels& got) {
    const std::vector<float> want_probs(want.action_probs.data(),
                                        want.action_probs.data() + want.action_probs.size());
    ASSERT_FALSE(want_probs.empty());
    ASSERT_EQ(Probs(got).size(), want_probs.size()) << "seq " << got.seq();
    for (size_t i = 0; i < want_probs.size(); ++i) {
      EXPECT_EQ(Probs(got)[i], want_probs[i]) << "seq " << got.seq() << " class " << i;
    }
    EXPECT_EQ(got.action_label(), want.action_label) << "seq " << got.seq();
    EXPECT_EQ(got.clip_label(), want.clip_label) << "seq " << got.seq();
    EXPECT_EQ(got.frame_index(), static_cast<uint64_t>(want.frame_index)) << "seq " << got.seq();
  }

  // The main loop's way: a stream a worker still holds is busy; try again.
  static Pipeline::HandOverOutcome HandOverWhenIdle(Pipeline* p, const std::string& id,
                                                    const std::string& detail,
                                                    msg::StreamState* state) {
    const int64_t deadline = SteadyNs() + 5'000 * kMs;
    Pipeline::HandOverOutcome outcome;
    while ((outcome = p->HandOver(id, detail, state)) == Pipeline::HandOverOutcome::kBusy &&
           SteadyNs() < deadline) {
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    return outcome;
  }

  // Replica A serves frames [0, n) of `id` and hands the stream over.
  // `b` adopts `state` (the stream handed over after `handed_after`
  // frames), then gets the overlap (seq 3 and 4, which the sender labelled)
  // and frames handed_after..frames-1; its labels of the stream.
  std::vector<msg::FrameLabels> AdoptThenServe(Pipeline* b, std::unique_ptr<msg::StreamState> state,
                                               const std::string& id, uint64_t handed_after,
                                               uint64_t frames) {
    b->Start();
    b->Adopt(std::move(state));
    b->Submit(MakeFrame(id, 3));
    b->Submit(MakeFrame(id, 4));
    for (uint64_t seq = handed_after; seq < frames; ++seq) b->Submit(MakeFrame(id, seq));
    EXPECT_TRUE(sink_b_.WaitFor(id, frames - handed_after));
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    return sink_b_.Of(id);
  }

  static msg::StreamState ServedByAThenHandedOver(const std::string& id, uint64_t n,
                                                  CollectingSink* sink) {
    RateLimitedLog log(1'000 * kMs);
    Pipeline a(*model_, Options("replica-a"), sink, &log);
    a.Start();
    for (uint64_t seq = 0; seq < n; ++seq) a.Submit(MakeFrame(id, seq));
    EXPECT_TRUE(sink->WaitFor(id, n));
    msg::StreamState state;
    EXPECT_EQ(HandOverWhenIdle(&a, id, "moved to replica 'replica-b' with its state", &state),
              Pipeline::HandOverOutcome::kHandedOver);
    return state;
  }

  static void ExpectAllServedBy(CollectingSink* sink, const std::string& replica) {
    for (const msg::FrameLabels& l : sink->all()) {
      EXPECT_EQ(l.served_by(), replica)
          << l.stream_id() << " seq " << l.seq() << " status " << static_cast<int>(l.status());
    }
  }

  static Model* model_;
  CollectingSink sink_a_, sink_b_;
  RateLimitedLog log_{1'000 * kMs};
};
Model* FleetPipeline::model_ = nullptr;

TEST_F(FleetPipeline, HandOverOfAnIdleStreamEndsItWithItsState) {
  const std::string id = "robot-1";
  RateLimitedLog log(1'000 * kMs);
  Pipeline a(*model_, Options("replica-a"), &sink_a_, &log);
  a.Start();
  for (uint64_t seq = 0; seq < 5; ++seq) a.Submit(MakeFrame(id, seq));
  a.Submit(MakeFrame("robot-2", 0));
  ASSERT_TRUE(sink_a_.WaitFor(id, 5));
  ASSERT_TRUE(sink_a_.WaitFor("robot-2", 1));

  msg::StreamState state;
  const std::string detail = "moved to replica 'replica-b' with its state";
  ASSERT_EQ(HandOverWhenIdle(&a, id, detail, &state), Pipeline::HandOverOutcome::kHandedOver);
  EXPECT_EQ(state.stream_id(), id);
  EXPECT_TRUE(state.has_last());
  EXPECT_EQ(state.last_seq(), 4u);
  EXPECT_EQ(state.last_episode(), 0u);
  EXPECT_EQ(state.last_source_stamp_ns(), 4 * 1000 + 7);
  EXPECT_FALSE(state.engine_state().empty());

  const std::vector<msg::FrameLabels> labels = sink_a_.Of(id);
  ASSERT_EQ(labels.size(), 6u);
  const std::vector<FrameOutput> want = Uninterrupted(id, 5);
  for (uint64_t seq = 0; seq < 5; ++seq) {
    EXPECT_EQ(labels[seq].seq(), seq);
    EXPECT_EQ(labels[seq].status(), msg::STATUS_OK);
    ExpectBitIdentical(want[seq], labels[seq]);
  }
  const msg::FrameLabels& end = labels.back();
  EXPECT_EQ(end.status(), msg::STATUS_END_OF_SESSION_MOVED);
  EXPECT_EQ(end.status_detail(), detail);
  EXPECT_EQ(end.seq(), 4u);  // the last frame it labelled
  const std::vector<std::string> ended = sink_a_.ended();
  EXPECT_NE(std::find(ended.begin(), ended.end(), id), ended.end());

  const std::vector<std::string> ids = a.StreamIds();
  EXPECT_EQ(ids, std::vector<std::string>{"robot-2"});
  EXPECT_EQ(a.HandOver(id, detail, &state), Pipeline::HandOverOutcome::kNotFound);
  EXPECT_EQ(a.HandOver("never-seen", detail, &state), Pipeline::HandOverOutcome::kNotFound);
  ExpectAllServedBy(&sink_a_, "replica-a");
}

TEST_F(FleetPipeline, TheAdopterContinuesBitIdenticalToOneUninterruptedSession) {
  const std::string id = "robot-1";
  constexpr uint64_t kHandedAfter = 5, kFrames = 10;
  std::unique_ptr<msg::StreamState> state =
      std::make_unique<msg::StreamState>(ServedByAThenHandedOver(id, kHandedAfter, &sink_a_));
  state->from_replica("replica-a");
  state->to_replica("replica-b");

  Pipeline b(*model_, Options("replica-b"), &sink_b_, &log_);
  const std::vector<msg::FrameLabels> labels =
      AdoptThenServe(&b, std::move(state), id, kHandedAfter, kFrames);
  ASSERT_EQ(labels.size(), kFrames - kHandedAfter) << "seq 3 and 4 must get no label";
  const std::vector<FrameOutput> want = Uninterrupted(id, kFrames);
  for (size_t i = 0; i < labels.size(); ++i) {
    const uint64_t seq = kHandedAfter + i;
    EXPECT_EQ(labels[i].seq(), seq);
    EXPECT_EQ(labels[i].status(), msg::STATUS_OK);
    EXPECT_EQ(labels[i].seq_gap(), 0u);
    EXPECT_EQ(labels[i].dropped_duplicate(), 0u);
    ExpectBitIdentical(want[seq], labels[i]);
  }
  EXPECT_EQ(b.streams_adopted(), 1u);
  ExpectAllServedBy(&sink_a_, "replica-a");
  ExpectAllServedBy(&sink_b_, "replica-b");
}

// A state made by another model (here: the same file in another
// precision, whose fingerprint differs) is refused, but its sequence
// bookkeeping is kept: the frames the sender labelled get no second label,
// the next one is a failover that says why, and from there the labels are
// a fresh session's, stepped from that frame.
TEST_F(FleetPipeline, AStateOfAnotherModelIsRefusedAndTheStreamStartsFreshAfterItsLastSeq) {
  const std::string id = "robot-1";
  constexpr uint64_t kHandedAfter = 5, kFrames = 10;
  std::unique_ptr<msg::StreamState> state =
      std::make_unique<msg::StreamState>(ServedByAThenHandedOver(id, kHandedAfter, &sink_a_));
  EXPECT_EQ(state->model_fingerprint(), model_->fingerprint());
  state->from_replica("replica-a");
  state->model_fingerprint(model_->fingerprint() ^ 0xbf16bf16bf16bf16ull);

  Pipeline b(*model_, Options("replica-b"), &sink_b_, &log_);
  const std::vector<msg::FrameLabels> labels =
      AdoptThenServe(&b, std::move(state), id, kHandedAfter, kFrames);
  ASSERT_EQ(labels.size(), kFrames - kHandedAfter) << "seq 3 and 4 must get no label";
  OnlineSession fresh = model_->NewSession(StreamSeed(id));
  for (size_t i = 0; i < labels.size(); ++i) {
    const uint64_t seq = kHandedAfter + i;
    EXPECT_EQ(labels[i].seq(), seq);
    EXPECT_EQ(labels[i].seq_gap(), 0u);
    FramePtr f = MakeFrame(id, seq);
    FrameOutput want;
    ASSERT_TRUE(model_->Step(&fresh, f->xyz.data(), f->points(), {}, {1}, &want).ok());
    ExpectBitIdentical(want, labels[i]);
  }
  EXPECT_EQ(labels[0].status(), msg::STATUS_SESSION_RESET_FAILOVER);
  EXPECT_NE(labels[0].status_detail().find("state from replica 'replica-a' refused: it was made "
                                           "by another model"),
            std::string::npos)
      << labels[0].status_detail();
  for (size_t i = 1; i < labels.size(); ++i) EXPECT_EQ(labels[i].status(), msg::STATUS_OK);
  EXPECT_EQ(b.streams_adopted(), 0u);
}

// Rate-aware stepping across a hand-over: a 30 Hz stream and a model
// trained at 15 Hz step every other frame. Handed over after an odd number
// of frames, the adopter steps exactly the frames one uninterrupted
// pipeline steps, and labels the others from the sender's last step: every
// label (stepped, frame_index, probabilities, classes) equal to it. A
// state without the gate's phase would step the adopter's first frame.
TEST_F(FleetPipeline, RateAwareStepsKeepTheirPhaseAcrossAHandOver) {
  const std::unique_ptr<Model> model = testing::RandomModelAtRate("tiny", 13, 15);
  ASSERT_NE(model, nullptr);
  const std::string id = "fast-robot";
  constexpr uint64_t kHandedAfter = 5, kFrames = 12;
  auto frame = [&](uint64_t seq) {
    FramePtr f = MakeFrame(id, seq);
    f->source_stamp_ns = 1'000'000'000 + static_cast<int64_t>(seq * 1e9 / 30);
    return f;
  };
  CollectingSink whole;
  {
    Pipeline p(*model, Options("replica-a"), &whole, &log_);
    p.Start();
    for (uint64_t seq = 0; seq < kFrames; ++seq) p.Submit(frame(seq));
    ASSERT_TRUE(whole.WaitFor(id, kFrames));
  }
  auto state = std::make_unique<msg::StreamState>();
  {
    Pipeline a(*model, Options("replica-a"), &sink_a_, &log_);
    a.Start();
    for (uint64_t seq = 0; seq < kHandedAfter; ++seq) a.Submit(frame(seq));
    ASSERT_TRUE(sink_a_.WaitFor(id, kHandedAfter));
    ASSERT_EQ(HandOverWhenIdle(&a, id, "moved", state.get()),
              Pipeline::HandOverOutcome::kHandedOver);
  }
  EXPECT_TRUE(state->has_last_output());
  state->from_replica("replica-a");
  Pipeline b(*model, Options("replica-b"), &sink_b_, &log_);
  b.Start();
  b.Adopt(std::move(state));
  for (uint64_t seq = kHandedAfter; seq < kFrames; ++seq) b.Submit(frame(seq));
  ASSERT_TRUE(sink_b_.WaitFor(id, kFrames - kHandedAfter));
  const std::vector<msg::FrameLabels> want = whole.Of(id), got = sink_b_.Of(id);
  ASSERT_EQ(got.size(), kFrames - kHandedAfter);
  for (size_t i = 0; i < got.size(); ++i) {
    const msg::FrameLabels& w = want[kHandedAfter + i];
    EXPECT_EQ(got[i].seq(), w.seq());
    EXPECT_EQ(got[i].stepped(), w.stepped()) << "seq " << w.seq();
    EXPECT_EQ(got[i].frame_index(), w.frame_index()) << "seq " << w.seq();
    EXPECT_EQ(Probs(got[i]), Probs(w)) << "seq " << w.seq();
    EXPECT_EQ(got[i].action_label(), w.action_label()) << "seq " << w.seq();
    EXPECT_EQ(got[i].clip_label(), w.clip_label()) << "seq " << w.seq();
  }
  EXPECT_FALSE(got.front().stepped()) << "frame 5 of a 30 Hz stream is not a 15 Hz step";
}

TEST_F(FleetPipeline, AHeldStreamWaitsForItsStateThenContinuesFromIt) {
  const std::string id = "robot-1";
  std::unique_ptr<msg::StreamState> state =
      std::make_unique<msg::StreamState>(ServedByAThenHandedOver(id, 5, &sink_a_));
  Pipeline b(*model_, Options("replica-b"), &sink_b_, &log_);
  const int64_t hold_until = SteadyNs() + 3'600'000 * kMs;
  b.SetNewStreamPolicy([&](const std::string& stream) {
    Pipeline::NewStream policy;
    if (stream == id) {
      policy.hold_until_ns = hold_until;
      policy.failover = "replica 'replica-a' handed no state over";
    }
    return policy;
  });
  b.Start();
  for (uint64_t seq = 3; seq < 10; ++seq) b.Submit(MakeFrame(id, seq));
  b.Submit(MakeFrame("robot-2", 0));  // not held
  ASSERT_TRUE(sink_b_.WaitFor("robot-2", 1));
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  EXPECT_TRUE(sink_b_.Of(id).empty()) << "held frames were processed";
  msg::StreamState ignored;
  EXPECT_EQ(b.HandOver(id, "", &ignored), Pipeline::HandOverOutcome::kBusy)
      << "a held stream cannot move on";
  b.ReleaseExpiredHolds(hold_until - 1);
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  EXPECT_TRUE(sink_b_.Of(id).empty()) << "released before its hold expired";

  b.Adopt(std::move(state));
  ASSERT_TRUE(sink_b_.WaitFor(id, 5));
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  const std::vector<msg::FrameLabels> labels = sink_b_.Of(id);
  ASSERT_EQ(labels.size(), 5u) << "the held seq 3 and 4 must get no label";
  const std::vector<FrameOutput> want = Uninterrupted(id, 10);
  for (size_t i = 0; i < labels.size(); ++i) {
    EXPECT_EQ(labels[i].seq(), 5 + i);
    EXPECT_EQ(labels[i].status(), msg::STATUS_OK) << "the state came: no failover";
    ExpectBitIdentical(want[5 + i], labels[i]);
  }
  ExpectAllServedBy(&sink_b_, "replica-b");
}

TEST_F(FleetPipeline, AHoldThatExpiresStartsTheStreamFreshSayingFailover) {
  const std::string id = "robot-1";
  const std::string failover =
      "replica 'replica-a' handed no state over within 700 ms; this replica started the stream "
      "without its history";
  Pipeline b(*model_, Options("replica-b"), &sink_b_, &log_);
  const int64_t hold_until = SteadyNs() + 3'600'000 * kMs;
  b.SetNewStreamPolicy([&](const std::string&) {
    Pipeline::NewStream policy;
    policy.hold_until_ns = hold_until;
    policy.failover = failover;
    return policy;
  });
  b.Start();
  for (uint64_t seq = 0; seq < 4; ++seq) b.Submit(MakeFrame(id, seq));
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  EXPECT_TRUE(sink_b_.Of(id).empty());
  b.ReleaseExpiredHolds(hold_until - 1);
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  EXPECT_TRUE(sink_b_.Of(id).empty());

  b.ReleaseExpiredHolds(hold_until + 1);
  ASSERT_TRUE(sink_b_.WaitFor(id, 4));
  const std::vector<msg::FrameLabels> labels = sink_b_.Of(id);
  ASSERT_EQ(labels.size(), 4u);
  const std::vector<FrameOutput> want = Uninterrupted(id, 4);
  EXPECT_EQ(labels[0].status(), msg::STATUS_SESSION_RESET_FAILOVER);
  EXPECT_EQ(labels[0].status_detail(), failover);
  for (size_t i = 0; i < labels.size(); ++i) {
    EXPECT_EQ(labels[i].seq(), i);
    if (i > 0) {
      EXPECT_EQ(labels[i].status(), msg::STATUS_OK);
      EXPECT_EQ(labels[i].status_detail(), "");
    }
    ExpectBitIdentical(want[i], labels[i]);  // a fresh session, no history
  }
  EXPECT_EQ(b.streams_adopted(), 0u);
  ExpectAllServedBy(&sink_b_, "replica-b");
}

TEST_F(FleetPipeline, AStateThatComesAfterTheStreamStartedFreshIsRefused) {
  const std::string id = "robot-1";
  std::unique_ptr<msg::StreamState> state =
      std::make_unique<msg::StreamState>(ServedByAThenHandedOver(id, 5, &sink_a_));
  Pipeline b(*model_, Options("replica-b"), &sink_b_, &log_);
  b.SetNewStreamPolicy([&](const std::string&) {
    Pipeline::NewStream policy;
    policy.hold_until_ns = 1;  // already expired
    policy.failover = "no state";
    return policy;
  });
  b.Start();
  for (uint64_t seq = 0; seq < 3; ++seq) b.Submit(MakeFrame(id, seq));
  b.ReleaseExpiredHolds(SteadyNs());
  ASSERT_TRUE(sink_b_.WaitFor(id, 3));
  b.Adopt(std::move(state));  // "too late"
  for (uint64_t seq = 3; seq < 6; ++seq) b.Submit(MakeFrame(id, seq));
  ASSERT_TRUE(sink_b_.WaitFor(id, 6)) << "seq 3 and 4 are this replica's own now";
  const std::vector<msg::FrameLabels> labels = sink_b_.Of(id);
  ASSERT_EQ(labels.size(), 6u);
  for (size_t i = 0; i < labels.size(); ++i) EXPECT_EQ(labels[i].seq(), i);
  EXPECT_EQ(b.streams_adopted(), 0u);
  ExpectAllServedBy(&sink_b_, "replica-b");
}

// BUG (service/pipeline.cc, RunTurn): after an adoption, every later frame of
// the adopted episode with seq <= the handed-over last_seq is dropped
// silently (no label, no counter), not only the overlap frames the old owner
// labelled. A robot that restarts its seq in the same episode (a client that
// never sets episode_id keeps it at 0) therefore gets no label until its seq
// passes the old last_seq, where an uninterrupted session labels the step
// back STATUS_SESSION_RESET_SEQ (docs/topics.md, PointFrame.seq). This test
// fails until the drop stops at the first frame past last_seq.
TEST_F(FleetPipeline, AfterAnAdoptionASeqStepBackResetsAsInAnUninterruptedSession) {
  const std::string id = "robot-1";
  {
    // The reference: one pipeline, no move, the same frames.
    CollectingSink sink;
    Pipeline single(*model_, Options("replica-a"), &sink, &log_);
    single.Start();
    for (uint64_t seq : {0, 1, 2, 3, 4, 5, 6, 7, 2}) single.Submit(MakeFrame(id, seq));
    ASSERT_TRUE(sink.WaitFor(id, 9));
    EXPECT_EQ(sink.Of(id).back().status(), msg::STATUS_SESSION_RESET_SEQ);
  }
  std::unique_ptr<msg::StreamState> state =
      std::make_unique<msg::StreamState>(ServedByAThenHandedOver(id, 5, &sink_a_));
  Pipeline b(*model_, Options("replica-b"), &sink_b_, &log_);
  b.Start();
  b.Adopt(std::move(state));
  for (uint64_t seq = 5; seq < 8; ++seq) b.Submit(MakeFrame(id, seq));
  ASSERT_TRUE(sink_b_.WaitFor(id, 3));
  b.Submit(MakeFrame(id, 2));  // the robot restarted its count
  ASSERT_TRUE(sink_b_.WaitFor(id, 4, 2000)) << "the step back to seq 2 got no label";
  const msg::FrameLabels step_back = sink_b_.Of(id).back();
  EXPECT_EQ(step_back.seq(), 2u);
  EXPECT_EQ(step_back.status(), msg::STATUS_SESSION_RESET_SEQ);
  EXPECT_EQ(step_back.frame_index(), 0u);
}

// A robot that starts its episode again right after a hand-over (seq 0,
// the same episode id: `pn4d replay` run twice) sends frames that look like
// the hand-over's overlap by seq alone; their source stamps are later than
// the sender's last, so they are new frames, labelled, the first as a reset.
// Frames of the overlap (stamped up to the sender's last) are still dropped.
// Before, every one of them was dropped unlabelled (the compose fleet's
// rejoin: 0 of 128 frames of the adopted streams labelled).
TEST_F(FleetPipeline, AfterAnAdoptionARestartedEpisodeIsLabelledTheOverlapIsNot) {
  const std::string id = "robot-1";
  std::unique_ptr<msg::StreamState> state =
      std::make_unique<msg::StreamState>(ServedByAThenHandedOver(id, 5, &sink_a_));
  ASSERT_EQ(state->last_seq(), 4u);
  Pipeline b(*model_, Options("replica-b"), &sink_b_, &log_);
  b.Start();
  b.Adopt(std::move(state));
  b.Submit(MakeFrame(id, 3));  // the overlap: replica-a labelled it
  for (uint64_t seq = 0; seq < 3; ++seq) {
    FramePtr f = MakeFrame(id, seq);
    f->source_stamp_ns += 1'000'000;  // the episode again, later
    b.Submit(std::move(f));
  }
  ASSERT_TRUE(sink_b_.WaitFor(id, 3, 2000)) << "the restarted episode got no labels";
  const std::vector<msg::FrameLabels> labels = sink_b_.Of(id);
  ASSERT_EQ(labels.size(), 3u);
  for (size_t i = 0; i < labels.size(); ++i) EXPECT_EQ(labels[i].seq(), i);
  EXPECT_EQ(labels[0].status(), msg::STATUS_SESSION_RESET_SEQ);
  EXPECT_EQ(labels[0].frame_index(), 0u);
}

TEST_F(FleetPipeline, RefusalLabelsNameTheReplicaToo) {
  PipelineOptions o = Options("replica-b");
  o.max_sessions = 1;
  Pipeline b(*model_, o, &sink_b_, &log_);
  b.Start();
  b.RefuseInvalid("robot-9", 1, 0, 0, Status::InvalidArgument("no finite point"));
  b.Submit(MakeFrame("robot-1", 0));
  b.Submit(MakeFrame("robot-2", 0));  // past max_sessions
  ASSERT_TRUE(sink_b_.WaitFor("robot-9", 1));
  ASSERT_TRUE(sink_b_.WaitFor("robot-1", 1));
  ASSERT_TRUE(sink_b_.WaitFor("robot-2", 1));
  EXPECT_EQ(sink_b_.Of("robot-9")[0].status(), msg::STATUS_INVALID_INPUT);
  EXPECT_EQ(sink_b_.Of("robot-2")[0].status(), msg::STATUS_REJECTED_SESSION_LIMIT);
  b.Drain(5'000 * kMs);
  ExpectAllServedBy(&sink_b_, "replica-b");
}

// The hand-over-done notice (docs/design/fleet.md, "Hand-over done"): the
// replica that held a stream for an old owner's state starts it as new once
// that owner says it handed over all it had; a stream held for another
// replica stays held.
TEST_F(FleetPipeline, EndHoldsFromStartsTheStreamsHeldForThatReplicaNewOrAsAFailover) {
  Pipeline b(*model_, Options("replica-b"), &sink_b_, &log_);
  const int64_t hold_until = SteadyNs() + 3'600'000 * kMs;
  b.SetNewStreamPolicy([&](const std::string& stream) {
    Pipeline::NewStream policy;
    policy.hold_until_ns = hold_until;
    policy.hold_from = stream == "robot-1" ? "replica-a" : "replica-c";
    policy.failover = "replica '" + policy.hold_from + "' handed no state over";
    return policy;
  });
  b.Start();
  for (uint64_t seq = 0; seq < 4; ++seq) b.Submit(MakeFrame("robot-1", seq));
  b.Submit(MakeFrame("robot-2", 0));
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  EXPECT_TRUE(sink_b_.all().empty()) << "held frames were processed";

  EXPECT_EQ(b.EndHoldsFrom("replica-x"), 0u);
  EXPECT_EQ(b.EndHoldsFrom("replica-a"), 1u);
  ASSERT_TRUE(sink_b_.WaitFor("robot-1", 4));
  const std::vector<msg::FrameLabels> labels = sink_b_.Of("robot-1");
  const std::vector<FrameOutput> want = Uninterrupted("robot-1", 4);
  ASSERT_EQ(labels.size(), 4u);
  for (size_t i = 0; i < labels.size(); ++i) {
    EXPECT_EQ(labels[i].seq(), i);
    EXPECT_EQ(labels[i].status(), msg::STATUS_OK) << "a stream new to the fleet: no failover";
    EXPECT_EQ(labels[i].status_detail(), "");
    ExpectBitIdentical(want[i], labels[i]);
  }
  EXPECT_EQ(b.EndHoldsFrom("replica-a"), 0u) << "released twice";
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  EXPECT_TRUE(sink_b_.Of("robot-2").empty()) << "held for another replica, released";
  // The replica it waits for leaves the fleet without handing it over.
  EXPECT_EQ(b.EndHoldsFrom("replica-c", "replica 'replica-c' left"), 1u);
  ASSERT_TRUE(sink_b_.WaitFor("robot-2", 1));
  EXPECT_EQ(sink_b_.Of("robot-2")[0].status(), msg::STATUS_SESSION_RESET_FAILOVER);
  EXPECT_EQ(sink_b_.Of("robot-2")[0].status_detail(), "replica 'replica-c' left");
}

// A state adopted first, then the notice: the adoption stands.
TEST_F(FleetPipeline, ANoticeAfterTheStateChangesNothing) {
  const std::string id = "robot-1";
  auto state = std::make_unique<msg::StreamState>(ServedByAThenHandedOver(id, 5, &sink_a_));
  Pipeline b(*model_, Options("replica-b"), &sink_b_, &log_);
  b.SetNewStreamPolicy([&](const std::string&) {
    Pipeline::NewStream policy;
    policy.hold_until_ns = SteadyNs() + 3'600'000 * kMs;
    policy.hold_from = "replica-a";
    policy.failover = "replica 'replica-a' handed no state over";
    return policy;
  });
  b.Start();
  for (uint64_t seq = 3; seq < 8; ++seq) b.Submit(MakeFrame(id, seq));
  b.Adopt(std::move(state));
  EXPECT_EQ(b.EndHoldsFrom("replica-a"), 0u);
  ASSERT_TRUE(sink_b_.WaitFor(id, 3));
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  const std::vector<msg::FrameLabels> labels = sink_b_.Of(id);
  ASSERT_EQ(labels.size(), 3u);
  const std::vector<FrameOutput> want = Uninterrupted(id, 8);
  for (size_t i = 0; i < labels.size(); ++i) {
    EXPECT_EQ(labels[i].seq(), 5 + i);
    EXPECT_EQ(labels[i].status(), msg::STATUS_OK);
    ExpectBitIdentical(want[5 + i], labels[i]);
  }
}

// ---------------------------------------------------------------------------
// FleetController: which new stream waits for a state

class FleetNewStreams : public ::testing::Test {
 protected:
  static proto::FleetConfig Config() {
    proto::FleetConfig c;
    c.set_handover_grace_ms(200);
    c.set_handover_timeout_ms(500);
    c.set_lease_ms(1000);
    c.set_replication(1);
    return c;
  }
  // r2 joined {r0, r1} `ago_ms` before now; a stream that moved from r1 to r2.
  std::string JoinedAgo(int64_t ago_ms) {
    const int64_t joined = SteadyNs() - ago_ms * kMs;
    ownership_.SetMembers({"r0", "r1"}, joined - 60'000 * kMs);
    ownership_.SetMembers({"r0", "r1", "r2"}, joined);
    for (const std::string& id : StreamIds(64)) {
      if (FirstIn(id, {"r0", "r1"}) == "r1" && FirstIn(id, {"r0", "r1", "r2"}) == "r2") return id;
    }
    ADD_FAILURE() << "no stream moves from r1 to r2";
    return "";
  }
  StreamOwnership ownership_{"r2", 1, 200 * kMs};
  FleetController controller_{Config(), nullptr, &ownership_, nullptr, {}, 0};
};

TEST_F(FleetNewStreams, AStreamWhoseFirstFrameComesLateIsStillHeldForTheOldOwnersState) {
  // 400 ms after the change: past the grace and a tick's margin, which used
  // to make it "new" (and then labelled twice, by r1 through its grace and
  // by r2 from a fresh state), before the longest hand-over
  // (FleetController::HoldNs: 200 + 2 x 500 + 2 x 1000 ms).
  const std::string id = JoinedAgo(400);
  const Pipeline::NewStream policy = controller_.NewStreamPolicy(id);
  EXPECT_GT(policy.hold_until_ns, SteadyNs());
  EXPECT_EQ(policy.hold_from, "r1");
  EXPECT_NE(policy.failover.find("replica 'r1' handed no state over within 3200 ms"),
            std::string::npos)
      << policy.failover;
}

TEST_F(FleetNewStreams, AfterTheOldOwnersNoticeForThisSetAStreamIsNew) {
  const std::string id = JoinedAgo(50);
  // A notice for another set says nothing about this one.
  controller_.OnNotice(FleetController::HandOverDoneNotice("r1", "r2", {"r0", "r1"}));
  EXPECT_NE(controller_.NewStreamPolicy(id).hold_until_ns, 0) << "a notice for another set";
  // Another replica's notice neither.
  controller_.OnNotice(FleetController::HandOverDoneNotice("r0", "r2", {"r2", "r1", "r0"}));
  EXPECT_NE(controller_.NewStreamPolicy(id).hold_until_ns, 0) << "r0's notice";
  controller_.OnNotice(FleetController::HandOverDoneNotice("r1", "r2", {"r2", "r1", "r0"}));
  const Pipeline::NewStream policy = controller_.NewStreamPolicy(id);
  EXPECT_EQ(policy.hold_until_ns, 0);
  EXPECT_EQ(policy.failover, "");
}

TEST_F(FleetNewStreams, PastTheLongestHandOverAStreamIsNew) {
  const std::string id = JoinedAgo(3300);
  const Pipeline::NewStream policy = controller_.NewStreamPolicy(id);
  EXPECT_EQ(policy.hold_until_ns, 0);
  EXPECT_EQ(policy.failover, "");
}

TEST(FleetNotices, AFramesHeardNoticeNamesItsStreamsAndSet) {
  const msg::StreamState notice =
      FleetController::FramesHeardNotice("r2", "r1", {"r2", "r0", "r1"}, {"robot-1", "robot-7"});
  EXPECT_TRUE(FleetController::IsNotice(notice));
  EXPECT_EQ(notice.to_replica(), wire::NoticeAddressee("r1"));
  EXPECT_NE(notice.stream_id(), FleetController::HandOverDoneNotice("r2", "r1", {"r0"}).stream_id())
      << "the two kinds to one peer share an instance";
  FrameLimits limits;
  limits.max_stream_id_length = 256;
  EXPECT_FALSE(ValidateStreamId(notice.stream_id(), limits).ok());
}

TEST(FleetNotices, TheHandOverDoneNoticeIsNoStreamAndNamesItsAddresseeAndSet) {
  const msg::StreamState notice =
      FleetController::HandOverDoneNotice("r1", "r2", {"r0", "r1", "r2"});
  EXPECT_TRUE(FleetController::IsNotice(notice));
  EXPECT_EQ(notice.from_replica(), "r1");
  // The addressee filter reads this; replicas before the notices skip it.
  EXPECT_EQ(notice.to_replica(), wire::NoticeAddressee("r2"));
  FrameLimits limits;
  limits.max_stream_id_length = 256;
  EXPECT_FALSE(ValidateStreamId(notice.stream_id(), limits).ok())
      << "a frame could have the notice's stream id";
  EXPECT_NE(FleetController::HandOverDoneNotice("r1", "r0", {"r0", "r1"}).stream_id(),
            notice.stream_id())
      << "notices to two peers share an instance";
  msg::StreamState state;
  state.stream_id("robot-1");
  EXPECT_FALSE(FleetController::IsNotice(state));
}

}  // namespace
}  // namespace pn4d::service
