// Hostile input against the real pn4d-serve process, inside this test's
// private network namespace: every oversized or malformed class of input
// sample (docs/design/hostile-input.md) is refused as stated, counted in
// telemetry, and the daemon stays up and keeps labelling.
//
// Malformed samples come from a raw writer: a type support registered
// under the real type name that writes whatever bytes it is given, as a
// hostile or broken peer would.
#include <gtest/gtest.h>
#include <signal.h>

#include <chrono>
#include <condition_variable>
#include <cstring>
#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>
#include <fstream>
#include <map>
#include <mutex>
#include <thread>

#include "clients/client.h"
#include "pn4d_framesPubSubTypes.h"
#include "sensor_msgs_pointcloud2PubSubTypes.h"
#include "tests/service/label_collector.h"
#include "tests/service/raw_sample_type.h"
#include "tests/service/serve_process.h"
#include "tests/service/test_model.h"
#include "wire/participant.h"
#include "wire/qos.h"
#include "wire/topic_names.h"

namespace pn4d::service {
namespace {

namespace dds = eprosima::fastdds::dds;

using testing::RawSample;
using RawType = testing::RawSampleType;

// Serialises a real sample the way its writer would.
template <typename Type, typename Sample>
std::vector<uint8_t> Serialise(Sample sample) {
  std::vector<uint8_t> bytes = testing::SerialiseSample<Type>(std::move(sample));
  EXPECT_FALSE(bytes.empty());
  return bytes;
}

using Labels = testing::LabelCollector;

// One memory figure of the daemon from /proc/PID/status, in MiB: "VmHWM"
// (peak resident), "VmRSS" (resident now), "RssAnon", "RssShmem".
long StatusMib(int pid, const std::string& field) {
  std::ifstream status("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  const std::string key = field + ":";
  while (std::getline(status, line)) {
    if (line.rfind(key, 0) == 0) return std::stol(line.substr(key.size())) / 1024;
  }
  return -1;
}

long PeakRssMib(int pid) { return StatusMib(pid, "VmHWM"); }

class HostileInput : public ::testing::Test {
 protected:
  void SetUp() override {
    domain_ = testing::TestDomain();
    const std::string dir = ::testing::TempDir();
    model_ = testing::WriteRandomModel("tiny", false, 5);
    const std::string cfg = dir + "/hostile_" + std::to_string(domain_) + ".textproto";
    std::ofstream(cfg) << R"(
pipeline { workers: 1 max_points: 1024 idle_timeout_ms: 60000 }
batch { max_frames: 4 max_total_points: 2048 }
topics { pointcloud2: "/lidar" }
telemetry_period_ms: 200
model: ")" << model_ << "\"\ndds_profiles_file: \""
                       << testing::ProfilesFile()
                       << "\"\ndds_participant_profile: \"pn4d_shm\"\ndomain_id: " << domain_
                       << "\n";
    process_ = std::make_unique<testing::ServeProcess>(
        std::vector<std::string>{"--config", cfg},
        dir + "/hostile_" + std::to_string(domain_) + ".log");
    clients::ClientOptions co;
    co.domain_id = domain_;
    co.profiles_file = testing::ProfilesFile();
    co.profile = "pn4d_shm";
    ASSERT_TRUE(clients::Client::Create(co, &client_).ok());
    ASSERT_TRUE(
        client_->SubscribeLabels([this](const msg::FrameLabels& l) { labels_.Add(l); }).ok());
    ASSERT_TRUE(client_
                    ->SubscribeTelemetry([this](const msg::Telemetry& t) {
                      std::lock_guard lock(telemetry_mu_);
                      last_telemetry_ = t;
                      cv_.notify_all();
                    })
                    .ok());
    ASSERT_TRUE(client_->WaitForService(15000)) << process_->Log();
    ASSERT_TRUE(client_->WaitForCloudReader("/lidar", 15000)) << process_->Log();
    OpenRawWriter();
  }

  void TearDown() override {
    if (raw_participant_ != nullptr) wire::DeleteParticipant(raw_participant_);
    client_.reset();
    if (process_) {
      EXPECT_EQ(process_->Stop(SIGTERM, 15000), 0) << process_->Log();
    }
  }

  void OpenRawWriter() {
    wire::ParticipantOptions po;
    po.domain_id = domain_;
    po.profiles_file = testing::ProfilesFile();
    po.profile = "pn4d_shm";
    po.name = "hostile-peer";
    ASSERT_TRUE(wire::CreateParticipant(po, &raw_participant_).ok());
    const wire::ServiceNames names = wire::ResolveNames(proto::ServeTopics());
    auto writer = [&](const std::string& topic, const std::string& type, bool keyed) {
      EXPECT_EQ(dds::TypeSupport(new RawType(type, keyed)).register_type(raw_participant_, type),
                ReturnCode_t::RETCODE_OK);
      dds::Topic* t = raw_participant_->create_topic(topic, type, dds::TOPIC_QOS_DEFAULT);
      EXPECT_NE(t, nullptr);
      dds::Publisher* p = raw_participant_->create_publisher(dds::PUBLISHER_QOS_DEFAULT);
      return p->create_datawriter(t, wire::WriterQos(wire::DefaultInputQos(), 16));
    };
    raw_frames_ = writer(names.frames.topic, names.frames.type, names.frames.keyed);
    raw_cloud_ = writer(wire::RosTopicName("/lidar"), wire::kPointCloud2TypeName, false);
    ASSERT_NE(raw_frames_, nullptr);
    ASSERT_NE(raw_cloud_, nullptr);
    for (dds::DataWriter* w : {raw_frames_, raw_cloud_}) {
      const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(15);
      dds::PublicationMatchedStatus matched;
      while (w->get_publication_matched_status(matched) == ReturnCode_t::RETCODE_OK &&
             matched.current_count == 0 && std::chrono::steady_clock::now() < deadline) {
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
      }
      ASSERT_GT(matched.current_count, 0) << "the raw writer found no service reader";
    }
  }

  void SendRaw(dds::DataWriter* w, std::vector<uint8_t> bytes, uint8_t instance) {
    RawSample s{std::move(bytes), instance};
    ASSERT_TRUE(w->write(&s));
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }

  msg::PointFrame Frame(const std::string& id, uint64_t seq, int points) {
    msg::PointFrame f;
    f.stream_id(id);
    f.seq(seq);
    f.source_stamp_ns(1000 + static_cast<int64_t>(seq));
    f.xyz(testing::RandomPoints(static_cast<uint32_t>(seq + 1), points));
    return f;
  }

  // Waits for a report whose counters reach these.
  bool WaitTelemetry(uint64_t oversized, uint64_t malformed, msg::Telemetry* out) {
    std::unique_lock lock(telemetry_mu_);
    const bool ok = cv_.wait_for(lock, std::chrono::seconds(10), [&] {
      return last_telemetry_.samples_oversized() >= oversized &&
             last_telemetry_.samples_malformed() >= malformed;
    });
    *out = last_telemetry_;
    return ok;
  }

  int domain_ = 0;
  std::string model_;
  std::unique_ptr<testing::ServeProcess> process_;
  std::unique_ptr<clients::Client> client_;
  Labels labels_;
  std::mutex telemetry_mu_;
  std::condition_variable cv_;
  msg::Telemetry last_telemetry_;
  dds::DomainParticipant* raw_participant_ = nullptr;
  dds::DataWriter* raw_frames_ = nullptr;
  dds::DataWriter* raw_cloud_ = nullptr;
};

TEST_F(HostileInput, EveryOversizedOrMalformedSampleIsRefusedAndTheDaemonStaysUp) {
  // A valid frame first: the stream is live, and labelled as usual.
  ASSERT_TRUE(client_->PublishFrame(Frame("robot", 1, 500)).ok());
  ASSERT_TRUE(labels_.Wait("robot", 1)) << process_->Log();
  EXPECT_EQ(labels_.Of("robot")[0].status(), msg::STATUS_OK);

  // 1. A native frame over its bound (3000 points, max_points 1024):
  //    refused before decoding, with a label naming the sizes.
  ASSERT_TRUE(client_->PublishFrame(Frame("robot", 2, 3000)).ok());
  ASSERT_TRUE(labels_.Wait("robot", 2)) << process_->Log();
  const msg::FrameLabels big = labels_.Of("robot")[1];
  EXPECT_EQ(big.status(), msg::STATUS_INVALID_INPUT);
  EXPECT_EQ(big.seq(), 2u);
  EXPECT_NE(big.status_detail().find("refused before decoding"), std::string::npos)
      << big.status_detail();
  EXPECT_NE(big.status_detail().find("pipeline.max_points"), std::string::npos);

  // 2. A frame within its bound but over max_points after decoding
  //    (1100 points): the validator's refusal, as before.
  ASSERT_TRUE(client_->PublishFrame(Frame("robot", 3, 1100)).ok());
  ASSERT_TRUE(labels_.Wait("robot", 3)) << process_->Log();
  EXPECT_EQ(labels_.Of("robot")[2].status(), msg::STATUS_INVALID_INPUT);
  EXPECT_NE(labels_.Of("robot")[2].status_detail().find("expected at most 1024"),
            std::string::npos);

  // 3. Malformed native frames: a boolean byte that is neither 0 nor 1 (Fast
  //    CDR throws BadParamException, which the generated type support does
  //    not catch), an unknown encapsulation, a truncated sample. No label
  //    (nothing attributable), a count, and no crash.
  std::vector<uint8_t> good = Serialise<msg::PointFramePubSubType>(Frame("robot", 4, 10));
  std::vector<uint8_t> bad_bool = good;
  bad_bool[bad_bool.size() - 2] = 7;  // want_point_labels
  SendRaw(raw_frames_, bad_bool, 1);
  std::vector<uint8_t> bad_encapsulation = good;
  bad_encapsulation[1] = 0x07;
  SendRaw(raw_frames_, bad_encapsulation, 2);
  SendRaw(raw_frames_, std::vector<uint8_t>(good.begin(), good.begin() + 40), 3);

  // 4. A PointCloud2 over its bound (2000 points x 64 bytes, more than
  //    max_points x max_point_step): refused with a label for its stream
  //    (the topic's), and a malformed one (is_bigendian = 9) counted.
  sensor_msgs::msg::dds_::PointCloud2_ cloud;
  cloud.header().frame_id("lidar");
  cloud.width(2000);
  cloud.height(1);
  cloud.point_step(64);
  cloud.row_step(64 * 2000);
  for (const char* name : {"x", "y", "z"}) {
    sensor_msgs::msg::dds_::PointField_ f;
    f.name(name);
    f.offset(static_cast<uint32_t>(4 * (name[0] - 'x')));
    f.datatype(7);
    f.count(1);
    cloud.fields().push_back(f);
  }
  cloud.data().assign(64 * 2000, 0);
  ASSERT_TRUE(client_->PublishCloud("/lidar", cloud).ok());
  ASSERT_TRUE(labels_.Wait("lidar", 1)) << process_->Log();
  EXPECT_EQ(labels_.Of("lidar")[0].status(), msg::STATUS_INVALID_INPUT);
  EXPECT_NE(labels_.Of("lidar")[0].status_detail().find("PointCloud2 sample of"), std::string::npos)
      << labels_.Of("lidar")[0].status_detail();
  cloud.width(4);
  cloud.row_step(64 * 4);
  cloud.data().assign(64 * 4, 0);
  std::vector<uint8_t> bad_cloud = Serialise<sensor_msgs::msg::dds_::PointCloud2_PubSubType>(cloud);
  // is_bigendian follows the fields: 4 (encapsulation) + 8 (stamp) + 4 + 6
  // ("lidar\0") + 2 (pad) + 8 (height, width) + the fields.
  size_t at = 4 + 8 + 4 + 6 + 2 + 8 + 4;
  for (int k = 0; k < 3; ++k)
    at += 4 + 2 + 2 + 4 + 1 + 3 + 4;  // name "x\0" padded, offset, type, count
  ASSERT_LT(at, bad_cloud.size());
  ASSERT_EQ(bad_cloud[at], 0) << "is_bigendian is not where this test expects it";
  bad_cloud[at] = 9;
  SendRaw(raw_cloud_, bad_cloud, 0);

  // 5. A batch request over its bound (4 frames of 1000 points, more than
  //    batch.max_total_points 2048): BATCH_INVALID_REQUEST, by request id.
  msg::BatchRequest request;
  request.request_id("too-big");
  for (uint64_t s = 0; s < 4; ++s) {
    msg::BatchFrame f;
    f.seq(s);
    f.xyz(testing::RandomPoints(static_cast<uint32_t>(s), 1000));
    request.frames().push_back(f);
  }
  msg::BatchReply reply;
  ASSERT_TRUE(client_->Batch(request, 15000, &reply).ok()) << process_->Log();
  EXPECT_EQ(reply.status(), msg::BATCH_INVALID_REQUEST);
  EXPECT_NE(reply.status_detail().find("batch.max_total_points"), std::string::npos)
      << reply.status_detail();

  // 6. A large frame (4M points, 48 MiB), over twice its bound: dropped by
  //    DDS as it arrives, never allocated (wire::InputReaderQos), so it has
  //    no label; the service counts it oversized and logs it.
  //    (Its anonymous memory: the shared memory it reads through is the
  //    writer's segment, HugeFramesDoNotStayResident.)
  const long anon_before = StatusMib(process_->pid(), "RssAnon");
  ASSERT_TRUE(client_->PublishFrame(Frame("robot", 5, 4 << 20)).ok());
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  const long anon_after = StatusMib(process_->pid(), "RssAnon");
  std::printf("pn4d-serve anonymous memory: %ld MiB before the 48 MiB frame, %ld MiB after\n",
              anon_before, anon_after);
  EXPECT_LT(anon_after - anon_before, 8) << "the 48 MiB frame was allocated";

  // The daemon is up, counted every refusal, and labels valid frames.
  ASSERT_TRUE(process_->running()) << process_->Log();
  ASSERT_TRUE(client_->PublishFrame(Frame("robot", 6, 500)).ok());
  ASSERT_TRUE(labels_.Wait("robot", 4)) << process_->Log();
  EXPECT_EQ(labels_.Of("robot").back().status(), msg::STATUS_OK);
  EXPECT_EQ(labels_.Of("robot").back().seq(), 6u);
  // None of the malformed frames (seq 4) was taken for a frame: Fast DDS
  // reports a sample whose deserialisation failed as valid data.
  for (const msg::FrameLabels& l : labels_.Of("robot")) {
    EXPECT_NE(l.seq(), 4u) << "a malformed sample was labelled, status " << l.status() << ": "
                           << l.status_detail();
  }
  msg::Telemetry t;
  EXPECT_TRUE(WaitTelemetry(3, 4, &t))
      << "oversized " << t.samples_oversized() << ", malformed " << t.samples_malformed() << "\n"
      << process_->Log();
  // Each refused sample counts once. Fast DDS deserialises a keyed sample
  // sent without a key hash twice (once for its key), and the malformed
  // frames were once counted twice (found by the overload soak).
  std::this_thread::sleep_for(std::chrono::milliseconds(600));  // three reports
  ASSERT_TRUE(WaitTelemetry(3, 4, &t));
  EXPECT_EQ(t.samples_malformed(), 4u) << "3 malformed frames and 1 malformed cloud were sent";
  EXPECT_EQ(t.samples_oversized(), 4u) << "a frame, a cloud and a batch request over their "
                                          "bounds were sent, and the 48 MiB frame";
  EXPECT_NE(process_->Log().find("PointFrame sample of 50331"), std::string::npos)
      << "the 48 MiB frame's drop is not logged";
  EXPECT_GE(t.total().rejected_invalid(), 3u);
  EXPECT_NE(process_->Log().find("refused before decoding"), std::string::npos);
}

// A sample over the frames or PointCloud2 reader's reception limit (twice
// its bound, at least 33 MiB) is dropped by DDS as it arrives, before any
// allocation. Before that limit,
// Fast DDS's default reader history grew a payload to whatever size a peer
// announced and kept it, even for a sample it never completed (lost over
// the transport): each huge frame left up to 48 MiB resident for good (the
// overload soak's +50 MiB step, docs/performance.md).
TEST_F(HostileInput, HugeFramesDoNotStayResident) {
  uint64_t seq = 1;
  auto valid_frames = [&](int n) {
    for (int i = 0; i < n; ++i) {
      ASSERT_TRUE(client_->PublishFrame(Frame("robot", seq++, 1000)).ok());
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
  };
  valid_frames(20);
  ASSERT_TRUE(labels_.Wait("robot", 20)) << process_->Log();
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  const int pid = process_->pid();
  const long rss_before = StatusMib(pid, "VmRSS");
  const long anon_before = StatusMib(pid, "RssAnon");
  // Two huge frames back to back, then valid ones that take the reader's
  // payloads next, three times.
  size_t expected = 20;
  for (int round = 0; round < 3; ++round) {
    ASSERT_TRUE(client_->PublishFrame(Frame("robot", seq++, 4 << 20)).ok());
    ASSERT_TRUE(client_->PublishFrame(Frame("robot", seq++, 4 << 20)).ok());
    valid_frames(10);
    expected += 10;
    ASSERT_TRUE(process_->running()) << process_->Log();
  }
  // And two 48 MiB PointCloud2 samples (4 Mi points of 12 bytes) on the
  // cloud topic: that reader has its own limit.
  sensor_msgs::msg::dds_::PointCloud2_ cloud;
  cloud.header().frame_id("lidar");
  cloud.width(4 << 20);
  cloud.height(1);
  cloud.point_step(12);
  cloud.row_step(12 * (4 << 20));
  for (const char* name : {"x", "y", "z"}) {
    sensor_msgs::msg::dds_::PointField_ f;
    f.name(name);
    f.offset(static_cast<uint32_t>(4 * (name[0] - 'x')));
    f.datatype(7);
    f.count(1);
    cloud.fields().push_back(f);
  }
  cloud.data().assign(size_t{12} << 22, 1);
  for (int k = 0; k < 2; ++k) ASSERT_TRUE(client_->PublishCloud("/lidar", cloud).ok());
  valid_frames(10);
  expected += 10;
  // Every valid frame is labelled; the huge samples get no label.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  size_t ok = 0;
  while (std::chrono::steady_clock::now() < deadline) {
    ok = 0;
    for (const msg::FrameLabels& l : labels_.Of("robot")) ok += l.status() == msg::STATUS_OK;
    if (ok >= expected) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  EXPECT_EQ(ok, expected) << process_->Log();
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  const long rss_after = StatusMib(pid, "VmRSS");
  const long anon_after = StatusMib(pid, "RssAnon");
  std::printf(
      "pn4d-serve: VmRSS %ld -> %ld MiB (anonymous %ld -> %ld, shared %ld), peak %ld MiB, "
      "after six 48 MiB frames and two 48 MiB clouds\n",
      rss_before, rss_after, anon_before, anon_after, StatusMib(pid, "RssShmem"), PeakRssMib(pid));
  // The huge frames reached the daemon and were counted: each is dropped
  // on its first fragment, so DDS loses none of them before that.
  msg::Telemetry t;
  EXPECT_TRUE(WaitTelemetry(8, 0, &t))
      << "oversized " << t.samples_oversized() << " for six 48 MiB frames and two clouds sent\n"
      << process_->Log();
  // (Eight: the frames alone are six. Their log lines share one rate limit.)
  EXPECT_TRUE(labels_.Of("lidar").empty()) << "a huge cloud was decoded and labelled";
  // One kept payload would be the whole 48 MiB. The shared memory that
  // grows is the writer's transport segment (32 MiB in pn4d_shm), mapped
  // from the peer and read through: bounded by the peer's segment, not by
  // what it sends.
  EXPECT_LT(anon_after - anon_before, 8)
      << "huge samples left their payloads resident (anonymous memory)";
}

}  // namespace
}  // namespace pn4d::service
