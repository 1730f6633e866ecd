// Pipeline: the online path of the service, independent of DDS. Frames that
// passed validation are submitted from any thread (DDS callbacks); each goes
// into its stream's bounded ring; a stream with work is put on the run queue;
// N workers each take a stream, step its frames strictly in order through
// the engine, publish one label per frame, and put the stream back.
//
// Thread-safety: Submit, Refuse, FetchHistory, CollectTelemetry and EvictIdle
// may be called from any thread at any time between Start and Drain. Frames
// of one stream are stepped by one worker at a time; different streams run
// in parallel. The per-frame path of a stream with a session takes no lock:
// a read of the copy-on-write session table inside an epoch read section,
// a pin on the session, a lock-free ring and a lock-free run queue
// (docs/design/admission.md). Only a stream new to the table (or one whose
// session is being ended right then) takes the table's writer lock, and
// never while its engine state is built.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <unordered_map>
#include <utility>
#include <vector>

#include "concurrentqueue/blockingconcurrentqueue.h"
#include "engine/model.h"
#include "pn4d/proto/serve_config.pb.h"
#include "pn4d_telemetry.h"
#include "service/frame.h"
#include "service/frame_processor.h"
#include "service/frame_validator.h"
#include "service/label_sink.h"
#include "service/latency_histogram.h"
#include "service/rate_limited_log.h"
#include "service/recording_store.h"
#include "service/session.h"
#include "service/session_table.h"
#include "service/telemetry_report.h"

namespace pn4d::service {

struct PipelineOptions {
  int workers = 2;
  size_t ring_capacity = 8;
  int max_frames_per_turn = 4;
  // Streams a worker steps together in one engine call (Model::StepBatch);
  // 1: one stream at a time. A batch waits at most batch_wait_ns for
  // company, and never when no other stream has a session.
  int max_batch = 1;
  int64_t batch_wait_ns = 1'000'000;
  proto::Backpressure backpressure = proto::BACKPRESSURE_DROP_OLDEST;
  FrameLimits limits;
  int max_sessions = 64;
  int64_t idle_timeout_ns = 10'000'000'000;
  int history_frames = 64;
  size_t history_max_bytes = 16u << 20;
  ProcessorOptions processor;
  std::string replica_id;  // every label's served_by (fleet.replica_id, or service_id)
};

// PipelineOptions from a validated ServeConfig.
PipelineOptions PipelineOptionsFromConfig(const proto::ServeConfig& config);

enum class SubmitOutcome {
  kQueued,
  kQueuedDroppedOldest,   // queued; the stream's oldest queued frame was dropped
  kRejectedQueueFull,     // reject-newest policy, ring full
  kRejectedSessionLimit,  // a new stream past max_sessions (a label says so)
  kRejectedShutdown,      // intake closed
};

class Pipeline {
 public:
  // `model` (causal) and `sink` must outlive the pipeline.
  Pipeline(const Model& model, const PipelineOptions& opt, LabelSink* sink, RateLimitedLog* log);
  ~Pipeline();
  Pipeline(const Pipeline&) = delete;
  Pipeline& operator=(const Pipeline&) = delete;

  // Starts the workers. Frames submitted before Start wait in their rings.
  void Start();

  // Takes a validated frame.
  SubmitOutcome Submit(FramePtr frame);

  // Answers a frame refused at ingest (bad input) with an INVALID_INPUT label.
  void RefuseInvalid(const std::string& stream_id, uint64_t seq, int64_t stamp_ns, uint64_t episode,
                     const Status& why);

  // Ends every stream idle for longer than the idle timeout, telling each
  // with an END_OF_SESSION_IDLE label. Returns how many were ended.
  int EvictIdle(int64_t now_steady_ns);

  // Frames [first, last] of a live stream's history. Served by the worker
  // that next holds the stream, so the history needs no lock; waits up to
  // `timeout_ns`.
  HistorySlice FetchHistory(const std::string& stream_id, uint64_t first_seq, uint64_t last_seq,
                            int64_t timeout_ns);

  // Stops intake, lets the workers finish queued frames for up to
  // `timeout_ns`, stops them, and ends every stream with an
  // END_OF_SESSION_SHUTDOWN label (frames still queued are counted as
  // dropped_shutdown in it). Returns true when everything queued was
  // processed in time. Idempotent.
  bool Drain(int64_t timeout_ns);

  // Fleet (docs/design/fleet.md). What a stream new to this pipeline waits
  // for: `hold_until_ns` > 0 holds its frames for a hand-over until then;
  // a non-empty `failover` makes its first label RESET_FAILOVER, saying so.
  struct NewStream {
    int64_t hold_until_ns = 0;
    // The replica whose state the session waits for while held.
    std::string hold_from;
    std::string failover;
    // A snapshot to start from (its owner died); the first label says so
    // in its detail, and its seq_gap counts the frames the snapshot missed.
    std::unique_ptr<msg::StreamState> restore;
  };
  // Called once for every session put in the table, under the table's
  // writer lock (so it must not call back into the pipeline); frames of
  // streams that already have a session go on meanwhile. Set before Start.
  void SetNewStreamPolicy(std::function<NewStream(const std::string& stream_id)> policy);

  // Every labelled frame (not model errors) also goes to `store`
  // (docs/design/recording.md), which must outlive the pipeline. Before Start.
  void SetRecorder(RecordingStore* store) { recorder_ = store; }

  // Every `every_frames` frames of a stream, the worker that stepped the
  // last one hands `sink` the stream's state (a snapshot). Before Start.
  void SetSnapshotSink(int every_frames, std::function<void(msg::StreamState* state)> sink);

  // Gives a held (or new) stream the state handed over by the replica it
  // moves from. The worker that next holds it restores it, if it has not
  // stepped a frame yet. Any thread.
  void Adopt(std::unique_ptr<msg::StreamState> state);

  // Releases every session whose hold expired by `now`: it starts without
  // the state, its first label says RESET_FAILOVER. Main loop.
  void ReleaseExpiredHolds(int64_t now_steady_ns);
  // Ends now the holds of the sessions held for `replica`'s state; returns
  // how many. `failover` empty: it has handed over every stream it had
  // (its hand-over-done notice), so these are new to the fleet and their
  // first label is STATUS_OK. Else it left without handing them over, and
  // their first label is STATUS_SESSION_RESET_FAILOVER with this detail.
  // Main loop.
  size_t EndHoldsFrom(const std::string& replica, const std::string& failover = "");
  // Every held session waits at least until `until_steady_ns`. Main loop.
  void ExtendHolds(int64_t until_steady_ns);
  // The streams held now for a replica's state, with that replica
  // (NewStream::hold_from; those without one left out). Main loop.
  std::vector<std::pair<std::string, std::string>> HeldStreams() const;
  // Steady ns of the stream's last frame in; 0 when it has no session.
  // Any thread.
  int64_t LastInputNs(const std::string& stream_id) const;

  enum class HandOverOutcome { kHandedOver, kBusy, kNotFound };
  // Moves a stream out: when its ring is empty and no worker holds it,
  // removes it, fills `state` with its engine state and bookkeeping, and
  // ends it with END_OF_SESSION_MOVED (detail `detail`). kBusy: frames are
  // still queued or a worker holds it; try again later. Main loop.
  HandOverOutcome HandOver(const std::string& stream_id, const std::string& detail,
                           msg::StreamState* state);

  // Replication 2: the worker that next holds the stream fills a copy of its
  // state between two frames and hands it to `done` (on that worker's
  // thread); false when the stream has no session here. Any thread.
  bool RequestState(const std::string& stream_id, std::function<void(msg::StreamState*)> done);

  // A healed partition (docs/design/fleet.md): removes the stream's session
  // without a label when it heard no frame for `stale_ns` and nothing is
  // queued, so that its next frame opens a session that waits for the state
  // of the replica that served the stream meanwhile. Main loop.
  bool DiscardIfStale(const std::string& stream_id, int64_t stale_ns, int64_t now_steady_ns);
  // The balanced assignment (docs/design/fleet.md): removes a session that
  // is still held for its state, its queued frames and all, without a
  // label; false when it has none or it is no longer held. For a stream
  // that moved here and away again before its state came: the replica it
  // never left labels its frames. Main loop.
  bool DropHeld(const std::string& stream_id);

  // The streams with a session now. Any thread.
  std::vector<std::string> StreamIds() const;
  // Whether `stream_id` has one (no allocation). Any thread.
  bool HasSession(const std::string& stream_id) const;

  // Fills the per-stream rows (at most max_streams, busiest first), totals,
  // and pipeline-level fields of a telemetry report. One caller at a time.
  void CollectTelemetry(int max_streams, msg::Telemetry* report);

  size_t sessions_active() const;
  uint64_t streams_adopted() const { return totals_.streams_adopted.load(); }
  size_t run_queue_depth() const { return run_queue_.size_approx(); }
  int workers() const { return options_.workers; }
  // Every stepped frame's latencies, since Start (service/metrics_http.h).
  const LatencyHistograms& latency_histograms() const { return histograms_; }
  // Upper bound on the bytes one stream can hold: ring, history, engine state.
  size_t MaxBytesPerStream() const;

 private:
  struct Totals {
    std::atomic<uint64_t> rejected_invalid{0};
    std::atomic<uint64_t> rejected_session_limit{0};
    std::atomic<uint64_t> rejected_shutdown{0};
    std::atomic<uint64_t> sessions_evicted{0};
    std::atomic<uint64_t> publish_failures{0};
    std::atomic<uint64_t> streams_adopted{0};
  };

  // A new stream's session, built without the table lock.
  std::shared_ptr<Session> MakeSession(const std::string& stream_id) const;
  // Submit for a stream with no open session in the table: builds one
  // outside the writer lock, then installs it (or finds the one another
  // producer installed meanwhile).
  SubmitOutcome SubmitNewStream(FramePtr frame);
  // Applies the new-stream policy to `s` and puts it in the table. Writer lock held.
  void InstallLocked(const std::shared_ptr<Session>& s);
  // Writer lock held, `s` in the table: takes it away from workers (claims
  // `scheduled`) and producers (closes it) when `removable` holds once no
  // producer can reach it any more; otherwise leaves it as it was and
  // returns false. The caller then removes it from the table.
  bool ClaimForRemoval(const std::shared_ptr<Session>& s,
                       const std::function<bool(const Session&)>& removable);
  // Lets go of `scheduled`, putting the session back on the run queue if
  // work arrived while it was held.
  void ReleaseScheduled(std::shared_ptr<Session> s);
  // Worker: restores a handed-over state. A state of another model, or
  // one that does not deserialise, is refused (logged): the stream starts
  // fresh after the sender's last seq, its first label a failover.
  void ApplyAdoption(Session* s, const msg::StreamState& state);
  // The stream's engine state and sequence bookkeeping, for a hand-over or
  // a snapshot, stamped with the model's fingerprint (its precision
  // included). Worker (or the claimer of the session).
  void FillState(const Session& s, msg::StreamState* state) const;
  SubmitOutcome Enqueue(Session* s, FramePtr frame);
  void Schedule(Session* s);
  void WorkerLoop();
  // A worker's turn on a session it took off the run queue, in parts that
  // the one-stream turn (RunTurn) and the batched turn (RunBatchTurn)
  // share: BeginTurn serves control requests and returns false (having put
  // the session back if needed) when the session is held; NextFrame pops
  // the next frame to step; FinishFrame publishes and records its label;
  // EndTurn lets go of the session.
  bool BeginTurn(std::shared_ptr<Session>* held);
  bool NextFrame(Session* s, FramePtr* frame);
  void FinishFrame(Session* s, FramePtr frame, bool labelled, msg::FrameLabels* label);
  void EndTurn(std::shared_ptr<Session> s);
  void RunTurn(std::shared_ptr<Session> s);
  void RunBatchTurn(std::shared_ptr<Session> first);
  void ServeControl(Session* s);
  void Publish(Session* s, msg::FrameLabels* label);
  // Every label goes out through here: it names this replica.
  bool SendLabel(msg::FrameLabels* label);
  // Tells a claimed and closed session's stream that it ended (its last
  // label, pending history requests, the sink). Writer lock held, before the
  // session leaves the table: the stream's next session, which can only be
  // made after that, labels nothing before this label.
  void EndSession(const std::shared_ptr<Session>& s, msg::LabelStatus status,
                  const std::string& detail, bool publish_label = true);
  // Moves an ended session's counters into the cumulative totals. After it
  // left the table.
  void RetireCounters(Session* s);

  std::function<NewStream(const std::string&)> new_stream_policy_;
  int snapshot_every_frames_ = 0;
  std::function<void(msg::StreamState*)> snapshot_sink_;
  RecordingStore* recorder_ = nullptr;
  const Model& model_;
  const PipelineOptions options_;
  LabelSink* sink_;
  RateLimitedLog* log_;
  FrameProcessor processor_;

  SessionTable table_;
  std::atomic<bool> accepting_{true};  // intake is open from construction to Drain

  moodycamel::BlockingConcurrentQueue<std::shared_ptr<Session>> run_queue_;
  std::vector<std::thread> workers_;
  std::atomic<bool> stop_workers_{false};
  std::atomic<bool> drained_{false};

  Totals totals_;
  LatencyHistograms histograms_;
  // Counters of ended sessions, so totals stay cumulative. Touched when a
  // stream ends and once per report, never per frame. A report holds it
  // while it reads the table, so that a session ending meanwhile is counted
  // either in its row or in retired_, never in both.
  std::mutex retired_mu_;
  msg::StreamTelemetry retired_;
  // Latency samples of streams that ended since the last report, so the
  // report after an eviction or the final one still counts their last window.
  StreamRow retired_samples_;
};

}  // namespace pn4d::service
