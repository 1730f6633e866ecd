// DDS Security end to end (docs/design/security.md): the real pn4d-serve
// process with `--security`, a PKI made by the real scripts/pki.sh, and real
// participants (secure, plain, and holding bad credentials) inside this
// test's private network namespace, over shared memory.
#include <gtest/gtest.h>
#include <signal.h>

#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <map>
#include <mutex>
#include <thread>

#include "clients/client.h"
#include "pn4d_fleet.h"
#include "service/session.h"
#include "tests/service/serve_process.h"
#include "tests/service/test_model.h"
#include "wire/participant.h"
#include "wire/qos.h"

namespace pn4d::service {
namespace {

namespace dds = eprosima::fastdds::dds;
using clients::Client;
using testing::RandomPoints;

class Counter {
 public:
  void Add(const msg::FrameLabels& l) {
    std::lock_guard lock(mu_);
    labels_[l.stream_id()].push_back(l);
  }
  std::vector<msg::FrameLabels> Of(const std::string& id) {
    std::lock_guard lock(mu_);
    return labels_[id];
  }
  size_t Total() {
    std::lock_guard lock(mu_);
    size_t n = 0;
    for (const auto& [id, v] : labels_) n += v.size();
    return n;
  }
  bool Wait(const std::string& id, size_t n, int timeout_ms) {
    const auto end = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
    while (Of(id).size() < n) {
      if (std::chrono::steady_clock::now() > end) return false;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return true;
  }

 private:
  std::mutex mu_;
  std::map<std::string, std::vector<msg::FrameLabels>> labels_;
};

class SecurityE2E : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    model_path_ = new std::string(testing::WriteRandomModel("tiny", false, 31));
    model_ = testing::LoadModel(*model_path_).release();
    pki_ = new std::string(::testing::TempDir() + "/pki");
    std::filesystem::remove_all(*pki_);
    const std::vector<std::string> argv = {
        "/bin/bash", std::string(PN4D_SOURCE_DIR) + "/scripts/pki.sh", *pki_, "--test-cases"};
    const int rc = testing::RunToExit(argv, ::testing::TempDir() + "/pki.log", 60000);
    ASSERT_EQ(rc, 0) << testing::ReadFile(::testing::TempDir() + "/pki.log");
  }
  static void TearDownTestSuite() {
    delete model_;
    delete model_path_;
    delete pki_;
  }

  // A secure pn4d-serve as `identity` (none: its default, service_id).
  void StartService(const std::vector<std::string>& extra = {}) {
    domain_ = testing::TestDomain() + 11 + static_cast<int>(started_++);
    std::vector<std::string> args = {"--model",
                                     *model_path_,
                                     "--domain",
                                     std::to_string(domain_),
                                     "--dds-profiles",
                                     testing::ProfilesFile(),
                                     "--dds-profile",
                                     "pn4d_shm",
                                     "--security",
                                     *pki_,
                                     "--telemetry-period-ms",
                                     "200"};
    args.insert(args.end(), extra.begin(), extra.end());
    serve_log_ = ::testing::TempDir() + "/secure_serve_" + std::to_string(domain_) + ".log";
    serve_ = std::make_unique<testing::ServeProcess>(args, serve_log_);
  }
  void TearDown() override {
    if (serve_) serve_->Stop(SIGTERM, 15000);
  }

  clients::ClientOptions Options(const std::string& dir, const std::string& identity) const {
    clients::ClientOptions o;
    o.domain_id = domain_;
    o.profiles_file = testing::ProfilesFile();
    o.profile = "pn4d_shm";
    o.name = identity.empty() ? "plain" : identity;
    o.security.dir = dir;
    o.security.identity = identity;
    return o;
  }

  static msg::PointFrame Frame(const std::string& id, uint64_t seq, std::vector<float> xyz) {
    msg::PointFrame f;
    f.stream_id(id);
    f.seq(seq);
    f.source_stamp_ns(static_cast<int64_t>(seq + 1) * 66'000'000);
    f.xyz(std::move(xyz));
    return f;
  }

  // Waits until the service's log has a line with every one of `parts`.
  bool ServiceLogged(const std::vector<std::string>& parts, int timeout_ms) {
    const auto end = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
    for (;;) {
      std::istringstream lines(serve_->Log());
      for (std::string line; std::getline(lines, line);) {
        bool all = true;
        for (const auto& p : parts) all = all && line.find(p) != std::string::npos;
        if (all) return true;
      }
      if (std::chrono::steady_clock::now() > end) return false;
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
  }

  static std::string* model_path_;
  static Model* model_;
  static std::string* pki_;
  int domain_ = 0;
  int started_ = 0;
  std::string serve_log_;
  std::unique_ptr<testing::ServeProcess> serve_;
};
std::string* SecurityE2E::model_path_ = nullptr;
Model* SecurityE2E::model_ = nullptr;
std::string* SecurityE2E::pki_ = nullptr;

// A raw secure participant with one writer on `topic` (for identities and
// topics the Client does not offer). Deletes itself.
class RawWriter {
 public:
  RawWriter(int domain, const std::string& dir, const std::string& identity,
            const wire::EndpointNames& names, Status* st) {
    wire::ParticipantOptions po;
    po.domain_id = domain;
    po.profiles_file = testing::ProfilesFile();
    po.profile = "pn4d_shm";
    po.name = identity;
    po.security.dir = dir;
    po.security.identity = identity;
    *st = wire::CreateParticipant(po, &participant_);
    if (!st->ok()) return;
    *st = wire::RegisterTypes(participant_, wire::ResolveNames({}));
    if (!st->ok()) return;
    dds::Topic* t = participant_->create_topic(names.topic, names.type, dds::TOPIC_QOS_DEFAULT);
    dds::Publisher* pub = participant_->create_publisher(dds::PUBLISHER_QOS_DEFAULT);
    proto::DdsQos q;
    q.set_reliable(true);
    q.set_depth(8);
    q.set_transient_local(true);  // matches every reader's durability (membership's too)
    writer_ = t == nullptr || pub == nullptr ? nullptr
                                             : pub->create_datawriter(t, wire::WriterQos(q, 16));
    if (writer_ == nullptr) *st = Status::IoError("no writer on " + names.topic);
  }
  ~RawWriter() { wire::DeleteParticipant(participant_); }
  dds::DataWriter* writer() { return writer_; }
  int matched() {
    dds::PublicationMatchedStatus s;
    writer_->get_publication_matched_status(s);
    return s.total_count;
  }

 private:
  dds::DomainParticipant* participant_ = nullptr;
  dds::DataWriter* writer_ = nullptr;
};

TEST_F(SecurityE2E, ValidRobotFramesAreLabelledExactlyAsWithoutSecurity) {
  StartService();
  std::unique_ptr<Client> robot;
  ASSERT_TRUE(Client::Create(Options(*pki_, "robot-1"), &robot).ok());
  Counter labels;
  ASSERT_TRUE(robot->SubscribeLabels([&](const msg::FrameLabels& l) { labels.Add(l); }).ok());
  ASSERT_TRUE(robot->WaitForService(20000)) << serve_->Log();
  constexpr int kFrames = 12;
  const std::vector<std::string> ids = {"robot-1/a", "robot-1/b"};
  std::map<std::string, std::vector<std::vector<float>>> sent;
  for (int s = 0; s < kFrames; ++s) {
    for (size_t i = 0; i < ids.size(); ++i) {
      sent[ids[i]].push_back(RandomPoints(static_cast<uint32_t>(100 * i + s), 300 + 29 * s));
      ASSERT_TRUE(robot->PublishFrame(Frame(ids[i], s, sent[ids[i]].back())).ok());
      std::this_thread::sleep_for(std::chrono::milliseconds(3));
    }
  }
  for (const auto& id : ids) {
    ASSERT_TRUE(labels.Wait(id, kFrames, 20000))
        << id << ": " << labels.Of(id).size() << " labels\n"
        << serve_->Log();
    // The engine alone over the same frames: what a plain service labels
    // (serve_e2e_test holds a plain service to the same reference).
    OnlineSession session = model_->NewSession(StreamSeed(id));
    const auto got = labels.Of(id);
    ASSERT_EQ(got.size(), static_cast<size_t>(kFrames));
    for (int s = 0; s < kFrames; ++s) {
      FrameOutput out;
      const auto& xyz = sent[id][s];
      ASSERT_TRUE(
          model_->Step(&session, xyz.data(), static_cast<int>(xyz.size() / 3), {}, {1}, &out).ok());
      EXPECT_EQ(got[s].seq(), static_cast<uint64_t>(s));
      ASSERT_EQ(got[s].action_probs().size(), static_cast<size_t>(out.action_probs.size()));
      for (size_t k = 0; k < got[s].action_probs().size(); ++k) {
        EXPECT_NEAR(got[s].action_probs()[k], out.action_probs[k], 1e-6f) << id << " seq " << s;
      }
    }
  }
}

TEST_F(SecurityE2E, PlainParticipantDiscoversNothingGetsNoLabelAndChangesNoSession) {
  StartService();
  std::unique_ptr<Client> robot, operator_client, plain;
  ASSERT_TRUE(Client::Create(Options(*pki_, "robot-1"), &robot).ok());
  auto op = Options(*pki_, "operator");
  op.publish_frames = false;
  ASSERT_TRUE(Client::Create(op, &operator_client).ok());
  ASSERT_TRUE(Client::Create(Options("", ""), &plain).ok());
  Counter robot_labels, plain_labels;
  std::mutex tmu;
  std::vector<msg::Telemetry> telemetry;
  ASSERT_TRUE(robot->SubscribeLabels([&](const msg::FrameLabels& l) { robot_labels.Add(l); }).ok());
  ASSERT_TRUE(plain->SubscribeLabels([&](const msg::FrameLabels& l) { plain_labels.Add(l); }).ok());
  ASSERT_TRUE(operator_client
                  ->SubscribeTelemetry([&](const msg::Telemetry& t) {
                    std::lock_guard lock(tmu);
                    telemetry.push_back(t);
                  })
                  .ok());
  ASSERT_TRUE(robot->WaitForService(20000)) << serve_->Log();
  // The secure service is there (the robot matched it); the plain
  // participant does not discover it.
  EXPECT_FALSE(plain->WaitForService(3000));
  constexpr int kFrames = 10;
  for (int s = 0; s < kFrames; ++s) {
    ASSERT_TRUE(plain->PublishFrame(Frame("intruder", s, RandomPoints(s, 200))).ok());
    ASSERT_TRUE(robot->PublishFrame(Frame("robot-1", s, RandomPoints(50 + s, 200))).ok());
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  ASSERT_TRUE(robot_labels.Wait("robot-1", kFrames, 20000)) << serve_->Log();
  // Two more telemetry periods, so a report covers every frame sent.
  std::this_thread::sleep_for(std::chrono::milliseconds(600));
  EXPECT_EQ(plain_labels.Total(), 0u);
  std::lock_guard lock(tmu);
  ASSERT_FALSE(telemetry.empty()) << "the operator identity read no telemetry\n" << serve_->Log();
  const msg::Telemetry& last = telemetry.back();
  EXPECT_EQ(last.total().frames_in(), static_cast<uint64_t>(kFrames));
  for (const auto& s : last.streams()) EXPECT_NE(s.stream_id(), "intruder");
  EXPECT_EQ(last.sessions_active(), 1u);
}

TEST_F(SecurityE2E, RobotIdentityCannotPublishLabels) {
  StartService();
  const wire::ServiceNames names = wire::ResolveNames({});
  // An honest DDS stack refuses the writer locally: its own permissions
  // do not grant labels.
  {
    Status st;
    RawWriter w(domain_, *pki_, "robot-1", names.labels, &st);
    EXPECT_FALSE(st.ok()) << "robot-1 made a labels writer";
  }
  // A stack that skips its local checks (the lax governance) makes the
  // writer; every subscriber refuses to match it, so no forged label is
  // ever seen, while the service's labels still are.
  std::unique_ptr<Client> robot2, watcher;
  ASSERT_TRUE(Client::Create(Options(*pki_, "robot-2"), &robot2).ok());
  auto op = Options(*pki_, "operator");
  op.publish_frames = false;
  ASSERT_TRUE(Client::Create(op, &watcher).ok());
  Counter seen;
  ASSERT_TRUE(watcher->SubscribeLabels([&](const msg::FrameLabels& l) { seen.Add(l); }).ok());
  ASSERT_TRUE(robot2->WaitForService(20000)) << serve_->Log();
  Status st;
  RawWriter forger(domain_, *pki_ + "/test/lax", "robot-1", names.labels, &st);
  ASSERT_TRUE(st.ok()) << st.message();
  std::this_thread::sleep_for(std::chrono::milliseconds(2000));
  for (int s = 0; s < 20; ++s) {
    msg::FrameLabels fake;
    fake.stream_id("forged");
    fake.seq(s);
    fake.action_label(7);
    ASSERT_TRUE(forger.writer()->write(&fake));
    ASSERT_TRUE(robot2->PublishFrame(Frame("robot-2", s, RandomPoints(s, 200))).ok());
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_TRUE(seen.Wait("robot-2", 20, 20000)) << serve_->Log();
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  EXPECT_EQ(seen.Of("forged").size(), 0u);
  EXPECT_EQ(forger.matched(), 0) << "a reader matched the forged labels writer";
}

// Each bad credential is refused by the service, with a line that says why.
TEST_F(SecurityE2E, BadCredentialsAreRefusedWithAClearLineOnTheService) {
  // In a fleet the service reads pn4d/replicas: the service-only topic a
  // robot must not write (a fake replica would take streams).
  StartService({"--replica", "replica-0"});
  ASSERT_TRUE(ServiceLogged({"subscribed to"}, 20000)) << serve_->Log();
  const wire::ServiceNames names = wire::ResolveNames({});
  msg::ReplicaAnnounce fake;
  fake.replica_id("fake");
  fake.serving(true);

  // A certificate from another CA. Which side checks the other's
  // certificate first follows the GUIDs, which DDS Security derives from
  // the subject names; the service sees the certificate only when the peer
  // begins the handshake (else the peer, trusting its own CA, refuses the
  // service's first). So names are tried until one begins it.
  bool logged = false;
  for (int n = 1; n <= 6 && !logged; ++n) {
    Status st;
    RawWriter w(domain_, *pki_ + "/test/another-ca", "robot-" + std::to_string(n), names.frames,
                &st);
    ASSERT_TRUE(st.ok()) << st.message();
    logged = ServiceLogged({"pn4d security:", "not issued by this PKI's identity CA"}, 4000);
    EXPECT_EQ(w.matched(), 0);
  }
  EXPECT_TRUE(logged) << serve_->Log();

  // An expired certificate. Fast DDS checks its own certificate's dates at
  // start, so the robot runs with its clock 400 days back (a robot without
  // a real-time clock), when the certificate was valid; the service, on
  // today's clock, refuses it.
  {
    const std::string log = ::testing::TempDir() + "/expired_robot.log";
    testing::ServeProcess robot("/usr/bin/env",
                                {"FAKETIME_DONT_FAKE_MONOTONIC=1",
                                 "faketime",
                                 "-f",
                                 "-400d",
                                 PN4D_CLI_BIN,
                                 "replay",
                                 "--robots",
                                 "1",
                                 "--frames",
                                 "20",
                                 "--domain",
                                 std::to_string(domain_),
                                 "--dds-profiles",
                                 testing::ProfilesFile(),
                                 "--dds-profile",
                                 "pn4d_shm",
                                 "--security",
                                 *pki_ + "/test/expired",
                                 "--identity",
                                 "robot-old"},
                                log);
    EXPECT_TRUE(ServiceLogged({"pn4d security:", "expired"}, 20000))
        << serve_->Log() << "\nrobot:\n"
        << robot.Log() << "\n(faketime comes from scripts/install-deps.sh)";
    robot.Stop(SIGTERM, 5000);
  }

  // Permissions signed by another CA (granting labels and replicas).
  {
    Status st;
    RawWriter w(domain_, *pki_ + "/test/forged-permissions", "robot-1", names.replicas, &st);
    ASSERT_TRUE(st.ok()) << st.message();
    EXPECT_TRUE(ServiceLogged({"pn4d security:", "permissions", "another permissions CA"}, 20000))
        << serve_->Log();
    w.writer()->write(&fake);
    EXPECT_EQ(w.matched(), 0);
  }

  // A valid robot asking to publish on a service-only topic. Its own stack
  // refuses the writer (the line is the robot's: "refused a writer of this
  // process ... pn4d/replicas topic not found in allow rule"). A stack that
  // skips that check (the lax governance) makes it; the service's security
  // manager refuses to pair it with the service's pn4d/replicas reader,
  // says so in the service's log naming the topic and the robot's
  // certificate, and the fake replica never joins the fleet.
  {
    Status st;
    RawWriter honest(domain_, *pki_, "robot-1", names.replicas, &st);
    EXPECT_FALSE(st.ok()) << "robot-1 made a pn4d/replicas writer";
  }
  {
    Status st;
    RawWriter w(domain_, *pki_ + "/test/lax", "robot-1", names.replicas, &st);
    ASSERT_TRUE(st.ok()) << st.message();
    // One line in the service's own (spdlog) log, at Fast DDS's level.
    EXPECT_TRUE(ServiceLogged(
        {"] [error] pn4d security: refused a remote writer on pn4d/replicas",
         "may not publish on this topic", "discovered on it: /CN=robot-1 (participant "},
        60000))
        << serve_->Log();
    w.writer()->write(&fake);
    std::this_thread::sleep_for(std::chrono::milliseconds(1500));
    EXPECT_EQ(w.matched(), 0);
    EXPECT_EQ(serve_->Log().find("fake"), std::string::npos) << serve_->Log();
  }
  EXPECT_TRUE(serve_->running());
}

// A permissions document edited after signing does not even start.
TEST_F(SecurityE2E, EditedPermissionsAreRefusedAtStartWithAClearLine) {
  domain_ = testing::TestDomain() + 19;
  const std::string log = ::testing::TempDir() + "/edited.log";
  const int rc = testing::RunToExit(
      {PN4D_CLI_BIN, "replay", "--robots", "1", "--frames", "20", "--domain",
       std::to_string(domain_), "--dds-profiles", testing::ProfilesFile(), "--dds-profile",
       "pn4d_shm", "--security", *pki_ + "/test/edited-permissions", "--identity", "robot-1"},
      log, 30000);
  const std::string out = testing::ReadFile(log);
  EXPECT_NE(rc, 0) << out;
  EXPECT_NE(out.find("identity 'robot-1': signed document"), std::string::npos) << out;
  EXPECT_NE(out.find("permissions.p7s does not verify"), std::string::npos) << out;
}

}  // namespace
}  // namespace pn4d::service
