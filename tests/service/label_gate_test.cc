// LabelGate (replication 2): what a standby publishes, and when. The
// ownership is real (rendezvous over a set), the writes are recorded.
#include "service/label_gate.h"

#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "common/rendezvous.h"

namespace pn4d::service {
namespace {

constexpr int64_t kMs = 1'000'000;
constexpr int64_t kPromoteAfter = 700 * kMs;

// A stream whose rendezvous order over {a, b} is `first`, then the other.
std::string StreamWithFirst(const std::string& first) {
  for (int i = 0;; ++i) {
    const std::string id = "robot-" + std::to_string(i);
    if (RendezvousOrder(id, {"a", "b"})[0] == first) return id;
  }
}

msg::FrameLabels Label(const std::string& stream, uint64_t seq, const std::string& by,
                       msg::LabelStatus status = msg::STATUS_OK) {
  msg::FrameLabels l;
  l.stream_id(stream);
  l.seq(seq);
  l.status(status);
  l.served_by(by);
  l.action_probs({static_cast<float>(seq)});
  return l;
}

class LabelGateTest : public ::testing::Test {
 protected:
  LabelGateTest()
      : ownership_("b", 2, 100 * kMs),
        gate_(&ownership_, 4, kPromoteAfter, [this](const msg::FrameLabels& l) {
          written_.push_back(l.seq());
          statuses_.push_back(l.status());
          return true;
        }) {
    ownership_.SetMembers({"a", "b"}, 0);
  }

  StreamOwnership ownership_;
  LabelGate gate_;
  std::vector<uint64_t> written_;
  std::vector<msg::LabelStatus> statuses_;
};

TEST_F(LabelGateTest, ThePrimaryPublishesEveryLabelTheStandbyNone) {
  const std::string mine = StreamWithFirst("b"), theirs = StreamWithFirst("a");
  for (uint64_t s = 0; s < 3; ++s) {
    ASSERT_TRUE(gate_.Route(Label(mine, s, "b"), 0));
    ASSERT_TRUE(gate_.Route(Label(theirs, 100 + s, "b"), 0));
  }
  EXPECT_EQ(written_, (std::vector<uint64_t>{0, 1, 2}));
  EXPECT_TRUE(gate_.IsLive(mine));
  EXPECT_FALSE(gate_.IsLive(theirs));
}

TEST_F(LabelGateTest, AStandbyWhosePrimaryDiedPublishesWhatNoSubscriberSawThenGoesLive) {
  const std::string s = StreamWithFirst("a");
  for (uint64_t q = 0; q < 6; ++q) {
    gate_.Route(Label(s, q, "b"), q * 50 * kMs);
    // The primary's labels reach the standby up to seq 3; 4 and 5 died with it.
    if (q <= 3) gate_.Observe(Label(s, q, "a"), q * 50 * kMs);
  }
  gate_.Tick(300 * kMs);
  EXPECT_TRUE(written_.empty()) << "the primary is still in the set";
  ownership_.SetMembers({"b"}, 1000 * kMs);  // its lease ran out
  gate_.Tick(1000 * kMs);
  EXPECT_EQ(written_, (std::vector<uint64_t>{4, 5}));
  gate_.Route(Label(s, 6, "b"), 1050 * kMs);
  EXPECT_EQ(written_, (std::vector<uint64_t>{4, 5, 6}));
  EXPECT_EQ(gate_.promotions(), 1u);
  EXPECT_EQ(gate_.labels_recovered(), 2u);
}

TEST_F(LabelGateTest, ALeavingPrimaryIsWaitedForUntilItEndsTheStreamAsMoved) {
  const std::string s = StreamWithFirst("a");
  for (uint64_t q = 0; q < 3; ++q) {
    gate_.Route(Label(s, q, "b"), 0);
    gate_.Observe(Label(s, q, "a"), 0);
  }
  // a stops cleanly: it leaves the set but keeps labelling through its grace.
  ownership_.SetMembers({"b"}, 10 * kMs, {"a"});
  gate_.Route(Label(s, 3, "b"), 20 * kMs);
  gate_.Observe(Label(s, 3, "a"), 20 * kMs);
  gate_.Route(Label(s, 4, "b"), 30 * kMs);
  gate_.Tick(40 * kMs);
  EXPECT_TRUE(written_.empty()) << "a still labels the stream";
  gate_.Observe(Label(s, 3, "a", msg::STATUS_END_OF_SESSION_MOVED), 50 * kMs);
  gate_.Tick(60 * kMs);
  EXPECT_EQ(written_, (std::vector<uint64_t>{4}));  // a labelled 0..3
}

// The standby's worker may be behind the primary (seen under ASan: the old
// primary labelled seq 68, ended the stream as moved, and the standby,
// promoted on that, published its own 68 after): a label of a frame some
// replica already published is not published again.
TEST_F(LabelGateTest, AStandbyBehindThePrimaryPublishesNoFrameTwiceAfterItsPromotion) {
  const std::string s = StreamWithFirst("a");
  for (uint64_t q = 0; q < 3; ++q) {
    gate_.Route(Label(s, q, "b"), 0);
    gate_.Observe(Label(s, q, "a"), 0);
  }
  ownership_.SetMembers({"b"}, 10 * kMs, {"a"});
  for (uint64_t q = 3; q < 6; ++q) gate_.Observe(Label(s, q, "a"), 20 * kMs);
  gate_.Observe(Label(s, 5, "a", msg::STATUS_END_OF_SESSION_MOVED), 30 * kMs);
  gate_.Tick(40 * kMs);  // promoted: b has labelled up to 2 only
  EXPECT_TRUE(gate_.IsLive(s));
  for (uint64_t q = 3; q < 8; ++q) gate_.Route(Label(s, q, "b"), 50 * kMs);
  EXPECT_EQ(written_, (std::vector<uint64_t>{6, 7})) << "a published 0..5";
}

TEST_F(LabelGateTest, WithoutAnySignAStandbyRankedFirstPromotesAfterTheTimeout) {
  const std::string s = StreamWithFirst("a");
  gate_.Route(Label(s, 0, "b"), 0);
  // The set says b is first (a is in the set of leaving replicas, so "gone"
  // is not known), and a has said nothing for the timeout.
  ownership_.SetMembers({"b"}, 0, {"a"});
  gate_.Tick(kPromoteAfter - kMs);
  EXPECT_TRUE(written_.empty());
  gate_.Tick(kPromoteAfter + kMs);
  EXPECT_EQ(written_, (std::vector<uint64_t>{0}));
}

TEST_F(LabelGateTest, AStandbysEndOfSessionIsSilentThePrimarysIsPublished) {
  const std::string mine = StreamWithFirst("b"), theirs = StreamWithFirst("a");
  gate_.Route(Label(mine, 0, "b"), 0);
  gate_.Route(Label(theirs, 0, "b"), 0);
  gate_.Route(Label(theirs, 0, "b", msg::STATUS_END_OF_SESSION_SHUTDOWN), 0);
  gate_.Route(Label(mine, 0, "b", msg::STATUS_END_OF_SESSION_SHUTDOWN), 0);
  EXPECT_EQ(statuses_,
            (std::vector<msg::LabelStatus>{msg::STATUS_OK, msg::STATUS_END_OF_SESSION_SHUTDOWN}));
  EXPECT_FALSE(gate_.IsLive(mine));  // forgotten
}

TEST_F(LabelGateTest, AStandbyKeepsOnlyItsRetainBoundAndSaysWhatNoReplicaPublished) {
  const std::string s = StreamWithFirst("a");
  gate_.Route(Label(s, 0, "b"), 0);
  gate_.Observe(Label(s, 0, "a"), 0);
  for (uint64_t q = 1; q < 10; ++q) gate_.Route(Label(s, q, "b"), 0);
  ownership_.SetMembers({"b"}, kMs);
  gate_.Tick(kMs);
  // Retains 4 (6..9); seq 1..5 were labelled by nobody (logged).
  EXPECT_EQ(written_, (std::vector<uint64_t>{6, 7, 8, 9}));
}

TEST_F(LabelGateTest, ASeqThatStepsBackIsFoundFromTheEnd) {
  const std::string s = StreamWithFirst("a");
  // A new episode restarted seq at 0 after 41: the primary published up to
  // the new seq 1.
  for (uint64_t q : {40, 41, 0, 1, 2}) gate_.Route(Label(s, q, "b"), 0);
  for (uint64_t q : {40, 41, 0, 1}) gate_.Observe(Label(s, q, "a"), 0);
  ownership_.SetMembers({"b"}, kMs);
  gate_.Tick(kMs);
  EXPECT_EQ(written_, (std::vector<uint64_t>{2}));
}

TEST_F(LabelGateTest, ADemotedPrimaryFallsSilentAndTakesOverAgainIfItsSuccessorDies) {
  std::string s;
  for (int i = 0; s.empty(); ++i) {
    const std::string id = "robot-" + std::to_string(i);
    if (RendezvousOrder(id, {"a", "b", "c"}) == std::vector<std::string>{"c", "b", "a"}) s = id;
  }
  gate_.Route(Label(s, 0, "b"), 0);
  gate_.Route(Label(s, 1, "b"), 0);
  // A new replica c ranks first for the stream; b copied its state at seq 1.
  ownership_.SetMembers({"a", "b", "c"}, kMs);
  gate_.Demote(s);
  gate_.Route(Label(s, 2, "b"), 2 * kMs);
  gate_.Observe(Label(s, 2, "c"), 2 * kMs);
  gate_.Route(Label(s, 3, "b"), 3 * kMs);
  EXPECT_EQ(written_, (std::vector<uint64_t>{0, 1}));
  // c dies before b's labels of 3 were seen from it.
  ownership_.SetMembers({"a", "b"}, 1000 * kMs);
  ASSERT_EQ(ownership_.RankNow(s), 0);
  gate_.Tick(1000 * kMs);
  EXPECT_EQ(written_, (std::vector<uint64_t>{0, 1, 3}));
}

}  // namespace
}  // namespace pn4d::service
