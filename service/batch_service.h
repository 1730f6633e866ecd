// BatchService: the offline endpoint. A request holds frames inline or names
// a seq range of a live stream's retained history; its frames go through the
// offline model's whole-sequence forward (bidirectional when the model is)
// and the reply carries per-frame labels and the clip label.
//
// Requests wait in a bounded queue (a full queue answers BATCH_BUSY) and run
// on their own threads, niced below the online workers so batch work cannot
// starve live streams. Submit is safe from any thread; Start/Stop from one.
#pragma once

#include <atomic>
#include <cstdint>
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
  virtual bool PublishReply(const msg::BatchReply& reply) = 0;
};

struct BatchOptions {
  int workers = 1;
  int queue_capacity = 8;
  int max_frames = 1024;
  int64_t max_total_points = 4 * 1024 * 1024;  // over a request's inline frames
  int nice = 10;
  FrameLimits limits;
  int64_t history_timeout_ns = 2'000'000'000;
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

  // Runs one request to completion on the calling thread.
  void Handle(const msg::BatchRequest& request, msg::BatchReply* reply) const;

  uint32_t queue_depth() const { return static_cast<uint32_t>(queued_.load()); }
  uint64_t requests() const { return requests_.load(); }

 private:
  void WorkerLoop();
  void Reply(const msg::BatchRequest& request, msg::BatchStatus status, const std::string& detail);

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
