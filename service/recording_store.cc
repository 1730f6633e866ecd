#include "service/recording_store.h"

#include <spdlog/spdlog.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>

#include "common/clock.h"
#include "datasets/ros_cdr.h"
#include "engine/frame_sampler.h"

namespace pn4d::service {
namespace {

datasets::RosFrameLabels ToRos(const msg::FrameLabels& l) {
  datasets::RosFrameLabels r;
  r.stream_id = l.stream_id();
  r.seq = l.seq();
  r.source_stamp_ns = l.source_stamp_ns();
  r.episode_id = l.episode_id();
  r.status = static_cast<uint32_t>(l.status());
  r.status_detail = l.status_detail();
  r.dropped_queue_full = l.dropped_queue_full();
  r.dropped_duplicate = l.dropped_duplicate();
  r.dropped_shutdown = l.dropped_shutdown();
  r.seq_gap = l.seq_gap();
  r.frame_index = l.frame_index();
  r.action_label = l.action_label();
  r.action_name = l.action_name();
  r.confidence = l.confidence();
  r.action_probs = l.action_probs();
  r.clip_label = l.clip_label();
  r.clip_confidence = l.clip_confidence();
  r.point_labels = l.point_labels();
  r.labelled_xyz = l.labelled_xyz();
  r.feature = l.feature();
  r.points_in = l.points_in();
  r.points_invalid = l.points_invalid();
  const msg::LatencyBreakdown& t = l.latency();
  r.latency = {t.received_ns(), t.decode_ns(), t.queue_wait_ns(), t.extract_ns(),
               t.temporal_ns(), t.step_ns(),   t.publish_ns()};
  r.served_by = l.served_by();
  r.stepped = l.stepped();
  return r;
}

}  // namespace

std::string StoreTopicPrefix(const std::string& stream_id) {
  std::string name;
  bool changed = stream_id.empty();
  for (char c : stream_id) {
    const bool ok =
        (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_';
    name += ok ? c : '_';
    changed |= !ok;
  }
  if (changed) {
    // FNV-1a of the original id: "a-b" and "a_b" get different topics.
    uint32_t h = 2166136261u;
    for (unsigned char c : stream_id) h = (h ^ c) * 16777619u;
    char suffix[16];
    std::snprintf(suffix, sizeof(suffix), "_%08x", h);
    name += suffix;
  }
  return "/pn4d_store/" + name;
}

RecordingOptions RecordingOptionsFromConfig(const proto::RecordingConfig& c, int num_points) {
  RecordingOptions o;
  o.dir = c.dir();
  o.num_points = num_points;
  o.batch_messages = c.batch_messages();
  o.queue_capacity = c.queue_capacity();
  o.max_age_ns = c.max_age_ms() * 1'000'000;
  o.max_bytes_per_topic = c.max_bytes_per_topic();
  o.max_bytes_per_stream = c.max_bytes_per_stream();
  o.max_total_bytes = c.max_total_bytes();
  o.prune_interval_ns = int64_t{c.prune_interval_ms()} * 1'000'000;
  o.nice = c.nice();
  return o;
}

Status RecordingStore::Open(const RecordingOptions& options, std::unique_ptr<RecordingStore>* out) {
  std::unique_ptr<RecordingStore> s(new RecordingStore(options));
  datasets::BagWriterOptions bo;
  bo.batch_messages = options.batch_messages;
  std::error_code ec;
  const bool existing =
      std::filesystem::is_directory(options.dir, ec) && !std::filesystem::is_empty(options.dir, ec);
  const Status st = existing ? datasets::Rosbag2Writer::OpenAppend(options.dir, bo, &s->bag_)
                             : datasets::Rosbag2Writer::Create(options.dir, bo, &s->bag_);
  if (!st.ok()) return st.WithContext("recording.dir");
  int64_t bytes = 0;
  PN4D_RETURN_IF_ERROR(s->bag_->PayloadBytes(&bytes));
  s->store_bytes_.store(static_cast<uint64_t>(bytes));
  *out = std::move(s);
  return Status::Ok();
}

RecordingStore::~RecordingStore() { Stop(); }

void RecordingStore::Start() {
  last_commit_ns_ = last_prune_ns_ = SteadyNs();
  writer_ = std::thread([this] {
    // Below the online workers: on a busy machine the store falls behind
    // (its queue absorbs it, then counts drops) before a stream does.
    setpriority(PRIO_PROCESS, static_cast<id_t>(syscall(SYS_gettid)), options_.nice);
    WriterLoop();
  });
}

Status RecordingStore::Stop() {
  if (stop_.exchange(true)) return writer_status_;
  if (writer_.joinable()) writer_.join();
  if (bag_) {
    const Status closed = bag_->Close();
    if (writer_status_.ok()) writer_status_ = closed;
  }
  return writer_status_;
}

bool RecordingStore::Record(SharedFrame frame, uint64_t sample_seed,
                            const msg::FrameLabels& label) {
  if (queued_.fetch_add(1, std::memory_order_relaxed) >= options_.queue_capacity) {
    queued_.fetch_sub(1, std::memory_order_relaxed);
    not_recorded_.fetch_add(1, std::memory_order_relaxed);
    return false;
  }
  queue_.enqueue(Item{std::move(frame), sample_seed, label, SteadyNs()});
  return true;
}

void RecordingStore::WriterLoop() {
  Item items[64];
  for (;;) {
    const size_t n = queue_.wait_dequeue_bulk_timed(items, 64, std::chrono::milliseconds(20));
    queued_.fetch_sub(static_cast<int>(n), std::memory_order_relaxed);
    for (size_t i = 0; i < n; ++i) {
      if (writer_status_.ok()) writer_status_ = Write(items[i]);
      items[i] = Item();
    }
    const int64_t now = SteadyNs();
    if (writer_status_.ok() && bag_->messages_pending() > 0 &&
        now - last_commit_ns_ >= options_.commit_interval_ns) {
      writer_status_ = CommitBatch();
    }
    if (writer_status_.ok() && now - last_prune_ns_ >= options_.prune_interval_ns) {
      writer_status_ = Prune();
      last_prune_ns_ = now;
    }
    if (!writer_status_.ok()) {
      spdlog::error("recording store {}: {}; recording stops", options_.dir,
                    writer_status_.ToString());
      // Frames queued from now on are counted as not recorded.
      while (!stop_.load()) {
        Item drop;
        if (queue_.wait_dequeue_timed(drop, std::chrono::milliseconds(50))) {
          queued_.fetch_sub(1, std::memory_order_relaxed);
          not_recorded_.fetch_add(1, std::memory_order_relaxed);
        }
      }
      return;
    }
    if (n == 0 && stop_.load() && queued_.load() <= 0) break;
  }
  if (writer_status_.ok()) writer_status_ = CommitBatch();
  // Retention holds on close too, whenever the last interval ended.
  if (writer_status_.ok()) writer_status_ = Prune();
}

Status RecordingStore::Write(const Item& item) {
  const std::string& stream = item.label.stream_id();
  auto it = topics_.find(stream);
  if (it == topics_.end()) {
    StreamTopics t;
    const std::string prefix = StoreTopicPrefix(stream);
    PN4D_RETURN_IF_ERROR(bag_->AddTopic(prefix + "/points", datasets::kPointCloud2Type,
                                        datasets::OfferedQosYaml(datasets::BagQos::kSensorData),
                                        &t.points));
    PN4D_RETURN_IF_ERROR(bag_->AddTopic(prefix + "/labels", datasets::kFrameLabelsType,
                                        datasets::OfferedQosYaml(datasets::BagQos::kReliable),
                                        &t.labels));
    it = topics_.emplace(stream, t).first;
  }
  // The points the model saw: Step resampled frame t of the session with
  // FrameSeed(seed, t), deterministically, so this is the same cloud.
  PointCloud seen;
  PN4D_RETURN_IF_ERROR(ResampleFrame(
      item.frame->xyz.data(), item.frame->points(), options_.num_points,
      FrameSeed(item.sample_seed, static_cast<int64_t>(item.label.frame_index())), &seen, nullptr));
  const int64_t stamp = item.label.latency().received_ns();
  const std::vector<uint8_t> points = datasets::SerializePointCloud2(
      datasets::PointCloud2FromXyz(seen, stream, item.frame->source_stamp_ns));
  const std::vector<uint8_t> label = datasets::SerializeFrameLabels(ToRos(item.label));
  if (bag_->messages_pending() == 0) oldest_uncommitted_ns_ = item.queued_steady_ns;
  const int64_t committed_before = bag_->messages_committed();
  PN4D_RETURN_IF_ERROR(bag_->Write(it->second.points, stamp, points));
  PN4D_RETURN_IF_ERROR(bag_->Write(it->second.labels, stamp, label));
  store_bytes_.fetch_add(points.size() + label.size(), std::memory_order_relaxed);
  recorded_.fetch_add(1, std::memory_order_relaxed);
  if (bag_->messages_committed() != committed_before) {
    // A full batch was committed inside Write.
    write_lag_ns_.store(static_cast<uint64_t>(SteadyNs() - oldest_uncommitted_ns_),
                        std::memory_order_relaxed);
    last_commit_ns_ = SteadyNs();
    if (bag_->messages_pending() > 0) oldest_uncommitted_ns_ = item.queued_steady_ns;
  }
  return Status::Ok();
}

Status RecordingStore::CommitBatch() {
  if (bag_->messages_pending() == 0) return Status::Ok();
  PN4D_RETURN_IF_ERROR(bag_->Commit());
  write_lag_ns_.store(static_cast<uint64_t>(SteadyNs() - oldest_uncommitted_ns_),
                      std::memory_order_relaxed);
  last_commit_ns_ = SteadyNs();
  return Status::Ok();
}

Status RecordingStore::Prune() {
  datasets::BagRetention r;
  r.max_age_ns = options_.max_age_ns;
  r.max_bytes_per_topic = options_.max_bytes_per_topic;
  // A stream's two topics share its namespace, /pn4d_store/<S>.
  r.max_bytes_per_namespace = options_.max_bytes_per_stream;
  r.max_total_bytes = options_.max_total_bytes;
  if (r.max_age_ns == 0 && r.max_bytes_per_topic == 0 && r.max_bytes_per_namespace == 0 &&
      r.max_total_bytes == 0) {
    return Status::Ok();
  }
  datasets::BagPruneResult res;
  // Message timestamps are the service's wall clock at receipt.
  PN4D_RETURN_IF_ERROR(bag_->Prune(r, WallNs(), &res));
  deleted_.fetch_add(static_cast<uint64_t>(res.messages_deleted), std::memory_order_relaxed);
  deleted_bytes_.fetch_add(static_cast<uint64_t>(res.bytes_deleted), std::memory_order_relaxed);
  store_bytes_.fetch_sub(static_cast<uint64_t>(res.bytes_deleted), std::memory_order_relaxed);
  return Status::Ok();
}

}  // namespace pn4d::service
