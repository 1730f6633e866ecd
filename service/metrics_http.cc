#include "service/metrics_http.h"

#include <civetweb.h>
#include <prometheus/counter.h>
#include <prometheus/exposer.h>
#include <prometheus/gauge.h>
#include <prometheus/histogram.h>
#include <prometheus/registry.h>

#include <pthread.h>
#include <signal.h>

#include <CivetServer.h>
#include <exception>
#include <vector>

#include "common/clock.h"

namespace pn4d::service {
namespace {

// The probes' hook is a plain function (CivetWeb's begin_request), so it
// finds the process's one MetricsHttp here.
std::atomic<const MetricsHttp*> g_probes{nullptr};

int Respond(mg_connection* conn, int code, const std::string& body) {
  mg_response_header_start(conn, code);
  mg_response_header_add(conn, "Content-Type", "text/plain; charset=utf-8", -1);
  mg_response_header_add(conn, "Cache-Control", "no-store", -1);
  mg_response_header_add(conn, "Content-Length", std::to_string(body.size() + 1).c_str(), -1);
  mg_response_header_send(conn);
  mg_write(conn, body.data(), body.size());
  mg_write(conn, "\n", 1);
  return code;
}

// begin_request: 0 hands the request on to the exposer (/metrics, or 404).
int AnswerProbe(mg_connection* conn) {
  const mg_request_info* request = mg_get_request_info(conn);
  const MetricsHttp* m = g_probes.load();
  if (m == nullptr || request == nullptr || request->local_uri == nullptr) return 0;
  const std::string uri = request->local_uri;
  if (uri == "/healthz") {
    std::string reason;
    const bool alive = m->alive(SteadyNs(), &reason);
    return Respond(conn, alive ? 200 : 503, reason);
  }
  if (uri == "/readyz") {
    const Readiness r = m->readiness();
    return Respond(conn, r.ready ? 200 : 503, r.ready ? r.reason : "not ready: " + r.reason);
  }
  return 0;
}

// Counters follow the telemetry's cumulative totals (which only grow).
void AdvanceTo(prometheus::Counter* c, uint64_t total) {
  const double now = static_cast<double>(total);
  if (now > c->Value()) c->Increment(now - c->Value());
}

prometheus::Histogram::BucketBoundaries LatencyBoundsSeconds() {
  prometheus::Histogram::BucketBoundaries bounds;
  for (uint64_t ns : LatencyHistogram::kUpperBoundsNs)
    bounds.push_back(static_cast<double>(ns) * 1e-9);
  return bounds;
}

}  // namespace

struct MetricsHttp::Impl {
  explicit Impl(const std::string& service_id)
      : registry(std::make_shared<prometheus::Registry>()), constant{{"service_id", service_id}} {}

  prometheus::Counter& Counter(const std::string& name, const std::string& help,
                               const prometheus::Labels& labels = {}) {
    return prometheus::BuildCounter()
        .Name(name)
        .Help(help)
        .Labels(constant)
        .Register(*registry)
        .Add(labels);
  }
  prometheus::Gauge& Gauge(const std::string& name, const std::string& help) {
    return prometheus::BuildGauge().Name(name).Help(help).Labels(constant).Register(*registry).Add(
        {});
  }

  std::shared_ptr<prometheus::Registry> registry;
  const prometheus::Labels constant;
  std::unique_ptr<prometheus::Exposer> exposer;
  CivetCallbacks callbacks;

  struct Stage {
    prometheus::Histogram* histogram = nullptr;
    LatencyHistogram::Snapshot seen;  // what was observed into it so far
    const LatencyHistogram* (*source)(const LatencyHistograms&) = nullptr;
  };
  std::vector<Stage> stages;

  prometheus::Counter *frames_in = nullptr, *frames_processed = nullptr,
                      *dropped_queue_full = nullptr, *dropped_duplicate = nullptr,
                      *dropped_shutdown = nullptr, *refused_invalid = nullptr,
                      *refused_session_limit = nullptr, *not_served = nullptr, *seq_gaps = nullptr,
                      *session_resets = nullptr, *sessions_evicted = nullptr,
                      *batch_requests = nullptr, *dds_lost = nullptr, *dds_rejected = nullptr,
                      *handed_over = nullptr, *adopted = nullptr, *recorded = nullptr,
                      *not_recorded = nullptr, *retention_deleted = nullptr;
  prometheus::Gauge *sessions = nullptr, *run_queue = nullptr, *stream_queues = nullptr,
                    *workers = nullptr, *batch_queue = nullptr, *members = nullptr,
                    *ready = nullptr, *store_bytes = nullptr, *write_lag = nullptr;
};

MetricsHttp::MetricsHttp(bool fleet) : fleet_(fleet) {}

MetricsHttp::~MetricsHttp() {
  const MetricsHttp* self = this;
  g_probes.compare_exchange_strong(self, nullptr);
  if (impl_) impl_->exposer.reset();  // stops the server before the metrics go
}

Status MetricsHttp::Start(const proto::MetricsConfig& config, const std::string& service_id,
                          bool fleet, std::unique_ptr<MetricsHttp>* out) {
  const std::string where = config.address() + ":" + std::to_string(config.port());
  std::unique_ptr<MetricsHttp> m(new MetricsHttp(fleet));
  m->port_ = config.port();
  m->impl_ = std::make_unique<Impl>(service_id);
  Impl& i = *m->impl_;
  auto& frames_dropped = prometheus::BuildCounter()
                             .Name("pn4d_frames_dropped_total")
                             .Help("Frames accepted but not processed, by reason")
                             .Labels(i.constant)
                             .Register(*i.registry);
  auto& frames_refused = prometheus::BuildCounter()
                             .Name("pn4d_frames_refused_total")
                             .Help(
                                 "Frames refused at intake (answered with a status label), by "
                                 "reason")
                             .Labels(i.constant)
                             .Register(*i.registry);
  i.frames_in = &i.Counter("pn4d_frames_received_total", "Frames received for a session");
  i.frames_processed =
      &i.Counter("pn4d_frames_processed_total", "Frames stepped and labelled (one label each)");
  i.dropped_queue_full = &frames_dropped.Add({{"reason", "queue_full"}});
  i.dropped_duplicate = &frames_dropped.Add({{"reason", "duplicate"}});
  i.dropped_shutdown = &frames_dropped.Add({{"reason", "shutdown"}});
  i.refused_invalid = &frames_refused.Add({{"reason", "invalid"}});
  i.refused_session_limit = &frames_refused.Add({{"reason", "session_limit"}});
  i.seq_gaps = &i.Counter("pn4d_seq_gaps_total", "Frames missing in streams' sequence numbers");
  i.session_resets =
      &i.Counter("pn4d_session_resets_total", "Streams whose state was reset (a seq going back)");
  i.sessions_evicted =
      &i.Counter("pn4d_sessions_evicted_total", "Sessions ended after idle_timeout_ms");
  i.batch_requests = &i.Counter("pn4d_batch_requests_total", "Batch (offline) requests served");
  i.dds_lost = &i.Counter("pn4d_dds_samples_lost_total", "Frame samples DDS reported lost");
  i.dds_rejected =
      &i.Counter("pn4d_dds_samples_rejected_total", "Frame samples refused by reader limits");
  i.sessions = &i.Gauge("pn4d_sessions_active", "Streams with a session");
  i.run_queue = &i.Gauge("pn4d_run_queue_depth", "Streams with work waiting for a worker");
  i.stream_queues = &i.Gauge("pn4d_frames_queued", "Frames queued in all streams' rings");
  i.workers = &i.Gauge("pn4d_workers", "Online worker threads");
  i.batch_queue = &i.Gauge("pn4d_batch_queue_depth", "Batch requests waiting");
  i.ready = &i.Gauge("pn4d_ready", "1 when /readyz answers 200");
  // The recording store (docs/design/recording.md); zero while it is off.
  i.recorded =
      &i.Counter("pn4d_recording_frames_total", "Labelled frames written to the recording store");
  i.not_recorded = &i.Counter("pn4d_recording_frames_dropped_total",
                              "Labelled frames not recorded: the store's queue was full or it "
                              "failed");
  i.retention_deleted = &i.Counter("pn4d_recording_retention_deleted_total",
                                   "Store messages (clouds and labels) deleted by retention");
  i.store_bytes =
      &i.Gauge("pn4d_recording_store_bytes", "Message payload bytes in the recording store");
  i.write_lag = &i.Gauge("pn4d_recording_write_lag_seconds",
                         "Longest wait of a frame of the last committed batch, from its label "
                         "to its commit");
  if (fleet) {
    i.not_served = &i.Counter("pn4d_fleet_frames_not_served_total",
                              "Frames of other replicas' streams, dropped here");
    i.handed_over = &i.Counter("pn4d_fleet_streams_handed_over_total",
                               "Streams moved to another replica with their state");
    i.adopted = &i.Counter("pn4d_fleet_streams_adopted_total",
                           "Streams taken over from another replica with their state");
    i.members = &i.Gauge("pn4d_fleet_members", "Replicas in the live set this one serves by");
  }
  auto& latency = prometheus::BuildHistogram()
                      .Name("pn4d_latency_seconds")
                      .Help(
                          "Latency of every stepped frame, by stage: end_to_end (received to "
                          "label published), step (engine), queue_wait")
                      .Labels(i.constant)
                      .Register(*i.registry);
  const auto bounds = LatencyBoundsSeconds();
  i.stages.push_back({&latency.Add({{"stage", "end_to_end"}}, bounds),
                      {},
                      [](const LatencyHistograms& h) { return &h.end_to_end; }});
  i.stages.push_back({&latency.Add({{"stage", "step"}}, bounds),
                      {},
                      [](const LatencyHistograms& h) { return &h.step; }});
  i.stages.push_back({&latency.Add({{"stage", "queue_wait"}}, bounds),
                      {},
                      [](const LatencyHistograms& h) { return &h.queue_wait; }});

  i.callbacks.begin_request = &AnswerProbe;
  const MetricsHttp* none = nullptr;
  if (!g_probes.compare_exchange_strong(none, m.get())) {
    return Status::Unsupported("metrics: an HTTP endpoint is already running in this process");
  }
  // The server's threads must never take SIGINT/SIGTERM, which the main
  // thread waits for: they start with every signal blocked.
  sigset_t all, previous;
  sigfillset(&all);
  pthread_sigmask(SIG_BLOCK, &all, &previous);
  try {
    i.exposer = std::make_unique<prometheus::Exposer>(
        std::vector<std::string>{"listening_ports", where, "num_threads", "2"}, &i.callbacks);
  } catch (const std::exception& e) {
    pthread_sigmask(SIG_SETMASK, &previous, nullptr);
    g_probes.store(nullptr);
    return Status::InvalidArgument("metrics: cannot listen on " + where + " (" + e.what() +
                                   "); is the port taken, or the address not on this host? Set "
                                   "metrics.port / --metrics-port and metrics.address / "
                                   "--metrics-address");
  }
  pthread_sigmask(SIG_SETMASK, &previous, nullptr);
  i.exposer->RegisterCollectable(i.registry);
  *out = std::move(m);
  return Status::Ok();
}

Readiness MetricsHttp::readiness() const {
  Readiness r;
  if (stopping_.load()) {
    r.reason = "shutting down (draining)";
  } else if (!model_loaded_.load()) {
    r.reason = "model not loaded yet";
  } else if (!dds_up_.load()) {
    r.reason = "DDS endpoints not open yet";
  } else if (fleet_ && !settled_.load()) {
    r.reason = "replica not settled into the fleet membership yet (fleet.settle_ms)";
  } else {
    r.ready = true;
    r.reason = "ready";
  }
  return r;
}

bool MetricsHttp::alive(int64_t now_ns, std::string* reason) const {
  const int64_t last = last_tick_ns_.load();
  // Before the main loop starts (the model loading) the process counts as alive.
  if (last != 0 && now_ns - last > kMainLoopStallNs) {
    *reason = "main loop stalled for " + std::to_string((now_ns - last) / 1'000'000) + " ms";
    return false;
  }
  *reason = "alive";
  return true;
}

void MetricsHttp::Update(const msg::Telemetry& t, const LatencyHistograms& histograms) {
  Impl& i = *impl_;
  const msg::StreamTelemetry& total = t.total();
  AdvanceTo(i.frames_in, total.frames_in());
  AdvanceTo(i.frames_processed, total.frames_processed());
  AdvanceTo(i.dropped_queue_full, total.dropped_queue_full());
  AdvanceTo(i.dropped_duplicate, total.dropped_duplicate());
  AdvanceTo(i.dropped_shutdown, total.dropped_shutdown());
  AdvanceTo(i.refused_invalid, total.rejected_invalid());
  AdvanceTo(i.refused_session_limit, total.rejected_session_limit());
  AdvanceTo(i.seq_gaps, total.seq_gaps());
  AdvanceTo(i.session_resets, total.session_resets());
  AdvanceTo(i.sessions_evicted, t.sessions_evicted());
  AdvanceTo(i.batch_requests, t.batch_requests());
  AdvanceTo(i.dds_lost, t.dds_samples_lost());
  AdvanceTo(i.dds_rejected, t.dds_samples_rejected());
  i.sessions->Set(t.sessions_active());
  i.run_queue->Set(t.run_queue_depth());
  i.stream_queues->Set(total.queue_depth());
  i.workers->Set(t.workers());
  i.batch_queue->Set(t.batch_queue_depth());
  i.ready->Set(readiness().ready ? 1 : 0);
  AdvanceTo(i.recorded, t.recording_frames());
  AdvanceTo(i.not_recorded, t.recording_frames_dropped());
  AdvanceTo(i.retention_deleted, t.recording_retention_deleted());
  i.store_bytes->Set(static_cast<double>(t.recording_store_bytes()));
  i.write_lag->Set(static_cast<double>(t.recording_write_lag_ns()) * 1e-9);
  if (fleet_) {
    AdvanceTo(i.not_served, t.frames_not_served());
    AdvanceTo(i.handed_over, t.streams_handed_over());
    AdvanceTo(i.adopted, t.streams_adopted());
    i.members->Set(static_cast<double>(t.fleet_members().size()));
  }
  for (Impl::Stage& stage : i.stages) {
    const LatencyHistogram::Snapshot now = stage.source(histograms)->Read();
    std::vector<double> increments(LatencyHistogram::kBuckets);
    bool any = false;
    for (size_t b = 0; b < LatencyHistogram::kBuckets; ++b) {
      increments[b] = static_cast<double>(now.counts[b] - stage.seen.counts[b]);
      any |= now.counts[b] != stage.seen.counts[b];
    }
    if (!any) continue;
    stage.histogram->ObserveMultiple(increments,
                                     static_cast<double>(now.sum_ns - stage.seen.sum_ns) * 1e-9);
    stage.seen = now;
  }
}

}  // namespace pn4d::service
