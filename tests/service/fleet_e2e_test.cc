// The fleet end to end (docs/design/fleet.md): real pn4d-serve replicas and
// a real robot client, inside this test's private network namespace. Every
// frame's label is checked against the rendezvous owner computed here and
// against the engine stepped directly over the same frames, through joins,
// rolling restarts (SIGTERM) and a kill -9.
#include <gtest/gtest.h>
#include <signal.h>

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <fstream>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <thread>

#include "clients/client.h"
#include "common/rendezvous.h"
#include "engine/model.h"
#include "service/session.h"
#include "tests/service/serve_process.h"
#include "tests/service/test_model.h"

namespace pn4d::service {
namespace {

using clients::Client;
using testing::RandomPoints;

bool IsNotice(msg::LabelStatus s) {
  return s == msg::STATUS_END_OF_SESSION_IDLE || s == msg::STATUS_END_OF_SESSION_SHUTDOWN ||
         s == msg::STATUS_END_OF_SESSION_MOVED;
}

// Every label a subscriber received, by stream.
class LabelLog {
 public:
  void Add(const msg::FrameLabels& l) {
    std::lock_guard lock(mu_);
    by_stream_[l.stream_id()].push_back(l);
    cv_.notify_all();
  }
  // Waits until every stream in `ids` has a frame label for seq `seq`.
  bool WaitForSeq(const std::vector<std::string>& ids, uint64_t seq, int timeout_ms) {
    std::unique_lock lock(mu_);
    return cv_.wait_for(lock, std::chrono::milliseconds(timeout_ms), [&] {
      for (const auto& id : ids) {
        bool found = false;
        for (const auto& l : by_stream_[id])
          found = found || (!IsNotice(l.status()) && l.seq() == seq);
        if (!found) return false;
      }
      return true;
    });
  }
  std::vector<msg::FrameLabels> Of(const std::string& id) {
    std::lock_guard lock(mu_);
    return by_stream_[id];
  }

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  std::map<std::string, std::vector<msg::FrameLabels>> by_stream_;
};

class FleetE2E : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    model_path_ = new std::string(testing::WriteRandomModel("tiny", false, 21));
    model_ = testing::LoadModel(*model_path_).release();
  }
  static void TearDownTestSuite() {
    delete model_;
    delete model_path_;
  }

  void SetUp() override {
    domain_ = testing::TestDomain();
    clients::ClientOptions co;
    co.domain_id = domain_;
    co.labels_depth = 1024;
    ASSERT_TRUE(Client::Create(co, &robot_).ok());
    ASSERT_TRUE(
        robot_->SubscribeLabels([this](const msg::FrameLabels& l) { labels_.Add(l); }).ok());
    ASSERT_TRUE(robot_
                    ->SubscribeTelemetry([this](const msg::Telemetry& t) {
                      std::lock_guard lock(telemetry_mu_);
                      members_[t.service_id()] = t.fleet_members();
                      telemetry_cv_.notify_all();
                    })
                    .ok());
    for (int i = 0; i < kStreams; ++i) ids_.push_back("robot-" + std::to_string(i));
  }

  void TearDown() override {
    for (auto& [id, p] : replicas_) {
      if (p) p->Stop(SIGKILL, 2000);
    }
  }

  void StartReplica(const std::string& id) {
    const std::string dir = ::testing::TempDir();
    const std::string cfg = dir + "/fleet_" + std::to_string(domain_) + "_" + id + ".textproto";
    std::ofstream(cfg) << "service_id: \"" << id << "\"\nmodel: \"" << *model_path_
                       << "\"\ndomain_id: " << domain_
                       << "\npipeline { workers: 1 ring_capacity: 32 idle_timeout_ms: 60000 }"
                          "\ntelemetry_period_ms: 100"
                          "\nfleet { enabled: true lease_ms: 1000 settle_ms: 1000 }\n";
    replicas_[id] = std::make_unique<testing::ServeProcess>(
        std::vector<std::string>{"--config", cfg},
        dir + "/fleet_" + std::to_string(domain_) + "_" + id + ".log");
  }

  // Waits until every replica in `live` reports exactly `live` as its set.
  bool WaitForMembers(std::vector<std::string> live, int timeout_ms = 20000) {
    std::sort(live.begin(), live.end());
    std::unique_lock lock(telemetry_mu_);
    return telemetry_cv_.wait_for(lock, std::chrono::milliseconds(timeout_ms), [&] {
      for (const auto& id : live) {
        auto it = members_.find(id);
        if (it == members_.end() || it->second != live) return false;
      }
      return true;
    });
  }

  // One frame per stream at `seq`, paced at about 20 Hz per stream.
  void SendRound(int seq) {
    for (int i = 0; i < kStreams; ++i) {
      std::vector<float> xyz = RandomPoints(static_cast<uint32_t>(7919 * i + seq), 300);
      msg::PointFrame f;
      f.stream_id(ids_[i]);
      f.seq(static_cast<uint64_t>(seq));
      f.source_stamp_ns(static_cast<int64_t>(seq) * 50'000'000);
      f.xyz(xyz);
      ASSERT_TRUE(robot_->PublishFrame(f).ok());
      sent_[ids_[i]].push_back(std::move(xyz));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }

  // The engine alone over every frame of the stream, from its first.
  std::vector<std::vector<float>> Reference(const std::string& id, size_t from_frame = 0) {
    OnlineSession s = model_->NewSession(StreamSeed(id));
    std::vector<std::vector<float>> probs;
    const auto& frames = sent_[id];
    for (size_t k = from_frame; k < frames.size(); ++k) {
      FrameOutput out;
      EXPECT_TRUE(
          model_->Step(&s, frames[k].data(), static_cast<int>(frames[k].size() / 3), {}, {1}, &out)
              .ok());
      probs.emplace_back(out.action_probs.data(),
                         out.action_probs.data() + out.action_probs.size());
    }
    return probs;
  }

  // Frame labels (notices left out) of a stream, by seq; fails on a seq
  // labelled twice.
  std::map<uint64_t, msg::FrameLabels> FrameLabelsOf(const std::string& id) {
    std::map<uint64_t, msg::FrameLabels> by_seq;
    for (const auto& l : labels_.Of(id)) {
      if (IsNotice(l.status())) continue;
      EXPECT_TRUE(by_seq.emplace(l.seq(), l).second)
          << id << " seq " << l.seq() << " labelled twice (by " << by_seq[l.seq()].served_by()
          << " and " << l.served_by() << ")";
    }
    return by_seq;
  }

  std::string Logs() {
    std::string out;
    for (auto& [id, p] : replicas_) {
      if (p) out += "---- " + id + "\n" + p->Log();
    }
    return out;
  }

  static constexpr int kStreams = 12;
  static std::string* model_path_;
  static Model* model_;

  int domain_ = 0;
  std::unique_ptr<Client> robot_;
  LabelLog labels_;
  std::mutex telemetry_mu_;
  std::condition_variable telemetry_cv_;
  std::map<std::string, std::vector<std::string>> members_;
  std::map<std::string, std::unique_ptr<testing::ServeProcess>> replicas_;
  std::vector<std::string> ids_;
  std::map<std::string, std::vector<std::vector<float>>> sent_;
};
std::string* FleetE2E::model_path_ = nullptr;
Model* FleetE2E::model_ = nullptr;

TEST_F(FleetE2E, ThreeReplicasShareTwelveStreamsOneLabelPerFrameFromTheRendezvousOwner) {
  const std::vector<std::string> fleet = {"r0", "r1", "r2"};
  for (const auto& id : fleet) StartReplica(id);
  ASSERT_TRUE(WaitForMembers(fleet)) << Logs();
  ASSERT_TRUE(robot_->WaitForService(15000));
  constexpr int kFrames = 20;
  for (int seq = 0; seq < kFrames; ++seq) SendRound(seq);
  ASSERT_TRUE(labels_.WaitForSeq(ids_, kFrames - 1, 20000)) << Logs();

  std::map<std::string, int> streams_per_replica;
  for (const auto& id : ids_) {
    const std::string owner = RendezvousOrder(id, fleet)[0];
    ++streams_per_replica[owner];
    const auto by_seq = FrameLabelsOf(id);
    ASSERT_EQ(by_seq.size(), static_cast<size_t>(kFrames)) << id << "\n" << Logs();
    const auto want = Reference(id);
    for (const auto& [seq, l] : by_seq) {
      EXPECT_EQ(l.served_by(), owner) << id << " seq " << seq;
      EXPECT_EQ(l.status(), msg::STATUS_OK) << id << " seq " << seq << ": " << l.status_detail();
      EXPECT_EQ(std::vector<float>(l.action_probs().begin(), l.action_probs().end()), want[seq])
          << id << " seq " << seq;
    }
  }
  // Every replica serves some: the split itself is the rendezvous split
  // (served_by above), balanced in expectation only; robot-0..11 over three
  // replicas split 5/5/2 (tests/common/rendezvous_test.cc holds the balance
  // over many streams).
  for (const auto& id : fleet) EXPECT_GT(streams_per_replica[id], 0) << id;
  for (const auto& id : fleet) EXPECT_EQ(replicas_[id]->Stop(SIGINT, 15000), 0) << Logs();
}

TEST_F(FleetE2E, JoinAndRollingRestartMoveStreamsWithTheirStateBitIdentical) {
  StartReplica("r0");
  StartReplica("r1");
  ASSERT_TRUE(WaitForMembers({"r0", "r1"})) << Logs();
  ASSERT_TRUE(robot_->WaitForService(15000));
  int seq = 0;
  for (; seq < 15; ++seq) SendRound(seq);
  // A replica joins mid-stream: it takes its share, with their state.
  StartReplica("r2");
  for (; seq < 45; ++seq) SendRound(seq);
  ASSERT_TRUE(WaitForMembers({"r0", "r1", "r2"}, 1000)) << Logs();
  // A rolling restart: r0 stops (SIGTERM) and hands its streams over.
  std::thread stop([&] { EXPECT_EQ(replicas_["r0"]->Stop(SIGTERM, 15000), 0); });
  for (; seq < 75; ++seq) SendRound(seq);
  stop.join();
  ASSERT_TRUE(labels_.WaitForSeq(ids_, seq - 1, 20000)) << Logs();

  int moved = 0;
  for (const auto& id : ids_) {
    const auto by_seq = FrameLabelsOf(id);
    ASSERT_EQ(by_seq.size(), static_cast<size_t>(seq)) << id << " has unlabelled frames\n"
                                                       << Logs();
    const auto want = Reference(id);
    std::set<std::string> servers;
    for (const auto& [s, l] : by_seq) {
      servers.insert(l.served_by());
      EXPECT_EQ(l.status(), msg::STATUS_OK) << id << " seq " << s << ": " << l.status_detail();
      EXPECT_EQ(std::vector<float>(l.action_probs().begin(), l.action_probs().end()), want[s])
          << id << " seq " << s << " served by " << l.served_by();
    }
    moved += servers.size() > 1;
  }
  // With 12 streams, a join and a leave move some of them (rendezvous: about
  // a third each time); none may move with a loss.
  EXPECT_GT(moved, 0);
  for (const auto& id : {"r1", "r2"}) EXPECT_EQ(replicas_[id]->Stop(SIGINT, 15000), 0) << Logs();
}

TEST_F(FleetE2E, AKilledReplicasStreamsResumeAtTheSurvivorsReportedAsFailover) {
  const std::vector<std::string> fleet = {"r0", "r1", "r2"};
  for (const auto& id : fleet) StartReplica(id);
  ASSERT_TRUE(WaitForMembers(fleet)) << Logs();
  ASSERT_TRUE(robot_->WaitForService(15000));
  int seq = 0;
  for (; seq < 10; ++seq) SendRound(seq);
  replicas_["r1"]->Stop(SIGKILL, 2000);
  // The lease is 1 s: 3 s of frames after the kill.
  for (; seq < 70; ++seq) SendRound(seq);
  ASSERT_TRUE(labels_.WaitForSeq(ids_, seq - 1, 20000)) << Logs();

  const std::vector<std::string> survivors = {"r0", "r2"};
  for (const auto& id : ids_) {
    const auto by_seq = FrameLabelsOf(id);
    const bool orphaned = RendezvousOrder(id, fleet)[0] == "r1";
    if (!orphaned) {
      EXPECT_EQ(by_seq.size(), static_cast<size_t>(seq)) << id;
      continue;
    }
    // Frames of the lease reached no live replica; every frame from the
    // takeover on is labelled by the new owner, the first as a failover.
    const std::string heir = RendezvousOrder(id, survivors)[0];
    auto first = std::find_if(by_seq.begin(), by_seq.end(),
                              [&](const auto& kv) { return kv.second.served_by() == heir; });
    ASSERT_NE(first, by_seq.end()) << id << " never resumed\n" << Logs();
    EXPECT_EQ(first->second.status(), msg::STATUS_SESSION_RESET_FAILOVER) << id;
    EXPECT_NE(first->second.status_detail().find("r1"), std::string::npos)
        << first->second.status_detail();
    for (uint64_t s = first->first; s < static_cast<uint64_t>(seq); ++s) {
      ASSERT_TRUE(by_seq.count(s)) << id << " seq " << s << " unlabelled after the takeover";
      EXPECT_EQ(by_seq.at(s).served_by(), heir);
    }
    EXPECT_LT(first->first, 10u + 40u) << id << " resumed more than 2 s after the kill";
  }
  for (const auto& id : survivors) EXPECT_EQ(replicas_[id]->Stop(SIGINT, 15000), 0) << Logs();
}

}  // namespace
}  // namespace pn4d::service
