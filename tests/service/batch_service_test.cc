// The batch endpoint without DDS: replies against the offline model's
// forward run directly on the same frames.
#include "service/batch_service.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <mutex>
#include <random>
#include <thread>

#include "datasets/ros_cdr.h"
#include "datasets/rosbag2_sqlite.h"
#include "engine/step_rate.h"
#include "engine/windowed_forward.h"
#include "service/recording_store.h"
#include "tests/service/test_model.h"

namespace pn4d::service {
namespace {

class NullLabels : public LabelSink {
 public:
  bool PublishLabel(const msg::FrameLabels&) override {
    ++labels;
    return true;
  }
  std::atomic<int> labels{0};
};

class Replies : public BatchReplySink {
 public:
  bool PublishReply(const msg::BatchReply& r) override {
    std::lock_guard lock(mu);
    replies.push_back(r);
    return true;
  }
  std::mutex mu;
  std::vector<msg::BatchReply> replies;
};

using testing::RandomPoints;

class BatchServiceTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    online_ = testing::LoadModel(testing::WriteRandomModel("tiny", false, 3)).release();
    offline_ = testing::LoadModel(testing::WriteRandomModel("tiny", true, 3)).release();
  }
  static void TearDownTestSuite() {
    delete online_;
    delete offline_;
  }
  SequenceOutput Direct(const std::vector<std::vector<float>>& frames) {
    std::vector<PointCloud> clouds;
    for (const auto& f : frames) {
      clouds.emplace_back(Eigen::Map<const PointCloud>(f.data(), f.size() / 3, 3));
    }
    SequenceOutput out;
    EXPECT_TRUE(offline_->Forward(clouds, {}, {1}, &out, 0).ok());
    return out;
  }
  void ExpectEqual(const SequenceOutput& want, const msg::BatchReply& got) {
    ASSERT_EQ(got.status(), msg::BATCH_OK) << got.status_detail();
    ASSERT_EQ(got.frames().size(), want.frames.size());
    for (size_t t = 0; t < want.frames.size(); ++t) {
      EXPECT_EQ(got.frames()[t].action_label(), want.frames[t].action_label);
      ASSERT_EQ(got.frames()[t].action_probs().size(),
                static_cast<size_t>(want.frames[t].action_probs.size()));
      for (int k = 0; k < want.frames[t].action_probs.size(); ++k) {
        EXPECT_NEAR(got.frames()[t].action_probs()[k], want.frames[t].action_probs[k], 1e-6f);
      }
    }
    EXPECT_EQ(got.clip_label(), want.clip_label);
  }
  // Ten frames of stream "robot", seq 0..9, into `pipeline`'s history,
  // stamped every `stamp_step_ns` (0: unstamped); returns their points.
  static std::vector<std::vector<float>> FillHistory(Pipeline* pipeline, NullLabels* labels,
                                                     uint32_t seed, int64_t stamp_step_ns) {
    std::vector<std::vector<float>> sent;
    for (uint32_t s = 0; s < 10; ++s) {
      auto f = std::make_unique<Frame>();
      f->stream_id = "robot";
      f->seq = s;
      if (stamp_step_ns > 0) f->source_stamp_ns = 1'000'000'000 + s * stamp_step_ns;
      f->xyz = RandomPoints(seed + s, 300);
      sent.push_back(f->xyz);
      pipeline->Submit(std::move(f));
    }
    for (int i = 0; i < 500 && labels->labels.load() < 10; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return sent;
  }
  // A request for stream "robot"'s history, seq [first, last].
  static msg::BatchRequest HistoryRequest(uint64_t first, uint64_t last) {
    msg::BatchRequest req;
    req.request_id("h");
    req.stream_id("robot");
    req.first_seq(first);
    req.last_seq(last);
    return req;
  }
  static Model* online_;
  static Model* offline_;
  RateLimitedLog log_{1'000'000'000};
};
Model* BatchServiceTest::online_ = nullptr;
Model* BatchServiceTest::offline_ = nullptr;

TEST_F(BatchServiceTest, InlineFramesEqualTheOfflineForward) {
  BatchService batch(offline_, BatchOptions(), nullptr, nullptr, &log_);
  msg::BatchRequest req;
  req.request_id("r1");
  std::vector<std::vector<float>> frames;
  for (uint32_t t = 0; t < 6; ++t) {
    frames.push_back(RandomPoints(t, 200 + 10 * t));
    msg::BatchFrame f;
    f.seq(100 + t);
    f.xyz(frames.back());
    req.frames().push_back(f);
  }
  msg::BatchReply reply;
  batch.Handle(req, &reply);
  ExpectEqual(Direct(frames), reply);
  EXPECT_EQ(reply.frames()[2].seq(), 102u);
  EXPECT_EQ(reply.request_id(), "r1");
}

TEST_F(BatchServiceTest, HistoryRangeEqualsTheOfflineForwardOnThoseFrames) {
  NullLabels labels;
  PipelineOptions po;
  po.workers = 1;
  po.ring_capacity = 16;  // all ten frames fit: none dropped
  Pipeline pipeline(*online_, po, &labels, &log_);
  pipeline.Start();
  const std::vector<std::vector<float>> sent = FillHistory(&pipeline, &labels, 50, 0);
  BatchService batch(offline_, BatchOptions(), &pipeline, nullptr, &log_);
  msg::BatchRequest req = HistoryRequest(3, 8);
  msg::BatchReply reply;
  batch.Handle(req, &reply);
  ExpectEqual(Direct({sent.begin() + 3, sent.begin() + 9}), reply);
  EXPECT_EQ(reply.frames().front().seq(), 3u);
  req.first_seq(0);
  req.last_seq(20);
  batch.Handle(req, &reply);
  EXPECT_EQ(reply.status(), msg::BATCH_NOT_FOUND);
}

// A 30 Hz stream's history, for a model trained at 15 Hz: every other
// frame steps the offline model, the ones between are the mean of the two
// steps around them; inline frames (no stamps) all step.
TEST_F(BatchServiceTest, StampedHistoryStepsAtTheModelRateInlineFramesAllStep) {
  NullLabels labels;
  PipelineOptions po;
  po.workers = 1;
  po.ring_capacity = 16;
  Pipeline pipeline(*online_, po, &labels, &log_);
  pipeline.Start();
  // 30 Hz.
  const std::vector<std::vector<float>> sent = FillHistory(&pipeline, &labels, 70, 33'333'333);
  BatchOptions o;
  o.step_period_ns = StepRateGate::PeriodNs(15);
  BatchService batch(offline_, o, &pipeline, nullptr, &log_);
  msg::BatchRequest req = HistoryRequest(3, 8);
  msg::BatchReply reply;
  batch.Handle(req, &reply);
  ASSERT_EQ(reply.status(), msg::BATCH_OK) << reply.status_detail();
  ASSERT_EQ(reply.frames().size(), 6u);
  EXPECT_NE(reply.status_detail().find("stepped 3 of 6 frames, at the 15 Hz"), std::string::npos)
      << reply.status_detail();
  const SequenceOutput steps = Direct({sent[3], sent[5], sent[7]});
  for (size_t k = 0; k < 3; ++k) {
    const auto& stepped = reply.frames()[2 * k];
    EXPECT_EQ(stepped.seq(), 3 + 2 * k);
    EXPECT_EQ(stepped.action_label(), steps.frames[k].action_label);
    const auto& between = reply.frames()[2 * k + 1];
    // The last frame follows the last step: its vector.
    const Vec want =
        k + 1 < 3
            ? Vec(0.5f * steps.frames[k].action_probs + 0.5f * steps.frames[k + 1].action_probs)
            : steps.frames[k].action_probs;
    ASSERT_EQ(between.action_probs().size(), static_cast<size_t>(want.size()));
    for (int c = 0; c < want.size(); ++c) {
      EXPECT_NEAR(between.action_probs()[c], want[c], 1e-5f) << k;
    }
  }
  EXPECT_EQ(reply.clip_label(), steps.clip_label);

  // The same range with every frame stepping, and inline frames.
  BatchService every(offline_, BatchOptions(), &pipeline, nullptr, &log_);
  every.Handle(req, &reply);
  ExpectEqual(Direct({sent.begin() + 3, sent.begin() + 9}), reply);
  EXPECT_EQ(reply.status_detail(), "");
  msg::BatchRequest inline_req;
  inline_req.request_id("i");
  for (uint32_t t = 3; t < 9; ++t) {
    msg::BatchFrame f;
    f.seq(t);
    f.xyz(sent[t]);
    inline_req.frames().push_back(f);
  }
  batch.Handle(inline_req, &reply);
  ExpectEqual(Direct({sent.begin() + 3, sent.begin() + 9}), reply);
}

TEST_F(BatchServiceTest, MalformedRequestsGetAStatus) {
  BatchOptions o;
  o.max_frames = 3;
  BatchService batch(offline_, o, nullptr, nullptr, &log_);
  msg::BatchReply reply;
  msg::BatchRequest none;
  none.request_id("a");
  batch.Handle(none, &reply);
  EXPECT_EQ(reply.status(), msg::BATCH_INVALID_REQUEST);
  msg::BatchRequest too_many;
  too_many.request_id("b");
  too_many.frames().resize(4);
  batch.Handle(too_many, &reply);
  EXPECT_EQ(reply.status(), msg::BATCH_INVALID_REQUEST);
  EXPECT_NE(reply.status_detail().find("batch.max_frames"), std::string::npos);
  msg::BatchRequest empty_frame;
  empty_frame.request_id("c");
  empty_frame.frames().resize(1);
  batch.Handle(empty_frame, &reply);
  EXPECT_EQ(reply.status(), msg::BATCH_INVALID_REQUEST);
  EXPECT_NE(reply.status_detail().find("frame 0"), std::string::npos);
  BatchService no_model(nullptr, o, nullptr, nullptr, &log_);
  no_model.Handle(none, &reply);
  EXPECT_EQ(reply.status(), msg::BATCH_NO_OFFLINE_MODEL);
}

TEST_F(BatchServiceTest, FullQueueAnswersBusy) {
  Replies replies;
  BatchOptions o;
  o.queue_capacity = 2;
  BatchService batch(offline_, o, nullptr, &replies, &log_);  // not started: nothing drains
  for (int i = 0; i < 5; ++i) {
    msg::BatchRequest r;
    std::string id = "q";
    id += std::to_string(i);
    r.request_id(id);
    batch.Submit(r);
  }
  {
    std::lock_guard lock(replies.mu);
    ASSERT_EQ(replies.replies.size(), 3u);
    for (const auto& r : replies.replies) EXPECT_EQ(r.status(), msg::BATCH_BUSY);
  }
  EXPECT_EQ(batch.queue_depth(), 2u);
  batch.Stop();  // the two queued are answered too
  std::lock_guard lock(replies.mu);
  EXPECT_EQ(replies.replies.size(), 5u);
}

// A recording store as the service writes it (service/recording_store.h):
// stream `id`'s frames as N-point clouds and their labels, each pair under
// one message timestamp. Frame t has seq first_seq + t, source stamp
// 100 ms x seq, and its clouds are kept in `clouds`.
struct StoreFixture {
  std::string dir;
  std::vector<PointCloud> clouds;

  StoreFixture(const std::string& name, const std::string& id, int frames, int num_points,
               uint64_t first_seq = 0) {
    dir = ::testing::TempDir() + "/" + name + "_" + std::to_string(getpid());
    std::filesystem::remove_all(dir);
    std::unique_ptr<datasets::Rosbag2Writer> bag;
    datasets::BagWriterOptions bo;
    bo.batch_messages = 4096;
    EXPECT_TRUE(datasets::Rosbag2Writer::Create(dir, bo, &bag).ok());
    int64_t points_topic = 0, labels_topic = 0;
    const std::string prefix = StoreTopicPrefix(id);
    EXPECT_TRUE(bag->AddTopic(prefix + "/points", datasets::kPointCloud2Type,
                              datasets::OfferedQosYaml(datasets::BagQos::kSensorData),
                              &points_topic)
                    .ok());
    EXPECT_TRUE(bag->AddTopic(prefix + "/labels", datasets::kFrameLabelsType,
                              datasets::OfferedQosYaml(datasets::BagQos::kReliable), &labels_topic)
                    .ok());
    for (int t = 0; t < frames; ++t) {
      const std::vector<float> xyz = testing::RandomPoints(7000 + t, num_points);
      clouds.emplace_back(Eigen::Map<const PointCloud>(xyz.data(), num_points, 3));
      const uint64_t seq = first_seq + static_cast<uint64_t>(t);
      const int64_t stamp = static_cast<int64_t>(seq) * 100'000'000;
      const int64_t received = 1'700'000'000'000'000'000 + int64_t{t} * 1'000'000;
      datasets::RosFrameLabels l;
      l.stream_id = id;
      l.seq = seq;
      l.source_stamp_ns = stamp;
      l.frame_index = static_cast<uint64_t>(t);
      l.stepped = true;
      EXPECT_TRUE(bag->Write(points_topic, received,
                             datasets::SerializePointCloud2(
                                 datasets::PointCloud2FromXyz(clouds.back(), id, stamp)))
                      .ok());
      EXPECT_TRUE(bag->Write(labels_topic, received, datasets::SerializeFrameLabels(l)).ok());
    }
    EXPECT_TRUE(bag->Close().ok());
  }
  ~StoreFixture() { std::filesystem::remove_all(dir); }
};

// Runs `req` and checks the chunk protocol on the way: chunks numbered
// 0, 1, ... with at most `chunk_frames` labels each, progress that adds up,
// only the last one final. Returns the chunks.
std::vector<msg::BatchReply> RunChunked(const BatchService& batch, const msg::BatchRequest& req,
                                        size_t chunk_frames) {
  std::vector<msg::BatchReply> chunks;
  uint64_t done = 0;
  batch.Run(req, [&](const msg::BatchReply& c) {
    EXPECT_EQ(c.chunk(), chunks.size());
    EXPECT_FALSE(!chunks.empty() && chunks.back().final_chunk()) << "a chunk after the final one";
    EXPECT_LE(c.frames().size(), chunk_frames);
    done += c.frames().size();
    EXPECT_EQ(c.frames_done(), done);
    EXPECT_GE(c.frames_total(), c.frames_done());
    chunks.push_back(c);
  });
  EXPECT_FALSE(chunks.empty());
  if (!chunks.empty()) {
    EXPECT_TRUE(chunks.back().final_chunk());
  }
  return chunks;
}

void ExpectSameFrame(const FrameOutput& want, const msg::BatchFrameLabel& got, size_t t) {
  ASSERT_EQ(got.action_label(), want.action_label) << "frame " << t;
  ASSERT_EQ(got.action_probs().size(), static_cast<size_t>(want.action_probs.size()));
  for (int k = 0; k < want.action_probs.size(); ++k) {
    // Bit-identical: the same windows over the same points.
    ASSERT_EQ(got.action_probs()[k], want.action_probs[k]) << "frame " << t << " class " << k;
  }
}

TEST_F(BatchServiceTest, StoreRangeOfTenThousandFramesOneLabelEachInChunks) {
  const int n = 10000;
  const int points = offline_->config().num_points();
  StoreFixture store("store10k", "robot-7", n, points);
  BatchOptions o;
  o.store_dir = store.dir;
  o.chunk_frames = 300;
  o.window = 512;
  o.overlap = 128;
  BatchService batch(offline_, o, nullptr, nullptr, &log_);
  msg::BatchRequest req;
  req.request_id("long");
  req.stream_id("robot-7");
  req.source(msg::BATCH_SOURCE_STORE);
  req.first_seq(0);
  req.last_seq(n - 1);
  const std::vector<msg::BatchReply> chunks = RunChunked(batch, req, 300);
  ASSERT_EQ(chunks.back().status(), msg::BATCH_OK) << chunks.back().status_detail();
  // Chunk 0 announces the total before any label is ready.
  EXPECT_TRUE(chunks.front().frames().empty());
  EXPECT_EQ(chunks.front().frames_total(), static_cast<uint64_t>(n));
  std::vector<msg::BatchFrameLabel> labels;
  for (const auto& c : chunks) labels.insert(labels.end(), c.frames().begin(), c.frames().end());
  ASSERT_EQ(labels.size(), static_cast<size_t>(n));
  for (int t = 0; t < n; ++t) ASSERT_EQ(labels[t].seq(), static_cast<uint64_t>(t));
  EXPECT_GE(chunks.size(), static_cast<size_t>(n / 300 + 1));

  // The independent reference: the windowed forward run here over the same
  // clouds, and its first window, which is a plain one-pass Forward.
  std::unique_ptr<WindowedForward> windows;
  WindowOptions wo;
  wo.window = 512;
  wo.overlap = 128;
  ASSERT_TRUE(WindowedForward::Create(offline_, wo, &windows).ok());
  std::vector<FrameOutput> want;
  for (const PointCloud& c : store.clouds) ASSERT_TRUE(windows->Push(c.data(), points).ok());
  ASSERT_TRUE(windows->Finish().ok());
  windows->TakeReady(&want);
  ASSERT_EQ(want.size(), static_cast<size_t>(n));
  for (int t = 0; t < n; ++t) ExpectSameFrame(want[t], labels[t], t);
  EXPECT_EQ(chunks.back().clip_label(), windows->clip_label());
  SequenceOutput first;
  ASSERT_TRUE(
      offline_->Forward({store.clouds.begin(), store.clouds.begin() + 512}, {}, {1}, &first, 0)
          .ok());
  for (int t = 0; t < 512 - 64; ++t) ExpectSameFrame(first.frames[t], labels[t], t);
}

TEST_F(BatchServiceTest, StoreRangeThatFitsOnePassEqualsTheOfflineForward) {
  const int points = offline_->config().num_points();
  StoreFixture store("store_one_pass", "a/b", 400, points, /*first_seq=*/1000);
  BatchOptions o;
  o.store_dir = store.dir;
  o.chunk_frames = 64;
  BatchService batch(offline_, o, nullptr, nullptr, &log_);
  msg::BatchRequest req;
  req.request_id("fits");
  req.stream_id("a/b");
  req.source(msg::BATCH_SOURCE_STORE);
  req.first_seq(1100);
  req.last_seq(1299);
  req.chunk_frames(1000);  // capped at the service's 64
  std::vector<msg::BatchReply> chunks = RunChunked(batch, req, 64);
  msg::BatchReply merged;
  batch.Handle(req, &merged);
  SequenceOutput want;
  ASSERT_TRUE(
      offline_->Forward({store.clouds.begin() + 100, store.clouds.begin() + 300}, {}, {1}, &want, 0)
          .ok());
  ASSERT_EQ(merged.status(), msg::BATCH_OK) << merged.status_detail();
  ASSERT_EQ(merged.frames().size(), 200u);
  for (size_t t = 0; t < 200; ++t) {
    EXPECT_EQ(merged.frames()[t].seq(), 1100 + t);
    ExpectSameFrame(want.frames[t], merged.frames()[t], t);
  }
  EXPECT_EQ(merged.clip_label(), want.clip_label);
  EXPECT_EQ(merged.frames_total(), 200u);

  // The same frames by source stamp (100 ms x seq), bounds inclusive.
  req.range(msg::BATCH_RANGE_STAMP);
  req.first_stamp_ns(int64_t{1100} * 100'000'000);
  req.last_stamp_ns(int64_t{1299} * 100'000'000);
  msg::BatchReply by_stamp;
  batch.Handle(req, &by_stamp);
  ASSERT_EQ(by_stamp.frames().size(), 200u);
  for (size_t t = 0; t < 200; ++t) ExpectSameFrame(want.frames[t], by_stamp.frames()[t], t);
}

TEST_F(BatchServiceTest, StoreRequestsThatCannotBeServedSayWhy) {
  const int points = offline_->config().num_points();
  StoreFixture store("store_errors", "cam", 20, points);
  BatchOptions o;
  o.store_dir = store.dir;
  BatchService batch(offline_, o, nullptr, nullptr, &log_);
  msg::BatchRequest req;
  req.request_id("e");
  req.source(msg::BATCH_SOURCE_STORE);
  req.stream_id("other");
  req.last_seq(10);
  msg::BatchReply reply;
  batch.Handle(req, &reply);
  EXPECT_EQ(reply.status(), msg::BATCH_NOT_FOUND);
  EXPECT_NE(reply.status_detail().find("'other' is not in the recording store"), std::string::npos)
      << reply.status_detail();
  EXPECT_TRUE(reply.final_chunk());
  req.stream_id("cam");
  req.first_seq(50);
  req.last_seq(60);
  batch.Handle(req, &reply);
  EXPECT_EQ(reply.status(), msg::BATCH_NOT_FOUND);
  EXPECT_NE(reply.status_detail().find("seqs 50..60"), std::string::npos) << reply.status_detail();
  req.first_seq(9);
  req.last_seq(3);
  batch.Handle(req, &reply);
  EXPECT_EQ(reply.status(), msg::BATCH_INVALID_REQUEST);
  EXPECT_NE(reply.status_detail().find("first_seq <= last_seq"), std::string::npos);
  req.first_seq(0);
  req.frames().resize(1);
  batch.Handle(req, &reply);
  EXPECT_EQ(reply.status(), msg::BATCH_INVALID_REQUEST);
  EXPECT_NE(reply.status_detail().find("carries no frames"), std::string::npos);

  BatchService no_store(offline_, BatchOptions(), nullptr, nullptr, &log_);
  req.frames().clear();
  no_store.Handle(req, &reply);
  EXPECT_EQ(reply.status(), msg::BATCH_NOT_FOUND);
  EXPECT_NE(reply.status_detail().find("--record"), std::string::npos);
}

// Inline answers longer than chunk_frames are chunked too, and a fleet
// replica answers only the requests whose key it owns.
TEST_F(BatchServiceTest, InlineAnswersAreChunkedAndOnlyTheOwnerAnswers) {
  BatchOptions o;
  o.chunk_frames = 4;
  BatchService batch(offline_, o, nullptr, nullptr, &log_);
  msg::BatchRequest req;
  req.request_id("c");
  std::vector<std::vector<float>> frames;
  for (uint32_t t = 0; t < 10; ++t) {
    frames.push_back(RandomPoints(900 + t, 100));
    msg::BatchFrame f;
    f.seq(t);
    f.xyz(frames.back());
    req.frames().push_back(f);
  }
  const std::vector<msg::BatchReply> chunks = RunChunked(batch, req, 4);
  ASSERT_EQ(chunks.size(), 3u);  // 4 + 4 + 2, the clip label on the last
  EXPECT_EQ(chunks[0].clip_label(), -1);
  msg::BatchReply merged;
  batch.Handle(req, &merged);
  ExpectEqual(Direct(frames), merged);

  Replies replies;
  BatchOptions fleet;
  fleet.answers = [](const std::string& key) { return key == "mine" || key == "robot-1"; };
  BatchService replica(offline_, fleet, nullptr, &replies, &log_);
  msg::BatchRequest r;
  r.request_id("theirs");
  replica.Submit(r);
  replica.Refuse(r, Status::InvalidArgument("x"));
  r.stream_id("robot-2");
  replica.Submit(r);
  EXPECT_EQ(replica.requests(), 0u);
  r.stream_id("robot-1");
  replica.Refuse(r, Status::InvalidArgument("too big"));
  std::lock_guard lock(replies.mu);
  ASSERT_EQ(replies.replies.size(), 1u);
  EXPECT_EQ(replies.replies[0].status(), msg::BATCH_INVALID_REQUEST);
  EXPECT_TRUE(replies.replies[0].final_chunk());
}

}  // namespace
}  // namespace pn4d::service
