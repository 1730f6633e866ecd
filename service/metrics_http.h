// MetricsHttp: pn4d-serve's HTTP endpoint for orchestrators and Prometheus
// (docs/design/metrics.md), on one port: /healthz (the process is alive and
// its main loop turns), /readyz (model loaded, DDS up, a replica settled into
// its fleet, not shutting down) and /metrics (Prometheus text format). The
// server and the exposition format are prometheus-cpp's pull exposer
// (CivetWeb underneath); the two probes answer from its request hook.
//
// Metrics are copied in by the main loop once per telemetry report
// (Update), so a scrape reads values at most telemetry_period_ms old and
// never touches the pipeline. Labels carry no stream ids: cardinality is a
// fixed set of reasons and stages, whatever the number of robots.
//
// Thread-safety: Set* and MainLoopTick from any thread; Update from one
// thread at a time (the main loop); scrapes and probes run on the exposer's
// threads. One MetricsHttp per process (the probes' hook is process-wide).
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <string>

#include "common/status.h"
#include "pn4d/proto/serve_config.pb.h"
#include "pn4d_telemetry.h"
#include "service/latency_histogram.h"

namespace pn4d::service {

// What /readyz reports, from the flags the daemon sets as it starts.
struct Readiness {
  bool ready = false;
  std::string reason;  // why not ready; "ready" when ready
};

class MetricsHttp {
 public:
  // Listens on config.address():config.port(). `fleet` says whether
  // readiness waits for the membership. The error names the address and
  // the likely cause (port taken, address not on this host).
  static Status Start(const proto::MetricsConfig& config, const std::string& service_id, bool fleet,
                      std::unique_ptr<MetricsHttp>* out);
  ~MetricsHttp();
  MetricsHttp(const MetricsHttp&) = delete;
  MetricsHttp& operator=(const MetricsHttp&) = delete;

  // The port listened on (config.port()).
  int port() const { return port_; }

  void SetModelLoaded() { model_loaded_.store(true); }
  void SetDdsUp() { dds_up_.store(true); }
  void SetMembershipSettled(bool settled) { settled_.store(settled); }
  // SIGINT/SIGTERM received: not ready from now on, so traffic moves away
  // while the service drains.
  void SetStopping() { stopping_.store(true); }
  // The main loop turned at `now_ns` (steady clock); /healthz fails when it
  // has not for kMainLoopStallNs.
  void MainLoopTick(int64_t now_ns) { last_tick_ns_.store(now_ns); }
  static constexpr int64_t kMainLoopStallNs = 10'000'000'000;

  Readiness readiness() const;
  // "alive", or why not (main loop stalled), given the steady clock now.
  bool alive(int64_t now_ns, std::string* reason) const;

  // Copies a telemetry report's totals and the latency histograms into the
  // exported metrics. Main loop.
  void Update(const msg::Telemetry& report, const LatencyHistograms& histograms);

 private:
  struct Impl;
  explicit MetricsHttp(bool fleet);

  const bool fleet_;
  int port_ = 0;
  std::atomic<bool> model_loaded_{false}, dds_up_{false}, settled_{false}, stopping_{false};
  std::atomic<int64_t> last_tick_ns_{0};
  std::unique_ptr<Impl> impl_;
};

}  // namespace pn4d::service
