#include "clients/loadgen/loadgen.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <thread>

#include "common/clock.h"

namespace pn4d::clients {
namespace {

using SteadyClock = std::chrono::steady_clock;

const char* StatusName(msg::LabelStatus s) {
  switch (s) {
    case msg::STATUS_OK:
      return "ok";
    case msg::STATUS_SESSION_RESET_EPISODE:
      return "session_reset_episode";
    case msg::STATUS_SESSION_RESET_SEQ:
      return "session_reset_seq";
    case msg::STATUS_INVALID_INPUT:
      return "invalid_input";
    case msg::STATUS_REJECTED_SESSION_LIMIT:
      return "rejected_session_limit";
    case msg::STATUS_END_OF_SESSION_IDLE:
      return "end_of_session_idle";
    case msg::STATUS_END_OF_SESSION_SHUTDOWN:
      return "end_of_session_shutdown";
    case msg::STATUS_MODEL_ERROR:
      return "model_error";
    case msg::STATUS_SESSION_RESET_FAILOVER:
      return "session_reset_failover";
    case msg::STATUS_END_OF_SESSION_MOVED:
      return "end_of_session_moved";
  }
  return "unknown";
}

}  // namespace

const char* LoadStageName(int stage) {
  static const char* names[kNumStages] = {"end_to_end",  "transport_in", "decode",   "queue_wait",
                                          "step",        "extract",      "temporal", "publish",
                                          "return_path", "non_compute"};
  return stage >= 0 && stage < kNumStages ? names[stage] : "?";
}

const char* TailPartName(int part) {
  static const char* names[kNumTailParts] = {"transport_in", "queue_wait", "publish",
                                             "return_path"};
  return part >= 0 && part < kNumTailParts ? names[part] : "?";
}

namespace {
bool SlowerFirst(const FrameParts& a, const FrameParts& b) {
  return a.non_compute_ns > b.non_compute_ns;  // std::*_heap with this: a min-heap
}
}  // namespace

TailAttribution AttributeTail(std::vector<FrameParts> frames, size_t keep) {
  TailAttribution t;
  if (frames.empty() || keep == 0) return t;
  std::sort(frames.begin(), frames.end(), SlowerFirst);
  frames.resize(std::min(keep, frames.size()));
  t.frames = static_cast<int64_t>(frames.size());
  t.non_compute_min_ns = frames.back().non_compute_ns;
  for (const FrameParts& f : frames) {
    int largest = 0;
    for (int p = 0; p < kNumTailParts; ++p) {
      t.mean_ns[static_cast<size_t>(p)] += static_cast<double>(f.ns[static_cast<size_t>(p)]);
      if (f.ns[static_cast<size_t>(p)] > f.ns[static_cast<size_t>(largest)]) largest = p;
    }
    ++t.largest[static_cast<size_t>(largest)];
  }
  for (double& m : t.mean_ns) m /= static_cast<double>(t.frames);
  return t;
}

void SlowestFrames::Reset(size_t keep) {
  heap_.clear();
  heap_.reserve(keep);
  keep_ = keep;
}

void SlowestFrames::Offer(const FrameParts& f) {
  if (keep_ == 0) return;
  if (heap_.size() < keep_) {
    heap_.push_back(f);
    std::push_heap(heap_.begin(), heap_.end(), SlowerFirst);
  } else if (f.non_compute_ns > heap_.front().non_compute_ns) {
    std::pop_heap(heap_.begin(), heap_.end(), SlowerFirst);
    heap_.back() = f;
    std::push_heap(heap_.begin(), heap_.end(), SlowerFirst);
  }
}

std::vector<FrameParts> SlowestFrames::Take() {
  std::vector<FrameParts> out;
  out.swap(heap_);
  return out;
}

int64_t StepResult::refused_total() const {
  int64_t n = 0;
  for (const auto& [name, count] : refused) n += count;
  return n;
}

Status LoadGenerator::Create(Client* client, const LoadFramePool* pool, const LoadOptions& opt,
                             std::unique_ptr<LoadGenerator>* out) {
  if (opt.streams < 1 || opt.rate_hz <= 0 || opt.duration_s <= 0) {
    return Status::InvalidArgument("loadgen: streams " + std::to_string(opt.streams) + ", rate " +
                                   std::to_string(opt.rate_hz) + " Hz, duration " +
                                   std::to_string(opt.duration_s) +
                                   " s; expected streams >= 1, rate > 0, duration > 0");
  }
  auto g = std::unique_ptr<LoadGenerator>(new LoadGenerator());
  g->client_ = client;
  g->pool_ = pool;
  g->opt_ = opt;
  for (int k = 0; k < opt.streams; ++k) {
    g->ids_.push_back(opt.stream_prefix + std::to_string(k));
    g->index_[g->ids_.back()] = k;
  }
  g->next_seq_.assign(static_cast<size_t>(opt.streams), 0);
  g->pool_pos_.resize(static_cast<size_t>(opt.streams));
  // Streams start at different pool frames so that they do not all send the
  // same cloud at the same instant.
  for (int k = 0; k < opt.streams; ++k)
    g->pool_pos_[static_cast<size_t>(k)] = (k * 7) % pool->size();
  LoadGenerator* self = g.get();
  PN4D_RETURN_IF_ERROR(
      client->SubscribeLabels([self](const msg::FrameLabels& l) { self->OnLabel(l); }));
  g->telemetry_target_ = std::make_shared<TelemetryTarget>();
  g->telemetry_target_->gen = self;
  PN4D_RETURN_IF_ERROR(
      client->SubscribeTelemetry([target = g->telemetry_target_](const msg::Telemetry& t) {
        std::lock_guard lock(target->mu);
        if (target->gen) target->gen->OnTelemetry(t);
      }));
  *out = std::move(g);
  return Status::Ok();
}

LoadGenerator::~LoadGenerator() {
  if (telemetry_target_) {
    std::lock_guard lock(telemetry_target_->mu);
    telemetry_target_->gen = nullptr;
  }
  if (client_) client_->UnsubscribeLabels();
}

Status LoadGenerator::WaitForService(int timeout_ms) {
  const bool ok = pool_->format() == LoadFormat::kNative
                      ? client_->WaitForService(timeout_ms)
                      : client_->WaitForCloudReader(opt_.cloud_topic, timeout_ms);
  if (!ok) {
    return Status::IoError("loadgen: no pn4d-serve reader matched within " +
                           std::to_string(timeout_ms) +
                           " ms (domain, profile and topics must match the service's" +
                           (pool_->format() == LoadFormat::kPointCloud2
                                ? std::string("; the service needs --pointcloud2 ") +
                                      opt_.cloud_topic + " --frame-id-streams)"
                                : std::string(")")));
  }
  return Status::Ok();
}

void LoadGenerator::OnLabel(const msg::FrameLabels& l) {
  const int64_t now = WallNs();
  auto it = index_.find(l.stream_id());
  if (it == index_.end()) return;  // another client's stream
  const size_t k = static_cast<size_t>(it->second);
  std::lock_guard lock(mu_);
  StepResult* r = step_;
  if (!r || l.source_stamp_ns() < step_start_ns_) return;  // a label of an earlier step
  if (k >= r->per_stream.size()) return;                   // a stream this step does not send on
  StreamCounts& sc = r->per_stream[k];
  const int64_t dropped = l.dropped_queue_full() + l.dropped_duplicate() + l.dropped_shutdown();
  r->dropped_queue_full += l.dropped_queue_full();
  r->dropped_duplicate += l.dropped_duplicate();
  r->dropped_shutdown += l.dropped_shutdown();
  r->seq_gaps += static_cast<int64_t>(l.seq_gap());
  sc.dropped += dropped;
  int64_t accounted = dropped;
  const bool flush = l.source_stamp_ns() >= flush_start_ns_;
  switch (l.status()) {
    case msg::STATUS_OK:
    case msg::STATUS_SESSION_RESET_EPISODE:
    case msg::STATUS_SESSION_RESET_SEQ: {
      if (flush) break;
      ++sc.labelled;
      ++r->labelled;
      ++accounted;
      const auto& b = l.latency();
      const int64_t received = b.received_ns();
      const int64_t service_done =
          received +
          static_cast<int64_t>(b.decode_ns() + b.queue_wait_ns() + b.step_ns() + b.publish_ns());
      r->stages[kEndToEnd].Record(now - l.source_stamp_ns());
      if (opt_.window_s > 0)
        e2e_by_send_.emplace_back(l.source_stamp_ns(), now - l.source_stamp_ns());
      r->stages[kTransportIn].Record(received - l.source_stamp_ns());
      r->stages[kDecode].Record(static_cast<int64_t>(b.decode_ns()));
      r->stages[kQueueWait].Record(static_cast<int64_t>(b.queue_wait_ns()));
      r->stages[kStep].Record(static_cast<int64_t>(b.step_ns()));
      r->stages[kExtract].Record(static_cast<int64_t>(b.extract_ns()));
      r->stages[kTemporal].Record(static_cast<int64_t>(b.temporal_ns()));
      r->stages[kPublish].Record(static_cast<int64_t>(b.publish_ns()));
      FrameParts parts;
      parts.ns[kTailTransportIn] = received - l.source_stamp_ns();
      parts.ns[kTailQueueWait] = static_cast<int64_t>(b.queue_wait_ns());  // decode included
      parts.ns[kTailPublish] = static_cast<int64_t>(b.publish_ns());
      parts.ns[kTailReturnPath] = now - service_done;
      parts.non_compute_ns = now - l.source_stamp_ns() - static_cast<int64_t>(b.step_ns());
      r->stages[kReturnPath].Record(parts.ns[kTailReturnPath]);
      r->stages[kNonCompute].Record(parts.non_compute_ns);
      slowest_.Offer(parts);
      last_label_ns_ = now;
      break;
    }
    case msg::STATUS_END_OF_SESSION_IDLE:
    case msg::STATUS_END_OF_SESSION_SHUTDOWN:
      break;  // about the stream, not a frame
    default:
      if (flush) break;
      ++r->refused[StatusName(l.status())];
      ++sc.refused;
      ++accounted;
      break;
  }
  accounted_.fetch_add(accounted, std::memory_order_relaxed);
}

void LoadGenerator::OnTelemetry(const msg::Telemetry& t) {
  std::lock_guard lock(mu_);
  StepResult* r = step_;
  if (!r || t.stamp_ns() < step_start_ns_) return;
  const msg::LatencyStats& w = t.total().publish();
  ++r->telemetry_reports;
  r->service_dds_samples_lost = static_cast<int64_t>(t.dds_samples_lost());
  if (w.samples() == 0) return;
  r->service_label_write_p50_us = w.p50_us();
  r->service_label_write_p99_us = std::max<double>(r->service_label_write_p99_us, w.p99_us());
}

Status LoadGenerator::Send(int stream, int64_t stamp_ns) {
  const size_t k = static_cast<size_t>(stream);
  const int pos = pool_pos_[k];
  pool_pos_[k] = (pos + 1) % pool_->size();
  if (pool_->format() == LoadFormat::kNative) {
    // A copy of the prebuilt frame (12 B/point) costs little beside the DDS
    // serialisation that follows, and keeps the pool immutable.
    frame_ = pool_->native(pos);
    frame_.stream_id(ids_[k]);
    frame_.seq(next_seq_[k]++);
    frame_.episode_id(1);
    frame_.source_stamp_ns(stamp_ns);
    return client_->PublishFrame(frame_);
  }
  cloud_ = pool_->cloud(pos);
  cloud_.header().frame_id(ids_[k]);
  cloud_.header().stamp().sec(static_cast<int32_t>(stamp_ns / 1'000'000'000));
  cloud_.header().stamp().nanosec(static_cast<uint32_t>(stamp_ns % 1'000'000'000));
  ++next_seq_[k];
  return client_->PublishCloud(opt_.cloud_topic, cloud_);
}

Status LoadGenerator::RunStep(double rate_hz, double duration_s, const LoadProgress& progress,
                              StepResult* result) {
  return RunStepOver(opt_.streams, rate_hz, duration_s, progress, result);
}

Status LoadGenerator::RunStepOver(int m, double rate_hz, double duration_s,
                                  const LoadProgress& progress, StepResult* result) {
  if (rate_hz <= 0 || duration_s <= 0) {
    return Status::InvalidArgument("loadgen step: rate and duration must be > 0");
  }
  const int64_t per_stream = std::max<int64_t>(1, std::llround(rate_hz * duration_s));
  const int64_t total = per_stream * m;
  *result = StepResult();
  result->streams = m;
  result->rate_hz = rate_hz;
  result->offered_hz = rate_hz * m;
  result->per_stream.assign(static_cast<size_t>(m), StreamCounts());
  accounted_.store(0);
  {
    std::lock_guard lock(mu_);
    step_ = result;
    step_start_ns_ = WallNs();
    flush_start_ns_ = INT64_MAX;
    last_label_ns_ = 0;
    e2e_by_send_.clear();
    slowest_.Reset(static_cast<size_t>(std::max<int64_t>(1, (total + 99) / 100)));
  }
  // Frame i of the step is due at i / (M R): streams interleaved round
  // robin, so the offered load is smooth rather than M frames at once.
  const double interval_s = 1.0 / (rate_hz * m);
  const auto start = SteadyClock::now();
  const int64_t start_wall = WallNs();
  auto last_progress = start;
  Status error;
  int64_t last_send_wall = start_wall;
  for (int64_t i = 0; i < total; ++i) {
    const auto due =
        start + std::chrono::duration_cast<SteadyClock::duration>(
                    std::chrono::duration<double>(static_cast<double>(i) * interval_s));
    std::this_thread::sleep_until(due);
    const auto late = SteadyClock::now() - due;
    result->send_late_max_ns =
        std::max<int64_t>(result->send_late_max_ns,
                          std::chrono::duration_cast<std::chrono::nanoseconds>(late).count());
    const int stream = static_cast<int>(i % m);
    last_send_wall = WallNs();
    error = Send(stream, last_send_wall);
    if (!error.ok()) break;
    ++result->per_stream[static_cast<size_t>(stream)].sent;
    ++result->sent;
    if (progress && SteadyClock::now() - last_progress > std::chrono::seconds(1)) {
      progress("send", result->sent, accounted_.load(), total);
      last_progress = SteadyClock::now();
    }
  }
  result->first_send_wall_ns = start_wall;
  result->last_send_wall_ns = last_send_wall;
  result->duration_s = 1e-9 * static_cast<double>(last_send_wall - start_wall);
  result->achieved_send_hz =
      result->duration_s > 0 ? static_cast<double>(result->sent - 1) / result->duration_s : 0;

  // Drain: wait for every frame to be accounted for; a stream that has gone
  // quiet for a second with frames unaccounted gets a flush frame, whose
  // label carries the drop counts of the frames before it.
  {
    std::lock_guard lock(mu_);
    flush_start_ns_ = WallNs() + 1;
  }
  const auto drain_deadline =
      SteadyClock::now() + std::chrono::duration_cast<SteadyClock::duration>(
                               std::chrono::duration<double>(opt_.drain_timeout_s));
  int64_t last_accounted = -1;
  auto last_change = SteadyClock::now();
  while (error.ok() && accounted_.load() < result->sent && SteadyClock::now() < drain_deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    const int64_t a = accounted_.load();
    if (a != last_accounted) {
      last_accounted = a;
      last_change = SteadyClock::now();
    } else if (SteadyClock::now() - last_change > std::chrono::seconds(1)) {
      std::vector<int> behind;
      {
        std::lock_guard lock(mu_);
        for (int k = 0; k < m; ++k) {
          const StreamCounts& s = result->per_stream[static_cast<size_t>(k)];
          if (s.labelled + s.refused + s.dropped < s.sent) behind.push_back(k);
        }
      }
      for (int k : behind) {
        error = Send(k, WallNs());
        if (!error.ok()) break;
        ++result->flush_frames;
      }
      last_change = SteadyClock::now();
    }
    if (progress && SteadyClock::now() - last_progress > std::chrono::seconds(1)) {
      progress("drain", result->sent, accounted_.load(), total);
      last_progress = SteadyClock::now();
    }
  }
  // Labels of flush frames sent last may still arrive; the step is closed
  // under the lock so none lands in a result the caller is reading.
  std::lock_guard lock(mu_);
  step_ = nullptr;
  const int64_t end = last_label_ns_ > 0 ? last_label_ns_ : WallNs();
  const double span_s = 1e-9 * static_cast<double>(end - start_wall);
  result->throughput_hz = span_s > 0 ? static_cast<double>(result->labelled) / span_s : 0;
  result->lost = result->sent - result->labelled - result->dropped_total();
  for (const StreamCounts& s : result->per_stream) result->streams_with_labels += s.labelled > 0;
  if (opt_.window_s > 0)
    result->windows = Windows(std::move(e2e_by_send_), start_wall, opt_.window_s);
  // The top 1% of the frames labelled (the heap kept 1% of those sent).
  result->tail = AttributeTail(
      slowest_.Take(), static_cast<size_t>(std::max<int64_t>(1, (result->labelled + 99) / 100)));
  return error;
}

std::vector<LatencyWindow> Windows(std::vector<std::pair<int64_t, int64_t>> e2e_by_send,
                                   int64_t start_wall_ns, double window_s) {
  std::vector<LatencyWindow> out;
  const auto width = static_cast<int64_t>(window_s * 1e9);
  if (width <= 0) return out;
  std::sort(e2e_by_send.begin(), e2e_by_send.end());
  size_t i = 0;
  std::vector<int64_t> e2e;
  while (i < e2e_by_send.size()) {
    const int64_t w = std::max<int64_t>(0, (e2e_by_send[i].first - start_wall_ns) / width);
    LatencyWindow win;
    win.start_wall_ns = start_wall_ns + w * width;
    e2e.clear();
    for (; i < e2e_by_send.size() && e2e_by_send[i].first < win.start_wall_ns + width; ++i) {
      e2e.push_back(e2e_by_send[i].second);
    }
    std::sort(e2e.begin(), e2e.end());
    win.labelled = static_cast<int64_t>(e2e.size());
    // Nearest rank, as LatencyHistogram's quantiles.
    auto rank = [&](double q) {
      const auto r = static_cast<size_t>(std::ceil(q * static_cast<double>(e2e.size())));
      return e2e[std::min(e2e.size() - 1, r == 0 ? 0 : r - 1)];
    };
    win.p50_ns = rank(0.5);
    win.p99_ns = rank(0.99);
    win.max_ns = e2e.back();
    out.push_back(win);
  }
  return out;
}

bool LoadGenerator::StepPasses(const StepResult& r, double p99_target_ms) {
  return r.lost == 0 && r.dropped_total() == 0 &&
         static_cast<double>(r.stages[kEndToEnd].ValueAtQuantile(0.99)) <= p99_target_ms * 1e6;
}

Status LoadGenerator::RunRamp(const RampOptions& ramp, const LoadProgress& progress,
                              RampResult* result) {
  if (ramp.start_hz <= 0 || ramp.factor <= 1.0 || ramp.max_hz < ramp.start_hz ||
      ramp.p99_target_ms <= 0 || ramp.failures_to_stop < 1) {
    return Status::InvalidArgument(
        "loadgen ramp: expected start > 0, factor > 1, max >= start, p99 target > 0");
  }
  *result = RampResult();
  // Runs one step at `hz` per stream; true when it passes.
  auto run = [&](double hz, bool* passed) -> Status {
    StepResult step;
    const std::string phase = "ramp " + std::to_string(static_cast<int>(result->steps.size() + 1));
    PN4D_RETURN_IF_ERROR(RunStep(
        hz, opt_.duration_s,
        [&](const std::string& p, int64_t s, int64_t a, int64_t t) {
          if (progress) progress(phase + " " + p, s, a, t);
        },
        &step));
    result->steps.push_back(std::move(step));
    const StepResult& r = result->steps.back();
    *passed = StepPasses(r, ramp.p99_target_ms);
    if (*passed && r.offered_hz > result->capacity_hz) {
      result->capacity_step = static_cast<int>(result->steps.size()) - 1;
      result->capacity_hz = r.offered_hz;
    }
    return Status::Ok();
  };
  int failures = 0;
  double pass_hz = 0, fail_hz = 0;  // per stream: highest passing, lowest failing above it
  for (double hz = ramp.start_hz; hz <= ramp.max_hz * (1 + 1e-9); hz *= ramp.factor) {
    bool passed = false;
    PN4D_RETURN_IF_ERROR(run(hz, &passed));
    if (passed) {
      failures = 0;
      pass_hz = hz;
      fail_hz = 0;
    } else {
      if (fail_hz == 0) fail_hz = hz;
      if (++failures >= ramp.failures_to_stop) break;
    }
  }
  for (int i = 0; i < ramp.refine_steps && pass_hz > 0 && fail_hz > pass_hz; ++i) {
    const double hz = std::sqrt(pass_hz * fail_hz);
    bool passed = false;
    PN4D_RETURN_IF_ERROR(run(hz, &passed));
    (passed ? pass_hz : fail_hz) = hz;
  }
  return Status::Ok();
}

Status LoadGenerator::RunStreamRamp(const std::vector<int>& counts, double p99_target_ms,
                                    const LoadProgress& progress, RampResult* result) {
  for (size_t i = 0; i < counts.size(); ++i) {
    if (counts[i] < 1 || counts[i] > opt_.streams || (i > 0 && counts[i] <= counts[i - 1])) {
      return Status::InvalidArgument(
          "loadgen stream ramp: expected ascending stream counts from 1 to " +
          std::to_string(opt_.streams));
    }
  }
  if (counts.empty() || p99_target_ms <= 0) {
    return Status::InvalidArgument("loadgen stream ramp: expected counts and a p99 target > 0");
  }
  *result = RampResult();
  bool passing = true;
  for (int m : counts) {
    StepResult step;
    const std::string phase = std::to_string(m) + " streams";
    PN4D_RETURN_IF_ERROR(RunStepOver(
        m, opt_.rate_hz, opt_.duration_s,
        [&](const std::string& p, int64_t s, int64_t a, int64_t t) {
          if (progress) progress(phase + " " + p, s, a, t);
        },
        &step));
    result->steps.push_back(std::move(step));
    passing = passing && StepPasses(result->steps.back(), p99_target_ms);
    if (passing) {
      result->capacity_step = static_cast<int>(result->steps.size()) - 1;
      result->capacity_hz = result->steps.back().offered_hz;
    }
  }
  return Status::Ok();
}

}  // namespace pn4d::clients
