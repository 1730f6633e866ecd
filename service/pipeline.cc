#include "service/pipeline.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <limits>

#include "common/clock.h"
#include "service/read_epoch.h"
#include "service/telemetry_report.h"

namespace pn4d::service {

namespace {

// Bytes a queued frame of `max_points` points can hold at most.
size_t MaxFrameBytes(int max_points, int max_id) {
  return sizeof(Frame) + static_cast<size_t>(max_points) * 3 * sizeof(float) +
         static_cast<size_t>(max_id);
}

constexpr size_t kMaxRetiredSamples = 65536;

}  // namespace

PipelineOptions PipelineOptionsFromConfig(const proto::ServeConfig& c) {
  const proto::PipelineConfig& p = c.pipeline();
  PipelineOptions o;
  o.workers = p.workers();
  o.ring_capacity = static_cast<size_t>(p.ring_capacity());
  o.max_frames_per_turn = p.max_frames_per_turn();
  o.backpressure = p.backpressure();
  o.limits.max_points = p.max_points();
  o.limits.max_stream_id_length = p.max_stream_id_length();
  o.limits.max_point_step = p.max_point_step();
  o.max_sessions = p.max_sessions();
  o.idle_timeout_ns = static_cast<int64_t>(p.idle_timeout_ms()) * 1'000'000;
  o.history_frames = p.history_frames();
  o.history_max_bytes = static_cast<size_t>(p.history_max_bytes());
  o.processor.always_point_labels = p.point_labels();
  o.processor.always_feature = p.feature();
  o.processor.rate_aware = p.step_rate() == proto::STEP_RATE_MODEL;
  o.max_batch = p.max_batch();
  o.batch_wait_ns = static_cast<int64_t>(p.batch_wait_us()) * 1000;
  o.replica_id = c.fleet().enabled() ? c.fleet().replica_id() : c.service_id();
  return o;
}

Pipeline::Pipeline(const Model& model, const PipelineOptions& opt, LabelSink* sink,
                   RateLimitedLog* log)
    : model_(model), options_(opt), sink_(sink), log_(log), processor_(model, opt.processor) {
  retired_.stream_id("*");
}

Pipeline::~Pipeline() {
  stop_workers_.store(true);
  for (auto& t : workers_) {
    if (t.joinable()) t.join();
  }
}

void Pipeline::Start() {
  for (int i = 0; i < options_.workers; ++i) workers_.emplace_back([this] { WorkerLoop(); });
}

size_t Pipeline::MaxBytesPerStream() const {
  return sizeof(Session) +
         options_.ring_capacity *
             MaxFrameBytes(options_.limits.max_points, options_.limits.max_stream_id_length) +
         options_.history_max_bytes + OnlineSession::StateBytes(model_.config());
}

size_t Pipeline::sessions_active() const { return table_.size(); }

std::shared_ptr<Session> Pipeline::MakeSession(const std::string& stream_id) const {
  SessionOptions so;
  so.ring_capacity = options_.ring_capacity;
  so.history_frames = options_.history_frames;
  so.history_max_bytes = options_.history_max_bytes;
  return std::make_shared<Session>(stream_id, model_.NewSession(StreamSeed(stream_id)), so);
}

void Pipeline::InstallLocked(const std::shared_ptr<Session>& s) {
  if (new_stream_policy_) {
    NewStream policy = new_stream_policy_(s->stream_id());
    s->hold_until_ns.store(policy.hold_until_ns, std::memory_order_relaxed);
    s->hold_from = std::move(policy.hold_from);
    s->worker.pending_failover = std::move(policy.failover);
    if (policy.restore) {
      ControlRequest req;
      req.adopt = std::move(policy.restore);
      s->control.enqueue(std::move(req));
    }
  }
  SessionTable::Map next = table_.Current();
  next.emplace(s->stream_id(), s);
  table_.Publish(std::move(next));
}

SubmitOutcome Pipeline::Submit(FramePtr frame) {
  // The section spans the whole call, so that Drain, which closes intake
  // and then waits for every section, knows no push is still under way.
  EpochReadSection read;
  if (!accepting_.load(std::memory_order_acquire)) {
    totals_.rejected_shutdown.fetch_add(1, std::memory_order_relaxed);
    return SubmitOutcome::kRejectedShutdown;
  }
  const SessionTable::Map& table = table_.Read();
  auto it = table.find(frame->stream_id);
  if (it != table.end() && it->second->TryPin()) {
    Session* s = it->second.get();
    const SubmitOutcome outcome = Enqueue(s, std::move(frame));
    s->Unpin();
    return outcome;
  }
  // No session, or one being ended (closed) by a writer right now.
  return SubmitNewStream(std::move(frame));
}

SubmitOutcome Pipeline::SubmitNewStream(FramePtr frame) {
  const std::string& id = frame->stream_id;
  const auto limit = static_cast<size_t>(options_.max_sessions);
  // Built before the writer lock: its engine state (523 KB at the small
  // preset) is allocated and zeroed while everyone else goes on.
  std::shared_ptr<Session> fresh = table_.size() >= limit ? nullptr : MakeSession(id);
  for (;;) {
    std::unique_lock lock = table_.LockWriters();
    if (!accepting_.load(std::memory_order_acquire)) {
      totals_.rejected_shutdown.fetch_add(1, std::memory_order_relaxed);
      return SubmitOutcome::kRejectedShutdown;
    }
    const SessionTable::Map& table = table_.Current();
    auto it = table.find(id);
    std::shared_ptr<Session> target;
    if (it != table.end()) {
      target = it->second;  // another producer installed it meanwhile
    } else if (table.size() >= limit) {
      lock.unlock();
      totals_.rejected_session_limit.fetch_add(1, std::memory_order_relaxed);
      const std::string detail = "session limit: " + std::to_string(options_.max_sessions) +
                                 " streams active (pipeline.max_sessions)";
      log_->Warn(Problem::kSessionLimit, "stream '" + id + "' refused, " + detail);
      msg::FrameLabels label;
      FrameProcessor::FillStatusLabel(id, frame->seq, frame->source_stamp_ns, frame->episode_id,
                                      msg::STATUS_REJECTED_SESSION_LIMIT, detail, &label);
      if (!SendLabel(&label)) totals_.publish_failures.fetch_add(1);
      sink_->StreamEnded(id);
      return SubmitOutcome::kRejectedSessionLimit;
    } else if (!fresh) {
      // The limit freed up meanwhile: build it outside the lock, then look again.
      lock.unlock();
      fresh = MakeSession(id);
      continue;
    } else {
      InstallLocked(fresh);
      target = std::move(fresh);
    }
    // Writers close a session only under the writer lock and remove it in
    // the same hold, so a session in the table here is open.
    const bool pinned = target->TryPin();
    lock.unlock();
    if (!pinned) continue;
    const SubmitOutcome outcome = Enqueue(target.get(), std::move(frame));
    target->Unpin();
    return outcome;
  }
}

// Called with the session pinned, so a writer that removes it (which must
// close it first) never sees a half-pushed frame.
SubmitOutcome Pipeline::Enqueue(Session* s, FramePtr frame) {
  s->counters.frames_in.fetch_add(1, std::memory_order_relaxed);
  s->last_input_steady_ns.store(frame->received_steady_ns, std::memory_order_relaxed);
  SubmitOutcome outcome = SubmitOutcome::kQueued;
  if (!s->ring.TryPush(frame)) {
    if (options_.backpressure == proto::BACKPRESSURE_REJECT_NEWEST) {
      s->counters.dropped_queue_full.fetch_add(1, std::memory_order_relaxed);
      s->pending_dropped_queue_full.fetch_add(1, std::memory_order_relaxed);
      log_->Warn(Problem::kQueueFull, "stream '" + s->stream_id() + "': queue full (" +
                                          std::to_string(s->ring.capacity()) +
                                          " frames), newest frame seq " +
                                          std::to_string(frame->seq) + " rejected");
      return SubmitOutcome::kRejectedQueueFull;
    }
    // Drop-oldest: take the stalest frame out (as a consumer would) and retry.
    FramePtr oldest;
    while (!s->ring.TryPush(frame)) {
      if (s->ring.TryPop(&oldest)) {
        s->counters.dropped_queue_full.fetch_add(1, std::memory_order_relaxed);
        s->pending_dropped_queue_full.fetch_add(1, std::memory_order_relaxed);
        log_->Warn(Problem::kQueueFull, "stream '" + s->stream_id() + "': queue full (" +
                                            std::to_string(s->ring.capacity()) +
                                            " frames), oldest frame seq " +
                                            std::to_string(oldest->seq) + " dropped");
        oldest.reset();
        outcome = SubmitOutcome::kQueuedDroppedOldest;
      }
    }
  }
  Schedule(s);
  return outcome;
}

void Pipeline::Schedule(Session* s) {
  // Pairs with the fence in RunTurn: either the worker sees our push, or we
  // see its scheduled == false and put the session back on the run queue.
  std::atomic_thread_fence(std::memory_order_seq_cst);
  if (!s->scheduled.exchange(true, std::memory_order_acq_rel)) {
    run_queue_.enqueue(s->shared_from_this());
  }
}

void Pipeline::WorkerLoop() {
  std::shared_ptr<Session> s;
  while (!stop_workers_.load(std::memory_order_acquire)) {
    if (run_queue_.wait_dequeue_timed(s, std::chrono::milliseconds(50))) {
      if (options_.max_batch > 1) {
        RunBatchTurn(std::move(s));
      } else {
        RunTurn(std::move(s));
      }
      s.reset();
    }
  }
}

bool Pipeline::BeginTurn(std::shared_ptr<Session>* held) {
  Session* s = held->get();
  // The hold is read before the control requests are served: whoever ends
  // a hold queues its request first (Adopt, EndHoldsFrom), so a hold
  // seen ended here has its request served next, before any frame. Read
  // after them, a hold ended just then would let the frames go first.
  const bool released = s->hold_until_ns.load(std::memory_order_acquire) == 0;
  ServeControl(s);
  if (released) return true;
  // Held for a hand-over: its frames wait. Adopt and ReleaseExpiredHolds
  // clear the hold, then schedule; if they did so while we held the
  // session (or the adoption just served did), we see it here and put it
  // back ourselves.
  s->scheduled.store(false, std::memory_order_seq_cst);
  std::atomic_thread_fence(std::memory_order_seq_cst);
  if ((s->control.size_approx() > 0 || s->hold_until_ns.load(std::memory_order_acquire) == 0) &&
      !s->scheduled.exchange(true, std::memory_order_acq_rel)) {
    run_queue_.enqueue(std::move(*held));
  }
  return false;
}

bool Pipeline::NextFrame(Session* s, FramePtr* frame) {
  Session::WorkerState& w = s->worker;
  while (s->ring.TryPop(frame)) {
    if (w.adopted) {
      // The overlap of a hand-over: the replica the stream came from
      // labelled these. The first later frame ends it, so that a seq that
      // steps back afterwards resets as in an uninterrupted session. Later
      // in source time is later too: a robot that starts its episode again
      // (seq 0, the same episode id) after the hand-over sends frames
      // stamped after the sender's last, and they are new.
      const bool stamped = w.adopted_through_stamp_ns != 0 && (*frame)->source_stamp_ns != 0;
      if ((*frame)->episode_id == w.adopted_episode && (*frame)->seq <= w.adopted_through_seq &&
          (!stamped || (*frame)->source_stamp_ns <= w.adopted_through_stamp_ns)) {
        continue;
      }
      w.adopted = false;
    }
    return true;
  }
  return false;
}

void Pipeline::FinishFrame(Session* s, FramePtr frame, bool labelled, msg::FrameLabels* label) {
  Session::WorkerState& w = s->worker;
  if (!labelled) {
    log_->Warn(Problem::kDuplicateSeq, "stream '" + s->stream_id() + "': duplicate seq " +
                                           std::to_string(frame->seq) + " dropped");
    return;
  }
  if (!w.pending_failover.empty()) {
    if (label->status() == msg::STATUS_OK) {
      label->status(msg::STATUS_SESSION_RESET_FAILOVER);
      label->status_detail(w.pending_failover);
    }
    w.pending_failover.clear();
  }
  if (!w.pending_note.empty()) {
    if (label->status_detail().empty()) label->status_detail(std::move(w.pending_note));
    w.pending_note.clear();
  }
  // A frame a rate-aware session did not step leaves frames_seen where the
  // last step put it: one snapshot per step.
  if (snapshot_sink_ && label->status() != msg::STATUS_MODEL_ERROR && label->stepped() &&
      w.engine.frames_seen() % snapshot_every_frames_ == 0) {
    msg::StreamState snapshot;
    FillState(*s, &snapshot);
    snapshot.snapshot(true);
    snapshot_sink_(&snapshot);
  }
  const int64_t received_steady_ns = frame->received_steady_ns;
  // Retained before its label goes out, so that the frame it evicts from
  // the history is back in the frame pool by the time anyone sees the
  // label (and sends the next frame): the pool then holds what is in
  // flight without growing (docs/design/admission.md).
  SharedFrame shared;
  if (label->status() != msg::STATUS_MODEL_ERROR) {
    shared = ShareFrame(std::move(frame));
    s->Retain(shared);
  }
  Publish(s, label);
  // The store takes a reference, not a copy; a full queue counts it.
  if (shared && recorder_ != nullptr)
    recorder_->Record(std::move(shared), w.engine.sample_seed(), *label);
  s->latency.queue_wait.Record(label->latency().queue_wait_ns());
  s->latency.decode.Record(label->latency().decode_ns());
  s->latency.extract.Record(label->latency().extract_ns());
  s->latency.temporal.Record(label->latency().temporal_ns());
  const auto end_to_end = static_cast<uint64_t>(SteadyNs() - received_steady_ns);
  s->latency.end_to_end.Record(end_to_end);
  histograms_.end_to_end.Record(end_to_end);
  histograms_.step.Record(label->latency().extract_ns() + label->latency().temporal_ns());
  histograms_.queue_wait.Record(label->latency().queue_wait_ns());
}

void Pipeline::EndTurn(std::shared_ptr<Session> s) {
  s->last_input_steady_ns.store(std::max(s->last_input_steady_ns.load(), SteadyNs()),
                                std::memory_order_relaxed);
  ReleaseScheduled(std::move(s));
}

void Pipeline::ReleaseScheduled(std::shared_ptr<Session> s) {
  s->scheduled.store(false, std::memory_order_seq_cst);
  std::atomic_thread_fence(std::memory_order_seq_cst);
  if ((s->ring.SizeApprox() > 0 || s->control.size_approx() > 0) &&
      !s->scheduled.exchange(true, std::memory_order_acq_rel)) {
    run_queue_.enqueue(std::move(s));
  }
}

void Pipeline::RunTurn(std::shared_ptr<Session> s) {
  if (!BeginTurn(&s)) return;
  for (int i = 0; i < options_.max_frames_per_turn; ++i) {
    FramePtr frame;
    if (!NextFrame(s.get(), &frame)) break;
    // This worker's, reused: Process resets it, keeping its buffers.
    thread_local msg::FrameLabels label;
    const bool labelled = processor_.Process(s.get(), *frame, SteadyNs(), &label);
    FinishFrame(s.get(), std::move(frame), labelled, &label);
  }
  EndTurn(std::move(s));
}

void Pipeline::RunBatchTurn(std::shared_ptr<Session> first) {
  // Form the batch: whatever else is ready now, then, while it is not full
  // and some other stream could still bring a frame, wait for company up to
  // batch_wait_ns after the first stream was taken. A lone stream never
  // waits.
  // This worker's, reused from turn to turn, emptied at its end (no
  // allocation once they have grown to max_batch).
  thread_local std::vector<std::shared_ptr<Session>> batch, active;
  thread_local std::vector<BatchSlot> slots;
  thread_local std::vector<FramePtr> frames;
  thread_local std::vector<msg::FrameLabels> labels;
  batch.clear();
  active.clear();
  batch.push_back(std::move(first));
  const int64_t deadline = SteadyNs() + options_.batch_wait_ns;
  auto take_ready = [&] {
    std::shared_ptr<Session> more[64];
    while (static_cast<int>(batch.size()) < options_.max_batch) {
      const size_t want = std::min<size_t>(64, options_.max_batch - batch.size());
      const size_t got = run_queue_.try_dequeue_bulk(more, want);
      if (got == 0) break;
      for (size_t i = 0; i < got; ++i) batch.push_back(std::move(more[i]));
    }
  };
  take_ready();
  while (static_cast<int>(batch.size()) < options_.max_batch && sessions_active() > batch.size()) {
    const int64_t left = deadline - SteadyNs();
    if (left <= 0) break;
    std::shared_ptr<Session> next;
    if (!run_queue_.wait_dequeue_timed(next, std::chrono::nanoseconds(left))) break;
    batch.push_back(std::move(next));
    take_ready();
  }
  // Sessions held for a hand-over leave the batch (BeginTurn requeues them).
  for (auto& s : batch) {
    if (BeginTurn(&s)) active.push_back(std::move(s));
  }
  batch.clear();
  // Up to max_frames_per_turn rounds, one frame of each stream per round,
  // one engine call per round.
  if (labels.size() < active.size()) labels.resize(active.size());
  for (int round = 0; round < options_.max_frames_per_turn; ++round) {
    slots.clear();
    frames.clear();
    for (size_t i = 0; i < active.size(); ++i) {
      FramePtr frame;
      if (!NextFrame(active[i].get(), &frame)) continue;
      slots.push_back(BatchSlot{active[i].get(), frame.get(), SteadyNs(), &labels[slots.size()]});
      frames.push_back(std::move(frame));
    }
    if (slots.empty()) break;
    processor_.ProcessBatch(slots);
    for (size_t k = 0; k < slots.size(); ++k) {
      FinishFrame(slots[k].session, std::move(frames[k]), slots[k].labelled, slots[k].label);
    }
  }
  slots.clear();
  frames.clear();
  for (auto& s : active) EndTurn(std::move(s));
  active.clear();
}

void Pipeline::ServeControl(Session* s) {
  ControlRequest req;
  while (s->control.try_dequeue(req)) {
    if (req.history)
      req.history->reply.set_value(s->History(req.history->first_seq, req.history->last_seq));
    if (req.adopt) ApplyAdoption(s, *req.adopt);
    if ((req.new_to_fleet || !req.failover.empty()) && !s->worker.adopted &&
        s->worker.engine.frames_seen() == 0) {
      s->worker.pending_failover = req.failover;
    }
    if (req.copy_state) {
      const Session::WorkerState& w = s->worker;
      if (s->hold_until_ns.load(std::memory_order_acquire) != 0 ||
          (w.engine.frames_seen() == 0 && !w.has_last)) {
        spdlog::warn("stream '{}': no state to copy yet (this replica is waiting for it too)",
                     s->stream_id());
      } else {
        msg::StreamState state;
        FillState(*s, &state);
        req.copy_state(&state);
      }
    }
    req = ControlRequest{};
  }
}

namespace {

std::string Hex(uint64_t v) {
  char buf[17];
  std::snprintf(buf, sizeof(buf), "%016llx", static_cast<unsigned long long>(v));
  return buf;
}

}  // namespace

void Pipeline::ApplyAdoption(Session* s, const msg::StreamState& state) {
  Session::WorkerState& w = s->worker;
  if (w.engine.frames_seen() > 0 || w.adopted) {
    spdlog::warn(
        "stream '{}': state from replica '{}' arrived after this replica started the "
        "stream without it; refused, the stream goes on from its own state",
        s->stream_id(), state.from_replica());
    return;
  }
  // A state of another model (another architecture, or the same one in
  // another precision: docs/design/precision.md) is refused. Only its
  // engine state: the sequence bookkeeping still says which frames the
  // sender labelled, so that none is labelled twice or reported missing.
  std::string refusal;
  if (state.model_fingerprint() != model_.fingerprint()) {
    refusal = "it was made by another model (fingerprint " + Hex(state.model_fingerprint()) +
              ", this replica's " + Hex(model_.fingerprint()) + ")";
  } else {
    const std::string bytes(reinterpret_cast<const char*>(state.engine_state().data()),
                            state.engine_state().size());
    if (Status st = w.engine.Deserialize(bytes); !st.ok()) refusal = st.message();
  }
  w.has_last = state.has_last();
  w.last_seq = state.last_seq();
  w.last_episode = state.last_episode();
  w.last_source_stamp_ns = state.last_source_stamp_ns();
  // A hand-over overlaps: the sender labelled frames this replica holds.
  // A snapshot does not (its sender died); the frames it missed show as
  // the next label's seq_gap.
  w.adopted = state.has_last() && !state.snapshot();
  w.adopted_through_seq = state.last_seq();
  w.adopted_episode = state.last_episode();
  w.adopted_through_stamp_ns = state.last_source_stamp_ns();
  if (!refusal.empty()) {
    spdlog::warn(
        "stream '{}': state from replica '{}' refused: {}; the stream starts fresh after "
        "seq {}",
        s->stream_id(), state.from_replica(), refusal, state.last_seq());
    w.pending_failover = "state from replica '" + state.from_replica() + "' refused: " + refusal;
  } else {
    w.step_gate.Restore({state.rate_primed(), state.rate_next_ns(), state.rate_last_stamp_ns()});
    w.has_last_output = state.has_last_output();
    if (w.has_last_output) {
      auto vec = [](const std::vector<float>& v) {
        return Vec(Eigen::Map<const Vec>(v.data(), static_cast<Eigen::Index>(v.size())));
      };
      w.last_output = FrameOutput();
      w.last_output.frame_index = state.last_output_frame_index();
      w.last_output.action_label = state.last_output_action_label();
      w.last_output.action_probs = vec(state.last_output_action_probs());
      w.last_output.clip_label = state.last_output_clip_label();
      w.last_output.clip_probs = vec(state.last_output_clip_probs());
      w.last_output.feature = vec(state.last_output_feature());
    }
    if (state.snapshot()) {
      w.pending_note = "restored from the snapshot replica '" + state.from_replica() +
                       "' sent after seq " + std::to_string(state.last_seq()) +
                       "; it left the fleet without handing the stream over";
    }
    w.pending_failover.clear();
    totals_.streams_adopted.fetch_add(1, std::memory_order_relaxed);
    spdlog::info("stream '{}': continues from replica '{}' after seq {} ({} frames of state)",
                 s->stream_id(), state.from_replica(), state.last_seq(), w.engine.frames_seen());
  }
  s->hold_until_ns.store(0, std::memory_order_release);
}

void Pipeline::SetNewStreamPolicy(std::function<NewStream(const std::string&)> policy) {
  new_stream_policy_ = std::move(policy);
}

void Pipeline::Adopt(std::unique_ptr<msg::StreamState> state) {
  // Built before the lock, as in Submit; unused when the stream has a session.
  std::shared_ptr<Session> fresh = MakeSession(state->stream_id());
  std::unique_lock lock = table_.LockWriters();
  if (!accepting_.load(std::memory_order_acquire)) return;
  const SessionTable::Map& table = table_.Current();
  auto it = table.find(state->stream_id());
  std::shared_ptr<Session> s = it != table.end() ? it->second : fresh;
  if (s == fresh) InstallLocked(fresh);
  // Under the writer lock the session is open (writers close and remove it
  // in one hold), so the request cannot land in a session being ended.
  ControlRequest req;
  req.adopt = std::move(state);
  s->control.enqueue(std::move(req));
  // The adoption clears the hold; the turn that serves it runs held frames.
  s->hold_until_ns.store(0, std::memory_order_release);
  Schedule(s.get());
}

bool Pipeline::RequestState(const std::string& stream_id,
                            std::function<void(msg::StreamState*)> done) {
  EpochReadSection read;
  const SessionTable::Map& table = table_.Read();
  auto it = table.find(stream_id);
  if (it == table.end() || !it->second->TryPin()) return false;
  Session* s = it->second.get();
  ControlRequest req;
  req.copy_state = std::move(done);
  s->control.enqueue(std::move(req));
  Schedule(s);
  s->Unpin();
  return true;
}

void Pipeline::ReleaseExpiredHolds(int64_t now) {
  EpochReadSection read;
  for (const auto& [id, s] : table_.Read()) {
    const int64_t hold = s->hold_until_ns.load(std::memory_order_acquire);
    if (hold == 0 || now < hold) continue;
    int64_t expected = hold;
    if (!s->hold_until_ns.compare_exchange_strong(expected, 0)) continue;
    // The session's first label says why (NewStream::failover, set when it
    // was created held). A session being ended meanwhile is claimed, so
    // Schedule leaves it alone.
    Schedule(s.get());
  }
}

size_t Pipeline::EndHoldsFrom(const std::string& replica, const std::string& failover) {
  EpochReadSection read;
  size_t released = 0;
  for (const auto& [id, s] : table_.Read()) {
    if (s->hold_from != replica || s->hold_until_ns.load(std::memory_order_acquire) == 0) continue;
    // The request goes first, so that the turn the release schedules sees
    // it before the first frame (BeginTurn). Should the hold end otherwise
    // meanwhile (a state came after all, or it expired), the request
    // changes nothing once a frame was stepped or a state adopted.
    ControlRequest req;
    req.new_to_fleet = failover.empty();
    req.failover = failover;
    s->control.enqueue(std::move(req));
    int64_t expected = s->hold_until_ns.load(std::memory_order_acquire);
    if (expected != 0 && s->hold_until_ns.compare_exchange_strong(expected, 0)) ++released;
    Schedule(s.get());
  }
  return released;
}

void Pipeline::ExtendHolds(int64_t until) {
  EpochReadSection read;
  for (const auto& [id, s] : table_.Read()) {
    int64_t hold = s->hold_until_ns.load(std::memory_order_acquire);
    // A hold that ends meanwhile (0) stays ended.
    while (hold != 0 && hold < until && !s->hold_until_ns.compare_exchange_weak(hold, until)) {
    }
  }
}

std::vector<std::pair<std::string, std::string>> Pipeline::HeldStreams() const {
  EpochReadSection read;
  std::vector<std::pair<std::string, std::string>> held;
  for (const auto& [id, s] : table_.Read()) {
    if (!s->hold_from.empty() && s->hold_until_ns.load(std::memory_order_acquire) != 0) {
      held.emplace_back(id, s->hold_from);
    }
  }
  return held;
}

int64_t Pipeline::LastInputNs(const std::string& stream_id) const {
  EpochReadSection read;
  const SessionTable::Map& table = table_.Read();
  auto it = table.find(stream_id);
  return it == table.end() ? 0 : it->second->last_input_steady_ns.load(std::memory_order_relaxed);
}

bool Pipeline::ClaimForRemoval(const std::shared_ptr<Session>& s,
                               const std::function<bool(const Session&)>& removable) {
  if (!removable(*s)) return false;
  bool expected = false;
  // Claiming `scheduled` keeps every worker away from the session.
  if (!s->scheduled.compare_exchange_strong(expected, true)) return false;
  // Closing it keeps every producer away. A producer that pushed since the
  // first look has left its frame in the ring, and the second look sees it.
  if (!s->TryClose()) {
    ReleaseScheduled(s);
    return false;
  }
  if (!removable(*s)) {
    s->Reopen();
    ReleaseScheduled(s);
    return false;
  }
  return true;
}

Pipeline::HandOverOutcome Pipeline::HandOver(const std::string& stream_id,
                                             const std::string& detail, msg::StreamState* state) {
  std::shared_ptr<Session> s;
  {
    std::unique_lock lock = table_.LockWriters();
    SessionTable::Map next = table_.Current();
    auto it = next.find(stream_id);
    if (it == next.end()) return HandOverOutcome::kNotFound;
    auto quiet = [](const Session& c) {
      return c.ring.SizeApprox() == 0 && c.control.size_approx() == 0 &&
             c.hold_until_ns.load() == 0;
    };
    if (!ClaimForRemoval(it->second, quiet)) return HandOverOutcome::kBusy;
    s = std::move(it->second);
    FillState(*s, state);
    EndSession(s, msg::STATUS_END_OF_SESSION_MOVED, detail);
    next.erase(it);
    table_.Publish(std::move(next));
  }
  RetireCounters(s.get());
  return HandOverOutcome::kHandedOver;
}

bool Pipeline::DropHeld(const std::string& stream_id) {
  std::shared_ptr<Session> s;
  {
    std::unique_lock lock = table_.LockWriters();
    SessionTable::Map next = table_.Current();
    auto it = next.find(stream_id);
    if (it == next.end()) return false;
    auto held = [](const Session& c) {
      return c.hold_until_ns.load(std::memory_order_acquire) != 0;
    };
    if (!ClaimForRemoval(it->second, held)) return false;
    s = std::move(it->second);
    next.erase(it);
    table_.Publish(std::move(next));
  }
  // Its frames are the stream's owner's to label: not counted as dropped.
  FramePtr frame;
  while (s->ring.TryPop(&frame)) {
  }
  ControlRequest req;
  while (s->control.try_dequeue(req)) {
    if (req.history) {
      req.history->reply.set_value(HistorySlice{
          Status::NotFound("stream '" + s->stream_id() + "' moved away before it started here"),
          {}});
    }
  }
  RetireCounters(s.get());
  return true;
}

bool Pipeline::DiscardIfStale(const std::string& stream_id, int64_t stale_ns, int64_t now) {
  std::shared_ptr<Session> s;
  {
    std::unique_lock lock = table_.LockWriters();
    SessionTable::Map next = table_.Current();
    auto it = next.find(stream_id);
    if (it == next.end()) return false;
    auto stale = [&](const Session& c) {
      return now - c.last_input_steady_ns.load(std::memory_order_relaxed) > stale_ns &&
             c.ring.SizeApprox() == 0 && c.control.size_approx() == 0;
    };
    if (!ClaimForRemoval(it->second, stale)) return false;
    s = std::move(it->second);
    EndSession(s, msg::STATUS_END_OF_SESSION_MOVED, "stale after a partition", false);
    next.erase(it);
    table_.Publish(std::move(next));
  }
  RetireCounters(s.get());
  return true;
}

void Pipeline::FillState(const Session& s, msg::StreamState* state) const {
  const Session::WorkerState& w = s.worker;
  state->stream_id(s.stream_id());
  state->model_fingerprint(model_.fingerprint());
  state->has_last(w.has_last);
  state->last_seq(w.last_seq);
  state->last_episode(w.last_episode);
  state->last_source_stamp_ns(w.last_source_stamp_ns);
  const std::string bytes = w.engine.Serialize();
  state->engine_state().assign(bytes.begin(), bytes.end());
  const StepRateGate::State gate = w.step_gate.state();
  state->rate_primed(gate.primed);
  state->rate_next_ns(gate.next_ns);
  state->rate_last_stamp_ns(gate.last_stamp_ns);
  state->has_last_output(w.has_last_output);
  if (w.has_last_output) {
    const FrameOutput& o = w.last_output;
    auto assign = [](const Vec& v, std::vector<float>* out) {
      out->assign(v.data(), v.data() + v.size());
    };
    state->last_output_frame_index(o.frame_index);
    state->last_output_action_label(o.action_label);
    assign(o.action_probs, &state->last_output_action_probs());
    state->last_output_clip_label(o.clip_label);
    assign(o.clip_probs, &state->last_output_clip_probs());
    assign(o.feature, &state->last_output_feature());
  }
}

void Pipeline::SetSnapshotSink(int every_frames, std::function<void(msg::StreamState*)> sink) {
  snapshot_every_frames_ = every_frames;
  snapshot_sink_ = every_frames > 0 ? std::move(sink) : nullptr;
}

bool Pipeline::HasSession(const std::string& stream_id) const {
  EpochReadSection read;
  const SessionTable::Map& table = table_.Read();
  return table.find(stream_id) != table.end();
}

std::vector<std::string> Pipeline::StreamIds() const {
  EpochReadSection read;
  const SessionTable::Map& table = table_.Read();
  std::vector<std::string> ids;
  ids.reserve(table.size());
  for (const auto& [id, s] : table) ids.push_back(id);
  return ids;
}

void Pipeline::Publish(Session* s, msg::FrameLabels* label) {
  const int64_t start = SteadyNs();
  if (!SendLabel(label)) {
    totals_.publish_failures.fetch_add(1, std::memory_order_relaxed);
    log_->Warn(Problem::kPublish, "stream '" + s->stream_id() + "': label seq " +
                                      std::to_string(label->seq()) + " could not be published");
  }
  s->latency.publish.Record(static_cast<uint64_t>(SteadyNs() - start));
}

bool Pipeline::SendLabel(msg::FrameLabels* label) {
  if (!options_.replica_id.empty()) label->served_by(options_.replica_id);
  return sink_->PublishLabel(*label);
}

void Pipeline::RefuseInvalid(const std::string& stream_id, uint64_t seq, int64_t stamp_ns,
                             uint64_t episode, const Status& why) {
  totals_.rejected_invalid.fetch_add(1, std::memory_order_relaxed);
  bool live = false;
  {
    EpochReadSection read;
    const SessionTable::Map& table = table_.Read();
    auto it = table.find(stream_id);
    if (it != table.end() && it->second->TryPin()) {
      it->second->counters.rejected_invalid.fetch_add(1, std::memory_order_relaxed);
      it->second->Unpin();
      live = true;
    }
  }
  log_->Warn(Problem::kInvalidInput, "stream '" + stream_id + "' seq " + std::to_string(seq) +
                                         " refused: " + why.message());
  msg::FrameLabels label;
  FrameProcessor::FillStatusLabel(stream_id, seq, stamp_ns, episode, msg::STATUS_INVALID_INPUT,
                                  why.message(), &label);
  if (!SendLabel(&label)) totals_.publish_failures.fetch_add(1);
  // A refused frame of an unknown stream opens nothing: release its instance.
  if (!live) sink_->StreamEnded(stream_id);
}

void Pipeline::EndSession(const std::shared_ptr<Session>& s, msg::LabelStatus status,
                          const std::string& detail, bool publish_label) {
  Session::WorkerState& w = s->worker;
  msg::FrameLabels label;
  FrameProcessor::FillStatusLabel(s->stream_id(), w.last_seq, w.last_source_stamp_ns,
                                  w.last_episode, status, detail, &label);
  label.frame_index(static_cast<uint64_t>(w.engine.frames_seen()));
  label.dropped_queue_full(s->pending_dropped_queue_full.exchange(0));
  label.dropped_duplicate(w.pending_dropped_duplicate);
  w.pending_dropped_duplicate = 0;
  uint32_t left = 0;
  FramePtr frame;
  while (s->ring.TryPop(&frame)) ++left;
  s->counters.dropped_shutdown.fetch_add(left, std::memory_order_relaxed);
  label.dropped_shutdown(left);
  ControlRequest req;
  while (s->control.try_dequeue(req)) {
    if (req.history) {
      req.history->reply.set_value(HistorySlice{
          Status::NotFound("stream '" + s->stream_id() + "' ended (" + detail + ")"), {}});
    }
  }
  if (publish_label && !SendLabel(&label)) totals_.publish_failures.fetch_add(1);
  sink_->StreamEnded(s->stream_id());
}

void Pipeline::RetireCounters(Session* s) {
  // The session is out of the table, and a report that read the table
  // before it left holds retired_mu_ until it is done: no telemetry read
  // can race this drain, nor count the session twice.
  std::lock_guard lock(retired_mu_);
  StreamRow last = ReadStream(s);
  AddCounters(s->counters, &retired_);
  auto keep = [](std::vector<uint64_t>* from, std::vector<uint64_t>* into) {
    // Bounded: a flood of short streams cannot grow this without limit.
    const size_t room = kMaxRetiredSamples - std::min(into->size(), kMaxRetiredSamples);
    into->insert(into->end(), from->begin(), from->begin() + std::min(room, from->size()));
  };
  keep(&last.end_to_end, &retired_samples_.end_to_end);
  keep(&last.queue_wait, &retired_samples_.queue_wait);
  keep(&last.decode, &retired_samples_.decode);
  keep(&last.extract, &retired_samples_.extract);
  keep(&last.temporal, &retired_samples_.temporal);
  keep(&last.publish, &retired_samples_.publish);
}

int Pipeline::EvictIdle(int64_t now) {
  auto idle = [&](const Session& s) {
    return now - s.last_input_steady_ns.load(std::memory_order_relaxed) >
               options_.idle_timeout_ns &&
           s.ring.SizeApprox() == 0 && s.control.size_approx() == 0;
  };
  // The scan (every 100 ms) takes no lock; only a stream found idle is
  // looked at again under the writer lock, which producers of other streams
  // never take.
  std::vector<std::shared_ptr<Session>> candidates;
  {
    EpochReadSection read;
    for (const auto& [id, s] : table_.Read()) {
      if (idle(*s)) candidates.push_back(s);
    }
  }
  std::vector<std::shared_ptr<Session>> ended;
  {
    std::unique_lock lock = table_.LockWriters();
    if (!candidates.empty()) {
      SessionTable::Map next = table_.Current();
      for (const std::shared_ptr<Session>& s : candidates) {
        auto it = next.find(s->stream_id());
        if (it == next.end() || it->second != s) continue;
        if (!ClaimForRemoval(s, idle)) continue;
        EndSession(
            s, msg::STATUS_END_OF_SESSION_IDLE,
            "idle for more than " + std::to_string(options_.idle_timeout_ns / 1'000'000) + " ms");
        ended.push_back(s);
        next.erase(it);
      }
      if (!ended.empty()) table_.Publish(std::move(next));
    }
    table_.Reclaim();
  }
  for (const auto& s : ended) {
    RetireCounters(s.get());
    totals_.sessions_evicted.fetch_add(1, std::memory_order_relaxed);
    spdlog::info("stream '{}' ended after {} ms idle ({} frames processed)", s->stream_id(),
                 options_.idle_timeout_ns / 1'000'000, s->counters.frames_processed.load());
  }
  return static_cast<int>(ended.size());
}

HistorySlice Pipeline::FetchHistory(const std::string& stream_id, uint64_t first_seq,
                                    uint64_t last_seq, int64_t timeout_ns) {
  ControlRequest req;
  req.history = std::make_unique<HistoryRequest>();
  req.history->first_seq = first_seq;
  req.history->last_seq = last_seq;
  std::future<HistorySlice> reply = req.history->reply.get_future();
  {
    EpochReadSection read;
    const SessionTable::Map& table = table_.Read();
    auto it = table.find(stream_id);
    if (it == table.end() || !accepting_.load() || !it->second->TryPin()) {
      return HistorySlice{Status::NotFound("stream '" + stream_id + "' has no live session"), {}};
    }
    it->second->control.enqueue(std::move(req));
    Schedule(it->second.get());
    it->second->Unpin();
  }
  if (reply.wait_for(std::chrono::nanoseconds(timeout_ns)) != std::future_status::ready) {
    return HistorySlice{Status::IoError("stream '" + stream_id + "' history not served within " +
                                        std::to_string(timeout_ns / 1'000'000) + " ms"),
                        {}};
  }
  return reply.get();
}

bool Pipeline::Drain(int64_t timeout_ns) {
  if (drained_.exchange(true)) return true;
  {
    std::unique_lock lock = table_.LockWriters();
    accepting_.store(false, std::memory_order_seq_cst);
  }
  // Every Submit that saw intake open is done pushing once its section ends.
  EpochWaitPassed(EpochRetireTag());
  // A stream held for a hand-over gets no state now: its frames are
  // processed like the rest (the first label says RESET_FAILOVER).
  ReleaseExpiredHolds(std::numeric_limits<int64_t>::max());
  const int64_t deadline = SteadyNs() + timeout_ns;
  bool done = false;
  while (!done) {
    done = true;
    {
      EpochReadSection read;
      for (const auto& [id, s] : table_.Read()) {
        if (s->ring.SizeApprox() > 0 || s->scheduled.load()) {
          done = false;
          break;
        }
      }
    }
    if (done || SteadyNs() >= deadline) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  stop_workers_.store(true);
  for (auto& t : workers_) t.join();
  workers_.clear();
  std::vector<std::shared_ptr<Session>> all;
  {
    std::unique_lock lock = table_.LockWriters();
    for (const auto& [id, s] : table_.Current()) {
      // Closed, so that a late RequestState or FetchHistory finds nothing.
      while (!s->TryClose()) std::this_thread::yield();
      EndSession(s, msg::STATUS_END_OF_SESSION_SHUTDOWN, "service shutdown");
      all.push_back(s);
    }
    table_.Publish({});
  }
  table_.WaitForReaders();
  for (const auto& s : all) RetireCounters(s.get());
  return done;
}

void Pipeline::CollectTelemetry(int max_streams, msg::Telemetry* report) {
  std::vector<StreamRow> rows;
  msg::StreamTelemetry total;
  {
    std::lock_guard lock(retired_mu_);
    {
      EpochReadSection read;
      const SessionTable::Map& table = table_.Read();
      rows.reserve(table.size() + 1);
      for (const auto& [id, s] : table) rows.push_back(ReadStream(s.get()));
      report->sessions_active(static_cast<uint32_t>(table.size()));
    }
    total = retired_;
    // Ended streams' last samples count in the totals, not as rows.
    StreamRow ended = std::move(retired_samples_);
    retired_samples_ = StreamRow();
    ended.row = msg::StreamTelemetry();
    rows.push_back(std::move(ended));
  }
  total.rejected_invalid(totals_.rejected_invalid.load());
  total.rejected_session_limit(totals_.rejected_session_limit.load());
  total.dropped_shutdown(total.dropped_shutdown() + totals_.rejected_shutdown.load());
  MergeRows(&rows, &total);
  rows.pop_back();  // the ended streams' samples, merged into the totals above
  std::sort(rows.begin(), rows.end(), [](const StreamRow& a, const StreamRow& b) {
    return a.row.frames_in() > b.row.frames_in();
  });
  report->streams().clear();
  for (size_t i = 0; i < rows.size() && i < static_cast<size_t>(max_streams); ++i) {
    report->streams().push_back(rows[i].row);
  }
  report->total(total);
  report->sessions_evicted(totals_.sessions_evicted.load());
  report->run_queue_depth(static_cast<uint32_t>(run_queue_.size_approx()));
  report->workers(static_cast<uint32_t>(options_.workers));
}

}  // namespace pn4d::service
