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
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <thread>

#include "clients/client.h"
#include "clients/point_cloud2.h"
#include "common/clock.h"
#include "common/format.h"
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
    received_ns_[l.stream_id()].push_back(SteadyNs());
    cv_.notify_all();
  }
  // When each label of Of(id) arrived here (steady ns).
  std::vector<int64_t> ReceivedNs(const std::string& id) {
    std::lock_guard lock(mu_);
    return received_ns_[id];
  }
  void Clear() {
    std::lock_guard lock(mu_);
    by_stream_.clear();
    received_ns_.clear();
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
  std::map<std::string, std::vector<int64_t>> received_ns_;
};

class FleetE2E : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    model_path_ = new std::string(testing::WriteRandomModel("tiny", false, 21));
    model_ = testing::LoadModel(*model_path_).release();
    if (CpuSupportsBf16()) {
      std::unique_ptr<Model> m;
      const Status st = Model::Load(*model_path_, &m, LoadOptions{Precision::kBf16});
      EXPECT_TRUE(st.ok()) << st.ToString();
      bf16_model_ = m.release();
    }
  }
  static void TearDownTestSuite() {
    delete bf16_model_;
    bf16_model_ = nullptr;
    delete model_;
    delete model_path_;
  }

  void SetUp() override {
    domain_ = testing::TestDomain();
    clients::ClientOptions co;
    co.domain_id = domain_;
    co.labels_depth = 1024;
    co.topics.set_ros_naming(ros_naming_);
    co.lease_ms = robot_lease_ms_;
    // A UDP-only profile: for hosts, shared memory would cross their cut
    // links; for repeated kills, a replica killed inside shared memory's
    // port lock leaves a named semaphore locked that stalls the next
    // participant on that port (docs/design/fleet.md).
    profiles_ = ::testing::TempDir() + "/fleet_udp_" + std::to_string(domain_) + ".xml";
    std::ofstream(profiles_)
        << "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
           "<dds xmlns=\"http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles\"><profiles>"
           "<transport_descriptors><transport_descriptor><transport_id>udp</transport_id>"
           "<type>UDPv4</type></transport_descriptor></transport_descriptors>"
           "<participant profile_name=\"hosts_udp\"><rtps><userTransports>"
           "<transport_id>udp</transport_id></userTransports>"
           "<useBuiltinTransports>false</useBuiltinTransports></rtps></participant>"
           "</profiles></dds>\n";
    if (reliable_frames_) {
      // Reliable frames: a frame the bridge dropped, or one that a replica
      // stalled for 200 ms under a loaded CI could not take before its
      // best-effort history overwrote it, would be a loss no replica could
      // prevent (seen once on one loopback: 5 frames of a stream moving at
      // a join). These tests are about the fleet's protocol; the partition
      // tests send best effort, as robots do.
      co.frames_qos.set_reliable(true);
      co.frames_qos.set_depth(32);
    }
    if (hosts_) {
      co.profiles_file = profiles_;
      co.profile = "hosts_udp";
      co.initial_peers = kHostPeers;
    }
    ASSERT_TRUE(Client::Create(co, &robot_).ok());
    ASSERT_TRUE(
        robot_->SubscribeLabels([this](const msg::FrameLabels& l) { labels_.Add(l); }).ok());
    ASSERT_TRUE(robot_
                    ->SubscribeTelemetry([this](const msg::Telemetry& t) {
                      std::lock_guard lock(telemetry_mu_);
                      members_[t.service_id()] = t.fleet_members();
                      batch_requests_[t.service_id()] = t.batch_requests();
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

  // `fleet_extra`: more fields of the fleet block.
  // `config_extra`: more top-level fields of the config.
  // `env`: NAME=VALUE in the replica's environment (fault injection).
  void StartReplica(const std::string& id, const std::string& fleet_extra = "",
                    const std::string& config_extra = "", const std::string& env = "") {
    const std::string dir = ::testing::TempDir();
    const std::string cfg = dir + "/fleet_" + std::to_string(domain_) + "_" + id + ".textproto";
    std::ofstream(cfg) << "service_id: \"" << id << "\"\nmodel: \"" << *model_path_
                       << "\"\ndomain_id: " << domain_
                       << "\npipeline { workers: 1 ring_capacity: 32 idle_timeout_ms: 60000 }"
                          "\ntelemetry_period_ms: 100"
                       << (ros_naming_ ? "\ntopics { ros_naming: true }" : "")
                       << (hosts_ ? "\ndds_profiles_file: \"" + profiles_ +
                                        "\"\ndds_participant_profile: \"hosts_udp\"" +
                                        "\ninitial_peers: \"" + kHostPeers + "\""
                                  : std::string())
                       << (reliable_frames_ ? "\ninput_qos { reliable: true depth: 32 }" : "")
                       << "\nfleet { enabled: true lease_ms: 1000 settle_ms: 1000 "
                       << fleet_default_ << " " << fleet_extra << " }\n"
                       << replica_extra_ << "\n"
                       << config_extra << "\n";
    const std::string log = dir + "/fleet_" + std::to_string(domain_) + "_" + id + ".log";
    if (hosts_) {
      // On the host (network namespace) named after the replica.
      replicas_[id] = std::make_unique<testing::ServeProcess>(
          "/usr/sbin/ip",
          std::vector<std::string>{"netns", "exec", id, testing::ServeBinary(), "--config", cfg},
          log);
    } else if (!env.empty()) {
      replicas_[id] = std::make_unique<testing::ServeProcess>(
          "/usr/bin/env", std::vector<std::string>{env, testing::ServeBinary(), "--config", cfg},
          log);
    } else {
      replicas_[id] =
          std::make_unique<testing::ServeProcess>(std::vector<std::string>{"--config", cfg}, log);
    }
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

  // One frame per stream (of `ids`, else the robot's kStreams) at `seq`,
  // paced at about 20 Hz per stream.
  void SendRound(int seq, const std::vector<std::string>* ids = nullptr) {
    const std::vector<std::string>& streams = ids != nullptr ? *ids : ids_;
    for (size_t i = 0; i < streams.size(); ++i) {
      std::vector<float> xyz =
          RandomPoints(static_cast<uint32_t>(7919 * (i + (ids != nullptr ? 100 : 0)) + seq), 300);
      msg::PointFrame f;
      f.stream_id(streams[i]);
      f.seq(static_cast<uint64_t>(seq));
      f.source_stamp_ns(static_cast<int64_t>(seq) * 50'000'000);
      f.xyz(xyz);
      ASSERT_TRUE(robot_->PublishFrame(f).ok());
      sent_[streams[i]].push_back(std::move(xyz));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }

  // The engine alone over every frame of the stream, from its first (or
  // from `from_frame`, fresh), in the replicas' precision unless `model`.
  std::vector<std::vector<float>> Reference(const std::string& id, size_t from_frame = 0,
                                            const Model* model = nullptr) {
    const Model* m = model != nullptr ? model : reference_model_;
    OnlineSession s = m->NewSession(StreamSeed(id));
    std::vector<std::vector<float>> probs;
    const auto& frames = sent_[id];
    for (size_t k = from_frame; k < frames.size(); ++k) {
      FrameOutput out;
      EXPECT_TRUE(
          m->Step(&s, frames[k].data(), static_cast<int>(frames[k].size() / 3), {}, {1}, &out)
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
      const bool once = by_seq.emplace(l.seq(), l).second;
      EXPECT_TRUE(once) << id << " seq " << l.seq() << " labelled twice (by "
                        << by_seq[l.seq()].served_by() << " and " << l.served_by() << ")"
                        << (once ? "" : LogsOnce());
    }
    return by_seq;
  }

  // `id`'s replicas in order over `set`: by rendezvous, or, under the
  // balanced assignment, with the overrides that balance the robot's
  // streams over `balanced_over` (common/rendezvous.h) after the set.
  std::vector<std::string> OrderOf(const std::string& id, const std::vector<std::string>& set,
                                   const std::vector<std::string>& balanced_over) const {
    if (fleet_default_.find("ASSIGNMENT_BALANCED") == std::string::npos) {
      return RendezvousOrder(id, set);
    }
    std::vector<std::string> with = set;
    for (const auto& e : BalancedOverrides(balanced_over, ids_)) with.push_back(e);
    return AssignmentOrder(id, with);
  }

  // Test bodies that also run with the replicas on hosts (FleetHostsE2E).
  // `joiner_env`: the joining replica's environment (StartReplica).
  void JoinAndRollingRestartMoveStreamsWithTheirStateBitIdentical(
      const std::string& joiner_env = "");
  void AKilledReplicasStreamsGoOnFromTheirSnapshotAtTheStandbyWithTheGapReported();
  void ReplicationTwoKilledPrimariesStreamsGoOnAtTheirWarmStandbysEveryFrameOnce();
  void ReplicationTwoJoinAndRollingRestartOneLabelPerFrameBitIdentical();
  // Under the balanced assignment (FleetBalancedE2E, FleetHostsBalancedE2E).
  void TwelveStreamsSplitFourFourFourAndMoveWithTheirState();

  // The frame labels of `id` (FrameLabelsOf): every one of `frames` frames
  // labelled once, STATUS_OK, its action probabilities bit-identical to
  // the engine stepped over every frame; `servers` collects who served.
  std::map<uint64_t, msg::FrameLabels> EveryFrameOnceBitIdentical(
      const std::string& id, int frames, std::set<std::string>* servers = nullptr) {
    auto by_seq = FrameLabelsOf(id);
    EXPECT_EQ(by_seq.size(), static_cast<size_t>(frames)) << id << " has unlabelled frames\n"
                                                          << Logs();
    const auto want = Reference(id);
    for (const auto& [q, l] : by_seq) {
      if (servers != nullptr) servers->insert(l.served_by());
      EXPECT_EQ(l.status(), msg::STATUS_OK) << id << " seq " << q << ": " << l.status_detail();
      if (q >= want.size()) continue;
      const std::vector<float> got(l.action_probs().begin(), l.action_probs().end());
      EXPECT_EQ(got, want[q]) << id << " seq " << q << " served by " << l.served_by()
                              << (got == want[q] ? "" : LogsOnce());
    }
    return by_seq;
  }

  // The replicas' logs, the first time a test asks (a failure's context,
  // printed once however many frames fail).
  std::string LogsOnce() {
    if (logs_shown_) return "";
    logs_shown_ = true;
    return "\n" + Logs();
  }

  std::string Logs() {
    std::string out;
    for (auto& [id, p] : replicas_) {
      if (p) out += "---- " + id + "\n" + p->Log();
    }
    return out;
  }

  static constexpr int kStreams = 12;
  // The hosts' addresses (scripts/lib/netns-hosts.bash: r0 r1 r2 robot).
  static constexpr char kHostPeers[] = "10.44.0.1;10.44.0.2;10.44.0.3;10.44.0.4";
  static std::string* model_path_;
  static Model* model_;
  static Model* bf16_model_;  // the same file in bf16, where the CPU has it

  bool logs_shown_ = false;      // LogsOnce
  bool ros_naming_ = false;      // FleetE2ERos
  bool hosts_ = false;           // FleetHostsE2E
  bool reliable_frames_ = true;  // FleetPartitionE2E: best effort, as robots send
  int robot_lease_ms_ = 0;       // the robot's DDS lease; 0: Fast DDS's (and ROS 2's) 20 s
  std::string replica_extra_;    // top-level config fields of every replica (FleetE2EBf16)
  const Model* reference_model_ = model_;  // what the replicas compute
  std::string profiles_;
  int domain_ = 0;
  std::unique_ptr<Client> robot_;
  LabelLog labels_;
  std::mutex telemetry_mu_;
  std::condition_variable telemetry_cv_;
  std::map<std::string, std::vector<std::string>> members_;
  std::map<std::string, uint64_t> batch_requests_;  // by replica, from telemetry
  std::map<std::string, std::unique_ptr<testing::ServeProcess>> replicas_;
  std::vector<std::string> ids_;
  std::map<std::string, std::vector<std::vector<float>>> sent_;
  std::string fleet_default_;  // more fields of every replica's fleet block
};
std::string* FleetE2E::model_path_ = nullptr;
Model* FleetE2E::model_ = nullptr;
Model* FleetE2E::bf16_model_ = nullptr;

// Every replica in bf16 (docs/design/precision.md): states move between
// replicas of the same precision as in fp32, bit-identically.
class FleetE2EBf16 : public FleetE2E {
 protected:
  void SetUp() override {
    if (!CpuSupportsBf16()) GTEST_SKIP() << "this CPU has no AVX-512 BF16";
    replica_extra_ = "precision: PRECISION_BF16";
    reference_model_ = bf16_model_;
    FleetE2E::SetUp();
  }
};

// Each replica on a host of its own (a network namespace named after it,
// on one bridge with this test's host): tests/service/fleet_partition_test.sh
// makes them and runs these tests there.
class FleetHostsE2E : public FleetE2E {
 protected:
  FleetHostsE2E() { hosts_ = std::getenv("PN4D_FLEET_HOSTS") != nullptr; }
  void SetUp() override {
    if (!hosts_) GTEST_SKIP() << "needs the hosts of tests/service/fleet_partition_test.sh";
    FleetE2E::SetUp();
  }
  static void Link(const std::string& host, const char* state) {
    const std::string cmd = "ip netns exec " + host + " ip link set eth0 " + state;
    ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  }
};

// The balanced assignment with each replica on a host of its own.
class FleetHostsBalancedE2E : public FleetHostsE2E {
 protected:
  FleetHostsBalancedE2E() { fleet_default_ = "assignment: ASSIGNMENT_BALANCED"; }
};

// A partition, with frames sent best effort as robots do (a reliable
// writer would deliver the cut-off replica's backlog when the link heals).
class FleetPartitionE2E : public FleetHostsE2E {
 protected:
  FleetPartitionE2E() { reliable_frames_ = false; }
  void PartitionedReplicaIsServedAroundThenRejoins();
};
// The same with a robot whose DDS lease is the fleet's (1 s) instead of
// ROS 2's 20 s: it finds the healed replica again before the replicas do.
class FleetPartitionShortLeaseE2E : public FleetPartitionE2E {
 protected:
  FleetPartitionShortLeaseE2E() { robot_lease_ms_ = 1000; }
};

// Every replica under the balanced assignment (docs/design/fleet.md): the
// streams that the balance moves, and those a join, a restart or a kill
// moves, keep their state as under rendezvous.
class FleetBalancedE2E : public FleetE2E {
 protected:
  FleetBalancedE2E() { fleet_default_ = "assignment: ASSIGNMENT_BALANCED"; }
};

// The same fleet under ROS 2 naming, where labels carry no key.
class FleetE2ERos : public FleetE2E {
 protected:
  FleetE2ERos() { ros_naming_ = true; }
};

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
  // over many streams; the balanced assignment splits these 4/4/4, below).
  for (const auto& id : fleet) EXPECT_GT(streams_per_replica[id], 0) << id;
  for (const auto& id : fleet) EXPECT_EQ(replicas_[id]->Stop(SIGINT, 15000), 0) << Logs();
}

// The balanced assignment (docs/design/fleet.md): the same fleet and
// streams, which rendezvous alone splits 2/5/5. The replicas start the
// streams at their rendezvous owners, tell each other which they serve,
// and move the streams that balance them, with their state: every frame is
// labelled once, as the engine alone labels it, and the fleet ends 4/4/4.
TEST_F(FleetBalancedE2E, TwelveStreamsSplitFourFourFourAndMoveWithTheirState) {
  TwelveStreamsSplitFourFourFourAndMoveWithTheirState();
}
TEST_F(FleetHostsBalancedE2E, TwelveStreamsSplitFourFourFourAndMoveWithTheirState) {
  TwelveStreamsSplitFourFourFourAndMoveWithTheirState();
}
void FleetE2E::TwelveStreamsSplitFourFourFourAndMoveWithTheirState() {
  const std::vector<std::string> fleet = {"r0", "r1", "r2"};
  for (const auto& id : fleet) StartReplica(id);
  ASSERT_TRUE(WaitForMembers(fleet)) << Logs();
  ASSERT_TRUE(robot_->WaitForService(15000));
  constexpr int kFrames = 40;
  for (int seq = 0; seq < kFrames; ++seq) SendRound(seq);
  ASSERT_TRUE(labels_.WaitForSeq(ids_, kFrames - 1, 20000)) << Logs();

  std::map<std::string, int> rendezvous, balanced;
  for (const auto& id : ids_) {
    ++rendezvous[RendezvousOrder(id, fleet)[0]];
    const auto by_seq = EveryFrameOnceBitIdentical(id, kFrames);
    ASSERT_FALSE(by_seq.empty()) << id;
    ++balanced[by_seq.rbegin()->second.served_by()];
  }
  EXPECT_EQ(std::max({rendezvous["r0"], rendezvous["r1"], rendezvous["r2"]}), 5);
  for (const auto& id : fleet) EXPECT_EQ(balanced[id], 4) << id << "\n" << Logs();
  for (const auto& id : fleet) EXPECT_EQ(replicas_[id]->Stop(SIGINT, 15000), 0) << Logs();
}

// Batch in a fleet: a request about a stream (its recorded range in the
// store, or its retained history) is answered by the stream's rendezvous
// owner alone, from its own store, and an inline request by its request
// id's owner alone. A second answer would show as a repeated chunk 0 in
// BatchChunks, or in the replicas' batch_requests counts.
TEST_F(FleetE2E, BatchRequestsAreAnsweredOnceByTheOwner) {
  const std::vector<std::string> fleet = {"r0", "r1", "r2"};
  const std::string stores = ::testing::TempDir() + "/fleet_stores_" + std::to_string(domain_);
  std::filesystem::remove_all(stores);
  for (const auto& id : fleet) {
    StartReplica(id, "", "recording { enabled: true dir: \"" + stores + "/" + id + "\" }");
  }
  ASSERT_TRUE(WaitForMembers(fleet)) << Logs();
  ASSERT_TRUE(robot_->WaitForService(15000));
  constexpr int kFrames = 12;
  for (int seq = 0; seq < kFrames; ++seq) SendRound(seq);
  ASSERT_TRUE(labels_.WaitForSeq(ids_, kFrames - 1, 20000)) << Logs();
  std::this_thread::sleep_for(std::chrono::milliseconds(600));  // the stores commit

  int requests = 0;
  auto answer = [&](msg::BatchRequest req, size_t frames) {
    std::vector<msg::BatchReply> chunks;
    const Status st =
        robot_->BatchChunks(req, 20000, [&](const msg::BatchReply& c) { chunks.push_back(c); });
    ++requests;
    ASSERT_TRUE(st.ok()) << st.ToString() << "\n" << Logs();
    ASSERT_EQ(chunks.back().status(), msg::BATCH_OK) << chunks.back().status_detail();
    size_t labels = 0;
    for (const auto& c : chunks) labels += c.frames().size();
    EXPECT_EQ(labels, frames);
  };
  for (int i = 0; i < 4; ++i) {
    msg::BatchRequest store;
    store.stream_id(ids_[i]);
    store.source(msg::BATCH_SOURCE_STORE);
    store.last_seq(kFrames - 1);
    answer(store, kFrames);
    msg::BatchRequest history;
    history.stream_id(ids_[i]);
    history.first_seq(2);
    history.last_seq(9);
    answer(history, 8);
  }
  msg::BatchRequest inline_frames;
  for (int t = 0; t < 5; ++t) {
    msg::BatchFrame f;
    f.seq(t);
    f.xyz(sent_[ids_[0]][t]);
    inline_frames.frames().push_back(f);
  }
  answer(inline_frames, 5);
  // Every replica's count of requests handled, summed: each once.
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  uint64_t handled = 0;
  {
    std::lock_guard lock(telemetry_mu_);
    for (const auto& id : fleet) handled += batch_requests_[id];
  }
  EXPECT_EQ(handled, static_cast<uint64_t>(requests)) << Logs();
  for (const auto& id : fleet) EXPECT_EQ(replicas_[id]->Stop(SIGINT, 15000), 0) << Logs();
  std::filesystem::remove_all(stores);
}

void FleetE2E::JoinAndRollingRestartMoveStreamsWithTheirStateBitIdentical(
    const std::string& joiner_env) {
  StartReplica("r0");
  StartReplica("r1");
  ASSERT_TRUE(WaitForMembers({"r0", "r1"})) << Logs();
  ASSERT_TRUE(robot_->WaitForService(15000));
  int seq = 0;
  for (; seq < 15; ++seq) SendRound(seq);
  // A replica joins mid-stream: it takes its share, with their state.
  StartReplica("r2", "", "", joiner_env);
  for (; seq < 45; ++seq) SendRound(seq);
  ASSERT_TRUE(WaitForMembers({"r0", "r1", "r2"}, 5000)) << Logs();
  // A rolling restart: r0 stops (SIGTERM) and hands its streams over.
  std::thread stop([&] { EXPECT_EQ(replicas_["r0"]->Stop(SIGTERM, 15000), 0); });
  for (; seq < 75; ++seq) SendRound(seq);
  stop.join();
  ASSERT_TRUE(labels_.WaitForSeq(ids_, seq - 1, 20000)) << Logs();

  int moved = 0;
  for (const auto& id : ids_) {
    std::set<std::string> servers;
    const auto by_seq = EveryFrameOnceBitIdentical(id, seq, &servers);
    ASSERT_FALSE(by_seq.empty()) << id;
    moved += servers.size() > 1;
  }
  // With 12 streams, a join and a leave move some of them (rendezvous: about
  // a third each time); none may move with a loss.
  EXPECT_GT(moved, 0);
  for (const auto& id : {"r1", "r2"}) EXPECT_EQ(replicas_[id]->Stop(SIGINT, 15000), 0) << Logs();
}
TEST_F(FleetE2E, JoinAndRollingRestartMoveStreamsWithTheirStateBitIdentical) {
  JoinAndRollingRestartMoveStreamsWithTheirStateBitIdentical();
}
// The same with the joiner's frames coming 500 ms late after each change
// (fault injection: its filter follows the set that late, as the robots'
// writers did under load in CI). The old owners keep serving the moving
// streams until the joiner says it hears them (docs/design/fleet.md,
// "Moving a stream with its state"): with a fixed 200 ms overlap, the frames between
// were labelled by neither, and the joiner stepped on from a state that
// missed them.
TEST_F(FleetBalancedE2E, JoinAndRollingRestartMoveStreamsWithTheirStateBitIdentical) {
  JoinAndRollingRestartMoveStreamsWithTheirStateBitIdentical();
}
TEST_F(FleetE2E, JoinAndRollingRestartWithTheJoinersFramesLateStayBitIdentical) {
  JoinAndRollingRestartMoveStreamsWithTheirStateBitIdentical(
      "PN4D_FAULT_FLEET_FILTER_DELAY_MS=500");
}
// The same with every replica on a host of its own
// (tests/service/fleet_partition_test.sh; docs/design/fleet.md, "Across hosts").
TEST_F(FleetHostsE2E, JoinAndRollingRestartMoveStreamsWithTheirStateBitIdentical) {
  JoinAndRollingRestartMoveStreamsWithTheirStateBitIdentical();
}

// Streams that start just after a replica joined are new to the fleet: the
// replica they go to holds them only until their previous owner (under the
// set before) says it has handed over every stream it had (its hand-over-
// done notice, docs/design/fleet.md), then labels them from their first
// frame, STATUS_OK. Without the notice they waited out the hand-over
// timeout and their first label said failover.
TEST_F(FleetE2E, StreamsThatStartJustAfterAJoinAreNewNotFailovers) {
  StartReplica("r0");
  StartReplica("r1");
  ASSERT_TRUE(WaitForMembers({"r0", "r1"})) << Logs();
  ASSERT_TRUE(robot_->WaitForService(15000));
  int seq = 0;
  for (; seq < 10; ++seq) SendRound(seq);
  StartReplica("r2");
  ASSERT_TRUE(WaitForMembers({"r0", "r1", "r2"})) << Logs();
  std::vector<std::string> fresh;
  for (int i = 0; i < kStreams; ++i) fresh.push_back("late-robot-" + std::to_string(i));
  constexpr int kFresh = 20;
  for (int k = 0; k < kFresh; ++k) {
    SendRound(seq + k);
    SendRound(k, &fresh);
  }
  seq += kFresh;
  ASSERT_TRUE(labels_.WaitForSeq(ids_, seq - 1, 20000)) << Logs();
  ASSERT_TRUE(labels_.WaitForSeq(fresh, kFresh - 1, 20000)) << Logs();
  int at_r2 = 0;
  for (const auto& id : fresh) {
    std::set<std::string> servers;
    EveryFrameOnceBitIdentical(id, kFresh, &servers);
    at_r2 += servers.count("r2") > 0;
  }
  EXPECT_GT(at_r2, 0) << "no new stream went to the joiner";
  for (const auto& id : ids_) EveryFrameOnceBitIdentical(id, seq);
  for (const auto& id : {"r0", "r1", "r2"}) {
    EXPECT_EQ(replicas_[id]->Stop(SIGINT, 15000), 0) << Logs();
  }
}

// The states that move within a bf16 fleet are bf16 states: they are
// adopted, and the labels stay bit-identical to the engine in bf16.
TEST_F(FleetE2EBf16, JoinAndRollingRestartMoveStreamsWithTheirStateBitIdentical) {
  JoinAndRollingRestartMoveStreamsWithTheirStateBitIdentical();
}

// An fp32 and a bf16 replica compute different last bits, so a state never
// moves between them (docs/design/precision.md, invariant 6): the bf16
// replica refuses the fp32 replica's states, with a log line, and starts
// those streams fresh, as a failover; from there its labels are the bf16
// engine's from a fresh session. No frame is lost or labelled twice.
TEST_F(FleetE2E, ReplicasOfAnotherPrecisionRefuseEachOthersStatesAndStartTheStreamsFresh) {
  if (!CpuSupportsBf16()) GTEST_SKIP() << "this CPU has no AVX-512 BF16";
  StartReplica("r0");
  ASSERT_TRUE(WaitForMembers({"r0"})) << Logs();
  ASSERT_TRUE(robot_->WaitForService(15000));
  int seq = 0;
  for (; seq < 15; ++seq) SendRound(seq);
  // A bf16 replica joins, takes its share, then serves everything once r0
  // stops (SIGTERM, a rolling upgrade that also changed the precision).
  StartReplica("r1", "", "precision: PRECISION_BF16");
  for (; seq < 45; ++seq) SendRound(seq);
  ASSERT_TRUE(WaitForMembers({"r0", "r1"}, 5000)) << Logs();
  std::thread stop([&] { EXPECT_EQ(replicas_["r0"]->Stop(SIGTERM, 15000), 0); });
  for (; seq < 75; ++seq) SendRound(seq);
  stop.join();
  ASSERT_TRUE(labels_.WaitForSeq(ids_, seq - 1, 20000)) << Logs();

  for (const auto& id : ids_) {
    const auto by_seq = FrameLabelsOf(id);
    EXPECT_EQ(by_seq.size(), static_cast<size_t>(seq)) << id << " has unlabelled frames\n"
                                                       << Logs();
    auto first = std::find_if(by_seq.begin(), by_seq.end(),
                              [](const auto& kv) { return kv.second.served_by() == "r1"; });
    ASSERT_NE(first, by_seq.end()) << id << " never moved to r1\n" << Logs();
    EXPECT_EQ(first->second.status(), msg::STATUS_SESSION_RESET_FAILOVER)
        << id << " seq " << first->first << ": " << first->second.status_detail();
    // Before the move: the fp32 engine over every frame; from it on: the
    // bf16 engine from a fresh session at the move's first frame.
    const auto fp32 = Reference(id, 0, model_);
    const auto bf16 = Reference(id, first->first, bf16_model_);
    for (const auto& [q, l] : by_seq) {
      const std::vector<float> probs(l.action_probs().begin(), l.action_probs().end());
      if (q < first->first) {
        EXPECT_EQ(l.served_by(), "r0") << id << " seq " << q;
        EXPECT_EQ(probs, fp32[q]) << id << " seq " << q << " (fp32, before the move)";
      } else {
        EXPECT_EQ(l.served_by(), "r1") << id << " seq " << q << " went back";
        EXPECT_EQ(probs, bf16[q - first->first]) << id << " seq " << q << " (bf16, fresh)";
      }
    }
  }
  const std::string log = replicas_["r1"]->Log();
  EXPECT_NE(log.find("refused: it was made by another model"), std::string::npos) << Logs();
  EXPECT_NE(log.find("serves another model"), std::string::npos) << Logs();
  EXPECT_EQ(replicas_["r1"]->Stop(SIGINT, 15000), 0) << Logs();
}

TEST_F(FleetE2E, WithoutSnapshotsAKilledReplicasStreamsResumeFreshReportedAsFailover) {
  const std::vector<std::string> fleet = {"r0", "r1", "r2"};
  for (const auto& id : fleet) StartReplica(id, "snapshot_every_frames: -1");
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

void FleetE2E::AKilledReplicasStreamsGoOnFromTheirSnapshotAtTheStandbyWithTheGapReported() {
  const std::vector<std::string> fleet = {"r0", "r1", "r2"};
  for (const auto& id : fleet) StartReplica(id, "snapshot_every_frames: 8");
  ASSERT_TRUE(WaitForMembers(fleet)) << Logs();
  ASSERT_TRUE(robot_->WaitForService(15000));
  int seq = 0;
  for (; seq < 13; ++seq) SendRound(seq);
  replicas_["r1"]->Stop(SIGKILL, 2000);
  for (; seq < 70; ++seq) SendRound(seq);
  ASSERT_TRUE(labels_.WaitForSeq(ids_, seq - 1, 20000)) << Logs();

  const std::vector<std::string> survivors = {"r0", "r2"};
  int restored = 0;
  for (const auto& id : ids_) {
    if (OrderOf(id, fleet, fleet)[0] != "r1") continue;
    // The standby (next in rank) holds the last snapshot and is the heir
    // (under the balanced assignment too: the overrides stay those of the
    // set before until the hand-overs are done).
    const std::string heir = OrderOf(id, survivors, fleet)[0];
    ASSERT_EQ(heir, OrderOf(id, fleet, fleet)[1]);
    const auto by_seq = FrameLabelsOf(id);
    auto first = std::find_if(by_seq.begin(), by_seq.end(),
                              [&](const auto& kv) { return kv.second.served_by() == heir; });
    ASSERT_NE(first, by_seq.end()) << id << " never resumed\n" << Logs();
    const msg::FrameLabels& resumed = first->second;
    EXPECT_EQ(resumed.status(), msg::STATUS_OK) << resumed.status_detail();
    EXPECT_NE(resumed.status_detail().find("snapshot"), std::string::npos)
        << resumed.status_detail();
    // Snapshots every 8 frames: the last before the kill was after seq 7
    // (frames 0..7 make 8); the gap counts every frame it did not see.
    const uint64_t snapshot_seq = resumed.seq() - resumed.seq_gap() - 1;
    EXPECT_EQ(snapshot_seq % 8, 7u) << id;
    EXPECT_LE(snapshot_seq, 12u);
    ++restored;
    // An uninterrupted run with the same gap: frames 0..snapshot_seq, then
    // the resumed ones.
    OnlineSession s = model_->NewSession(StreamSeed(id));
    const auto& frames = sent_[id];
    auto step = [&](size_t k) {
      FrameOutput out;
      EXPECT_TRUE(
          model_->Step(&s, frames[k].data(), static_cast<int>(frames[k].size() / 3), {}, {1}, &out)
              .ok());
      return std::vector<float>(out.action_probs.data(),
                                out.action_probs.data() + out.action_probs.size());
    };
    for (uint64_t k = 0; k <= snapshot_seq; ++k) step(k);
    for (uint64_t k = resumed.seq(); k < static_cast<uint64_t>(seq); ++k) {
      ASSERT_TRUE(by_seq.count(k)) << id << " seq " << k << " unlabelled after the restore";
      EXPECT_EQ(std::vector<float>(by_seq.at(k).action_probs().begin(),
                                   by_seq.at(k).action_probs().end()),
                step(k))
          << id << " seq " << k;
    }
  }
  EXPECT_GT(restored, 0);
  for (const auto& id : survivors) EXPECT_EQ(replicas_[id]->Stop(SIGINT, 15000), 0) << Logs();
}
TEST_F(FleetE2E, AKilledReplicasStreamsGoOnFromTheirSnapshotAtTheStandbyWithTheGapReported) {
  AKilledReplicasStreamsGoOnFromTheirSnapshotAtTheStandbyWithTheGapReported();
}
// The same with every replica on a host of its own
// (tests/service/fleet_partition_test.sh; docs/design/fleet.md, "Across hosts").
TEST_F(FleetBalancedE2E,
       AKilledReplicasStreamsGoOnFromTheirSnapshotAtTheStandbyWithTheGapReported) {
  AKilledReplicasStreamsGoOnFromTheirSnapshotAtTheStandbyWithTheGapReported();
}
TEST_F(FleetHostsE2E, AKilledReplicasStreamsGoOnFromTheirSnapshotAtTheStandbyWithTheGapReported) {
  AKilledReplicasStreamsGoOnFromTheirSnapshotAtTheStandbyWithTheGapReported();
}

TEST_F(FleetE2E, PointCloud2TopicsAreReadOnlyByTheReplicaThatServesThem) {
  // A PointCloud2 topic is one sensor, one stream: its owner alone subscribes.
  std::vector<std::string> topics;
  for (int i = 0; i < 6; ++i) {
    topics.push_back("cam" + std::to_string(i) + "/points");
  }
  const std::vector<std::string> fleet = {"r0", "r1", "r2"};
  for (const auto& id : fleet) {
    std::string cfg = "topics {";
    for (const auto& t : topics) cfg += " pointcloud2: \"" + t + "\"";
    StartReplica(id, "", cfg + " }");
  }
  ASSERT_TRUE(WaitForMembers(fleet)) << Logs();
  for (const auto& t : topics) ASSERT_TRUE(robot_->WaitForCloudReader(t, 15000)) << t;
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  for (const auto& t : topics) EXPECT_EQ(robot_->CloudReadersMatched(t), 1) << t << "\n" << Logs();
  auto send = [&](int from, int to) {
    for (int k = from; k < to; ++k) {
      for (size_t i = 0; i < topics.size(); ++i) {
        const auto xyz = RandomPoints(static_cast<uint32_t>(31 * i + k), 300);
        const PointCloud pts =
            Eigen::Map<const PointCloud>(xyz.data(), static_cast<Eigen::Index>(xyz.size() / 3), 3);
        ASSERT_TRUE(
            robot_->PublishCloud(topics[i], clients::ToCloud(pts, "sensor", (k + 1) * 50'000'000))
                .ok());
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
  };
  auto expect_labelled = [&](int frames, const std::vector<std::string>& set) {
    for (const auto& t : topics) {
      const auto deadline = SteadyNs() + 10'000'000'000;
      while (FrameLabelsOf(t).size() < static_cast<size_t>(frames) && SteadyNs() < deadline) {
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
      }
      const auto by_seq = FrameLabelsOf(t);
      EXPECT_EQ(by_seq.size(), static_cast<size_t>(frames)) << t << "\n" << Logs();
      EXPECT_EQ(by_seq.rbegin()->second.served_by(), RendezvousOrder(t, set)[0]) << t;
      EXPECT_EQ(robot_->CloudReadersMatched(t), 1) << t;
    }
  };
  send(0, 10);
  expect_labelled(10, fleet);
  // r0 stops (SIGTERM): its topics move, and their new owners subscribe.
  std::thread stop([&] { EXPECT_EQ(replicas_["r0"]->Stop(SIGTERM, 15000), 0); });
  send(10, 40);
  stop.join();
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  expect_labelled(40, {"r1", "r2"});
  for (const char* id : {"r1", "r2"}) EXPECT_EQ(replicas_[id]->Stop(SIGINT, 15000), 0) << Logs();
}

void FleetE2E::ReplicationTwoKilledPrimariesStreamsGoOnAtTheirWarmStandbysEveryFrameOnce() {
  const std::vector<std::string> fleet = {"r0", "r1", "r2"};
  for (const auto& id : fleet) StartReplica(id, "replication: 2");
  ASSERT_TRUE(WaitForMembers(fleet)) << Logs();
  ASSERT_TRUE(robot_->WaitForService(15000));
  int seq = 0;
  for (; seq < 13; ++seq) SendRound(seq);
  // r1 dies: its streams go on at their standbys, which label the frames
  // of the lease too; the streams r1 stood by for get a new standby, seeded
  // with a copy of the state.
  replicas_["r1"]->Stop(SIGKILL, 2000);
  for (; seq < 50; ++seq) SendRound(seq);
  ASSERT_TRUE(WaitForMembers({"r0", "r2"}, 5000)) << Logs();
  // Then r0 dies too: r2 serves every stream, each from the state it stepped
  // itself or was copied after the first kill.
  replicas_["r0"]->Stop(SIGKILL, 2000);
  for (; seq < 90; ++seq) SendRound(seq);
  ASSERT_TRUE(labels_.WaitForSeq(ids_, seq - 1, 20000)) << Logs();

  int taken_over = 0;
  for (const auto& id : ids_) {
    std::set<std::string> servers;
    const auto by_seq = EveryFrameOnceBitIdentical(id, seq, &servers);
    ASSERT_FALSE(by_seq.empty()) << id;
    // The first owner labels from the start, r2 at the end.
    EXPECT_EQ(by_seq.begin()->second.served_by(), RendezvousOrder(id, fleet)[0]) << id;
    EXPECT_EQ(by_seq.rbegin()->second.served_by(), "r2") << id;
    taken_over += servers.size() > 1;
  }
  EXPECT_GT(taken_over, 0);
  EXPECT_EQ(replicas_["r2"]->Stop(SIGINT, 15000), 0) << Logs();
}
TEST_F(FleetE2E, ReplicationTwoKilledPrimariesStreamsGoOnAtTheirWarmStandbysEveryFrameOnce) {
  ReplicationTwoKilledPrimariesStreamsGoOnAtTheirWarmStandbysEveryFrameOnce();
}
// The same with every replica on a host of its own
// (tests/service/fleet_partition_test.sh; docs/design/fleet.md, "Across hosts").
TEST_F(FleetHostsE2E, ReplicationTwoKilledPrimariesStreamsGoOnAtTheirWarmStandbysEveryFrameOnce) {
  ReplicationTwoKilledPrimariesStreamsGoOnAtTheirWarmStandbysEveryFrameOnce();
}

void FleetE2E::ReplicationTwoJoinAndRollingRestartOneLabelPerFrameBitIdentical() {
  StartReplica("r0", "replication: 2");
  StartReplica("r1", "replication: 2");
  ASSERT_TRUE(WaitForMembers({"r0", "r1"})) << Logs();
  ASSERT_TRUE(robot_->WaitForService(15000));
  int seq = 0;
  for (; seq < 15; ++seq) SendRound(seq);
  // A join: the streams it ranks first or second for are copied to it.
  StartReplica("r2", "replication: 2");
  for (; seq < 45; ++seq) SendRound(seq);
  ASSERT_TRUE(WaitForMembers({"r0", "r1", "r2"}, 5000)) << Logs();
  // An operator restarts the next replica once the fleet has settled (its
  // readiness): the copies of the join take a grace and a hand-over.
  for (const int end = seq + 20; seq < end; ++seq) SendRound(seq);
  // A rolling restart under load: r0 stops (SIGTERM), then r1.
  for (const char* victim : {"r0", "r1"}) {
    std::thread stop([&] { EXPECT_EQ(replicas_[victim]->Stop(SIGTERM, 15000), 0); });
    for (const int end = seq + 30; seq < end; ++seq) SendRound(seq);
    stop.join();
  }
  ASSERT_TRUE(labels_.WaitForSeq(ids_, seq - 1, 20000)) << Logs();

  for (const auto& id : ids_) {
    const auto by_seq = EveryFrameOnceBitIdentical(id, seq);
    ASSERT_FALSE(by_seq.empty()) << id;
    EXPECT_EQ(by_seq.rbegin()->second.served_by(), "r2") << id;
  }
  EXPECT_EQ(replicas_["r2"]->Stop(SIGINT, 15000), 0) << Logs();
}
TEST_F(FleetE2E, ReplicationTwoJoinAndRollingRestartOneLabelPerFrameBitIdentical) {
  ReplicationTwoJoinAndRollingRestartOneLabelPerFrameBitIdentical();
}
// The same with every replica on a host of its own
// (tests/service/fleet_partition_test.sh; docs/design/fleet.md, "Across hosts").
TEST_F(FleetHostsE2E, ReplicationTwoJoinAndRollingRestartOneLabelPerFrameBitIdentical) {
  ReplicationTwoJoinAndRollingRestartOneLabelPerFrameBitIdentical();
}

TEST_F(FleetE2ERos, ReplicationTwoUnderRosNamingAKilledPrimarysStreamsGoOnEveryFrameOnce) {
  // Unkeyed labels: DDS ownership would be arbitrated per topic; the
  // standby's gate keys on stream_id instead.
  const std::vector<std::string> fleet = {"r0", "r1"};
  for (const auto& id : fleet) StartReplica(id, "replication: 2");
  ASSERT_TRUE(WaitForMembers(fleet)) << Logs();
  ASSERT_TRUE(robot_->WaitForService(15000));
  int seq = 0;
  for (; seq < 13; ++seq) SendRound(seq);
  replicas_["r0"]->Stop(SIGKILL, 2000);
  for (; seq < 60; ++seq) SendRound(seq);
  ASSERT_TRUE(labels_.WaitForSeq(ids_, seq - 1, 20000)) << Logs();
  int taken_over = 0;
  for (const auto& id : ids_) {
    const auto by_seq = EveryFrameOnceBitIdentical(id, seq);
    ASSERT_FALSE(by_seq.empty()) << id;
    taken_over += RendezvousOrder(id, fleet)[0] == "r0";
  }
  EXPECT_GT(taken_over, 0);
  EXPECT_EQ(replicas_["r1"]->Stop(SIGINT, 15000), 0) << Logs();
}

void FleetPartitionE2E::PartitionedReplicaIsServedAroundThenRejoins() {
  const std::vector<std::string> fleet = {"r0", "r1", "r2"};
  for (const auto& id : fleet) StartReplica(id, "snapshot_every_frames: -1");
  ASSERT_TRUE(WaitForMembers(fleet)) << Logs();
  ASSERT_TRUE(robot_->WaitForService(15000));
  int seq = 0;
  for (; seq < 13; ++seq) SendRound(seq);
  std::this_thread::sleep_for(std::chrono::milliseconds(200));  // r1's last labels
  // r1's link goes down: neither the robot nor the other replicas reach it.
  Link("r1", "down");
  const int cut = seq;
  for (; seq < 80; ++seq) SendRound(seq);
  ASSERT_TRUE(labels_.WaitForSeq(ids_, seq - 1, 20000)) << Logs();
  // The rest of the fleet declared it gone (its lease) and serves without it.
  ASSERT_TRUE(WaitForMembers({"r0", "r2"}, 15000)) << Logs();

  const std::vector<std::string> rest = {"r0", "r2"};
  int orphaned = 0;
  for (const auto& id : ids_) {
    const auto by_seq = FrameLabelsOf(id);  // fails on a frame labelled twice
    const std::string owner = RendezvousOrder(id, fleet)[0];
    for (const auto& [q, l] : by_seq) {
      // Nothing from the cut-off replica reaches the subscriber.
      if (l.served_by() == "r1") {
        EXPECT_LT(q, static_cast<uint64_t>(cut)) << id;
      }
    }
    if (owner != "r1") {
      EXPECT_EQ(by_seq.size(), static_cast<size_t>(seq)) << id;  // untouched
      continue;
    }
    ++orphaned;
    const std::string heir = RendezvousOrder(id, rest)[0];
    // Declared a lease (1 s, 20 rounds) after the cut, and taken over within
    // a few ticks: from then on, every frame is labelled by the heir.
    auto first = std::find_if(by_seq.begin(), by_seq.end(),
                              [&](const auto& kv) { return kv.second.served_by() == heir; });
    ASSERT_NE(first, by_seq.end()) << id << " never taken over\n" << Logs();
    EXPECT_LE(first->first, static_cast<uint64_t>(cut + 60)) << id << ": taken over after 3 s";
    for (uint64_t q = first->first; q < static_cast<uint64_t>(seq); ++q) {
      ASSERT_TRUE(by_seq.count(q)) << id << " seq " << q << " unlabelled after the partition\n"
                                   << Logs();
      EXPECT_EQ(by_seq.at(q).served_by(), heir) << id << " seq " << q;
    }
    // Its history stayed behind the cut: the first label says so.
    EXPECT_EQ(first->second.status(), msg::STATUS_SESSION_RESET_FAILOVER) << id;
  }
  EXPECT_GT(orphaned, 0);

  // The partition heals. r1 was alive all along (a cut link, not a
  // restart), and it heard no frame while cut off: its participant may
  // still hold the robot's, whose lease outlasted the cut, while the robot
  // dropped r1's, and such a pair never exchanges frames again in Fast DDS
  // 2.9. So r1 restarts and rejoins as a new replica, admitting no frame
  // meanwhile (docs/design/fleet.md, "Partitions"); r0 and r2 serve its
  // streams until they hand them over to it, with their state.
  Link("r1", "up");
  const int healed = seq;
  for (; seq < healed + 100; ++seq) SendRound(seq);
  ASSERT_TRUE(WaitForMembers(fleet, 20000)) << Logs();
  ASSERT_TRUE(labels_.WaitForSeq(ids_, seq - 1, 20000)) << Logs();
  EXPECT_NE(replicas_["r1"]->Log().find("restarts to rejoin as a new replica"), std::string::npos)
      << Logs();
  for (const auto& id : ids_) {
    std::map<uint64_t, int> count;
    for (const auto& l : labels_.Of(id)) {
      if (!IsNotice(l.status())) ++count[l.seq()];
    }
    for (int q = healed; q < seq; ++q) {
      EXPECT_EQ(count[q], 1) << id << " seq " << q << " after the heal\n" << Logs();
    }
    const auto by_seq = FrameLabelsOf(id);
    const std::string owner = RendezvousOrder(id, fleet)[0];
    ASSERT_EQ(by_seq.rbegin()->second.served_by(), owner) << id;
    if (owner != "r1") continue;
    // Moved back to r1 with its state: no reset.
    auto back = std::find_if(by_seq.lower_bound(healed), by_seq.end(),
                             [](const auto& kv) { return kv.second.served_by() == "r1"; });
    ASSERT_NE(back, by_seq.end()) << id;
    EXPECT_EQ(back->second.status(), msg::STATUS_OK)
        << id << " seq " << back->first << ": " << back->second.status_detail();
  }
  for (const auto& id : fleet) EXPECT_EQ(replicas_[id]->Stop(SIGINT, 15000), 0) << Logs();
}
TEST_F(FleetPartitionE2E, APartitionedReplicasStreamsAreServedByTheOthersThenItRejoins) {
  PartitionedReplicaIsServedAroundThenRejoins();
}
TEST_F(FleetPartitionShortLeaseE2E, APartitionedReplicasStreamsAreServedByTheOthersThenItRejoins) {
  PartitionedReplicaIsServedAroundThenRejoins();
}

// Not a test but the measurement behind docs/performance.md's fleet rows
// (scripts/perf-fleet.sh runs it): how long a stream goes unlabelled when
// its replica is killed (kill -9) or stopped (SIGTERM), from the last label
// of the old owner to the first of the new one, as this subscriber receives
// them, and how many of its frames were never labelled. PN4D_FLEET_MOVES
// sets the moves per kind (20), PN4D_FLEET_REPLICATION the replication (1).
TEST_F(FleetE2E, DISABLED_MeasureFailoverAndHandOverGaps) {
  const char* env = std::getenv("PN4D_FLEET_MOVES");
  const int moves = env ? std::atoi(env) : 20;
  const char* rep_env = std::getenv("PN4D_FLEET_REPLICATION");
  const int replication = rep_env ? std::atoi(rep_env) : 1;
  const std::vector<std::string> fleet = {"r0", "r1", "r2"};
  std::printf(
      "replication %d\n\n| move | kind | streams moved | gap p50 ms | gap max ms | frames "
      "unlabelled |\n|---|---|---:|---:|---:|---:|\n",
      replication);
  std::map<std::string, std::vector<double>> all_gaps;
  std::map<std::string, int> all_unlabelled;
  const std::string udp_only =
      "dds_profiles_file: \"" + profiles_ + "\"\ndds_participant_profile: \"hosts_udp\"";
  for (int m = 0; m < 2 * moves; ++m) {
    const bool kill = m % 2 == 0;
    const std::string victim = fleet[m % 3];
    labels_.Clear();
    sent_.clear();
    for (const auto& id : fleet) {
      StartReplica(id, "replication: " + std::to_string(replication), udp_only);
    }
    ASSERT_TRUE(WaitForMembers(fleet)) << Logs();
    ASSERT_TRUE(robot_->WaitForService(15000));
    int seq = 0;
    for (; seq < 10; ++seq) SendRound(seq);
    std::thread stopper;
    if (kill) {
      replicas_[victim]->Stop(SIGKILL, 2000);
    } else {
      stopper = std::thread([p = replicas_[victim].get()] { p->Stop(SIGTERM, 15000); });
    }
    for (; seq < 50; ++seq) SendRound(seq);
    if (stopper.joinable()) stopper.join();
    labels_.WaitForSeq(ids_, seq - 1, 10000);
    std::vector<double> gaps;
    int unlabelled = 0;
    for (const auto& id : ids_) {
      if (RendezvousOrder(id, fleet)[0] != victim) continue;
      const auto labels = labels_.Of(id);
      const auto at = labels_.ReceivedNs(id);
      int64_t last_old = 0, first_new = 0;
      std::set<uint64_t> labelled;
      for (size_t k = 0; k < labels.size(); ++k) {
        if (IsNotice(labels[k].status())) continue;
        labelled.insert(labels[k].seq());
        if (labels[k].served_by() == victim) last_old = at[k];
        if (labels[k].served_by() != victim && first_new == 0) first_new = at[k];
      }
      unlabelled += seq - static_cast<int>(labelled.size());
      if (last_old > 0 && first_new > 0)
        gaps.push_back(1e-6 * static_cast<double>(first_new - last_old));
    }
    const char* kind = kill ? "kill -9" : "SIGTERM";
    for (double g : gaps) all_gaps[kind].push_back(g);
    all_unlabelled[kind] += unlabelled;
    std::printf("| %d | %s | %zu | %.0f | %.0f | %d |\n", m + 1, kind, gaps.size(),
                NearestRankPercentile(gaps, 0.5), NearestRankPercentile(gaps, 1.0), unlabelled);
    std::fflush(stdout);
    for (auto& [id, p] : replicas_) {
      if (p && p->running()) p->Stop(SIGKILL, 2000);
    }
    replicas_.clear();
    std::this_thread::sleep_for(std::chrono::milliseconds(1500));  // the dead ones' leases
  }
  std::printf(
      "\n| replication | kind | moved streams | gap p50 ms | gap p99 ms | gap max ms | frames "
      "unlabelled |\n|---:|---|---:|---:|---:|---:|---:|\n");
  for (const auto& [kind, gaps] : all_gaps) {
    std::printf("| %d | %s | %zu | %.0f | %.0f | %.0f | %d |\n", replication, kind.c_str(),
                gaps.size(), NearestRankPercentile(gaps, 0.5), NearestRankPercentile(gaps, 0.99),
                NearestRankPercentile(gaps, 1.0), all_unlabelled[kind]);
  }
}

}  // namespace
}  // namespace pn4d::service
