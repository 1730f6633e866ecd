// The online pipeline without DDS: frames submitted as the DDS callbacks
// would, labels collected at the sink, and checked against the engine
// stepped directly on the same frames (the independent reference).
#include "service/pipeline.h"

#include <gtest/gtest.h>
#include <malloc.h>
#include <spdlog/spdlog.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <future>
#include <map>
#include <mutex>
#include <random>
#include <thread>

#include "tests/service/test_model.h"

#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define PN4D_SANITIZER_HEAP 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer)
#define PN4D_SANITIZER_HEAP 1
#endif
#endif
#ifdef PN4D_SANITIZER_HEAP
#include <sanitizer/allocator_interface.h>
#endif

namespace pn4d::service {
namespace {

int64_t SteadyNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

// Collects labels; also checks that no two labels of one stream are ever
// being published at the same time (they would be if two workers held it).
class CollectingSink : public LabelSink {
 public:
  bool PublishLabel(const msg::FrameLabels& label) override {
    {
      std::lock_guard lock(mu_);
      if (in_flight_[label.stream_id()]++ > 0) ++overlaps_;
    }
    std::this_thread::sleep_for(std::chrono::microseconds(50));
    std::lock_guard lock(mu_);
    --in_flight_[label.stream_id()];
    labels_.push_back(label);
    cv_.notify_all();
    return true;
  }
  void StreamEnded(const std::string& id) override {
    std::lock_guard lock(mu_);
    ended_.push_back(id);
  }
  bool WaitFor(size_t n, int timeout_ms = 20000) {
    std::unique_lock lock(mu_);
    return cv_.wait_for(lock, std::chrono::milliseconds(timeout_ms),
                        [&] { return labels_.size() >= n; });
  }
  std::vector<msg::FrameLabels> Of(const std::string& id) {
    std::lock_guard lock(mu_);
    std::vector<msg::FrameLabels> out;
    for (const auto& l : labels_) {
      if (l.stream_id() == id) out.push_back(l);
    }
    return out;
  }
  size_t size() {
    std::lock_guard lock(mu_);
    return labels_.size();
  }
  int overlaps() {
    std::lock_guard lock(mu_);
    return overlaps_;
  }
  std::vector<std::string> ended() {
    std::lock_guard lock(mu_);
    return ended_;
  }

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  std::vector<msg::FrameLabels> labels_;
  std::map<std::string, int> in_flight_;
  std::vector<std::string> ended_;
  int overlaps_ = 0;
};

using testing::RandomPoints;

FramePtr MakeFrame(const std::string& id, uint64_t seq, uint64_t episode = 0, int n = 300) {
  auto f = std::make_unique<Frame>();
  f->stream_id = id;
  f->seq = seq;
  f->episode_id = episode;
  f->source_stamp_ns = static_cast<int64_t>(seq) * 1000;
  f->xyz = RandomPoints(
      static_cast<uint32_t>(std::hash<std::string>()(id) * 131 + seq * 7 + episode), n);
  f->received_steady_ns = SteadyNs();
  return f;
}

// Every test runs twice: workers stepping one stream at a time, and workers
// stepping up to 8 streams per engine call (pipeline.max_batch): the labels
// must be the same.
class PipelineTest : public ::testing::TestWithParam<int> {
 protected:
  static void SetUpTestSuite() {
    model_ = testing::LoadModel(testing::WriteRandomModel("tiny", false, 7)).release();
  }
  static void TearDownTestSuite() { delete model_; }

  PipelineOptions Options() {
    PipelineOptions o;
    o.workers = 3;
    o.ring_capacity = 64;
    o.max_sessions = 16;
    o.idle_timeout_ns = 60'000'000'000;
    o.max_batch = GetParam();
    return o;
  }

  // The engine on its own: a fresh session per stream, stepped in order.
  std::vector<float> Reference(const std::string& id, const std::vector<uint64_t>& seqs,
                               uint64_t episode = 0) {
    OnlineSession s = model_->NewSession(StreamSeed(id));
    FrameOutput out;
    for (uint64_t seq : seqs) {
      FramePtr f = MakeFrame(id, seq, episode);
      EXPECT_TRUE(model_->Step(&s, f->xyz.data(), f->points(), {}, {1}, &out).ok());
    }
    return std::vector<float>(out.action_probs.data(),
                              out.action_probs.data() + out.action_probs.size());
  }

  static Model* model_;
  CollectingSink sink_;
  RateLimitedLog log_{1'000'000'000};
};
Model* PipelineTest::model_ = nullptr;

void ExpectProbsEqual(const std::vector<float>& want, const std::vector<float>& got) {
  ASSERT_EQ(want.size(), got.size());
  // Bit-identical: a batched step equals stepping streams one at a time.
  for (size_t i = 0; i < want.size(); ++i) EXPECT_EQ(want[i], got[i]) << i;
}

TEST_P(PipelineTest, EveryFrameGetsExactlyOneLabelInOrderEqualToTheEngine) {
  Pipeline p(*model_, Options(), &sink_, &log_);
  p.Start();
  const std::vector<std::string> ids = {"robot-a", "robot-b", "robot-c", "robot-d", "robot-e"};
  constexpr int kFrames = 12;
  // Two producer threads, as two DDS receive threads would be.
  std::thread t1([&] {
    for (int s = 0; s < kFrames; ++s)
      for (size_t i = 0; i < 3; ++i) p.Submit(MakeFrame(ids[i], s));
  });
  std::thread t2([&] {
    for (int s = 0; s < kFrames; ++s)
      for (size_t i = 3; i < ids.size(); ++i) p.Submit(MakeFrame(ids[i], s));
  });
  t1.join();
  t2.join();
  ASSERT_TRUE(sink_.WaitFor(ids.size() * kFrames));
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  EXPECT_EQ(sink_.size(), ids.size() * kFrames);  // nothing extra
  EXPECT_EQ(sink_.overlaps(), 0);
  for (const auto& id : ids) {
    const auto labels = sink_.Of(id);
    ASSERT_EQ(labels.size(), static_cast<size_t>(kFrames)) << id;
    std::vector<uint64_t> seqs;
    for (int s = 0; s < kFrames; ++s) {
      EXPECT_EQ(labels[s].seq(), static_cast<uint64_t>(s)) << id;
      EXPECT_EQ(labels[s].status(), msg::STATUS_OK);
      EXPECT_EQ(labels[s].frame_index(), static_cast<uint64_t>(s));
      seqs.push_back(s);
      if (s == 0 || s == kFrames - 1)
        ExpectProbsEqual(Reference(id, seqs), labels[s].action_probs());
    }
  }
}

TEST_P(PipelineTest, DropOldestKeepsTheNewestAndCountsEveryDrop) {
  PipelineOptions o = Options();
  o.ring_capacity = 3;
  Pipeline p(*model_, o, &sink_, &log_);
  // Workers not started yet: the ring fills, as under overload.
  int dropped_outcomes = 0;
  for (int s = 0; s < 10; ++s) {
    dropped_outcomes += p.Submit(MakeFrame("r", s)) == SubmitOutcome::kQueuedDroppedOldest;
  }
  EXPECT_EQ(dropped_outcomes, 7);
  p.Start();
  ASSERT_TRUE(sink_.WaitFor(3));
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  const auto labels = sink_.Of("r");
  ASSERT_EQ(labels.size(), 3u);
  EXPECT_EQ(labels[0].seq(), 7u);
  EXPECT_EQ(labels[0].dropped_queue_full(), 7u);  // reported on the next label
  EXPECT_EQ(labels[1].dropped_queue_full(), 0u);
  EXPECT_EQ(labels[2].seq(), 9u);
  msg::Telemetry t;
  p.CollectTelemetry(10, &t);
  EXPECT_EQ(t.total().frames_in(), 10u);
  EXPECT_EQ(t.total().dropped_queue_full(), 7u);
  EXPECT_EQ(t.total().frames_processed(), 3u);
}

TEST_P(PipelineTest, RejectNewestKeepsWhatIsQueued) {
  PipelineOptions o = Options();
  o.ring_capacity = 2;
  o.backpressure = proto::BACKPRESSURE_REJECT_NEWEST;
  Pipeline p(*model_, o, &sink_, &log_);
  int rejected = 0;
  for (int s = 0; s < 6; ++s)
    rejected += p.Submit(MakeFrame("r", s)) == SubmitOutcome::kRejectedQueueFull;
  EXPECT_EQ(rejected, 4);
  p.Start();
  ASSERT_TRUE(sink_.WaitFor(2));
  const auto labels = sink_.Of("r");
  ASSERT_EQ(labels.size(), 2u);
  EXPECT_EQ(labels[0].seq(), 0u);
  EXPECT_EQ(labels[1].seq(), 1u);
  EXPECT_EQ(labels[0].dropped_queue_full() + labels[1].dropped_queue_full(), 4u);
}

TEST_P(PipelineTest, DuplicateGapAndBackwardsSeq) {
  Pipeline p(*model_, Options(), &sink_, &log_);
  p.Start();
  for (uint64_t s : {0, 1, 1, 2, 6, 3}) p.Submit(MakeFrame("r", s));
  ASSERT_TRUE(sink_.WaitFor(5));
  const auto l = sink_.Of("r");
  ASSERT_EQ(l.size(), 5u);
  EXPECT_EQ(l[2].seq(), 2u);
  EXPECT_EQ(l[2].dropped_duplicate(), 1u);  // the repeated seq 1
  EXPECT_EQ(l[3].seq(), 6u);
  EXPECT_EQ(l[3].seq_gap(), 3u);  // 3, 4, 5 never seen
  EXPECT_EQ(l[4].seq(), 3u);
  EXPECT_EQ(l[4].status(), msg::STATUS_SESSION_RESET_SEQ);
  EXPECT_EQ(l[4].frame_index(), 0u);
  // After the reset the stream is a fresh session: equal to the engine
  // started afresh on seq 3.
  ExpectProbsEqual(Reference("r", {3}), l[4].action_probs());
}

TEST_P(PipelineTest, EpisodeChangeResetsTheSession) {
  Pipeline p(*model_, Options(), &sink_, &log_);
  p.Start();
  for (uint64_t s : {0, 1, 2}) p.Submit(MakeFrame("r", s, 1));
  for (uint64_t s : {0, 1}) p.Submit(MakeFrame("r", s, 2));
  ASSERT_TRUE(sink_.WaitFor(5));
  const auto l = sink_.Of("r");
  EXPECT_EQ(l[3].status(), msg::STATUS_SESSION_RESET_EPISODE);
  EXPECT_EQ(l[4].status(), msg::STATUS_OK);
  EXPECT_EQ(l[4].frame_index(), 1u);
  ExpectProbsEqual(Reference("r", {0, 1}, 2), l[4].action_probs());
}

TEST_P(PipelineTest, SessionCapRefusesNewStreamsWithAStatus) {
  PipelineOptions o = Options();
  o.max_sessions = 2;
  Pipeline p(*model_, o, &sink_, &log_);
  p.Start();
  EXPECT_EQ(p.Submit(MakeFrame("a", 0)), SubmitOutcome::kQueued);
  EXPECT_EQ(p.Submit(MakeFrame("b", 0)), SubmitOutcome::kQueued);
  EXPECT_EQ(p.Submit(MakeFrame("c", 0)), SubmitOutcome::kRejectedSessionLimit);
  EXPECT_EQ(p.Submit(MakeFrame("a", 1)), SubmitOutcome::kQueued);
  ASSERT_TRUE(sink_.WaitFor(4));
  const auto c = sink_.Of("c");
  ASSERT_EQ(c.size(), 1u);
  EXPECT_EQ(c[0].status(), msg::STATUS_REJECTED_SESSION_LIMIT);
  EXPECT_EQ(c[0].action_label(), -1);
  EXPECT_EQ(sink_.Of("a").size(), 2u);
  msg::Telemetry t;
  p.CollectTelemetry(10, &t);
  EXPECT_EQ(t.total().rejected_session_limit(), 1u);
  EXPECT_EQ(t.sessions_active(), 2u);
}

TEST_P(PipelineTest, IdleStreamIsEndedAndTold) {
  Pipeline p(*model_, Options(), &sink_, &log_);
  p.Start();
  p.Submit(MakeFrame("r", 0));
  p.Submit(MakeFrame("r", 1));
  ASSERT_TRUE(sink_.WaitFor(2));
  EXPECT_EQ(p.EvictIdle(SteadyNs()), 0);  // not idle yet
  // The worker may still be finishing its turn after the last label.
  int evicted = 0;
  for (int i = 0; i < 200 && evicted == 0; ++i) {
    evicted = p.EvictIdle(SteadyNs() + 61'000'000'000);
    if (evicted == 0) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  EXPECT_EQ(evicted, 1);
  ASSERT_TRUE(sink_.WaitFor(3));
  auto l = sink_.Of("r");
  EXPECT_EQ(l[2].status(), msg::STATUS_END_OF_SESSION_IDLE);
  EXPECT_EQ(l[2].seq(), 1u);  // the last frame it processed
  EXPECT_EQ(p.sessions_active(), 0u);
  // The stream comes back as a new session.
  p.Submit(MakeFrame("r", 2));
  ASSERT_TRUE(sink_.WaitFor(4));
  l = sink_.Of("r");
  EXPECT_EQ(l[3].frame_index(), 0u);
  msg::Telemetry t;
  p.CollectTelemetry(10, &t);
  EXPECT_EQ(t.total().frames_processed(), 3u);  // cumulative across the eviction
  EXPECT_EQ(t.sessions_evicted(), 1u);
}

TEST_P(PipelineTest, DrainLabelsEverythingThenEndsEveryStream) {
  Pipeline p(*model_, Options(), &sink_, &log_);
  p.Start();
  for (int s = 0; s < 8; ++s) {
    p.Submit(MakeFrame("a", s));
    p.Submit(MakeFrame("b", s));
  }
  EXPECT_TRUE(p.Drain(10'000'000'000));
  EXPECT_EQ(p.Submit(MakeFrame("a", 9)), SubmitOutcome::kRejectedShutdown);
  for (const char* id : {"a", "b"}) {
    const auto l = sink_.Of(id);
    ASSERT_EQ(l.size(), 9u) << id;
    for (int s = 0; s < 8; ++s) EXPECT_EQ(l[s].status(), msg::STATUS_OK);
    EXPECT_EQ(l[8].status(), msg::STATUS_END_OF_SESSION_SHUTDOWN);
    EXPECT_EQ(l[8].dropped_shutdown(), 0u);
  }
}

TEST_P(PipelineTest, DrainTimeoutCountsWhatWasLeft) {
  PipelineOptions o = Options();
  o.workers = 1;
  Pipeline p(*model_, o, &sink_, &log_);
  // Never started: nothing can be processed, so all of it is left at shutdown.
  for (int s = 0; s < 5; ++s) p.Submit(MakeFrame("a", s));
  EXPECT_FALSE(p.Drain(20'000'000));
  const auto l = sink_.Of("a");
  ASSERT_EQ(l.size(), 1u);
  EXPECT_EQ(l[0].status(), msg::STATUS_END_OF_SESSION_SHUTDOWN);
  EXPECT_EQ(l[0].dropped_shutdown(), 5u);
}

TEST_P(PipelineTest, HistoryRangeIsServedByTheStreamsWorker) {
  PipelineOptions o = Options();
  o.history_frames = 5;
  Pipeline p(*model_, o, &sink_, &log_);
  p.Start();
  for (int s = 0; s < 8; ++s) p.Submit(MakeFrame("r", s));
  ASSERT_TRUE(sink_.WaitFor(8));
  HistorySlice h = p.FetchHistory("r", 4, 6, 5'000'000'000);
  ASSERT_TRUE(h.status.ok()) << h.status.ToString();
  ASSERT_EQ(h.frames.size(), 3u);
  EXPECT_EQ(h.frames[0]->seq, 4u);
  EXPECT_EQ(h.frames[2]->seq, 6u);
  EXPECT_EQ(h.frames[1]->xyz, MakeFrame("r", 5)->xyz);
  // Only the last 5 (seq 3..7) are kept.
  EXPECT_EQ(p.FetchHistory("r", 1, 4, 5'000'000'000).status.code(), Status::Code::kNotFound);
  EXPECT_EQ(p.FetchHistory("nobody", 0, 1, 5'000'000'000).status.code(), Status::Code::kNotFound);
}

TEST_P(PipelineTest, HistoryByteBudgetBoundsRetention) {
  PipelineOptions o = Options();
  o.history_frames = 100;
  o.history_max_bytes = 3 * MakeFrame("r", 0)->Bytes() + 10;
  Pipeline p(*model_, o, &sink_, &log_);
  p.Start();
  for (int s = 0; s < 10; ++s) p.Submit(MakeFrame("r", s));
  ASSERT_TRUE(sink_.WaitFor(10));
  EXPECT_TRUE(p.FetchHistory("r", 7, 9, 5'000'000'000).status.ok());
  EXPECT_FALSE(p.FetchHistory("r", 6, 9, 5'000'000'000).status.ok());
}

TEST_P(PipelineTest, RefusedInputDoesNotDisturbOtherStreams) {
  Pipeline p(*model_, Options(), &sink_, &log_);
  p.Start();
  for (int s = 0; s < 4; ++s) {
    p.Submit(MakeFrame("good", s));
    p.RefuseInvalid("bad", s, 0, 0, Status::InvalidArgument("frame has no point"));
  }
  ASSERT_TRUE(sink_.WaitFor(8));
  const auto bad = sink_.Of("bad");
  ASSERT_EQ(bad.size(), 4u);
  for (const auto& l : bad) EXPECT_EQ(l.status(), msg::STATUS_INVALID_INPUT);
  const auto good = sink_.Of("good");
  ASSERT_EQ(good.size(), 4u);
  ExpectProbsEqual(Reference("good", {0, 1, 2, 3}), good[3].action_probs());
  msg::Telemetry t;
  p.CollectTelemetry(10, &t);
  EXPECT_EQ(t.total().rejected_invalid(), 4u);
  EXPECT_EQ(t.sessions_active(), 1u);  // a refused stream opens no session
}

TEST_P(PipelineTest, TelemetryCountsAndLatencies) {
  Pipeline p(*model_, Options(), &sink_, &log_);
  p.Start();
  for (int s = 0; s < 6; ++s) p.Submit(MakeFrame("x", s));
  for (int s = 0; s < 3; ++s) p.Submit(MakeFrame("y", s));
  ASSERT_TRUE(sink_.WaitFor(9));
  // Latencies are recorded just after each label is published.
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  msg::Telemetry t;
  p.CollectTelemetry(10, &t);
  ASSERT_EQ(t.streams().size(), 2u);
  EXPECT_EQ(t.streams()[0].stream_id(), "x");  // busiest first
  EXPECT_EQ(t.streams()[0].frames_processed(), 6u);
  // The engine's own split of each step, one sample per frame and stage.
  for (const msg::LatencyStats* st : {&t.streams()[0].extract(), &t.streams()[0].temporal()}) {
    EXPECT_EQ(st->samples(), 6u);
    EXPECT_GT(st->p50_us(), 0.0f);
    EXPECT_LE(st->p50_us(), st->max_us());
  }
  EXPECT_EQ(t.total().extract().samples(), 9u);
  EXPECT_EQ(t.total().temporal().samples(), 9u);
  // Both parts are timed inside Model::Step, so they fit in the time
  // measured around the call.
  for (const auto& l : sink_.Of("x")) {
    EXPECT_GT(l.latency().extract_ns(), 0u);
    EXPECT_GT(l.latency().temporal_ns(), 0u);
    EXPECT_LE(l.latency().extract_ns() + l.latency().temporal_ns(), l.latency().step_ns());
  }
  EXPECT_EQ(t.total().frames_processed(), 9u);
  EXPECT_EQ(t.total().end_to_end().samples(), 9u);
  msg::Telemetry again;
  p.CollectTelemetry(1, &again);
  EXPECT_EQ(again.streams().size(), 1u);
  EXPECT_EQ(again.total().end_to_end().samples(), 0u);  // window: nothing new since
}

TEST_P(PipelineTest, MemoryPerStreamBoundFollowsTheConfig) {
  PipelineOptions o = Options();
  o.ring_capacity = 4;
  o.limits.max_points = 1000;
  o.history_max_bytes = 1 << 20;
  Pipeline p(*model_, o, &sink_, &log_);
  const size_t bound = p.MaxBytesPerStream();
  EXPECT_GE(bound, 4u * 1000 * 12 + (1u << 20) + OnlineSession::StateBytes(model_->config()));
  EXPECT_LE(bound,
            4u * 1000 * 12 + (1u << 20) + OnlineSession::StateBytes(model_->config()) + 64 * 1024);
}

TEST_P(PipelineTest, QueuedStreamsAreSteppedTogetherWhenBatching) {
  Pipeline p(*model_, Options(), &sink_, &log_);
  const std::vector<std::string> ids = {"b0", "b1", "b2", "b3", "b4", "b5"};
  for (int s = 0; s < 3; ++s) {
    for (const auto& id : ids) p.Submit(MakeFrame(id, s));
  }
  p.Start();
  ASSERT_TRUE(sink_.WaitFor(ids.size() * 3));
  // Frames stepped in one engine call share its step time, to the ns.
  std::map<uint64_t, int> frames_per_step;
  for (const auto& id : ids) {
    for (const auto& l : sink_.Of(id)) ++frames_per_step[l.latency().step_ns()];
  }
  int largest = 0;
  for (const auto& [ns, count] : frames_per_step) largest = std::max(largest, count);
  if (GetParam() > 1) {
    EXPECT_GT(largest, 1) << "no two streams were stepped in one call";
  } else {
    // One call per frame. Two separate calls of the same length, to the ns,
    // happen by chance (18 calls of a few µs' spread: 7 runs in 200 here,
    // --gtest_repeat=200), three almost never; a path that batched would
    // share one step time among many frames.
    EXPECT_LE(largest, 2);
    EXPECT_GE(frames_per_step.size(), ids.size() * 3 - 2);
  }
  for (const auto& id : ids) {
    ExpectProbsEqual(Reference(id, {0, 1, 2}), sink_.Of(id).back().action_probs());
  }
}

TEST_P(PipelineTest, ALoneStreamNeverWaitsForCompany) {
  PipelineOptions o = Options();
  o.batch_wait_ns = 60'000'000'000;  // a minute: any wait for company would show
  Pipeline p(*model_, o, &sink_, &log_);
  p.Start();
  const int64_t start = SteadyNs();
  for (int s = 0; s < 3; ++s) {
    p.Submit(MakeFrame("alone", s));
    ASSERT_TRUE(sink_.WaitFor(static_cast<size_t>(s + 1), 30000));
  }
  EXPECT_LT(SteadyNs() - start, int64_t{30'000'000'000});
}

// Rate-aware stepping: a model trained at 15 Hz fed a 30 Hz stream steps
// every other frame; every frame still gets one label, the stepped ones
// equal the engine stepped on those frames alone, the others repeat the
// last step's classes and frame_index. A 10 Hz stream steps every frame,
// and STEP_RATE_EVERY_FRAME (rate_aware off) steps every frame of any rate.
TEST_P(PipelineTest, RateAwareSessionsStepAtTheModelRate) {
  const std::unique_ptr<Model> model = testing::RandomModelAtRate("tiny", 7, 15);
  ASSERT_NE(model, nullptr);
  auto run = [&](const std::string& id, double source_hz, bool rate_aware) {
    PipelineOptions o = Options();
    o.workers = 1;
    o.processor.rate_aware = rate_aware;
    CollectingSink sink;
    Pipeline p(*model, o, &sink, &log_);
    p.Start();
    constexpr int kFrames = 24;
    for (int s = 0; s < kFrames; ++s) {
      FramePtr f = MakeFrame(id, s);
      f->source_stamp_ns = 1'000'000'000 + static_cast<int64_t>(s * 1e9 / source_hz);
      p.Submit(std::move(f));
    }
    EXPECT_TRUE(sink.WaitFor(kFrames));
    return sink.Of(id);
  };
  {
    const auto labels = run("fast", 30, true);
    ASSERT_EQ(labels.size(), 24u);
    OnlineSession reference = model->NewSession(StreamSeed("fast"));
    for (int s = 0; s < 24; ++s) {
      const bool stepped = s % 2 == 0;
      EXPECT_EQ(labels[s].stepped(), stepped) << s;
      EXPECT_EQ(labels[s].seq(), static_cast<uint64_t>(s));
      EXPECT_EQ(labels[s].frame_index(), static_cast<uint64_t>(s / 2)) << s;
      if (stepped) {
        FramePtr f = MakeFrame("fast", s);
        FrameOutput out;
        ASSERT_TRUE(model->Step(&reference, f->xyz.data(), f->points(), {}, {1}, &out).ok());
        ExpectProbsEqual(std::vector<float>(out.action_probs.data(),
                                            out.action_probs.data() + out.action_probs.size()),
                         labels[s].action_probs());
      } else {
        ExpectProbsEqual(labels[s - 1].action_probs(), labels[s].action_probs());
        EXPECT_EQ(labels[s].action_label(), labels[s - 1].action_label());
        EXPECT_EQ(labels[s].latency().step_ns(), 0u);
      }
    }
  }
  for (const auto& [hz, aware] : {std::pair{10.0, true}, std::pair{30.0, false}}) {
    const auto labels = run(aware ? "slow" : "fast-every-frame", hz, aware);
    ASSERT_EQ(labels.size(), 24u);
    for (int s = 0; s < 24; ++s) {
      EXPECT_TRUE(labels[s].stepped()) << hz << " Hz, frame " << s;
      EXPECT_EQ(labels[s].frame_index(), static_cast<uint64_t>(s));
    }
  }
}

// Admission (docs/design/admission.md): a writer holding the session
// table's writer lock, here a new stream whose policy is held blocked, does
// not hold up the frames of a stream that already has a session. With a
// table lock that readers share with writers, stream A's Submit would wait
// for B's creation, and this test would time out.
TEST_P(PipelineTest, LiveStreamsAreAdmittedWhileANewStreamIsBeingCreated) {
  Pipeline p(*model_, Options(), &sink_, &log_);
  std::promise<void> b_entered;
  std::promise<void> release_b;
  std::shared_future<void> released = release_b.get_future().share();
  p.SetNewStreamPolicy([&](const std::string& id) {
    if (id == "b") {
      b_entered.set_value();
      released.wait();
    }
    return Pipeline::NewStream{};
  });
  p.Start();
  ASSERT_EQ(p.Submit(MakeFrame("a", 0)), SubmitOutcome::kQueued);
  std::thread creating_b([&] { EXPECT_EQ(p.Submit(MakeFrame("b", 0)), SubmitOutcome::kQueued); });
  b_entered.get_future().wait();  // B's creation now holds the writer lock
  constexpr int kFrames = 20;
  auto a_frames = std::async(std::launch::async, [&] {
    for (int s = 1; s <= kFrames; ++s) {
      if (p.Submit(MakeFrame("a", s)) != SubmitOutcome::kQueued) return false;
    }
    return true;
  });
  const bool admitted = a_frames.wait_for(std::chrono::seconds(10)) == std::future_status::ready;
  // A's frames are stepped and labelled meanwhile, too.
  const bool labelled = admitted && sink_.WaitFor(kFrames + 1, 10000);
  const size_t b_labels_while_blocked = sink_.Of("b").size();
  release_b.set_value();
  creating_b.join();
  ASSERT_TRUE(admitted) << "stream a's frames waited for stream b's creation";
  EXPECT_TRUE(a_frames.get());
  EXPECT_TRUE(labelled);
  EXPECT_EQ(b_labels_while_blocked, 0u);
  ASSERT_TRUE(sink_.WaitFor(kFrames + 2));
  const auto a = sink_.Of("a");
  ASSERT_EQ(a.size(), static_cast<size_t>(kFrames + 1));
  for (int s = 0; s <= kFrames; ++s) EXPECT_EQ(a[s].seq(), static_cast<uint64_t>(s));
  ASSERT_EQ(sink_.Of("b").size(), 1u);
  EXPECT_EQ(sink_.Of("b")[0].status(), msg::STATUS_OK);
}

std::string ProducerStream(int producer, int k) {
  char id[32];
  std::snprintf(id, sizeof(id), "p%d-%d", producer, k);
  return id;
}

// Eviction racing producers: with an idle timeout of zero, an evictor ends
// every session the moment its ring is empty and no worker holds it, while
// four producers keep pushing. Every accepted frame must get exactly one
// label, in order, and no session may end with frames still queued (they
// would be counted as dropped_shutdown in its end label). Without the pin
// (or with the eviction's second look skipped), frames land in sessions
// already out of the table.
TEST_P(PipelineTest, EvictionRacingProducersLosesAndDuplicatesNoFrame) {
  PipelineOptions o = Options();
  o.idle_timeout_ns = 0;
  o.ring_capacity = 512;
  o.max_sessions = 64;
  Pipeline p(*model_, o, &sink_, &log_);
  p.Start();
  constexpr int kProducers = 4;
  constexpr int kStreamsEach = 2;
  constexpr int kFrames = 150;
  std::atomic<bool> producing{true};
  std::atomic<int> evicted{0};
  std::thread evictor([&] {
    while (producing.load()) {
      evicted += p.EvictIdle(SteadyNs() + 1);
      std::this_thread::yield();
    }
  });
  std::atomic<int> accepted{0};
  auto ended_idle = [&](const std::string& id) {
    int n = 0;
    for (const auto& l : sink_.Of(id)) n += l.status() == msg::STATUS_END_OF_SESSION_IDLE;
    return n;
  };
  std::vector<std::thread> producers;
  for (int t = 0; t < kProducers; ++t) {
    producers.emplace_back([&, t] {
      std::mt19937 rng(t);
      for (int s = 0; s < kFrames; ++s) {
        for (int k = 0; k < kStreamsEach; ++k) {
          const std::string id = ProducerStream(t, k);
          if (p.Submit(MakeFrame(id, s, 0, 32)) == SubmitOutcome::kQueued) ++accepted;
        }
        // Pauses of every length: most end while the worker still holds the
        // stream or just after; every tenth frame waits until the evictor
        // has ended both streams, so that every stream is evicted and comes
        // back many times.
        if (s % 10 == 9) {
          for (int k = 0; k < kStreamsEach; ++k) {
            const std::string id = ProducerStream(t, k);
            for (int i = 0; i < 2000 && ended_idle(id) <= s / 10; ++i) {
              std::this_thread::sleep_for(std::chrono::milliseconds(1));
            }
          }
        } else {
          std::this_thread::sleep_for(std::chrono::microseconds(rng() % 300));
        }
      }
    });
  }
  for (auto& t : producers) t.join();
  ASSERT_EQ(accepted.load(), kProducers * kStreamsEach * kFrames);
  // Let the workers label what is queued, then stop evicting.
  auto frame_labels = [&] {
    size_t n = 0;
    for (int t = 0; t < kProducers; ++t)
      for (int k = 0; k < kStreamsEach; ++k)
        for (const auto& l : sink_.Of(ProducerStream(t, k)))
          n += l.status() != msg::STATUS_END_OF_SESSION_IDLE &&
               l.status() != msg::STATUS_END_OF_SESSION_SHUTDOWN;
    return n;
  };
  for (int i = 0; i < 2000 && frame_labels() < static_cast<size_t>(accepted.load()); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  producing = false;
  evictor.join();
  EXPECT_TRUE(p.Drain(10'000'000'000));
  // Every stream was ended at each of its long pauses at least.
  EXPECT_GE(evicted.load(), kStreamsEach * kProducers * (kFrames / 10)) << "too few evictions";
  for (int t = 0; t < kProducers; ++t) {
    for (int k = 0; k < kStreamsEach; ++k) {
      const std::string id = ProducerStream(t, k);
      std::vector<uint64_t> seqs;
      uint64_t dropped = 0;
      for (const auto& l : sink_.Of(id)) {
        dropped += l.dropped_shutdown() + l.dropped_queue_full();
        if (l.status() == msg::STATUS_END_OF_SESSION_IDLE ||
            l.status() == msg::STATUS_END_OF_SESSION_SHUTDOWN) {
          continue;
        }
        seqs.push_back(l.seq());
      }
      EXPECT_EQ(dropped, 0u) << id;
      ASSERT_EQ(seqs.size(), static_cast<size_t>(kFrames)) << id << ": lost or duplicated";
      for (int s = 0; s < kFrames; ++s) EXPECT_EQ(seqs[s], static_cast<uint64_t>(s)) << id;
    }
  }
  EXPECT_EQ(sink_.overlaps(), 0);
  msg::Telemetry t;
  p.CollectTelemetry(64, &t);
  EXPECT_EQ(t.total().frames_in(), static_cast<uint64_t>(accepted.load()));
  EXPECT_EQ(t.total().frames_processed(), static_cast<uint64_t>(accepted.load()));
  EXPECT_EQ(t.sessions_evicted(), static_cast<uint64_t>(evicted.load()));
}

// Bytes the process holds in malloc'd blocks now (every arena, and the
// blocks malloc maps on their own). Under ASan or TSan, whose allocator
// replaces malloc's, that allocator's own count.
size_t HeapBytesInUse() {
#ifdef PN4D_SANITIZER_HEAP
  return __sanitizer_get_current_allocated_bytes();
#else
  const struct mallinfo2 m = mallinfo2();
  return m.uordblks + m.hblkhd;
#endif
}

// Counts what the churn test needs and keeps nothing per label, so that the
// sink itself does not grow with the streams.
class CountingSink : public LabelSink {
 public:
  bool PublishLabel(const msg::FrameLabels& label) override {
    if (label.status() == msg::STATUS_END_OF_SESSION_IDLE) {
      ended_idle_.fetch_add(1);
    } else if (label.status() == msg::STATUS_OK) {
      labelled_.fetch_add(1);
    } else {
      other_.fetch_add(1);
    }
    return true;
  }
  void StreamEnded(const std::string&) override { streams_ended_.fetch_add(1); }
  uint64_t labelled() const { return labelled_.load(); }
  uint64_t ended_idle() const { return ended_idle_.load(); }
  uint64_t other() const { return other_.load(); }
  uint64_t streams_ended() const { return streams_ended_.load(); }

 private:
  std::atomic<uint64_t> labelled_{0}, ended_idle_{0}, other_{0}, streams_ended_{0};
};

// Stream churn (issue 19, item 7): waves of short-lived streams, each
// opened by two frames and ended by the idle scan, 5,000 distinct streams
// in all. After every wave the table is empty; after the last, the heap in
// use is back within a bound of where it stood after the first wave (the
// allocator's and the engine's one-time costs paid). The bound is 0.5% of
// what the evicted sessions would hold if eviction kept them, measured in
// this run from a wave alive (~60 KiB a session with this model, its
// latency recorders alone 12 KiB): a pipeline that took sessions out of
// the table but kept them anywhere (the session table's retired maps, the
// run queue, a counter row, the sink) fails it, and so does one that kept
// one session in 200. Measured here: +6 to +26 KiB against a bound of
// ~1.4 MiB.
TEST_P(PipelineTest, ThousandsOfEvictedStreamsLeaveNoSessionAndNoMemoryBehind) {
  const spdlog::level::level_enum level = spdlog::get_level();
  spdlog::set_level(spdlog::level::warn);  // one info line per eviction otherwise
  constexpr int kWaves = 20;
  constexpr int kStreamsPerWave = 250;
  constexpr int kFramesPerStream = 2;
  PipelineOptions o = Options();
  o.max_sessions = kStreamsPerWave;
  o.ring_capacity = 8;
  CountingSink sink;
  Pipeline p(*model_, o, &sink, &log_);
  p.Start();
  msg::Telemetry t;
  size_t heap_after_first = 0, heap_live_wave = 0, heap_before_live = 0;
  for (int wave = 0; wave < kWaves; ++wave) {
    const size_t heap_before = HeapBytesInUse();
    for (int k = 0; k < kStreamsPerWave; ++k) {
      const std::string id = "churn-" + std::to_string(wave) + "-" + std::to_string(k);
      for (int f = 0; f < kFramesPerStream; ++f) {
        ASSERT_EQ(p.Submit(MakeFrame(id, f, 0, 32)), SubmitOutcome::kQueued) << id;
      }
    }
    const uint64_t want = static_cast<uint64_t>(wave + 1) * kStreamsPerWave * kFramesPerStream;
    for (int i = 0; i < 4000 && sink.labelled() < want; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    ASSERT_EQ(sink.labelled(), want) << "wave " << wave;
    ASSERT_EQ(p.sessions_active(), static_cast<size_t>(kStreamsPerWave));
    if (wave == 1) {
      heap_before_live = heap_before;
      heap_live_wave = HeapBytesInUse();
    }
    // As the service's main loop does: scans until every stream has been
    // ended (a worker may still be finishing its turn after the last
    // label), and a telemetry report, which takes the ended streams' rows.
    for (int i = 0; i < 2000 && p.sessions_active() > 0; ++i) {
      if (p.EvictIdle(SteadyNs() + 61'000'000'000) == 0) {
        std::this_thread::sleep_for(std::chrono::milliseconds(1));
      }
    }
    ASSERT_EQ(p.sessions_active(), 0u) << "wave " << wave << ": sessions left in the table";
    p.CollectTelemetry(16, &t);
    ASSERT_EQ(t.sessions_active(), 0u);
    if (wave == 0) heap_after_first = HeapBytesInUse();
  }
  const size_t heap_end = HeapBytesInUse();
  constexpr uint64_t kStreams = static_cast<uint64_t>(kWaves) * kStreamsPerWave;
  EXPECT_EQ(sink.ended_idle(), kStreams);
  EXPECT_EQ(sink.streams_ended(), kStreams);
  EXPECT_EQ(sink.other(), 0u);
  EXPECT_EQ(t.sessions_evicted(), kStreams);
  EXPECT_EQ(t.total().frames_processed(), kStreams * kFramesPerStream);

  // What one session holds, seen from the heap: a wave alive against the
  // heap just before it. Never less than its latency recorders, or the
  // heap count does not see the sessions and the bound below means nothing.
  const double per_session =
      (static_cast<double>(heap_live_wave) - static_cast<double>(heap_before_live)) /
      kStreamsPerWave;
  ASSERT_GE(per_session, static_cast<double>(sizeof(SessionLatency)))
      << "the heap count does not see the sessions";
  const double growth = static_cast<double>(heap_end) - static_cast<double>(heap_after_first);
  const double leaked_if_kept = per_session * static_cast<double>(kStreams - kStreamsPerWave);
  std::printf(
      "churn: %llu streams; heap %.2f MiB after the first wave, %.2f MiB at the end (%+.1f KiB); "
      "a live session holds %.1f KiB, so %.1f MiB if evicted sessions were kept\n",
      static_cast<unsigned long long>(kStreams), heap_after_first / 1048576.0, heap_end / 1048576.0,
      growth / 1024.0, per_session / 1024.0, leaked_if_kept / 1048576.0);
  EXPECT_LT(growth, 0.005 * leaked_if_kept) << "the heap grew with the evicted streams";
  EXPECT_TRUE(p.Drain(10'000'000'000));
  spdlog::set_level(level);
}

INSTANTIATE_TEST_SUITE_P(Workers, PipelineTest, ::testing::Values(1, 8), [](const auto& info) {
  return info.param == 1 ? std::string("OneStreamPerStep") : "Batch" + std::to_string(info.param);
});

}  // namespace
}  // namespace pn4d::service
