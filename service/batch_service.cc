#include "service/batch_service.h"

#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <deque>
#include <memory>
#include <string>

#include "common/clock.h"
#include "datasets/rosbag2_sqlite.h"
#include "engine/stamped_forward.h"
#include "service/store_range.h"

namespace pn4d::service {
namespace {

// What a reply says when the model stepped fewer frames than it labelled.
std::string SteppedNote(const StampedForward& seq) {
  if (seq.frames_stepped() == seq.frames_pushed()) return "";
  char hz[32];
  std::snprintf(hz, sizeof(hz), "%g", 1e9 / static_cast<double>(seq.step_period_ns()));
  return "the model stepped " + std::to_string(seq.frames_stepped()) + " of " +
         std::to_string(seq.frames_pushed()) + " frames, at the " + hz +
         " Hz it was trained at; the others are interpolated between the steps around them "
         "(batch.step_rate)";
}

}  // namespace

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

bool BatchService::Answers(const msg::BatchRequest& request) const {
  if (!options_.answers) return true;
  const bool named = request.frames().empty() && !request.stream_id().empty();
  return options_.answers(named ? request.stream_id() : request.request_id());
}

void BatchService::Submit(msg::BatchRequest request) {
  if (!Answers(request)) return;  // another replica's request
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
  if (!Answers(request)) return;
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
    Run(req, [&](const msg::BatchReply& chunk) {
      if (!sink_->PublishReply(chunk)) {
        log_->Warn(Problem::kBatch, "batch reply '" + req.request_id() + "' chunk " +
                                        std::to_string(chunk.chunk()) + " could not be published");
      }
    });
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
  reply.final_chunk(true);
  sink_->PublishReply(reply);
}

// Cuts a request's labels into replies of at most `chunk_frames` labels,
// numbered in order, each with the progress so far; the last is final.
class BatchService::Chunker {
 public:
  Chunker(const msg::BatchRequest& req, int chunk_frames, const Model* model,
          const std::function<void(const msg::BatchReply&)>& emit)
      : req_(req), chunk_frames_(chunk_frames), model_(model), emit_(emit) {
    Reset();
  }

  void SetTotal(uint64_t total) { total_ = total; }
  // Chunk 0 without labels: the request was accepted and covers `total_` frames.
  void Announce() { Flush(false); }
  void Add(uint64_t seq, const FrameOutput& f) {
    msg::BatchFrameLabel l;
    l.seq(seq);
    l.action_label(f.action_label);
    if (f.action_label >= 0) {
      l.confidence(f.action_probs[f.action_label]);
      l.action_probs().assign(f.action_probs.data(), f.action_probs.data() + f.action_probs.size());
    }
    l.point_labels().assign(f.point_labels.begin(), f.point_labels.end());
    reply_.frames().push_back(std::move(l));
    ++done_;
    if (reply_.frames().size() >= static_cast<size_t>(chunk_frames_)) Flush(false);
  }
  // The final chunk: what is left, the clip label, the compute time.
  void Finish(int clip_label, const Vec& clip_probs, int64_t compute_ns,
              const std::string& detail) {
    reply_.status(msg::BATCH_OK);
    reply_.status_detail(detail);
    reply_.clip_label(clip_label);
    if (clip_label >= 0) {
      reply_.clip_confidence(clip_probs[clip_label]);
      reply_.clip_probs().assign(clip_probs.data(), clip_probs.data() + clip_probs.size());
      const auto& names = model_->clip_classes();
      if (clip_label < static_cast<int>(names.size())) reply_.clip_name(names[clip_label]);
    }
    reply_.compute_ns(static_cast<uint64_t>(compute_ns));
    Flush(true);
  }
  // A final chunk with a failure; labels sent before it stand.
  void Fail(msg::BatchStatus status, const std::string& detail) {
    reply_.frames().clear();
    done_ = sent_;
    reply_.status(status);
    reply_.status_detail(detail);
    Flush(true);
  }
  bool finished() const { return finished_; }

 private:
  void Reset() {
    reply_ = msg::BatchReply();
    reply_.request_id(req_.request_id());
    reply_.client_id(req_.client_id());
    reply_.status(msg::BATCH_OK);
    reply_.clip_label(-1);
  }
  void Flush(bool final) {
    reply_.chunk(chunk_++);
    reply_.final_chunk(final);
    reply_.frames_done(done_);
    reply_.frames_total(std::max(total_, done_));
    sent_ = done_;
    emit_(reply_);
    finished_ = final;
    Reset();
  }

  const msg::BatchRequest& req_;
  const int chunk_frames_;
  const Model* model_;
  const std::function<void(const msg::BatchReply&)>& emit_;
  msg::BatchReply reply_;
  uint32_t chunk_ = 0;
  uint64_t done_ = 0, sent_ = 0, total_ = 0;
  bool finished_ = false;
};

void BatchService::Handle(const msg::BatchRequest& req, msg::BatchReply* reply) const {
  *reply = msg::BatchReply();
  std::vector<msg::BatchFrameLabel> frames;
  Run(req, [&](const msg::BatchReply& chunk) {
    for (const auto& f : chunk.frames()) frames.push_back(f);
    if (chunk.final_chunk()) *reply = chunk;
  });
  reply->frames() = std::move(frames);
}

void BatchService::Run(const msg::BatchRequest& req,
                       const std::function<void(const msg::BatchReply&)>& emit) const {
  const int64_t start = SteadyNs();
  const int chunk_frames =
      req.chunk_frames() == 0
          ? options_.chunk_frames
          : std::min(options_.chunk_frames,
                     static_cast<int>(std::min<uint32_t>(req.chunk_frames(), 1u << 30)));
  Chunker out(req, chunk_frames, model_, emit);
  auto fail = [&](msg::BatchStatus status, const std::string& detail) {
    log_->Warn(Problem::kBatch, "batch request '" + req.request_id() + "': " + detail);
    out.Fail(status, detail);
  };
  if (model_ == nullptr)
    return fail(msg::BATCH_NO_OFFLINE_MODEL, "the service has no model for batch");
  BatchLimits limits;
  limits.frame = options_.limits;
  limits.max_frames = options_.max_frames;
  limits.max_total_points = options_.max_total_points;
  const Status valid = ValidateBatchRequest(req, limits);
  if (!valid.ok()) return fail(msg::BATCH_INVALID_REQUEST, valid.message());
  if (req.source() == msg::BATCH_SOURCE_STORE) return RunFromStore(req, &out);

  // Inline frames carry no stamps (0): every one steps. History frames
  // step at the model's rate, as their stream did.
  struct Ref {
    const float* xyz;
    int points;
    uint64_t seq;
    int64_t stamp_ns;
  };
  std::vector<Ref> refs;
  HistorySlice slice;
  if (!req.frames().empty()) {
    for (const auto& f : req.frames()) {
      refs.push_back({f.xyz().data(), static_cast<int>(f.xyz().size() / 3), f.seq(), 0});
    }
  } else {
    if (history_ == nullptr) return fail(msg::BATCH_NOT_FOUND, "the service retains no history");
    slice = history_->FetchHistory(req.stream_id(), req.first_seq(), req.last_seq(),
                                   options_.history_timeout_ns);
    if (!slice.status.ok()) return fail(msg::BATCH_NOT_FOUND, slice.status.message());
    for (const SharedFrame& f : slice.frames) {
      refs.push_back({f->xyz.data(), f->points(), f->seq, f->source_stamp_ns});
    }
  }
  // One pass over the whole request.
  WindowOptions wo;
  wo.window = static_cast<int>(std::max<size_t>(1, refs.size()));
  wo.overlap = 0;
  wo.request = StepRequest{req.want_point_labels()};
  wo.run = RunOptions{1};
  std::unique_ptr<StampedForward> seq;
  Status st = StampedForward::Create(model_, wo, options_.step_period_ns, &seq);
  for (size_t t = 0; st.ok() && t < refs.size(); ++t) {
    st = seq->Push(refs[t].xyz, refs[t].points, refs[t].stamp_ns);
  }
  if (st.ok()) st = seq->Finish();
  if (!st.ok()) return fail(msg::BATCH_MODEL_ERROR, st.ToString());
  std::vector<FrameOutput> frames;
  seq->TakeReady(&frames);
  out.SetTotal(frames.size());
  for (size_t t = 0; t < frames.size(); ++t) out.Add(refs[t].seq, frames[t]);
  out.Finish(seq->clip_label(), seq->clip_probs(), SteadyNs() - start, SteppedNote(*seq));
}

void BatchService::RunFromStore(const msg::BatchRequest& req, Chunker* out) const {
  const int64_t start = SteadyNs();
  auto fail = [&](msg::BatchStatus status, const std::string& detail) {
    log_->Warn(Problem::kBatch, "batch request '" + req.request_id() + "': " + detail);
    out->Fail(status, detail);
  };
  if (options_.store_dir.empty()) {
    return fail(msg::BATCH_NOT_FOUND,
                "the service keeps no recording store (recording.enabled, --record DIR)");
  }
  std::unique_ptr<datasets::Rosbag2Reader> store;
  Status st = datasets::Rosbag2Reader::Open(options_.store_dir, &store);
  if (!st.ok()) return fail(msg::BATCH_NOT_FOUND, "recording store: " + st.message());
  StoreRangeQuery query;
  query.stream_id = req.stream_id();
  query.by_stamp = req.range() == msg::BATCH_RANGE_STAMP;
  query.first_seq = req.first_seq();
  query.last_seq = req.last_seq();
  query.first_stamp_ns = req.first_stamp_ns();
  query.last_stamp_ns = req.last_stamp_ns();
  std::vector<StoreFrameRef> frames;
  st = IndexStoreRange(*store, query, &frames);
  if (!st.ok()) {
    return fail(
        st.code() == Status::Code::kNotFound ? msg::BATCH_NOT_FOUND : msg::BATCH_MODEL_ERROR,
        st.message());
  }
  out->SetTotal(frames.size());
  out->Announce();
  WindowOptions wo;
  wo.window = options_.window;
  wo.overlap = options_.overlap;
  wo.request = StepRequest{req.want_point_labels()};
  wo.run = RunOptions{1};
  std::unique_ptr<StampedForward> windows;
  st = StampedForward::Create(model_, wo, options_.step_period_ns, &windows);
  if (!st.ok()) return fail(msg::BATCH_MODEL_ERROR, st.ToString());
  // The seqs of the frames pushed and not yet labelled, in order.
  std::deque<uint64_t> pending;
  std::vector<FrameOutput> ready;
  auto drain = [&] {
    ready.clear();
    windows->TakeReady(&ready);
    for (const FrameOutput& f : ready) {
      out->Add(pending.front(), f);
      pending.pop_front();
    }
  };
  int64_t missing = 0;
  st = ReadStoreClouds(
      *store, req.stream_id(), frames,
      [&](size_t k, const float* xyz, int points) {
        PN4D_RETURN_IF_ERROR(windows->Push(xyz, points, frames[k].stamp_ns));
        pending.push_back(frames[k].seq);
        drain();
        return Status::Ok();
      },
      &missing);
  if (st.ok()) st = windows->Finish();
  if (!st.ok()) return fail(msg::BATCH_MODEL_ERROR, st.ToString());
  drain();
  std::string detail = SteppedNote(*windows);
  if (missing > 0) {
    if (!detail.empty()) detail += "; ";
    detail += std::to_string(missing) +
              " frames of the range were deleted by retention while it was read: not labelled";
  }
  out->Finish(windows->clip_label(), windows->clip_probs(), SteadyNs() - start, detail);
}

}  // namespace pn4d::service
