#include "service/serve_config.h"

#include <arpa/inet.h>

#include <algorithm>

#include "common/text_proto.h"
#include "service/frame_validator.h"
#include "wire/qos.h"

namespace pn4d::service {
namespace {

// Fast DDS's default participant announcement period (a third of its 20 s
// lease: 3 s), which ROS 2 nodes keep unless configured.
constexpr int32_t kRobotAnnouncementMs = 3000;

Status Range(const std::string& field, int64_t value, int64_t lo, int64_t hi) {
  if (value < lo || value > hi) {
    return Status::InvalidArgument(field + ": " + std::to_string(value) + ", expected " +
                                   std::to_string(lo) + ".." + std::to_string(hi));
  }
  return Status::Ok();
}

}  // namespace

Status ParseServeConfig(const std::string& text, const std::string& origin,
                        proto::ServeConfig* config) {
  return ParseTextProto(text, origin, config);
}

Status LoadServeConfig(const std::string& path, proto::ServeConfig* config) {
  std::string text;
  PN4D_RETURN_IF_ERROR(ReadTextFile(path, "service config", &text));
  return ParseServeConfig(text, path, config);
}

void FillServeDefaults(proto::ServeConfig* c) {
  if (c->service_id().empty()) c->set_service_id("pn4d-serve");
  proto::PipelineConfig* p = c->mutable_pipeline();
  if (p->workers() == 0) p->set_workers(2);
  if (p->ring_capacity() == 0) p->set_ring_capacity(8);
  if (p->max_frames_per_turn() == 0) p->set_max_frames_per_turn(4);
  if (p->max_points() == 0) p->set_max_points(200000);
  if (p->max_stream_id_length() == 0) p->set_max_stream_id_length(128);
  if (p->max_point_step() == 0) p->set_max_point_step(64);
  if (p->max_sessions() == 0) p->set_max_sessions(64);
  if (p->idle_timeout_ms() == 0) p->set_idle_timeout_ms(10000);
  if (p->history_frames() == 0) p->set_history_frames(64);
  if (p->history_max_bytes() == 0) p->set_history_max_bytes(16 << 20);
  if (p->max_batch() == 0) p->set_max_batch(1);
  if (p->batch_wait_us() == 0) p->set_batch_wait_us(1000);
  if (p->prewarm_sessions() == 0) p->set_prewarm_sessions(std::min(64, p->max_sessions()));
  proto::BatchConfig* b = c->mutable_batch();
  if (b->workers() == 0) b->set_workers(1);
  if (b->queue_capacity() == 0) b->set_queue_capacity(8);
  if (b->max_frames() == 0) b->set_max_frames(1024);
  if (b->max_total_points() == 0) b->set_max_total_points(4 << 20);
  if (b->nice() == 0) b->set_nice(10);
  if (b->chunk_frames() == 0) b->set_chunk_frames(256);
  if (b->window() == 0) b->set_window(512);
  if (b->overlap() == 0) b->set_overlap(128);
  if (c->telemetry_period_ms() == 0) c->set_telemetry_period_ms(1000);
  if (c->telemetry_max_streams() == 0) c->set_telemetry_max_streams(64);
  if (c->drain_timeout_ms() == 0) c->set_drain_timeout_ms(2000);
  if (!c->has_input_qos()) *c->mutable_input_qos() = wire::DefaultInputQos();
  if (!c->has_labels_qos()) *c->mutable_labels_qos() = wire::DefaultLabelsQos();
  if (!c->has_telemetry_qos()) *c->mutable_telemetry_qos() = wire::DefaultTelemetryQos();
  if (!c->has_batch_qos()) *c->mutable_batch_qos() = wire::DefaultBatchQos();
  if (c->log_interval_ms() == 0) c->set_log_interval_ms(1000);
  if (c->log_level().empty()) c->set_log_level("info");
  if (c->metrics().address().empty()) c->mutable_metrics()->set_address("0.0.0.0");
  proto::FleetConfig* f = c->mutable_fleet();
  if (f->replica_id().empty()) f->set_replica_id(c->service_id());
  if (f->lease_ms() == 0) f->set_lease_ms(1000);
  if (f->settle_ms() == 0) f->set_settle_ms(f->lease_ms());
  // A joining replica must have discovered the robots before it takes
  // streams over, and a Fast DDS participant (a ROS 2 node's) announces
  // itself every 3 s at its default lease: a replica that starts while it
  // runs finds it at its next announcement (docs/design/fleet.md).
  if (f->join_discovery_ms() == 0) f->set_join_discovery_ms(kRobotAnnouncementMs + 500);
  if (f->replication() == 0) f->set_replication(1);
  if (f->handover_grace_ms() == 0) f->set_handover_grace_ms(200);
  if (f->handover_timeout_ms() == 0) f->set_handover_timeout_ms(500);
  if (f->snapshot_every_frames() == 0) {
    f->set_snapshot_every_frames(f->replication() >= 2 ? -1 : 64);
  }
  if (f->standby_retain_frames() == 0) f->set_standby_retain_frames(128);
  proto::RecordingConfig* r = c->mutable_recording();
  if (r->batch_messages() == 0) r->set_batch_messages(256);
  if (r->queue_capacity() == 0) r->set_queue_capacity(4096);
  if (r->prune_interval_ms() == 0) r->set_prune_interval_ms(1000);
  if (r->nice() == 0) r->set_nice(10);
}

Status ValidateServeConfig(const proto::ServeConfig& c) {
  if (c.model().empty()) return Status::InvalidArgument("model: empty, expected a model file path");
  PN4D_RETURN_IF_ERROR(Range("domain_id", c.domain_id(), 0, 232));
  if (!c.dds_profiles_file().empty() && c.dds_participant_profile().empty()) {
    return Status::InvalidArgument(
        "dds_participant_profile: empty, expected a profile name of dds_profiles_file");
  }
  const proto::PipelineConfig& p = c.pipeline();
  PN4D_RETURN_IF_ERROR(Range("pipeline.workers", p.workers(), 1, 256));
  PN4D_RETURN_IF_ERROR(Range("pipeline.ring_capacity", p.ring_capacity(), 1, 4096));
  PN4D_RETURN_IF_ERROR(Range("pipeline.max_frames_per_turn", p.max_frames_per_turn(), 1, 4096));
  PN4D_RETURN_IF_ERROR(Range("pipeline.max_points", p.max_points(), 1, 10'000'000));
  PN4D_RETURN_IF_ERROR(Range("pipeline.max_stream_id_length", p.max_stream_id_length(), 1, 4096));
  PN4D_RETURN_IF_ERROR(Range("pipeline.max_point_step", p.max_point_step(), 12, 4096));
  PN4D_RETURN_IF_ERROR(Range("pipeline.max_sessions", p.max_sessions(), 1, 100000));
  PN4D_RETURN_IF_ERROR(Range("pipeline.idle_timeout_ms", p.idle_timeout_ms(), 1, 86'400'000));
  PN4D_RETURN_IF_ERROR(Range("pipeline.history_frames", p.history_frames(), 0, 1'000'000));
  PN4D_RETURN_IF_ERROR(
      Range("pipeline.history_max_bytes", p.history_max_bytes(), 0, int64_t{1} << 40));
  PN4D_RETURN_IF_ERROR(Range("pipeline.max_batch", p.max_batch(), 1, 256));
  PN4D_RETURN_IF_ERROR(Range("pipeline.batch_wait_us", p.batch_wait_us(), 1, 1'000'000));
  if (p.prewarm_sessions() > p.max_sessions() || p.prewarm_sessions() < -1) {
    return Status::InvalidArgument(
        "pipeline.prewarm_sessions: " + std::to_string(p.prewarm_sessions()) +
        ", expected -1 (none) to pipeline.max_sessions (" + std::to_string(p.max_sessions()) + ")");
  }
  const proto::BatchConfig& b = c.batch();
  PN4D_RETURN_IF_ERROR(Range("batch.workers", b.workers(), 1, 64));
  PN4D_RETURN_IF_ERROR(Range("batch.queue_capacity", b.queue_capacity(), 1, 100000));
  PN4D_RETURN_IF_ERROR(Range("batch.max_frames", b.max_frames(), 1, 1'000'000));
  // 12 bytes a point: a request's sample bound stays under 4 GiB.
  PN4D_RETURN_IF_ERROR(Range("batch.max_total_points", b.max_total_points(), 1, int64_t{1} << 28));
  PN4D_RETURN_IF_ERROR(Range("batch.nice", b.nice(), 0, 19));
  PN4D_RETURN_IF_ERROR(Range("batch.chunk_frames", b.chunk_frames(), 1, 65536));
  PN4D_RETURN_IF_ERROR(Range("batch.window", b.window(), 2, 1 << 16));
  PN4D_RETURN_IF_ERROR(Range("batch.overlap", b.overlap(), 0, b.window() - 1));
  if (b.overlap() % 2 != 0) {
    return Status::InvalidArgument("batch.overlap: " + std::to_string(b.overlap()) +
                                   ", expected an even number (half the overlap is each "
                                   "window's context on either side of a cut)");
  }
  PN4D_RETURN_IF_ERROR(Range("telemetry_period_ms", c.telemetry_period_ms(), 10, 3'600'000));
  PN4D_RETURN_IF_ERROR(Range("telemetry_max_streams", c.telemetry_max_streams(), 0, 100000));
  PN4D_RETURN_IF_ERROR(Range("drain_timeout_ms", c.drain_timeout_ms(), 1, 600'000));
  PN4D_RETURN_IF_ERROR(Range("log_interval_ms", c.log_interval_ms(), 1, 3'600'000));
  PN4D_RETURN_IF_ERROR(wire::ValidateQos(c.input_qos(), "input_qos"));
  PN4D_RETURN_IF_ERROR(wire::ValidateQos(c.labels_qos(), "labels_qos"));
  PN4D_RETURN_IF_ERROR(wire::ValidateQos(c.telemetry_qos(), "telemetry_qos"));
  PN4D_RETURN_IF_ERROR(wire::ValidateQos(c.batch_qos(), "batch_qos"));
  PN4D_RETURN_IF_ERROR(Range("fleet.lease_ms", c.fleet().lease_ms(), 100, 600'000));
  PN4D_RETURN_IF_ERROR(Range("fleet.settle_ms", c.fleet().settle_ms(), 0, 600'000));
  PN4D_RETURN_IF_ERROR(Range("fleet.join_discovery_ms", c.fleet().join_discovery_ms(), 0, 600'000));
  // Replica ids name replicas in filters, logs and the fleet's notices
  // (one id per line): printable ASCII.
  PN4D_RETURN_IF_ERROR(ValidatePrintableAscii(c.fleet().replica_id(), "fleet.replica_id:"));
  if (c.fleet().replica_id() == "*") {
    return Status::InvalidArgument(
        "fleet.replica_id: \"*\" addresses every replica in the fleet's notices; expected a "
        "replica's own name");
  }
  if (c.fleet().assignment() == proto::ASSIGNMENT_BALANCED && c.fleet().replication() != 1) {
    return Status::InvalidArgument(
        "fleet.assignment: ASSIGNMENT_BALANCED with replication " +
        std::to_string(c.fleet().replication()) +
        "; the balanced assignment is built for replication 1 only (its moves between "
        "primaries and standbys are untested: docs/design/fleet.md, \"Balanced assignment\")");
  }
  if (c.fleet().replication() != 1 && c.fleet().replication() != 2) {
    return Status::InvalidArgument("fleet.replication: " + std::to_string(c.fleet().replication()) +
                                   ", expected 1 (one replica per stream) or 2 (and a warm "
                                   "standby)");
  }
  PN4D_RETURN_IF_ERROR(
      Range("fleet.standby_retain_frames", c.fleet().standby_retain_frames(), 1, 100'000));
  PN4D_RETURN_IF_ERROR(Range("fleet.handover_grace_ms", c.fleet().handover_grace_ms(), 1, 60'000));
  PN4D_RETURN_IF_ERROR(
      Range("fleet.handover_timeout_ms", c.fleet().handover_timeout_ms(), 1, 60'000));
  PN4D_RETURN_IF_ERROR(
      Range("fleet.snapshot_every_frames", c.fleet().snapshot_every_frames(), -1, 1'000'000));
  PN4D_RETURN_IF_ERROR(Range("metrics.port", c.metrics().port(), 0, 65535));
  in_addr metrics_address{};
  if (c.metrics().port() != 0 &&
      inet_pton(AF_INET, c.metrics().address().c_str(), &metrics_address) != 1) {
    return Status::InvalidArgument("metrics.address: '" + c.metrics().address() +
                                   "', expected an IPv4 address such as 0.0.0.0 or 127.0.0.1");
  }
  static const char* kLevels[] = {"trace", "debug", "info", "warn", "error", "critical", "off"};
  bool level_ok = false;
  for (const char* l : kLevels) level_ok |= c.log_level() == l;
  if (!level_ok) {
    return Status::InvalidArgument("log_level: '" + c.log_level() +
                                   "', expected trace|debug|info|warn|error|critical|off");
  }
  for (int i = 0; i < c.topics().pointcloud2_size(); ++i) {
    if (c.topics().pointcloud2(i).empty() || c.topics().pointcloud2(i) == "/") {
      return Status::InvalidArgument("topics.pointcloud2[" + std::to_string(i) +
                                     "]: empty, expected a ROS 2 topic name");
    }
  }
  const proto::RecordingConfig& r = c.recording();
  if (r.enabled() && r.dir().empty()) {
    return Status::InvalidArgument(
        "recording.dir: empty with recording.enabled, expected the store's bag directory");
  }
  PN4D_RETURN_IF_ERROR(Range("recording.batch_messages", r.batch_messages(), 1, 1'000'000));
  PN4D_RETURN_IF_ERROR(Range("recording.queue_capacity", r.queue_capacity(), 1, 10'000'000));
  PN4D_RETURN_IF_ERROR(Range("recording.max_age_ms", r.max_age_ms(), 0, int64_t{1} << 50));
  PN4D_RETURN_IF_ERROR(
      Range("recording.max_bytes_per_topic", r.max_bytes_per_topic(), 0, int64_t{1} << 50));
  PN4D_RETURN_IF_ERROR(
      Range("recording.max_bytes_per_stream", r.max_bytes_per_stream(), 0, int64_t{1} << 50));
  PN4D_RETURN_IF_ERROR(
      Range("recording.max_total_bytes", r.max_total_bytes(), 0, int64_t{1} << 50));
  PN4D_RETURN_IF_ERROR(Range("recording.prune_interval_ms", r.prune_interval_ms(), 1, 86'400'000));
  PN4D_RETURN_IF_ERROR(Range("recording.nice", r.nice(), 0, 19));
  if (c.security().dir().empty() && !c.security().identity().empty()) {
    return Status::InvalidArgument("security.identity: '" + c.security().identity() +
                                   "' without security.dir, expected a scripts/pki.sh directory");
  }
  return Status::Ok();
}

LoadOptions ModelLoadOptions(const proto::ServeConfig& config, bool online) {
  LoadOptions load;
  load.precision =
      config.precision() == proto::PRECISION_BF16 ? Precision::kBf16 : Precision::kFp32;
  if (online && config.pipeline().label_filter() == proto::LABEL_FILTER_NONE) {
    load.label_margin = 0;
  }
  return load;
}

}  // namespace pn4d::service
