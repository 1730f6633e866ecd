// BatchService: the offline endpoint. A request holds frames inline, names
// a seq range of a live stream's retained history, or names a seq or
// source-stamp range of any length of a stream in the recording store. Its
// frames go through the offline model (bidirectional when the model is):
// inline and history frames in one whole-sequence forward, store ranges in
// overlapping windows (engine/windowed_forward.h) as they are read, so
// memory is bounded by the window. Stamped frames (history and store) step
// the model at the rate it was trained at, as live streams do; the frames
// between are interpolated (engine/stamped_forward.h). The answer is a sequence of replies of
// at most chunk_frames labels each, chunk 0, 1, ..., the last flagged
// final_chunk and carrying the clip label; each says how many frames are
// done out of how many, which is the progress report.
//
// Requests wait in a bounded queue (a full queue answers BATCH_BUSY) and run
// on their own threads, niced below the online workers so batch work cannot
// starve live streams. Submit is safe from any thread; Start/Stop from one.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <string>
#include <thread>
#include <vector>

#include "concurrentqueue/blockingconcurrentqueue.h"
#include "engine/model.h"
#include "pn4d_batch.h"
#include "service/batch_validator.h"
#include "service/frame_validator.h"
#include "service/pipeline.h"
#include "service/rate_limited_log.h"

namespace pn4d::service {

class BatchReplySink {
 public:
  virtual ~BatchReplySink() = default;
  // Publishes one reply chunk; chunks of one request arrive in order.
  virtual bool PublishReply(const msg::BatchReply& reply) = 0;
};

struct BatchOptions {
  int workers = 1;
  int queue_capacity = 8;
  int max_frames = 1024;                       // inline and history requests
  int64_t max_total_points = 4 * 1024 * 1024;  // over a request's inline frames
  int nice = 10;
  FrameLimits limits;
  int64_t history_timeout_ns = 2'000'000'000;
  int chunk_frames = 256;  // the most labels in one reply
  // The recording store's directory; empty: store requests get BATCH_NOT_FOUND.
  std::string store_dir;
  int window = 512;   // store requests: frames in one offline pass ...
  int overlap = 128;  // ... and shared by consecutive windows
  // History and store frames, which carry source stamps, step the model at
  // this period (StepRateGate::PeriodNs of the model's rate; 0: every
  // frame), the frames between interpolated (engine/stamped_forward.h).
  // Inline frames have no stamps and all step.
  int64_t step_period_ns = 0;
  // In a fleet, whether this replica answers a request about `key` (the
  // stream id of a history or store request, the request id of an inline
  // one): the rendezvous owner does, the others stay silent. Empty: always.
  std::function<bool(const std::string& key)> answers;
};

class BatchService {
 public:
  // `model` may be null (every request then gets BATCH_NO_OFFLINE_MODEL);
  // `history` may be null (range requests get BATCH_NOT_FOUND). All
  // pointers must outlive the service.
  BatchService(const Model* model, const BatchOptions& opt, Pipeline* history, BatchReplySink* sink,
               RateLimitedLog* log);
  ~BatchService();

  void Start();
  // Finishes the request in hand, answers the queued ones BATCH_BUSY.
  void Stop();

  void Submit(msg::BatchRequest request);
  // Answers a request refused before it was decoded (its ids only are
  // known) BATCH_INVALID_REQUEST, with `why`. Any thread.
  void Refuse(const msg::BatchRequest& request, const Status& why);

  // Runs one request to completion on the calling thread, handing each
  // reply chunk to `emit` in order (the last has final_chunk set).
  void Run(const msg::BatchRequest& request,
           const std::function<void(const msg::BatchReply&)>& emit) const;
  // Run, with the chunks gathered into one reply: the labels of every
  // chunk, and the final chunk's status, clip and counts.
  void Handle(const msg::BatchRequest& request, msg::BatchReply* reply) const;
  // Whether this replica answers `request` (BatchOptions::answers).
  bool Answers(const msg::BatchRequest& request) const;

  uint32_t queue_depth() const { return static_cast<uint32_t>(queued_.load()); }
  uint64_t requests() const { return requests_.load(); }

 private:
  class Chunker;
  void WorkerLoop();
  void Reply(const msg::BatchRequest& request, msg::BatchStatus status, const std::string& detail);
  // The store path of Run: index, then stream the clouds through windows.
  void RunFromStore(const msg::BatchRequest& request, Chunker* out) const;

  const Model* model_;
  const BatchOptions options_;
  Pipeline* history_;
  BatchReplySink* sink_;
  RateLimitedLog* log_;
  moodycamel::BlockingConcurrentQueue<msg::BatchRequest> queue_;
  std::atomic<int> queued_{0};
  std::atomic<uint64_t> requests_{0};
  std::atomic<bool> stop_{false};
  std::vector<std::thread> workers_;
};

}  // namespace pn4d::service
