#include "service/batch_service.h"

#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <chrono>

#include "common/clock.h"

namespace pn4d::service {

BatchService::BatchService(const Model* model, const BatchOptions& opt, Pipeline* history,
                           BatchReplySink* sink, RateLimitedLog* log)
    : model_(model), options_(opt), history_(history), sink_(sink), log_(log) {}

BatchService::~BatchService() { Stop(); }

void BatchService::Start() {
  for (int i = 0; i < options_.workers; ++i) {
    workers_.emplace_back([this] {
      // Linux nices threads one by one: only this thread drops in priority.
      setpriority(PRIO_PROCESS, static_cast<id_t>(syscall(SYS_gettid)), options_.nice);
      WorkerLoop();
    });
  }
}

void BatchService::Stop() {
  if (stop_.exchange(true)) return;
  for (auto& t : workers_) t.join();
  workers_.clear();
  msg::BatchRequest req;
  while (queue_.try_dequeue(req)) {
    queued_.fetch_sub(1);
    Reply(req, msg::BATCH_BUSY, "service shutting down");
  }
}

void BatchService::Submit(msg::BatchRequest request) {
  requests_.fetch_add(1, std::memory_order_relaxed);
  if (stop_.load() || queued_.fetch_add(1) >= options_.queue_capacity) {
    if (!stop_.load()) queued_.fetch_sub(1);
    log_->Warn(Problem::kBatch, "batch request '" + request.request_id() + "' refused: queue full");
    Reply(request, msg::BATCH_BUSY,
          "batch queue full (" + std::to_string(options_.queue_capacity) +
              " requests, batch.queue_capacity)");
    return;
  }
  queue_.enqueue(std::move(request));
}

void BatchService::Refuse(const msg::BatchRequest& request, const Status& why) {
  requests_.fetch_add(1, std::memory_order_relaxed);
  log_->Warn(Problem::kBatch, "batch request '" + request.request_id() + "' from '" +
                                  request.client_id() + "' refused: " + why.message());
  Reply(request, msg::BATCH_INVALID_REQUEST, why.message());
}

void BatchService::WorkerLoop() {
  msg::BatchRequest req;
  while (!stop_.load()) {
    if (!queue_.wait_dequeue_timed(req, std::chrono::milliseconds(50))) continue;
    queued_.fetch_sub(1);
    msg::BatchReply reply;
    Handle(req, &reply);
    if (!sink_->PublishReply(reply)) {
      log_->Warn(Problem::kBatch, "batch reply '" + req.request_id() + "' could not be published");
    }
  }
}

void BatchService::Reply(const msg::BatchRequest& request, msg::BatchStatus status,
                         const std::string& detail) {
  msg::BatchReply reply;
  reply.request_id(request.request_id());
  reply.client_id(request.client_id());
  reply.status(status);
  reply.status_detail(detail);
  reply.clip_label(-1);
  sink_->PublishReply(reply);
}

void BatchService::Handle(const msg::BatchRequest& req, msg::BatchReply* reply) const {
  const int64_t start = SteadyNs();
  *reply = msg::BatchReply();
  reply->request_id(req.request_id());
  reply->client_id(req.client_id());
  reply->clip_label(-1);
  auto fail = [&](msg::BatchStatus status, const std::string& detail) {
    reply->status(status);
    reply->status_detail(detail);
    log_->Warn(Problem::kBatch, "batch request '" + req.request_id() + "': " + detail);
  };
  if (model_ == nullptr)
    return fail(msg::BATCH_NO_OFFLINE_MODEL, "the service has no model for batch");
  BatchLimits limits;
  limits.frame = options_.limits;
  limits.max_frames = options_.max_frames;
  limits.max_total_points = options_.max_total_points;
  const Status valid = ValidateBatchRequest(req, limits);
  if (!valid.ok()) return fail(msg::BATCH_INVALID_REQUEST, valid.message());

  std::vector<PointCloud> clouds;
  std::vector<uint64_t> seqs;
  if (!req.frames().empty()) {
    for (const auto& f : req.frames()) {
      const Eigen::Index n = static_cast<Eigen::Index>(f.xyz().size() / 3);
      clouds.emplace_back(Eigen::Map<const PointCloud>(f.xyz().data(), n, 3));
      seqs.push_back(f.seq());
    }
  } else {
    if (history_ == nullptr) return fail(msg::BATCH_NOT_FOUND, "the service retains no history");
    HistorySlice slice = history_->FetchHistory(req.stream_id(), req.first_seq(), req.last_seq(),
                                                options_.history_timeout_ns);
    if (!slice.status.ok()) return fail(msg::BATCH_NOT_FOUND, slice.status.message());
    for (const SharedFrame& f : slice.frames) {
      clouds.emplace_back(Eigen::Map<const PointCloud>(f->xyz.data(), f->points(), 3));
      seqs.push_back(f->seq);
    }
  }
  SequenceOutput out;
  const Status st = model_->Forward(clouds, StepRequest{req.want_point_labels()}, RunOptions{1},
                                    &out, /*sample_seed=*/0);
  if (!st.ok()) return fail(msg::BATCH_MODEL_ERROR, st.ToString());
  reply->frames().resize(out.frames.size());
  for (size_t t = 0; t < out.frames.size(); ++t) {
    const FrameOutput& f = out.frames[t];
    msg::BatchFrameLabel& l = reply->frames()[t];
    l.seq(seqs[t]);
    l.action_label(f.action_label);
    if (f.action_label >= 0) {
      l.confidence(f.action_probs[f.action_label]);
      l.action_probs().assign(f.action_probs.data(), f.action_probs.data() + f.action_probs.size());
    }
    l.point_labels().assign(f.point_labels.begin(), f.point_labels.end());
  }
  reply->clip_label(out.clip_label);
  if (out.clip_label >= 0) {
    reply->clip_confidence(out.clip_probs[out.clip_label]);
    reply->clip_probs().assign(out.clip_probs.data(),
                               out.clip_probs.data() + out.clip_probs.size());
    const auto& names = model_->clip_classes();
    if (out.clip_label < static_cast<int>(names.size())) reply->clip_name(names[out.clip_label]);
  }
  reply->status(msg::BATCH_OK);
  reply->compute_ns(static_cast<uint64_t>(SteadyNs() - start));
}

}  // namespace pn4d::service
