// pn4d-serve: the real-time PointNet4D service. Reads its config (protobuf
// text format; flags override fields), loads the model(s), and serves DDS
// until SIGINT/SIGTERM, then stops intake, drains within a bound, publishes
// a final telemetry report and exits 0. A fleet replica back from a
// partition in which it was cut off stops the same way and re-executes
// itself (FleetController::rejoin_requested).
#include <fcntl.h>
#include <pthread.h>
#include <signal.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <memory>
#include <string>
#include <system_error>
#include <thread>

#include "common/clock.h"
#include "common/data_path.h"
#include "common/process_memory.h"
#include "engine/model.h"
#include "engine/step_rate.h"
#include "service/batch_service.h"
#include "service/dds_service.h"
#include "service/fleet_controller.h"
#include "service/metrics_http.h"
#include "service/pipeline.h"
#include "service/serve_config.h"
#include "service/session_prewarm.h"
#include "wire/security.h"

namespace {

using pn4d::SteadyNs;
using pn4d::WallNs;

using pn4d::Status;
namespace svc = pn4d::service;

int Fail(const std::string& message) {
  std::fprintf(stderr, "pn4d-serve: %s\n", message.c_str());
  return 2;
}

// One line naming the config field, the file and what to do: the shipped
// config points at the trainer's models, which a fresh checkout may lack.
std::string ModelLoadError(const std::string& field, const std::string& flag,
                           const std::string& path, const Status& st) {
  std::string line = "cannot load `" + field + "`: " + st.message();
  if (!std::filesystem::exists(path)) {
    line +=
        " (no such file; the shipped models are written by pn4d-train (train/), "
        "or pass another model file with " +
        flag + ")";
  }
  return line;
}

struct Overrides {
  std::string model, offline_model, profiles, profile, log_level, backpressure, replica,
      discovery_servers, initial_peers, metrics_address, security_dir, identity, record, precision;
  std::vector<std::string> pointcloud2;
  int domain = -1, metrics_port = -1, workers = 0, max_sessions = 0, idle_timeout_ms = 0,
      telemetry_period_ms = 0, replication = 0, max_batch = 0, batch_wait_us = 0;
  bool ros_naming = false, frame_id_streams = false;
};

Status ApplyOverrides(const Overrides& o, pn4d::proto::ServeConfig* c) {
  // The online and offline models are a pair trained together (same class
  // lists): a --model given without --offline-model replaces the pair, so a
  // config's offline model is never served next to an unrelated online one.
  if (!o.model.empty()) {
    c->set_model(o.model);
    c->set_offline_model(o.offline_model);
  }
  if (!o.offline_model.empty()) c->set_offline_model(o.offline_model);
  if (!o.profiles.empty()) c->set_dds_profiles_file(o.profiles);
  if (!o.profile.empty()) c->set_dds_participant_profile(o.profile);
  if (!o.log_level.empty()) c->set_log_level(o.log_level);
  if (!o.record.empty()) {
    c->mutable_recording()->set_enabled(true);
    c->mutable_recording()->set_dir(o.record);
  }
  if (!o.precision.empty()) {
    pn4d::Precision p;
    if (!pn4d::ParsePrecision(o.precision, &p)) {
      return Status::InvalidArgument("--precision: '" + o.precision +
                                     "' is not a precision; expected fp32 or bf16");
    }
    c->set_precision(p == pn4d::Precision::kBf16 ? pn4d::proto::PRECISION_BF16
                                                 : pn4d::proto::PRECISION_FP32);
  }
  if (o.domain >= 0) c->set_domain_id(o.domain);
  if (o.workers > 0) c->mutable_pipeline()->set_workers(o.workers);
  if (o.max_sessions > 0) c->mutable_pipeline()->set_max_sessions(o.max_sessions);
  if (o.max_batch > 0) c->mutable_pipeline()->set_max_batch(o.max_batch);
  if (o.batch_wait_us > 0) c->mutable_pipeline()->set_batch_wait_us(o.batch_wait_us);
  if (o.idle_timeout_ms > 0) c->mutable_pipeline()->set_idle_timeout_ms(o.idle_timeout_ms);
  if (o.telemetry_period_ms > 0) c->set_telemetry_period_ms(o.telemetry_period_ms);
  if (o.ros_naming) c->mutable_topics()->set_ros_naming(true);
  if (!o.discovery_servers.empty()) c->set_discovery_servers(o.discovery_servers);
  if (!o.initial_peers.empty()) c->set_initial_peers(o.initial_peers);
  if (o.metrics_port >= 0) c->mutable_metrics()->set_port(o.metrics_port);
  if (!o.metrics_address.empty()) c->mutable_metrics()->set_address(o.metrics_address);
  if (!o.security_dir.empty()) c->mutable_security()->set_dir(o.security_dir);
  if (!o.identity.empty()) c->mutable_security()->set_identity(o.identity);
  if (!o.replica.empty()) {
    c->mutable_fleet()->set_enabled(true);
    c->mutable_fleet()->set_replica_id(o.replica);
    // Telemetry names the replica too, so the monitor tells them apart.
    c->set_service_id(o.replica);
  }
  if (o.replication > 0) c->mutable_fleet()->set_replication(o.replication);
  if (o.frame_id_streams) c->set_pointcloud2_stream_id(pn4d::proto::STREAM_ID_FROM_FRAME_ID);
  for (const auto& t : o.pointcloud2) c->mutable_topics()->add_pointcloud2(t);
  if (o.backpressure == "drop-oldest") {
    c->mutable_pipeline()->set_backpressure(pn4d::proto::BACKPRESSURE_DROP_OLDEST);
  } else if (o.backpressure == "reject-newest") {
    c->mutable_pipeline()->set_backpressure(pn4d::proto::BACKPRESSURE_REJECT_NEWEST);
  } else if (!o.backpressure.empty()) {
    return Status::InvalidArgument("--backpressure: '" + o.backpressure +
                                   "', expected drop-oldest or reject-newest");
  }
  return Status::Ok();
}

void Report(const pn4d::proto::ServeConfig& c, svc::Pipeline& pipeline, svc::BatchService& batch,
            svc::DdsService& dds, const svc::StreamOwnership& ownership,
            const svc::FleetController* fleet, svc::MetricsHttp* http,
            const svc::RecordingStore* store, uint64_t index, bool final_report) {
  pn4d::msg::Telemetry t;
  t.service_id(c.service_id());
  t.stamp_ns(WallNs());
  t.report_index(index);
  t.final_report(final_report);
  pipeline.CollectTelemetry(c.telemetry_max_streams(), &t);
  t.batch_queue_depth(batch.queue_depth());
  t.batch_requests(batch.requests());
  t.dds_samples_lost(dds.samples_lost());
  t.dds_samples_rejected(dds.samples_rejected());
  t.samples_oversized(dds.samples_oversized());
  t.samples_malformed(dds.samples_malformed());
  if (fleet != nullptr) {
    t.fleet_members(ownership.replicas());
    t.frames_not_served(dds.frames_not_served());
    t.streams_handed_over(fleet->streams_handed_over());
    t.streams_adopted(pipeline.streams_adopted());
    t.states_copied(fleet->states_copied());
  }
  if (store != nullptr) {
    t.recording_frames(store->frames_recorded());
    t.recording_frames_dropped(store->frames_not_recorded());
    t.recording_store_bytes(store->store_bytes());
    t.recording_write_lag_ns(store->write_lag_ns());
    t.recording_retention_deleted(store->retention_messages_deleted());
  }
  if (const svc::LabelGate* gate = dds.label_gate()) {
    t.streams_taken_over(gate->promotions());
    t.labels_recovered(gate->labels_recovered());
  }
  if (http != nullptr) http->Update(t, pipeline.latency_histograms());
  if (!dds.PublishTelemetry(t)) spdlog::warn("telemetry report {} could not be published", index);
  if (final_report) {
    const auto& tot = t.total();
    spdlog::info(
        "final: {} frames in, {} processed, {} dropped (queue full), {} duplicate, {} at "
        "shutdown, {} invalid, {} over session limit, {} DDS lost, {} oversized, {} malformed",
        tot.frames_in(), tot.frames_processed(), tot.dropped_queue_full(), tot.dropped_duplicate(),
        tot.dropped_shutdown(), tot.rejected_invalid(), tot.rejected_session_limit(),
        t.dds_samples_lost(), t.samples_oversized(), t.samples_malformed());
  }
}

// Replaces this process with a fresh pn4d-serve of the same arguments (a
// fleet replica rejoining after a partition): the same pid, for whatever
// supervises it, and a new DDS participant. Every descriptor but the
// standard three closes on the way.
[[noreturn]] void Reexec(char** argv) {
  spdlog::info("pn4d-serve: restarting to rejoin the fleet");
  spdlog::default_logger()->flush();
  std::fflush(nullptr);
  std::error_code no_proc;  // without /proc, descriptors stay as they are
  for (const auto& entry : std::filesystem::directory_iterator("/proc/self/fd", no_proc)) {
    const int fd = std::atoi(entry.path().filename().c_str());
    if (fd > 2) fcntl(fd, F_SETFD, FD_CLOEXEC);
  }
  execv("/proc/self/exe", argv);
  std::fprintf(stderr, "pn4d-serve: cannot restart itself (execv /proc/self/exe): %s\n",
               std::strerror(errno));
  std::_Exit(3);
}

// Everything but the restart: returns the exit status, with `rejoin` set
// when the process should re-execute itself.
int Serve(int argc, char** argv, bool* rejoin);

}  // namespace

int main(int argc, char** argv) {
  bool rejoin = false;
  const int status = Serve(argc, argv, &rejoin);
  if (rejoin) Reexec(argv);
  return status;
}

namespace {

int Serve(int argc, char** argv, bool* rejoin) {
  pn4d::KeepFreedMemory();
  CLI::App app{"pn4d-serve: real-time PointNet4D labels for robot point cloud streams over DDS"};
  std::string config_path;
  Overrides o;
  std::vector<std::string> data_dirs;
  app.add_option("-c,--config", config_path, "Service config (protobuf text format)")
      ->check(CLI::ExistingFile);
  app.add_option("--data-dir", data_dirs,
                 "Folder holding models/ and config/, where the config's relative paths are "
                 "looked for after the current directory, before $PN4D_DATA_PATH, the install "
                 "prefix and the source tree (repeatable)");
  app.add_option("-m,--model", o.model,
                 "Online (causal) model file; overrides `model` and, unless --offline-model is "
                 "given too, clears `offline_model` (batch then uses this model)");
  app.add_option("--offline-model", o.offline_model,
                 "Bidirectional model for the batch endpoint; overrides `offline_model`");
  app.add_option("--domain", o.domain, "DDS domain id");
  app.add_option("--dds-profiles", o.profiles, "Fast DDS XML profiles file");
  app.add_option("--dds-profile", o.profile, "Participant profile name in that file");
  app.add_option("--workers", o.workers, "Online worker threads");
  app.add_option("--max-sessions", o.max_sessions, "Concurrent streams");
  app.add_option("--max-batch", o.max_batch,
                 "Streams a worker steps in one engine call; 1: no batching (pipeline.max_batch)");
  app.add_option("--batch-wait-us", o.batch_wait_us,
                 "Longest wait of a batch for company, microseconds (pipeline.batch_wait_us)");
  app.add_option("--idle-timeout-ms", o.idle_timeout_ms, "Evict a stream after this idle time");
  app.add_option("--precision", o.precision,
                 "fp32 or bf16: the models' arithmetic (`precision`, docs/design/precision.md)");
  app.add_option("--telemetry-period-ms", o.telemetry_period_ms, "Telemetry report period");
  app.add_option("--backpressure", o.backpressure, "drop-oldest or reject-newest");
  app.add_option("--pointcloud2", o.pointcloud2, "ROS 2 PointCloud2 topic to subscribe (repeat)");
  app.add_flag("--frame-id-streams", o.frame_id_streams,
               "Take PointCloud2 stream ids from header.frame_id instead of the topic");
  app.add_flag("--ros-naming", o.ros_naming, "ROS 2 names (rt/ prefix, pkg::msg::dds_::T_)");
  app.add_option("--discovery-server", o.discovery_servers,
                 "Discover through these Fast DDS discovery servers (IP:PORT;IP:PORT, as "
                 "ROS_DISCOVERY_SERVER), not multicast");
  app.add_option("--initial-peers", o.initial_peers,
                 "Also announce to these peers by unicast (IP[:PORT];IP[:PORT]): static set-ups, "
                 "networks without multicast");
  app.add_option("--security", o.security_dir,
                 "DDS Security from this scripts/pki.sh directory (security.dir; "
                 "docs/design/security.md)");
  app.add_option("--identity", o.identity,
                 "Identity in that directory (security.identity; default: service_id, which "
                 "--replica sets)");
  app.add_option("--replica", o.replica,
                 "Join the fleet as this replica id (fleet.enabled, fleet.replica_id and "
                 "service_id; docs/design/fleet.md)");
  app.add_option("--replication", o.replication,
                 "Replicas per stream: 1, or 2 for a warm standby (fleet.replication)");
  app.add_option("--metrics-port", o.metrics_port,
                 "Serve /healthz, /readyz and /metrics on this TCP port (metrics.port; 0: off)");
  app.add_option("--metrics-address", o.metrics_address,
                 "IPv4 address the metrics port binds (metrics.address; 0.0.0.0)");
  app.add_option("--log-level", o.log_level, "trace|debug|info|warn|error|critical|off");
  app.add_option("--record", o.record,
                 "Record every stream's frames and labels into this ROS 2 bag directory "
                 "(recording { enabled: true dir: DIR }, docs/design/recording.md)");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }

  pn4d::SetDataDirs(data_dirs);
  pn4d::proto::ServeConfig config;
  if (!config_path.empty()) {
    const Status st = svc::LoadServeConfig(config_path, &config);
    if (!st.ok()) return Fail(st.message());
  }
  if (Status st = ApplyOverrides(o, &config); !st.ok()) return Fail(st.message());
  svc::FillServeDefaults(&config);
  if (Status st = svc::ValidateServeConfig(config); !st.ok()) {
    return Fail("invalid config: " + st.message());
  }
  spdlog::set_level(spdlog::level::from_str(config.log_level()));
  // Fast DDS's security refusals (wire/security.h) in this log, with its
  // time stamps and levels, rather than beside it on stderr.
  pn4d::wire::SetSecurityLogSink([](bool is_error, const std::string& line) {
    if (is_error) {
      spdlog::error("{}", line);
    } else {
      spdlog::warn("{}", line);
    }
  });
  // Relative paths in the config name shipped files: found from the current
  // directory or on the data search path (an installed daemon).
  config.set_model(pn4d::ResolveDataFile(config.model()));
  config.set_offline_model(pn4d::ResolveDataFile(config.offline_model()));
  config.set_dds_profiles_file(pn4d::ResolveDataFile(config.dds_profiles_file()));
  std::unique_ptr<svc::MetricsHttp> http;
  if (config.metrics().port() != 0) {
    const Status st = svc::MetricsHttp::Start(config.metrics(), config.service_id(),
                                              config.fleet().enabled(), &http);
    if (!st.ok()) return Fail(st.message());
    spdlog::info("/healthz, /readyz and /metrics on {}:{}", config.metrics().address(),
                 http->port());
  }

  std::unique_ptr<pn4d::Model> model, offline;
  if (Status st = pn4d::Model::Load(config.model(), &model, svc::ModelLoadOptions(config, true));
      !st.ok()) {
    return Fail(ModelLoadError("model", "--model", config.model(), st));
  }
  if (!model->causal()) {
    return Fail("model " + config.model() +
                " is bidirectional; the online path needs a causal model (offline_model takes "
                "the bidirectional one)");
  }
  if (!config.offline_model().empty()) {
    if (Status st = pn4d::Model::Load(config.offline_model(), &offline,
                                      svc::ModelLoadOptions(config, false));
        !st.ok()) {
      return Fail(ModelLoadError("offline_model", "--offline-model", config.offline_model(), st));
    }
  }
  const pn4d::Model* batch_model = offline ? offline.get() : model.get();
  if (const int n = config.pipeline().prewarm_sessions(); n > 0) {
    // Before any stream can arrive: the first n streams' sessions then
    // reuse faulted-in memory (service/session_prewarm.h).
    const svc::PrewarmResult r = svc::PrewarmSessionMemory(*model, n);
    spdlog::info("pipeline.prewarm_sessions: {} sessions' memory touched ({} pages) in {:.1f} ms",
                 r.sessions, r.page_faults, r.ms);
  }
  if (http) http->SetModelLoaded();

  // Signals are taken synchronously by the main thread: block them before
  // any thread starts so every thread inherits the mask.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  svc::RateLimitedLog log(static_cast<int64_t>(config.log_interval_ms()) * 1'000'000);
  svc::DdsService dds(config, &log);
  const pn4d::proto::FleetConfig& fleet_config = config.fleet();
  const int64_t start_ns = SteadyNs();
  // Outside a fleet this serves every stream; in one, the main loop feeds it
  // the live set (docs/design/fleet.md).
  svc::StreamOwnership ownership =
      fleet_config.enabled()
          ? svc::StreamOwnership(fleet_config.replica_id(), fleet_config.replication(),
                                 fleet_config.handover_grace_ms() * int64_t{1'000'000},
                                 svc::FleetController::HoldNs(fleet_config))
          : svc::StreamOwnership();
  if (fleet_config.enabled()) {
    pn4d::msg::ReplicaAnnounce self;
    self.replica_id(fleet_config.replica_id());
    char host[256] = {};
    gethostname(host, sizeof(host) - 1);
    self.host(host);
    self.started_ns(WallNs());
    self.replication(static_cast<uint32_t>(fleet_config.replication()));
    // Replicas of another precision count as serving another model.
    self.model_fingerprint(model->fingerprint());
    self.serving(false);
    dds.EnableFleet(&ownership, self);
  }
  if (Status st = dds.OpenWriters(); !st.ok()) return Fail(st.message());
  // Before the pipeline, so that it outlives the workers that feed it.
  std::unique_ptr<svc::RecordingStore> store;
  if (config.recording().enabled()) {
    const Status st = svc::RecordingStore::Open(
        svc::RecordingOptionsFromConfig(config.recording(), model->config().num_points()), &store);
    if (!st.ok()) return Fail(st.ToString());
    spdlog::info("recording every stream into {} (rosbag2 sqlite3)", config.recording().dir());
  }
  svc::Pipeline pipeline(*model, svc::PipelineOptionsFromConfig(config), &dds, &log);
  if (store) {
    pipeline.SetRecorder(store.get());
    store->Start();
  }
  std::unique_ptr<svc::FleetController> fleet;
  // Destroyed before `fleet`: DDS's threads reach the controller no more.
  struct DetachNotices {
    svc::DdsService* dds;
    ~DetachNotices() { dds->SetFleetNoticeHandler(nullptr); }
  } detach_notices{&dds};
  if (fleet_config.enabled()) {
    svc::FleetController::Outputs outputs;
    // Fault injection, for tests only (docs/design/fleet.md, "Why the
    // overlap waits for the new owner"): the frames' filter follows each
    // change this much later, as when the robots' writers learn this
    // replica's new filter late.
    const char* delay_env = std::getenv("PN4D_FAULT_FLEET_FILTER_DELAY_MS");
    const int64_t filter_delay_ns = delay_env != nullptr ? std::atoll(delay_env) * 1'000'000 : 0;
    if (filter_delay_ns > 0) {
      spdlog::warn("fleet: fault injection: the frames' filter follows each change {} ms late",
                   filter_delay_ns / 1'000'000);
    }
    outputs.members_changed = [&dds, &ownership, filter_delay_ns](
                                  const std::vector<std::string>& members,
                                  const std::vector<std::string>& previous,
                                  const std::vector<std::string>& earlier) {
      if (filter_delay_ns > 0 && SteadyNs() < ownership.changed_ns() + filter_delay_ns) return;
      dds.UpdateFleetFilter(members, previous, earlier);
      dds.UpdateCloudReaders(SteadyNs());
    };
    outputs.publish_state = [&dds](const pn4d::msg::StreamState& s) { return dds.PublishState(s); };
    outputs.take_snapshot = [&dds](const std::string& id) { return dds.TakeSnapshot(id); };
    outputs.frames_heard = [&dds] { return dds.frames_heard(); };
    outputs.state_readers_matched = [&dds] { return dds.state_readers_matched(); };
    outputs.pause_intake = [&dds](bool paused) { dds.SetIntakePaused(paused); };
    if (svc::LabelGate* gate = dds.label_gate()) {
      outputs.demote_labels = [gate](const std::string& id) { gate->Demote(id); };
      outputs.tick_labels = [gate](int64_t now) { gate->Tick(now); };
    }
    fleet = std::make_unique<svc::FleetController>(fleet_config, dds.membership(), &ownership,
                                                   &pipeline, std::move(outputs), start_ns);
    svc::FleetController* controller = fleet.get();
    dds.SetFleetNoticeHandler(
        [controller](const pn4d::msg::StreamState& s) { controller->OnNotice(s); });
    pipeline.SetNewStreamPolicy(
        [controller](const std::string& id) { return controller->NewStreamPolicy(id); });
    // A warm standby (replication 2) needs no snapshots.
    if (fleet_config.replication() == 1) {
      pipeline.SetSnapshotSink(
          fleet_config.snapshot_every_frames(),
          [controller](pn4d::msg::StreamState* s) { controller->PublishSnapshot(s); });
    }
  }
  svc::BatchOptions bo;
  bo.workers = config.batch().workers();
  bo.queue_capacity = config.batch().queue_capacity();
  bo.max_frames = config.batch().max_frames();
  bo.max_total_points = config.batch().max_total_points();
  bo.nice = config.batch().nice();
  bo.limits.max_points = config.pipeline().max_points();
  bo.limits.max_stream_id_length = config.pipeline().max_stream_id_length();
  bo.limits.max_point_step = config.pipeline().max_point_step();
  bo.chunk_frames = config.batch().chunk_frames();
  bo.window = config.batch().window();
  bo.overlap = config.batch().overlap();
  if (batch_model != nullptr && batch_model->frame_rate_hz() > 0 &&
      config.batch().step_rate() == pn4d::proto::STEP_RATE_MODEL) {
    bo.step_period_ns = pn4d::StepRateGate::PeriodNs(batch_model->frame_rate_hz());
    spdlog::info(
        "batch: history and store ranges step the offline model at the {} Hz it was trained "
        "at, the frames between interpolated; batch.step_rate: STEP_RATE_EVERY_FRAME turns "
        "this off",
        batch_model->frame_rate_hz());
  }
  if (store) bo.store_dir = store->dir();
  if (fleet_config.enabled()) {
    // One replica answers each request: the stream's owner, or for inline
    // frames the request id's (docs/design/recording.md).
    bo.answers = [&ownership, self = fleet_config.replica_id()](const std::string& key) {
      return ownership.OwnerOf(key) == self;
    };
  }
  svc::BatchService batch(batch_model, bo, &pipeline, &dds, &log);
  pipeline.Start();
  batch.Start();
  if (Status st = dds.OpenReaders(&pipeline, &batch); !st.ok()) return Fail(st.message());
  if (http) http->SetDdsUp();
  spdlog::info(
      "pn4d-serve '{}' ready: domain {}, model {} ({}, {} workers, {} max sessions, <= {} KiB "
      "per stream), frames on {}, labels on {}",
      config.service_id(), config.domain_id(), config.model(),
      pn4d::PrecisionName(model->precision()), config.pipeline().workers(),
      config.pipeline().max_sessions(), pipeline.MaxBytesPerStream() / 1024,
      dds.names().frames.topic, dds.names().labels.topic);
  if (model->frame_rate_hz() > 0) {
    if (config.pipeline().step_rate() == pn4d::proto::STEP_RATE_MODEL) {
      spdlog::info(
          "rate-aware stepping: the model was trained at {} Hz; faster streams step at that "
          "rate, their other frames are labelled from the last step (stepped: false); "
          "pipeline.step_rate: STEP_RATE_EVERY_FRAME turns this off",
          model->frame_rate_hz());
    } else {
      spdlog::info("every frame steps (pipeline.step_rate); the model was trained at {} Hz",
                   model->frame_rate_hz());
    }
  }
  if (model->label_margin() > 0) {
    spdlog::info(
        "label hysteresis: a stream's label changes only to a class {} more probable than the "
        "label it replaces (the model's metadata.label_margin); action_probs are the model's "
        "own; pipeline.label_filter: LABEL_FILTER_NONE publishes every frame's arg max",
        model->label_margin());
  } else if (model->metadata().label_margin() > 0) {
    spdlog::info(
        "every frame's arg max is published (pipeline.label_filter); the model "
        "records a label margin of {}",
        model->metadata().label_margin());
  }

  const int64_t period_ns = static_cast<int64_t>(config.telemetry_period_ms()) * 1'000'000;
  int64_t next_report = SteadyNs() + period_ns;
  uint64_t report_index = 0;
  int signal_number = 0;
  while (signal_number == 0) {
    const int64_t wait_ns = std::max<int64_t>(next_report - SteadyNs(), 1'000'000);
    // Eviction runs at least every 100 ms so idle timeouts stay accurate; a
    // fleet replica ticks every 20 ms, so that it sees a change of the set
    // within a few ms of the others.
    const int64_t tick = std::min<int64_t>(wait_ns, fleet ? 20'000'000 : 100'000'000);
    timespec ts{static_cast<time_t>(tick / 1'000'000'000), static_cast<long>(tick % 1'000'000'000)};
    const int s = sigtimedwait(&signals, nullptr, &ts);
    if (s > 0) {
      signal_number = s;
      break;
    }
    pipeline.EvictIdle(SteadyNs());
    if (fleet) fleet->Tick(SteadyNs());
    if (fleet && fleet->rejoin_requested()) {
      *rejoin = true;
      break;
    }
    if (http) {
      http->MainLoopTick(SteadyNs());
      if (fleet) http->SetMembershipSettled(fleet->serving());
    }
    if (SteadyNs() >= next_report) {
      Report(config, pipeline, batch, dds, ownership, fleet.get(), http.get(), store.get(),
             report_index++, false);
      next_report += period_ns;
    }
  }
  if (http) http->SetStopping();
  // A replica that stops hands its streams over before it drains: their
  // next owners continue them from their state (docs/design/fleet.md).
  if (fleet) fleet->Leave(static_cast<int64_t>(config.drain_timeout_ms()) * 1'000'000);
  spdlog::info("{}: stopping intake, draining (at most {} ms)",
               *rejoin ? "Rejoin" : strsignal(signal_number), config.drain_timeout_ms());
  // Intake closes in the pipeline (frames that still arrive are counted as
  // rejected at shutdown); the readers go last, with the rest of DDS.
  batch.Stop();
  const bool drained = pipeline.Drain(static_cast<int64_t>(config.drain_timeout_ms()) * 1'000'000);
  if (!drained) spdlog::warn("drain timed out; frames left were counted as dropped_shutdown");
  if (store) {
    // Every labelled frame is queued by now: write, commit, metadata.yaml.
    if (const Status st = store->Stop(); !st.ok()) {
      spdlog::error("recording store {}: {}", store->dir(), st.ToString());
    } else {
      spdlog::info("recording store {}: {} frames, {} payload bytes, {} not recorded", store->dir(),
                   store->frames_recorded(), store->store_bytes(), store->frames_not_recorded());
    }
  }
  Report(config, pipeline, batch, dds, ownership, fleet.get(), http.get(), store.get(),
         report_index, true);
  if (const svc::InstanceReleaser* r = dds.label_releaser()) {
    spdlog::info(
        "labels instances of ended streams: {} released, {} failed, {} pending; {} rounds "
        "waited for an acknowledgement, {} held the writes ({} timed out)",
        r->released(), r->failed(), r->pending(), r->rounds_waited(), r->pauses(),
        r->pauses_timed_out());
    const svc::InstanceReleaser::Contention c = r->contention();
    spdlog::info(
        "labels writer: {} writes, {} ({:.2f}%) waited for the write lock, {:.3f} ms in all "
        "(longest {:.3f} ms); the writes took {:.3f} ms in all ({:.1f} us each)",
        c.writes, c.contended, c.writes > 0 ? 100.0 * c.contended / c.writes : 0.0, c.wait_ns / 1e6,
        c.max_wait_ns / 1e6, c.write_ns / 1e6, c.writes > 0 ? c.write_ns / 1e3 / c.writes : 0.0);
  }
  // Give reliable readers a moment to acknowledge the last labels and report.
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  // Everything a subscriber needs is published. Fast DDS 2.9 can deadlock
  // deleting endpoints while peers go away at the same moment (three fleet
  // replicas stopped together, docs/design/fleet.md): a stalled teardown
  // must not hold up a rolling upgrade.
  std::thread([restart = *rejoin, argv] {
    std::this_thread::sleep_for(std::chrono::seconds(5));
    std::fprintf(stderr, "pn4d-serve: DDS teardown stalled for 5 s; %s without it\n",
                 restart ? "restarting" : "exiting");
    if (restart) Reexec(argv);
    std::_Exit(0);
  }).detach();
  dds.CloseReaders();
  spdlog::info("pn4d-serve stopped");
  return 0;
}

}  // namespace
