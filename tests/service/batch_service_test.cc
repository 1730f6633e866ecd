// The batch endpoint without DDS: replies against the offline model's
// forward run directly on the same frames.
#include "service/batch_service.h"

#include <gtest/gtest.h>

#include <chrono>
#include <mutex>
#include <random>
#include <thread>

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
  std::vector<std::vector<float>> sent;
  for (uint32_t s = 0; s < 10; ++s) {
    auto f = std::make_unique<Frame>();
    f->stream_id = "robot";
    f->seq = s;
    f->xyz = RandomPoints(50 + s, 300);
    sent.push_back(f->xyz);
    pipeline.Submit(std::move(f));
  }
  for (int i = 0; i < 500 && labels.labels.load() < 10; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  BatchService batch(offline_, BatchOptions(), &pipeline, nullptr, &log_);
  msg::BatchRequest req;
  req.request_id("h");
  req.stream_id("robot");
  req.first_seq(3);
  req.last_seq(8);
  msg::BatchReply reply;
  batch.Handle(req, &reply);
  ExpectEqual(Direct({sent.begin() + 3, sent.begin() + 9}), reply);
  EXPECT_EQ(reply.frames().front().seq(), 3u);
  req.first_seq(0);
  req.last_seq(20);
  batch.Handle(req, &reply);
  EXPECT_EQ(reply.status(), msg::BATCH_NOT_FOUND);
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

}  // namespace
}  // namespace pn4d::service
