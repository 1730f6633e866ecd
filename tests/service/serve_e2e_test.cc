// End to end: the real pn4d-serve process and real clients, over DDS shared
// memory, inside this test's private network namespace. Labels over DDS are
// checked against the engine stepped directly on the same frames, batch
// replies against the offline forward.
#include <gtest/gtest.h>
#include <signal.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <mutex>
#include <random>
#include <thread>

#include "clients/client.h"
#include "clients/replay.h"
#include "datasets/ros_cdr.h"
#include "datasets/rosbag2_sqlite.h"
#include "datasets/synth4d.h"
#include "engine/model_file.h"
#include "engine/windowed_forward.h"
#include "service/session.h"
#include "tests/service/label_collector.h"
#include "tests/service/serve_process.h"
#include "tests/service/test_model.h"

namespace pn4d::service {
namespace {

using clients::Client;
using Cloud = sensor_msgs::msg::dds_::PointCloud2_;

using testing::RandomPoints;

using Labels = testing::LabelCollector;

// The client comes after what its listeners write to, so it is destroyed
// (its listeners stopped) first: a test that fails early leaves the daemon
// labelling, and a label must not land in a destroyed collector (found by
// LeakSanitizer: a label copied into the collector's freed map, leaked).
struct Daemon {
  std::unique_ptr<testing::ServeProcess> process;
  Labels labels;
  std::mutex telemetry_mu;
  std::vector<msg::Telemetry> telemetry;
  std::unique_ptr<Client> client;
  int domain = 0;
};

class ServeE2E : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    online_path_ = new std::string(testing::WriteRandomModel("tiny", false, 11));
    offline_path_ = new std::string(testing::WriteRandomModel("tiny", true, 11));
    online_ = testing::LoadModel(*online_path_).release();
    offline_ = testing::LoadModel(*offline_path_).release();
  }
  static void TearDownTestSuite() {
    delete online_;
    delete offline_;
    delete online_path_;
    delete offline_path_;
  }

  // Starts a daemon with `config_text` (the model and DDS lines are added)
  // and a client subscribed to its labels and telemetry.
  void StartDaemon(Daemon* d, const std::string& config_text, bool ros_naming = false,
                   int domain_offset = 0, const std::string& offline_path = "") {
    d->domain = testing::TestDomain() + domain_offset;
    const std::string dir = ::testing::TempDir();
    const std::string cfg = dir + "/serve_" + std::to_string(d->domain) + ".textproto";
    std::ofstream(cfg) << config_text << "\nmodel: \"" << *online_path_ << "\"\noffline_model: \""
                       << (offline_path.empty() ? *offline_path_ : offline_path)
                       << "\"\ndds_profiles_file: \"" << testing::ProfilesFile()
                       << "\"\ndds_participant_profile: \"pn4d_shm\"\ndomain_id: " << d->domain
                       << "\n";
    std::vector<std::string> args = {"--config", cfg};
    if (ros_naming) args.push_back("--ros-naming");
    d->process = std::make_unique<testing::ServeProcess>(
        args, dir + "/serve_" + std::to_string(d->domain) + ".log");
    clients::ClientOptions co;
    co.domain_id = d->domain;
    co.profiles_file = testing::ProfilesFile();
    co.profile = "pn4d_shm";
    co.topics.set_ros_naming(ros_naming);
    // The service's input reader is best effort (ROS sensor data); over
    // shared memory, paced frames arrive intact, so exact accounting holds.
    ASSERT_TRUE(Client::Create(co, &d->client).ok());
    ASSERT_TRUE(
        d->client->SubscribeLabels([d](const msg::FrameLabels& l) { d->labels.Add(l); }).ok());
    ASSERT_TRUE(d->client
                    ->SubscribeTelemetry([d](const msg::Telemetry& t) {
                      std::lock_guard lock(d->telemetry_mu);
                      d->telemetry.push_back(t);
                    })
                    .ok());
    ASSERT_TRUE(d->client->WaitForService(15000)) << d->process->Log();
  }

  msg::PointFrame Frame(const std::string& id, uint64_t seq, std::vector<float> xyz,
                        uint64_t episode = 0) {
    msg::PointFrame f;
    f.stream_id(id);
    f.seq(seq);
    f.episode_id(episode);
    f.source_stamp_ns(static_cast<int64_t>(seq) * 66'000'000);
    f.xyz(std::move(xyz));
    return f;
  }

  void Publish(Daemon* d, const msg::PointFrame& f) {
    ASSERT_TRUE(d->client->PublishFrame(f).ok());
    // Paced like a sensor: the input QoS is best effort (ROS sensor data).
    std::this_thread::sleep_for(std::chrono::milliseconds(3));
  }

  // The engine on its own over the same frames.
  std::vector<std::vector<float>> Reference(const std::string& id,
                                            const std::vector<std::vector<float>>& frames) {
    OnlineSession s = online_->NewSession(StreamSeed(id));
    std::vector<std::vector<float>> probs;
    for (const auto& xyz : frames) {
      FrameOutput out;
      EXPECT_TRUE(
          online_->Step(&s, xyz.data(), static_cast<int>(xyz.size() / 3), {}, {1}, &out).ok());
      probs.emplace_back(out.action_probs.data(),
                         out.action_probs.data() + out.action_probs.size());
    }
    return probs;
  }

  static void ExpectProbs(const std::vector<float>& want, const std::vector<float>& got) {
    ASSERT_EQ(want.size(), got.size());
    for (size_t i = 0; i < want.size(); ++i) EXPECT_NEAR(want[i], got[i], 1e-6f);
  }

  static int Stop(Daemon* d) { return d->process->Stop(SIGTERM, 15000); }

  static std::string Diagnose(Daemon* d) {
    std::lock_guard lock(d->telemetry_mu);
    std::string s = std::to_string(d->telemetry.size()) + " telemetry reports";
    if (!d->telemetry.empty()) {
      const auto& t = d->telemetry.back().total();
      s += ", last: frames_in " + std::to_string(t.frames_in()) + " processed " +
           std::to_string(t.frames_processed()) + " lost " +
           std::to_string(d->telemetry.back().dds_samples_lost());
    }
    return s + "\n" + d->process->Log();
  }

  static std::string* online_path_;
  static std::string* offline_path_;
  static Model* online_;
  static Model* offline_;
};
std::string* ServeE2E::online_path_ = nullptr;
std::string* ServeE2E::offline_path_ = nullptr;
Model* ServeE2E::online_ = nullptr;
Model* ServeE2E::offline_ = nullptr;

const char* kBaseConfig = R"(
pipeline { workers: 2 max_points: 150000 idle_timeout_ms: 60000 }
telemetry_period_ms: 200
)";

TEST_F(ServeE2E, NativeFramesOneLabelEachInOrderEqualToTheEngineAndCleanShutdown) {
  Daemon d;
  StartDaemon(&d, kBaseConfig);
  const std::vector<std::string> ids = {"robot-1", "robot-2", "robot-3"};
  constexpr int kFrames = 15;
  std::map<std::string, std::vector<std::vector<float>>> sent;
  for (int s = 0; s < kFrames; ++s) {
    for (size_t i = 0; i < ids.size(); ++i) {
      sent[ids[i]].push_back(RandomPoints(static_cast<uint32_t>(1000 * i + s), 500 + 37 * s));
      Publish(&d, Frame(ids[i], s, sent[ids[i]].back()));
    }
  }
  // One LiDAR-sized frame: 120k points (1.4 MB) through the same path.
  sent["lidar"].push_back(RandomPoints(77, 120000));
  Publish(&d, Frame("lidar", 0, sent["lidar"].back()));
  for (const auto& id : ids) {
    ASSERT_TRUE(d.labels.Wait(id, kFrames))
        << id << ": " << d.labels.Of(id).size() << " labels; " << Diagnose(&d);
    const auto labels = d.labels.Of(id);
    const auto want = Reference(id, sent[id]);
    ASSERT_EQ(labels.size(), static_cast<size_t>(kFrames));
    for (int s = 0; s < kFrames; ++s) {
      EXPECT_EQ(labels[s].seq(), static_cast<uint64_t>(s));
      EXPECT_EQ(labels[s].status(), msg::STATUS_OK);
      EXPECT_EQ(labels[s].dropped_queue_full(), 0u);
      ExpectProbs(want[s], labels[s].action_probs());
      EXPECT_EQ(labels[s].points_in(), static_cast<uint32_t>(500 + 37 * s));
      const auto& lat = labels[s].latency();
      EXPECT_GT(lat.extract_ns(), 0u);
      EXPECT_GT(lat.temporal_ns(), 0u);
      EXPECT_LE(lat.extract_ns() + lat.temporal_ns(), lat.step_ns());
    }
  }
  ASSERT_TRUE(d.labels.Wait("lidar", 1)) << d.process->Log();
  ExpectProbs(Reference("lidar", sent["lidar"])[0], d.labels.Of("lidar")[0].action_probs());

  EXPECT_EQ(Stop(&d), 0) << d.process->Log();
  // Told at shutdown: every live stream gets an end-of-session label.
  for (const auto& id : ids) {
    ASSERT_TRUE(d.labels.Wait(id, kFrames + 1, 5000)) << id;
    EXPECT_EQ(d.labels.Of(id).back().status(), msg::STATUS_END_OF_SESSION_SHUTDOWN);
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  std::lock_guard lock(d.telemetry_mu);
  ASSERT_FALSE(d.telemetry.empty());
  const msg::Telemetry& last = d.telemetry.back();
  EXPECT_TRUE(last.final_report());
  EXPECT_EQ(last.total().frames_in(), ids.size() * kFrames + 1);
  EXPECT_EQ(last.total().frames_processed(), ids.size() * kFrames + 1);
  // Latency windows do not overlap: over all reports, each processed frame
  // is one end-to-end sample.
  uint64_t samples = 0;
  for (const auto& t : d.telemetry) samples += t.total().end_to_end().samples();
  EXPECT_EQ(samples, ids.size() * kFrames + 1);
}

Cloud MakeCloud(const std::vector<float>& xyz, uint32_t width, uint32_t height, uint32_t point_step,
                uint32_t x_offset, bool big, int64_t stamp_ns, const std::string& frame_id) {
  Cloud c;
  c.header().stamp().sec(static_cast<int32_t>(stamp_ns / 1'000'000'000));
  c.header().stamp().nanosec(static_cast<uint32_t>(stamp_ns % 1'000'000'000));
  c.header().frame_id(frame_id);
  c.width(width);
  c.height(height);
  c.point_step(point_step);
  c.row_step(width * point_step);
  c.is_bigendian(big);
  const char* names[] = {"x", "y", "z"};
  for (int k = 0; k < 3; ++k) {
    sensor_msgs::msg::dds_::PointField_ f;
    f.name(names[k]);
    f.offset(x_offset + 4 * k);
    f.datatype(7);
    f.count(1);
    c.fields().push_back(f);
  }
  if (x_offset >= 4) {  // an intensity field in front, as many drivers do
    sensor_msgs::msg::dds_::PointField_ f;
    f.name("intensity");
    f.offset(0);
    f.datatype(7);
    f.count(1);
    c.fields().push_back(f);
  }
  std::vector<uint8_t> data(static_cast<size_t>(c.row_step()) * height, 0);
  for (size_t i = 0; i < static_cast<size_t>(width) * height; ++i) {
    for (int k = 0; k < 3; ++k) {
      uint8_t b[4];
      std::memcpy(b, &xyz[3 * i + k], 4);
      for (int j = 0; j < 4; ++j)
        data[i * point_step + x_offset + 4 * k + j] = big ? b[3 - j] : b[j];
    }
  }
  c.data(std::move(data));
  return c;
}

TEST_F(ServeE2E, PointCloud2LayoutsGiveTheSameLabelsAsNativeFrames) {
  Daemon d;
  StartDaemon(&d, std::string(kBaseConfig) + "topics { pointcloud2: \"lidar/front\" }");
  ASSERT_TRUE(d.client->WaitForCloudReader("lidar/front", 15000));
  std::vector<std::vector<float>> frames;
  for (int t = 0; t < 4; ++t) frames.push_back(RandomPoints(500 + t, 24 * 16));
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (int i : {0, 5, 17, 100})
    frames[3][3 * i] = frames[3][3 * i + 1] = frames[3][3 * i + 2] = nan;
  const int64_t t0 = 1'700'000'000'000'000'000;
  const std::vector<Cloud> clouds = {
      MakeCloud(frames[0], 384, 1, 12, 0, false, t0, "base"),  // packed
      MakeCloud(frames[1], 384, 1, 32, 4, false, t0 + 1'000'000,
                "base"),                                                  // padded, intensity first
      MakeCloud(frames[2], 384, 1, 16, 0, true, t0 + 2'000'000, "base"),  // big-endian
      MakeCloud(frames[3], 24, 16, 16, 4, false, t0 + 3'000'000, "base"),  // organised, NaN returns
  };
  for (const Cloud& c : clouds) {
    ASSERT_TRUE(d.client->PublishCloud("lidar/front", c).ok());
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  ASSERT_TRUE(d.labels.Wait("lidar/front", 4)) << d.process->Log();
  const auto labels = d.labels.Of("lidar/front");
  const auto want = Reference("lidar/front", frames);
  for (int t = 0; t < 4; ++t) {
    EXPECT_EQ(labels[t].status(), msg::STATUS_OK) << labels[t].status_detail();
    EXPECT_EQ(labels[t].source_stamp_ns(), t0 + t * 1'000'000);
    ExpectProbs(want[t], labels[t].action_probs());
  }
  EXPECT_EQ(labels[3].points_invalid(), 4u);
  EXPECT_EQ(Stop(&d), 0);
}

TEST_F(ServeE2E, BadInputEachGetsAStatusAndOtherStreamsAreUnchanged) {
  Daemon d;
  StartDaemon(&d,
              "pipeline { workers: 2 max_points: 2000 max_stream_id_length: 16 }\n"
              "telemetry_period_ms: 200\n"
              "topics { pointcloud2: \"bad/cloud\" }");
  ASSERT_TRUE(d.client->WaitForCloudReader("bad/cloud", 15000));
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  std::vector<std::vector<float>> good;
  int good_seq = 0;
  auto good_frame = [&] {
    good.push_back(RandomPoints(900 + good_seq, 300));
    Publish(&d, Frame("good", good_seq++, good.back()));
  };
  good_frame();
  struct Bad {
    std::string id;
    std::vector<float> xyz;
    std::string expect;
  };
  const std::vector<Bad> bad = {
      {"nan", std::vector<float>(30, nan), "finite"},
      {"inf", {inf, 0, 0, 0, -inf, 0}, "finite"},
      {"empty", {}, "no point"},
      {"too-many", RandomPoints(1, 2001), "at most 2000"},
      {"", RandomPoints(2, 10), "stream id is empty"},
      {"a-stream-id-longer-than-16", RandomPoints(3, 10), "at most 16"},
  };
  for (const Bad& b : bad) {
    Publish(&d, Frame(b.id, 0, b.xyz));
    good_frame();
  }
  // A frame with some NaN points is accepted; the NaN points are counted.
  auto partly = RandomPoints(4, 100);
  for (int i = 0; i < 10; ++i) partly[3 * i] = nan;
  Publish(&d, Frame("partly-nan", 0, partly));
  for (const Bad& b : bad) {
    ASSERT_TRUE(d.labels.Wait(b.id, 1)) << "'" << b.id << "'\n" << d.process->Log();
    const auto l = d.labels.Of(b.id)[0];
    EXPECT_EQ(l.status(), msg::STATUS_INVALID_INPUT) << b.id;
    EXPECT_NE(l.status_detail().find(b.expect), std::string::npos)
        << b.id << ": " << l.status_detail();
  }
  ASSERT_TRUE(d.labels.Wait("partly-nan", 1));
  EXPECT_EQ(d.labels.Of("partly-nan")[0].status(), msg::STATUS_OK);
  EXPECT_EQ(d.labels.Of("partly-nan")[0].points_invalid(), 10u);

  // Malformed PointCloud2, stream id = topic "bad/cloud".
  std::vector<Cloud> clouds;
  const auto pts = RandomPoints(5, 64);
  int64_t stamp = 1'000'000'000;
  auto cloud = [&] { return MakeCloud(pts, 64, 1, 16, 0, false, stamp += 1000, "f"); };
  Cloud no_z = cloud();
  no_z.fields().erase(no_z.fields().begin() + 2);
  Cloud f64 = cloud();
  f64.fields()[0].datatype(8);
  Cloud small_step = cloud();
  small_step.point_step(8);
  Cloud short_data = cloud();
  short_data.data().resize(short_data.data().size() - 3);
  Cloud overflow = cloud();
  overflow.width(0x10000);
  overflow.height(0x10000);
  for (const Cloud* c : {&no_z, &f64, &small_step, &short_data, &overflow}) {
    ASSERT_TRUE(d.client->PublishCloud("bad/cloud", *c).ok());
    std::this_thread::sleep_for(std::chrono::milliseconds(3));
    good_frame();
  }
  ASSERT_TRUE(d.labels.Wait("bad/cloud", 5)) << d.process->Log();
  const char* expect[] = {"no field 'z'", "FLOAT64", "point_step", "bytes, expected",
                          "at most 2000"};
  const auto cl = d.labels.Of("bad/cloud");
  for (int i = 0; i < 5; ++i) {
    EXPECT_EQ(cl[i].status(), msg::STATUS_INVALID_INPUT);
    EXPECT_NE(cl[i].status_detail().find(expect[i]), std::string::npos) << cl[i].status_detail();
  }
  // Duplicate and out-of-order seq on a stream of its own.
  for (uint64_t s : {0, 1, 1, 2, 0}) Publish(&d, Frame("dup", s, RandomPoints(7, 50)));
  ASSERT_TRUE(d.labels.Wait("dup", 4));
  const auto dup = d.labels.Of("dup");
  EXPECT_EQ(dup[2].seq(), 2u);
  EXPECT_EQ(dup[2].dropped_duplicate(), 1u);
  EXPECT_EQ(dup[3].status(), msg::STATUS_SESSION_RESET_SEQ);

  // The good stream saw every one of its frames, equal to the engine alone.
  ASSERT_TRUE(d.labels.Wait("good", good.size())) << d.process->Log();
  const auto g = d.labels.Of("good");
  const auto want = Reference("good", good);
  ASSERT_EQ(g.size(), good.size());
  for (size_t i = 0; i < good.size(); ++i) ExpectProbs(want[i], g[i].action_probs());
  EXPECT_TRUE(d.process->running());
  // One rate-limited log line per kind: far fewer lines than bad frames.
  const std::string log = d.process->Log();
  EXPECT_NE(log.find("refused"), std::string::npos);
  EXPECT_LT(std::count(log.begin(), log.end(), '\n'), 40) << log;
  EXPECT_EQ(Stop(&d), 0) << log;
  std::lock_guard lock(d.telemetry_mu);
  EXPECT_EQ(d.telemetry.back().total().rejected_invalid(), bad.size() + 5);
}

TEST_F(ServeE2E, SessionCapFloodAndIdleEviction) {
  Daemon d;
  StartDaemon(&d, "pipeline { max_sessions: 3 idle_timeout_ms: 700 }\ntelemetry_period_ms: 100");
  Publish(&d, Frame("keep", 0, RandomPoints(1, 100)));
  // A flood of new stream ids: two fit under the cap, the rest are refused.
  for (int i = 0; i < 40; ++i)
    Publish(&d, Frame("flood-" + std::to_string(i), 0, RandomPoints(i, 50)));
  Publish(&d, Frame("keep", 1, RandomPoints(2, 100)));
  ASSERT_TRUE(d.labels.Wait("keep", 2)) << d.process->Log();
  int accepted = 0, refused = 0;
  for (int i = 0; i < 40; ++i) {
    const std::string id = "flood-" + std::to_string(i);
    ASSERT_TRUE(d.labels.Wait(id, 1)) << id;
    const auto st = d.labels.Of(id)[0].status();
    accepted += st == msg::STATUS_OK;
    refused += st == msg::STATUS_REJECTED_SESSION_LIMIT;
  }
  EXPECT_EQ(accepted, 2);
  EXPECT_EQ(refused, 38);
  // Idle eviction, told to the stream.
  ASSERT_TRUE(d.labels.Wait("keep", 3, 5000));
  EXPECT_EQ(d.labels.Of("keep")[2].status(), msg::STATUS_END_OF_SESSION_IDLE);
  EXPECT_EQ(d.labels.Of("keep")[2].seq(), 1u);
  // Slots are free again: a new stream is accepted.
  Publish(&d, Frame("late", 0, RandomPoints(3, 100)));
  ASSERT_TRUE(d.labels.Wait("late", 1));
  EXPECT_EQ(d.labels.Of("late")[0].status(), msg::STATUS_OK);
  EXPECT_EQ(Stop(&d), 0);
}

TEST_F(ServeE2E, BatchInlineAndHistoryRangeEqualTheOfflineForward) {
  Daemon d;
  StartDaemon(&d, kBaseConfig);
  std::vector<std::vector<float>> frames;
  for (int s = 0; s < 8; ++s) {
    frames.push_back(RandomPoints(300 + s, 400));
    Publish(&d, Frame("hist", s, frames.back()));
  }
  ASSERT_TRUE(d.labels.Wait("hist", 8));
  auto direct = [&](size_t from, size_t to) {
    std::vector<PointCloud> clouds;
    for (size_t i = from; i < to; ++i) {
      clouds.emplace_back(Eigen::Map<const PointCloud>(frames[i].data(), frames[i].size() / 3, 3));
    }
    SequenceOutput out;
    EXPECT_TRUE(offline_->Forward(clouds, {}, {1}, &out, 0).ok());
    return out;
  };
  auto expect_equal = [&](const SequenceOutput& want, const msg::BatchReply& got) {
    ASSERT_EQ(got.status(), msg::BATCH_OK) << got.status_detail();
    ASSERT_EQ(got.frames().size(), want.frames.size());
    for (size_t t = 0; t < want.frames.size(); ++t) {
      const auto& p = want.frames[t].action_probs;
      ExpectProbs(std::vector<float>(p.data(), p.data() + p.size()),
                  got.frames()[t].action_probs());
    }
    EXPECT_EQ(got.clip_label(), want.clip_label);
  };
  msg::BatchRequest inline_req;
  for (int s = 0; s < 8; ++s) {
    msg::BatchFrame f;
    f.seq(s);
    f.xyz(frames[s]);
    inline_req.frames().push_back(f);
  }
  msg::BatchReply reply;
  ASSERT_TRUE(d.client->Batch(inline_req, 20000, &reply).ok()) << d.process->Log();
  expect_equal(direct(0, 8), reply);

  msg::BatchRequest range;
  range.stream_id("hist");
  range.first_seq(2);
  range.last_seq(6);
  ASSERT_TRUE(d.client->Batch(range, 20000, &reply).ok());
  expect_equal(direct(2, 7), reply);
  EXPECT_EQ(reply.frames().front().seq(), 2u);

  range.stream_id("nobody");
  ASSERT_TRUE(d.client->Batch(range, 20000, &reply).ok());
  EXPECT_EQ(reply.status(), msg::BATCH_NOT_FOUND);
  EXPECT_EQ(Stop(&d), 0);
}

// The wiring of batch.step_rate: an offline model that records 15 Hz steps a
// 30 Hz stream's history range at that rate (the frames between are the
// mean of the steps around them, the last one the last step's, and the
// reply says so), and STEP_RATE_EVERY_FRAME steps them all.
TEST_F(ServeE2E, BatchHistoryOfAFasterStreamStepsAtTheOfflineModelsRate) {
  proto::ModelFile file;
  ASSERT_TRUE(ReadModelFile(*offline_path_, &file).ok());
  file.mutable_metadata()->set_frame_rate_hz(15);
  const std::string at15 = ::testing::TempDir() + "/offline_15hz.pn4d";
  ASSERT_TRUE(WriteModelFile(at15, file).ok());
  std::vector<std::vector<float>> frames;
  for (int s = 0; s < 8; ++s) frames.push_back(RandomPoints(700 + s, 300));
  auto direct = [&](const std::vector<size_t>& which) {
    std::vector<PointCloud> clouds;
    for (size_t i : which) {
      clouds.emplace_back(Eigen::Map<const PointCloud>(frames[i].data(), frames[i].size() / 3, 3));
    }
    SequenceOutput out;
    EXPECT_TRUE(offline_->Forward(clouds, {}, {1}, &out, 0).ok());
    return out;
  };
  auto probs = [](const Vec& v) { return std::vector<float>(v.data(), v.data() + v.size()); };
  for (const bool every_frame : {false, true}) {
    SCOPED_TRACE(every_frame);
    Daemon d;
    StartDaemon(&d,
                std::string(kBaseConfig) +
                    (every_frame ? "batch { step_rate: STEP_RATE_EVERY_FRAME }\n" : ""),
                false, 0, at15);
    for (int s = 0; s < 8; ++s) {
      msg::PointFrame f = Frame("fast", s, frames[s]);
      f.source_stamp_ns(1'000'000'000 + static_cast<int64_t>(s) * 33'333'333);  // 30 Hz
      Publish(&d, f);
    }
    ASSERT_TRUE(d.labels.Wait("fast", 8));
    msg::BatchRequest range;
    range.stream_id("fast");
    range.first_seq(2);
    range.last_seq(7);
    msg::BatchReply reply;
    ASSERT_TRUE(d.client->Batch(range, 20000, &reply).ok()) << d.process->Log();
    ASSERT_EQ(reply.status(), msg::BATCH_OK) << reply.status_detail();
    ASSERT_EQ(reply.frames().size(), 6u);
    if (every_frame) {
      const SequenceOutput all = direct({2, 3, 4, 5, 6, 7});
      for (size_t t = 0; t < 6; ++t) {
        ExpectProbs(probs(all.frames[t].action_probs), reply.frames()[t].action_probs());
      }
      EXPECT_EQ(reply.status_detail(), "");
    } else {
      const SequenceOutput steps = direct({2, 4, 6});
      EXPECT_NE(reply.status_detail().find("stepped 3 of 6 frames, at the 15 Hz"),
                std::string::npos)
          << reply.status_detail();
      for (size_t k = 0; k < 3; ++k) {
        ExpectProbs(probs(steps.frames[k].action_probs), reply.frames()[2 * k].action_probs());
        const Vec between =
            k + 1 < 3
                ? Vec(0.5f * steps.frames[k].action_probs + 0.5f * steps.frames[k + 1].action_probs)
                : steps.frames[k].action_probs;
        const auto& got = reply.frames()[2 * k + 1].action_probs();
        ASSERT_EQ(got.size(), static_cast<size_t>(between.size()));
        for (int c = 0; c < between.size(); ++c) EXPECT_NEAR(got[c], between[c], 1e-5f) << k;
      }
      EXPECT_EQ(reply.clip_label(), steps.clip_label);
    }
    EXPECT_EQ(Stop(&d), 0);
  }
}

// The recording store end to end: a recording pn4d-serve answers a request
// for a stream's store range in chunks, each label equal to the offline
// model's windows over the clouds the store holds (read back here with the
// bag reader); then kill -9: the store opens with every frame committed
// before the kill, and a new pn4d-serve on the same store answers the same
// request with the same labels.
TEST_F(ServeE2E, StoreRangeBatchIsChunkedAndSurvivesKillNine) {
  const std::string store_dir =
      ::testing::TempDir() + "/store_e2e_" + std::to_string(testing::TestDomain());
  std::filesystem::remove_all(store_dir);
  const std::string config = std::string(kBaseConfig) + "recording { enabled: true dir: \"" +
                             store_dir +
                             "\" }\nbatch { chunk_frames: 64 window: 128 overlap: 32 }\n";
  const int n = 300;
  auto request = [&](Daemon* d, uint64_t first, uint64_t last, std::vector<msg::BatchReply>* got) {
    msg::BatchRequest req;
    req.stream_id("rec");
    req.source(msg::BATCH_SOURCE_STORE);
    req.first_seq(first);
    req.last_seq(last);
    got->clear();
    const Status st =
        d->client->BatchChunks(req, 30000, [&](const msg::BatchReply& c) { got->push_back(c); });
    ASSERT_TRUE(st.ok()) << st.ToString() << "\n" << d->process->Log();
    ASSERT_FALSE(got->empty());
    ASSERT_EQ(got->back().status(), msg::BATCH_OK) << got->back().status_detail();
  };
  auto labels_of = [](const std::vector<msg::BatchReply>& chunks) {
    std::vector<msg::BatchFrameLabel> out;
    for (const auto& c : chunks) out.insert(out.end(), c.frames().begin(), c.frames().end());
    return out;
  };
  // The store's clouds of stream "rec", in order, read as any bag reader would.
  auto stored_clouds = [&] {
    std::unique_ptr<datasets::Rosbag2Reader> bag;
    EXPECT_TRUE(datasets::Rosbag2Reader::Open(store_dir, &bag).ok());
    std::vector<PointCloud> clouds;
    const datasets::BagTopic* t = bag ? bag->FindTopic("/pn4d_store/rec/points") : nullptr;
    if (t == nullptr) return clouds;
    datasets::BagReadFilter f;
    f.topic_ids = {t->id};
    EXPECT_TRUE(bag->Read(f,
                          [&](const datasets::BagMessage& m) {
                            datasets::RosPointCloud2 c;
                            PN4D_RETURN_IF_ERROR(
                                datasets::DeserializePointCloud2(m.data.data(), m.data.size(), &c));
                            PointCloud xyz;
                            PN4D_RETURN_IF_ERROR(datasets::XyzFromPointCloud2(c, &xyz));
                            clouds.push_back(std::move(xyz));
                            return Status::Ok();
                          })
                    .ok());
    return clouds;
  };

  std::vector<msg::BatchReply> before;
  {
    Daemon d;
    StartDaemon(&d, config);
    for (int s = 0; s < n; ++s) Publish(&d, Frame("rec", s, RandomPoints(4000 + s, 300)));
    ASSERT_TRUE(d.labels.Wait("rec", n)) << Diagnose(&d);
    // A partial batch commits 200 ms after its first message.
    std::this_thread::sleep_for(std::chrono::milliseconds(800));
    request(&d, 0, n - 1, &before);
    const std::vector<msg::BatchFrameLabel> labels = labels_of(before);
    ASSERT_EQ(labels.size(), static_cast<size_t>(n));
    for (int t = 0; t < n; ++t) ASSERT_EQ(labels[t].seq(), static_cast<uint64_t>(t));
    EXPECT_TRUE(before.front().frames().empty());  // chunk 0: the total, before any label
    EXPECT_EQ(before.front().frames_total(), static_cast<uint64_t>(n));
    for (size_t c = 0; c < before.size(); ++c) {
      EXPECT_EQ(before[c].chunk(), c);
      EXPECT_LE(before[c].frames().size(), 64u);
      EXPECT_EQ(before[c].final_chunk(), c + 1 == before.size());
    }
    // The reference: the offline model's windows over the stored clouds.
    const std::vector<PointCloud> clouds = stored_clouds();
    ASSERT_EQ(clouds.size(), static_cast<size_t>(n));
    WindowOptions wo;
    wo.window = 128;
    wo.overlap = 32;
    std::unique_ptr<WindowedForward> windows;
    ASSERT_TRUE(WindowedForward::Create(offline_, wo, &windows).ok());
    for (const PointCloud& c : clouds) {
      ASSERT_TRUE(windows->Push(c.data(), static_cast<int>(c.rows())).ok());
    }
    ASSERT_TRUE(windows->Finish().ok());
    std::vector<FrameOutput> want;
    windows->TakeReady(&want);
    ASSERT_EQ(want.size(), static_cast<size_t>(n));
    for (int t = 0; t < n; ++t) {
      const auto& p = want[t].action_probs;
      ExpectProbs(std::vector<float>(p.data(), p.data() + p.size()), labels[t].action_probs());
    }
    // A range that fits one pass is the plain offline Forward.
    std::vector<msg::BatchReply> part;
    request(&d, 100, 189, &part);
    SequenceOutput one_pass;
    ASSERT_TRUE(
        offline_->Forward({clouds.begin() + 100, clouds.begin() + 190}, {}, {1}, &one_pass, 0)
            .ok());
    const std::vector<msg::BatchFrameLabel> part_labels = labels_of(part);
    ASSERT_EQ(part_labels.size(), 90u);
    for (size_t t = 0; t < 90; ++t) {
      const auto& p = one_pass.frames[t].action_probs;
      ExpectProbs(std::vector<float>(p.data(), p.data() + p.size()), part_labels[t].action_probs());
    }
    EXPECT_EQ(part.back().clip_label(), one_pass.clip_label);
    EXPECT_EQ(d.process->Stop(SIGKILL, 5000), -1);
  }
  // After kill -9: the store opens and holds every frame committed before.
  EXPECT_EQ(stored_clouds().size(), static_cast<size_t>(n));
  {
    Daemon d;
    StartDaemon(&d, config);
    std::vector<msg::BatchReply> after;
    request(&d, 0, n - 1, &after);
    const auto a = labels_of(after), b = labels_of(before);
    ASSERT_EQ(a.size(), b.size());
    for (size_t t = 0; t < a.size(); ++t) {
      ASSERT_EQ(a[t].action_probs(), b[t].action_probs()) << "frame " << t;
    }
    EXPECT_EQ(Stop(&d), 0);
  }
  std::filesystem::remove_all(store_dir);
}

// Batch work runs on its own niced threads: while a large offline request is
// in flight, an online stream keeps being labelled in order, its ring never
// overflows (no frame dropped, so queue wait stays below ring_capacity
// frames), and labels keep arriving before the batch reply does. Phase 1 is
// the same stream without batch load, the baseline.
TEST_F(ServeE2E, BatchWorkDoesNotStarveOnlineStreams) {
  Daemon d;
  StartDaemon(&d, R"(
pipeline { workers: 1 ring_capacity: 16 idle_timeout_ms: 60000 }
batch { workers: 1 max_frames: 1024 }
telemetry_period_ms: 200
)");
  auto publish_paced = [&](uint64_t seq) {
    Publish(&d, Frame("online", seq, RandomPoints(9000 + static_cast<uint32_t>(seq), 400)));
    std::this_thread::sleep_for(std::chrono::milliseconds(7));  // ~100 Hz with Publish's 3 ms
  };
  constexpr uint64_t kBaseline = 30;
  for (uint64_t s = 0; s < kBaseline; ++s) publish_paced(s);
  ASSERT_TRUE(d.labels.Wait("online", kBaseline)) << Diagnose(&d);

  msg::BatchRequest big;
  for (int t = 0; t < 1024; ++t) {
    msg::BatchFrame f;
    f.seq(static_cast<uint64_t>(t));
    f.xyz(RandomPoints(20000 + t, 256));
    big.frames().push_back(std::move(f));
  }
  std::atomic<bool> replied{false};
  size_t labels_before_reply = 0;
  Status batch_status;
  msg::BatchReply reply;
  std::thread batch([&] {
    batch_status = d.client->Batch(big, 120000, &reply);
    labels_before_reply = d.labels.Of("online").size();
    replied.store(true);
  });
  uint64_t seq = kBaseline;
  // Bounded in case the reply never comes (then the batch assertions fail).
  while (!replied.load() && seq < kBaseline + 12000) publish_paced(seq++);
  batch.join();
  const uint64_t sent = seq;

  ASSERT_TRUE(batch_status.ok()) << batch_status.ToString() << d.process->Log();
  EXPECT_EQ(reply.status(), msg::BATCH_OK) << reply.status_detail();
  EXPECT_EQ(reply.frames().size(), 1024u);
  ASSERT_TRUE(d.labels.Wait("online", sent))
      << d.labels.Of("online").size() << " of " << sent << " labels; " << Diagnose(&d);
  const auto labels = d.labels.Of("online");
  ASSERT_EQ(labels.size(), sent);
  uint64_t baseline_wait = 0, loaded_wait = 0;
  for (uint64_t s = 0; s < sent; ++s) {
    EXPECT_EQ(labels[s].seq(), s);
    EXPECT_EQ(labels[s].status(), msg::STATUS_OK);
    EXPECT_EQ(labels[s].dropped_queue_full(), 0u) << "seq " << s;
    uint64_t& worst = s < kBaseline ? baseline_wait : loaded_wait;
    worst = std::max(worst, labels[s].latency().queue_wait_ns());
  }
  // Online frames sent while the batch ran were labelled before its reply.
  EXPECT_GT(labels_before_reply, kBaseline) << "sent " << sent;
  std::printf(
      "online frames during batch: %llu sent, %zu labelled before the reply; max queue "
      "wait %.3f ms without batch, %.3f ms with; batch compute %.1f ms\n",
      static_cast<unsigned long long>(sent - kBaseline), labels_before_reply - kBaseline,
      baseline_wait / 1e6, loaded_wait / 1e6, reply.compute_ns() / 1e6);
  EXPECT_EQ(Stop(&d), 0);
}

// Online accuracy over DDS equals the engine's: `pn4d replay`'s code sends
// Synth4D episodes through the daemon; per-frame labels, and so the accuracy
// against ground truth, equal Model::Step on the same frames seeded as the
// service seeds a stream (StreamSeed(stream id), docs/topics.md).
TEST_F(ServeE2E, ReplayedSynth4DLabelsAndAccuracyEqualTheEngine) {
  Daemon d;
  StartDaemon(&d, kBaseConfig, false, /*domain_offset=*/2);
  clients::ClientOptions co;
  co.domain_id = d.domain;
  co.profiles_file = testing::ProfilesFile();
  co.profile = "pn4d_shm";
  std::unique_ptr<Client> robot_client;
  ASSERT_TRUE(Client::Create(co, &robot_client).ok());
  clients::ReplayOptions opt;
  opt.robots = 2;
  opt.rate_hz = 40;
  opt.episodes_per_robot = 1;
  opt.first_episode = 3;
  opt.stream_prefix = "acc-";
  opt.synth.frames = 20;
  opt.synth.points = 512;
  opt.trailing_wait_ms = 10000;
  clients::ReplayReport report;
  ASSERT_TRUE(clients::RunReplay(robot_client.get(), opt, {}, &report).ok()) << d.process->Log();
  ASSERT_EQ(report.total.frames_sent, 40);
  ASSERT_EQ(report.total.labelled_ok, 40) << Diagnose(&d);

  std::unique_ptr<datasets::Synth4D> synth;
  ASSERT_TRUE(datasets::Synth4D::Create(opt.synth, &synth).ok());
  for (int r = 0; r < opt.robots; ++r) {
    const std::string id = opt.stream_prefix + std::to_string(r);
    datasets::Episode ep;
    ASSERT_TRUE(synth->Generate(opt.first_episode + r, &ep).ok());
    OnlineSession session = online_->NewSession(StreamSeed(id));
    ASSERT_TRUE(d.labels.Wait(id, ep.frames.size()));
    const auto labels = d.labels.Of(id);
    int64_t correct = 0;
    for (size_t t = 0; t < ep.frames.size(); ++t) {
      FrameOutput out;
      ASSERT_TRUE(online_
                      ->Step(&session, ep.frames[t].data(), static_cast<int>(ep.frames[t].rows()),
                             {}, {1}, &out)
                      .ok());
      correct += out.action_label == ep.action_labels[t];
      ASSERT_EQ(labels[t].seq(), t);
      EXPECT_EQ(labels[t].action_label(), out.action_label) << id << " frame " << t;
      ExpectProbs(std::vector<float>(out.action_probs.data(),
                                     out.action_probs.data() + out.action_probs.size()),
                  labels[t].action_probs());
    }
    const auto row =
        std::find_if(report.streams.begin(), report.streams.end(),
                     [&](const clients::StreamReplayStats& s) { return s.stream_id == id; });
    ASSERT_NE(row, report.streams.end());
    EXPECT_EQ(row->correct, correct) << id;
    EXPECT_EQ(row->labelled_ok, static_cast<int64_t>(ep.frames.size()));
  }
  EXPECT_EQ(Stop(&d), 0);
}

TEST_F(ServeE2E, RosNamingServesRosTopicsAndTypeNames) {
  Daemon d;
  StartDaemon(&d, kBaseConfig, /*ros_naming=*/true, /*domain_offset=*/1);
  EXPECT_EQ(d.client->names().labels.topic, "rt/pn4d/labels");
  EXPECT_EQ(d.client->names().labels.type, "pn4d_msgs::msg::dds_::FrameLabels_");
  Publish(&d, Frame("ros-robot", 0, RandomPoints(1, 200)));
  ASSERT_TRUE(d.labels.Wait("ros-robot", 1)) << d.process->Log();
  EXPECT_EQ(d.labels.Of("ros-robot")[0].status(), msg::STATUS_OK);
  EXPECT_EQ(Stop(&d), 0);
}

// The shipped config names the trainer's models, which a checkout may lack:
// a model that cannot be loaded exits 2 with one line naming the config
// field and the file. `--model` replaces the online/offline pair, so the
// config's (here missing) offline model is not loaded next to it.
TEST_F(ServeE2E, MissingModelIsNamedAndModelFlagReplacesThePair) {
  const std::string dir = ::testing::TempDir();
  const std::string cfg = dir + "/missing_models.textproto";
  std::ofstream(cfg) << "model: \"" << dir << "/no_online.pn4d\"\noffline_model: \"" << dir
                     << "/no_offline.pn4d\"\ndds_profiles_file: \"" << testing::ProfilesFile()
                     << "\"\ndds_participant_profile: \"pn4d_shm\"\ndomain_id: "
                     << testing::TestDomain() + 3 << "\n";
  {
    testing::ServeProcess p({"--config", cfg}, dir + "/missing_model.log");
    for (int i = 0; i < 500 && p.running(); ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    ASSERT_FALSE(p.running());
    EXPECT_EQ(p.exit_code(), 2);
    const std::string log = p.Log();
    EXPECT_NE(log.find("`model`"), std::string::npos) << log;
    EXPECT_NE(log.find(dir + "/no_online.pn4d"), std::string::npos) << log;
    EXPECT_NE(log.find("no such file"), std::string::npos) << log;
  }
  {
    testing::ServeProcess p(
        {"--config", cfg, "--offline-model", dir + "/no_offline.pn4d", "--model", *online_path_},
        dir + "/missing_offline.log");
    for (int i = 0; i < 500 && p.running(); ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    ASSERT_FALSE(p.running());
    EXPECT_EQ(p.exit_code(), 2);
    EXPECT_NE(p.Log().find("`offline_model`"), std::string::npos) << p.Log();
  }
  testing::ServeProcess p({"--config", cfg, "--model", *online_path_}, dir + "/pair.log");
  bool ready = false;
  for (int i = 0; i < 1500 && p.running() && !ready; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
    ready = p.Log().find("ready") != std::string::npos;
  }
  ASSERT_TRUE(ready) << p.Log();
  EXPECT_EQ(p.Stop(SIGINT, 15000), 0) << p.Log();
}

TEST_F(ServeE2E, InvalidConfigExitsNonZeroNamingTheField) {
  const std::string cfg = ::testing::TempDir() + "/bad.textproto";
  std::ofstream(cfg) << "model: \"x\"\npipeline { ring_capacity: -1 }\n";
  testing::ServeProcess p({"--config", cfg}, ::testing::TempDir() + "/bad.log");
  for (int i = 0; i < 200 && p.running(); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  EXPECT_FALSE(p.running());
  EXPECT_EQ(p.exit_code(), 2);
  EXPECT_NE(p.Log().find("pipeline.ring_capacity"), std::string::npos) << p.Log();
}

}  // namespace
}  // namespace pn4d::service
