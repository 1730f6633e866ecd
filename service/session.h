// Session: everything the service keeps for one input stream — its bounded
// frame ring, its scheduling flag, the engine's recurrent state, sequence
// bookkeeping, the retained history for the batch endpoint, counters and
// latency samples.
//
// Ownership and thread-safety, field by field:
//  - ring, control, scheduled, the atomics in Counters, last_input_steady_ns
//    and the latency recorders may be touched from any thread; a producer
//    pushes into ring or control only while it holds a pin (TryPin);
//  - everything in `worker` belongs to whichever worker holds the session,
//    i.e. the thread that moved `scheduled` from false to true and dequeued
//    it from the run queue. There is at most one such thread at a time, so
//    these fields need no lock.
#pragma once

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <deque>
#include <functional>
#include <future>
#include <memory>
#include <string>
#include <vector>

#include "common/status.h"
#include "concurrentqueue/concurrentqueue.h"
#include "engine/model.h"
#include "engine/session_state.h"
#include "engine/step_rate.h"
#include "pn4d_fleet.h"
#include "service/bounded_ring.h"
#include "service/frame.h"
#include "service/latency_recorder.h"

namespace pn4d::service {

// Frames [first_seq, last_seq] of a stream's retained history.
struct HistorySlice {
  Status status;
  std::vector<SharedFrame> frames;
};

struct HistoryRequest {
  uint64_t first_seq = 0;
  uint64_t last_seq = 0;
  std::promise<HistorySlice> reply;
};

// Work for the worker that next holds a session, served before its frames:
// a history request (batch), or a stream's state handed over by the fleet
// replica that served it before (docs/design/fleet.md).
struct ControlRequest {
  std::unique_ptr<HistoryRequest> history;
  std::unique_ptr<msg::StreamState> adopt;
  // Fleet, replication 2: a copy of the state for a replica that starts
  // serving the stream, taken between two frames.
  std::function<void(msg::StreamState* state)> copy_state;
  // Fleet: the replica this session was held for has handed over every
  // stream it had, and not this one: the stream is new to the fleet, so its
  // first label is STATUS_OK, not a failover (Pipeline::EndHoldsFrom).
  bool new_to_fleet = false;
  // Fleet: the replica it was held for left without handing it over: the
  // first label says so (a failover), unless a state came after all.
  std::string failover;
};

struct SessionCounters {
  std::atomic<uint64_t> frames_in{0};
  std::atomic<uint64_t> frames_processed{0};
  std::atomic<uint64_t> dropped_queue_full{0};
  std::atomic<uint64_t> dropped_duplicate{0};
  std::atomic<uint64_t> dropped_shutdown{0};
  std::atomic<uint64_t> rejected_invalid{0};
  std::atomic<uint64_t> model_errors{0};
  std::atomic<uint64_t> seq_gaps{0};
  std::atomic<uint64_t> session_resets{0};
};

struct SessionLatency {
  LatencyRecorder end_to_end, queue_wait, decode, extract, temporal, publish;
};

struct SessionOptions {
  size_t ring_capacity = 8;
  int history_frames = 64;
  size_t history_max_bytes = 16u << 20;
};

// A stream's retained frames, oldest first: a ring that grows to the
// history's frame bound once and then reuses its slots, so that retaining a
// frame and evicting the oldest allocates nothing (std::deque allocates and
// frees a block every few dozen frames).
class FrameHistory {
 public:
  size_t size() const { return size_; }
  bool empty() const { return size_ == 0; }
  const SharedFrame& operator[](size_t i) const { return slots_[(head_ + i) % slots_.size()]; }
  const SharedFrame& front() const { return (*this)[0]; }
  const SharedFrame& back() const { return (*this)[size_ - 1]; }
  void push_back(SharedFrame frame) {
    if (size_ == slots_.size()) Grow();
    slots_[(head_ + size_) % slots_.size()] = std::move(frame);
    ++size_;
  }
  void pop_front() {
    slots_[head_].reset();
    head_ = (head_ + 1) % slots_.size();
    --size_;
  }
  void clear() {
    while (size_ > 0) pop_front();
  }

 private:
  void Grow() {
    std::vector<SharedFrame> bigger(std::max<size_t>(8, 2 * slots_.size()));
    for (size_t i = 0; i < size_; ++i) bigger[i] = std::move(slots_[(head_ + i) % slots_.size()]);
    slots_ = std::move(bigger);
    head_ = 0;
  }
  std::vector<SharedFrame> slots_;
  size_t head_ = 0, size_ = 0;
};

class Session : public std::enable_shared_from_this<Session> {
 public:
  Session(std::string stream_id, OnlineSession engine_state, const SessionOptions& opt);

  const std::string& stream_id() const { return stream_id_; }
  const SessionOptions& options() const { return options_; }

  // Admission (docs/design/admission.md). A producer pins the session for
  // the span of one push; TryPin fails once the session is closed, and the
  // producer then treats the stream as one without a session. TryClose
  // succeeds only while no producer holds a pin, so that the writer who
  // closes a session (to remove it from the table) sees every push that
  // was made and no push can follow. Reopen undoes a TryClose that found
  // work after all. Pins never wait.
  bool TryPin() {
    if ((admission_.fetch_add(1, std::memory_order_acq_rel) & kClosed) == 0) return true;
    admission_.fetch_sub(1, std::memory_order_release);
    return false;
  }
  void Unpin() { admission_.fetch_sub(1, std::memory_order_release); }
  bool TryClose() {
    uint32_t open_unpinned = 0;
    return admission_.compare_exchange_strong(open_unpinned, kClosed, std::memory_order_acq_rel);
  }
  void Reopen() { admission_.fetch_and(~kClosed, std::memory_order_acq_rel); }

  BoundedRing<FramePtr> ring;
  moodycamel::ConcurrentQueue<ControlRequest> control;
  // Fleet: while non-zero (a steady-clock deadline), the session's frames
  // wait unprocessed for the state of the replica it moves from.
  std::atomic<int64_t> hold_until_ns{0};
  // The replica whose state a held session waits for (NewStream::hold_from);
  // set before the session is published, then read-only.
  std::string hold_from;
  // True while the session is on the run queue or held by a worker.
  std::atomic<bool> scheduled{false};
  std::atomic<int64_t> last_input_steady_ns{0};
  // Frames dropped by backpressure since the last label (producers add, the
  // worker takes them into the next label).
  std::atomic<uint32_t> pending_dropped_queue_full{0};
  std::atomic<int32_t> last_action_label{-1};
  std::atomic<float> last_confidence{0.0f};
  SessionCounters counters;
  SessionLatency latency;

  struct WorkerState {
    explicit WorkerState(OnlineSession e) : engine(std::move(e)) {}
    OnlineSession engine;
    bool has_last = false;
    uint64_t last_seq = 0;
    uint64_t last_episode = 0;
    int64_t last_source_stamp_ns = 0;
    uint32_t pending_dropped_duplicate = 0;
    // Fleet hand-over: frames up to this seq of this episode were labelled
    // by the replica the stream came from, and are dropped here unseen.
    bool adopted = false;
    uint64_t adopted_through_seq = 0;
    uint64_t adopted_episode = 0;
    int64_t adopted_through_stamp_ns = 0;  // the sender's last source stamp; 0: none
    // Non-empty: the next label is STATUS_SESSION_RESET_FAILOVER, saying this.
    std::string pending_failover;
    // Non-empty: the next label's status_detail (a restore from a snapshot).
    std::string pending_note;
    FrameHistory history;
    size_t history_bytes = 0;
    // Rate-aware stepping (docs/design/service.md): which frames step the
    // model, and the last step's output, which labels the frames between.
    StepRateGate step_gate;
    bool has_last_output = false;
    FrameOutput last_output;
  } worker;

  // Worker only: retains `frame`, evicting the oldest past the frame and
  // byte budgets; a frame bigger than the whole byte budget is not kept.
  void Retain(SharedFrame frame);
  // Worker only: the retained frames with seq in [first, last], in order.
  HistorySlice History(uint64_t first_seq, uint64_t last_seq) const;
  // Worker only: forgets the history (a reset starts a new sequence).
  void ClearHistory();

 private:
  static constexpr uint32_t kClosed = 1u << 31;
  // Pins held (low bits) and the closed flag (high bit).
  std::atomic<uint32_t> admission_{0};
  const std::string stream_id_;
  const SessionOptions options_;
};

// Deterministic resampling seed of a stream (FNV-1a of its id), so a stream's
// labels do not depend on which worker or which run processed it.
uint64_t StreamSeed(const std::string& stream_id);

}  // namespace pn4d::service
