// LoadGenerator: M simulated robots publishing frames to pn4d-serve at R Hz
// each, and the bookkeeping that turns the labels coming back into the
// load test's figures — end-to-end latency (publish -> label received, both
// read from this process's wall clock), per-stage latency from the labels'
// breakdown, throughput, and the accounting sent = labelled + refused +
// reported-dropped, whose remainder is `lost` (must be 0).
//
// A run is a sequence of steps (one for a fixed load, several for a ramp).
// Streams keep their ids and seq numbers across steps; a step ends only
// when every frame it sent is accounted for or the drain timeout passes, so
// a step's labels never count in the next one. Drop counts travel on the
// next label of a stream, so a stream whose last frames were dropped gets a
// "flush" frame (not measured) to carry them.
//
// Thread-safety: RunStep and RunRamp are called from one thread; they own
// the sender thread and take labels from the client's receive threads.
#pragma once

#include <array>
#include <atomic>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <unordered_map>
#include <vector>

#include "clients/client.h"
#include "clients/loadgen/latency_histogram.h"
#include "clients/loadgen/loadgen_frames.h"

namespace pn4d::clients {

// The stages of a label's life; kEndToEnd is measured here, the rest come
// from the label's LatencyBreakdown (transport_in and return_path by
// subtraction of the service's wall clock from ours: one machine, one clock).
enum LoadStage {
  kEndToEnd,
  kTransportIn,  // publish -> service decoded (received_ns)
  kDecode,
  kQueueWait,
  kStep,      // the whole engine call
  kExtract,   // within the step: resample + PointNet++
  kTemporal,  // within the step: the temporal stack and the heads
  kPublish,
  kReturnPath,  // label published -> label callback here
  kNonCompute,  // end-to-end minus the engine step: transport + service overhead
  kNumStages
};
const char* LoadStageName(int stage);

struct LoadOptions {
  int streams = 4;
  double rate_hz = 10;  // per stream
  double duration_s = 10;
  std::string stream_prefix = "lg-";
  std::string cloud_topic = "pn4d/loadgen/points";  // PointCloud2 only (ROS name)
  double drain_timeout_s = 5;
  // > 0: also report the end-to-end latency per window of this many seconds
  // of send time (StepResult::windows), to see how fast a step recovers.
  double window_s = 0;
};

// End-to-end latency of the frames sent in one window of a step.
struct LatencyWindow {
  int64_t start_wall_ns = 0;  // the window's first send time it covers
  int64_t labelled = 0;
  int64_t p50_ns = 0, p99_ns = 0, max_ns = 0;
};

// Where the slowest frames' non-compute time went: the labelled frames
// whose non_compute is in the top 1% of the step (at least one), with the
// mean of each part of it and how many frames each part was the largest
// share of. A stage's own p99 does not show this: rare delays in different
// stages each stay under their stage's p99 and still make the frame's tail.
enum TailPart { kTailTransportIn, kTailQueueWait, kTailPublish, kTailReturnPath, kNumTailParts };
const char* TailPartName(int part);

struct TailAttribution {
  int64_t frames = 0;              // frames in the tail
  int64_t non_compute_min_ns = 0;  // the smallest non_compute among them
  std::array<double, kNumTailParts> mean_ns{};
  std::array<int64_t, kNumTailParts> largest{};  // frames whose largest part it is
};

// One labelled frame's parts (TailPart order) and their sum, non_compute.
struct FrameParts {
  int64_t non_compute_ns = 0;
  std::array<int64_t, kNumTailParts> ns{};
};

// The tail of `frames` (the top `keep` by non_compute, all when fewer).
TailAttribution AttributeTail(std::vector<FrameParts> frames, size_t keep);

// The `keep` frames with the largest non_compute of those offered, in
// O(log keep) per frame and `keep` entries of memory (a min-heap), so that a
// long step does not hold every frame.
class SlowestFrames {
 public:
  void Reset(size_t keep);
  void Offer(const FrameParts& f);
  std::vector<FrameParts> Take();  // in no order; empties it

 private:
  std::vector<FrameParts> heap_;
  size_t keep_ = 0;
};

struct StreamCounts {
  int64_t sent = 0, labelled = 0, refused = 0, dropped = 0;
};

struct StepResult {
  int streams = 0;
  double rate_hz = 0;     // asked, per stream
  double offered_hz = 0;  // asked, all streams
  double achieved_send_hz = 0;
  double duration_s = 0;  // first send to last send
  int64_t first_send_wall_ns = 0, last_send_wall_ns = 0;
  double throughput_hz = 0;  // labelled / (first send -> last label)
  int64_t sent = 0, labelled = 0;
  std::map<std::string, int64_t> refused;  // by label status name
  int64_t dropped_queue_full = 0, dropped_duplicate = 0, dropped_shutdown = 0;
  // Seq numbers the service saw skipped: frames lost before it and those
  // its own queue dropped (already counted above); shown, not accounted.
  int64_t seq_gaps = 0;
  int64_t lost = 0;  // sent - labelled - refused - dropped
  int64_t flush_frames = 0;
  int64_t send_late_max_ns = 0;  // worst lag of a send behind its schedule
  // From the service's telemetry during the step: the DDS write of a label
  // (which the label's own breakdown cannot hold), the worst 1 s window's
  // p99 and the last window's p50, and DDS's cumulative lost-sample count.
  int telemetry_reports = 0;
  double service_label_write_p50_us = 0, service_label_write_p99_us = 0;
  int64_t service_dds_samples_lost = 0;
  std::vector<StreamCounts> per_stream;
  int streams_with_labels = 0;
  std::array<LatencyHistogram, kNumStages> stages;
  std::vector<LatencyWindow> windows;  // LoadOptions::window_s > 0 only
  TailAttribution tail;

  int64_t refused_total() const;
  int64_t dropped_total() const {
    return dropped_queue_full + dropped_duplicate + dropped_shutdown + refused_total();
  }
};

// The windows of `window_s` seconds from `start_wall_ns` that hold any of
// these (send stamp, end-to-end ns) samples, in order; empty ones are left
// out.
std::vector<LatencyWindow> Windows(std::vector<std::pair<int64_t, int64_t>> e2e_by_send,
                                   int64_t start_wall_ns, double window_s);

struct RampOptions {
  double start_hz = 5;  // per stream
  double factor = 1.25;
  double max_hz = 1000;
  double p99_target_ms = 25;
  int failures_to_stop = 1;  // consecutive failing steps that end the ramp
  // Then this many steps bisect (geometrically) between the highest passing
  // rate and the lowest failing one above it, so capacity is not read off a
  // grid of factor-sized steps: 3 steps narrow 1.25x to 2.8%.
  int refine_steps = 0;
};

struct RampResult {
  std::vector<StepResult> steps;
  int capacity_step = -1;  // index of the highest passing step, -1 if none
  double capacity_hz = 0;  // its offered load (frames/s, all streams)
};

// (frames sent, labels accounted, frames to send) every second.
using LoadProgress =
    std::function<void(const std::string& phase, int64_t sent, int64_t accounted, int64_t total)>;

class LoadGenerator {
 public:
  // `client` and `pool` must outlive the generator. Subscribes to labels.
  static Status Create(Client* client, const LoadFramePool* pool, const LoadOptions& opt,
                       std::unique_ptr<LoadGenerator>* out);
  ~LoadGenerator();

  // Waits for the service's reader(s) to match (timeout in ms).
  Status WaitForService(int timeout_ms);
  Status RunStep(double rate_hz, double duration_s, const LoadProgress& progress,
                 StepResult* result);
  // Steps of opt.duration_s from start_hz up by factor until a step fails
  // (p99 end-to-end over the target, a drop, or a loss).
  Status RunRamp(const RampOptions& ramp, const LoadProgress& progress, RampResult* result);
  // A ramp over stream count: one step of opt.duration_s at opt.rate_hz per
  // stream for each count (ascending, each <= opt.streams), the first
  // `count` streams sending. Every count runs; capacity_step is the knee,
  // the last step of the run of passing steps that starts at the first.
  Status RunStreamRamp(const std::vector<int>& counts, double p99_target_ms,
                       const LoadProgress& progress, RampResult* result);
  static bool StepPasses(const StepResult& r, double p99_target_ms);

 private:
  LoadGenerator() = default;
  void OnLabel(const msg::FrameLabels& l);
  void OnTelemetry(const msg::Telemetry& t);
  Status Send(int stream, int64_t stamp_ns);
  // RunStep with the first `streams` streams sending.
  Status RunStepOver(int streams, double rate_hz, double duration_s, const LoadProgress& progress,
                     StepResult* result);

  // The client cannot unsubscribe telemetry, so its callback may outlive
  // this object: it reaches us only through this guarded pointer, cleared
  // by the destructor.
  struct TelemetryTarget {
    std::mutex mu;
    LoadGenerator* gen = nullptr;
  };
  std::shared_ptr<TelemetryTarget> telemetry_target_;

  Client* client_ = nullptr;
  const LoadFramePool* pool_ = nullptr;
  LoadOptions opt_;
  std::vector<std::string> ids_;
  std::unordered_map<std::string, int> index_;  // read-only after Create
  std::vector<uint64_t> next_seq_;
  std::vector<int> pool_pos_;
  msg::PointFrame frame_;  // stamped by the one sending thread
  sensor_msgs::msg::dds_::PointCloud2_ cloud_;

  std::mutex mu_;  // everything below
  StepResult* step_ = nullptr;
  int64_t step_start_ns_ = 0;
  int64_t flush_start_ns_ = 0;
  int64_t last_label_ns_ = 0;
  // (send stamp, end-to-end) of each labelled frame, for the windows.
  std::vector<std::pair<int64_t, int64_t>> e2e_by_send_;
  SlowestFrames slowest_;  // 1% of the step's frames
  std::atomic<int64_t> accounted_{0};
};

}  // namespace pn4d::clients
