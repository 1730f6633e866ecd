// pn4d loadgen: load-tests a running pn4d-serve with M simulated robots at
// R Hz (or a ramp of rates), and reports end-to-end and per-stage latency
// percentiles, throughput and the frame accounting (lost must be 0) as a
// markdown table, with an optional JSON report and gnuplot PNGs.
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <iostream>
#include <sstream>

#include "cli/commands.h"
#include "clients/client_flags.h"
#include "clients/loadgen/loadgen.h"
#include "clients/loadgen/loadgen_report.h"

namespace pn4d::cli {
namespace {

struct LoadgenArgs {
  clients::ClientFlags flags;
  clients::LoadOptions opt;
  clients::RampOptions ramp;
  clients::LoadFramePoolOptions pool;
  std::string format = "native";
  bool lidar = false;
  bool do_ramp = false;
  std::vector<int> ramp_streams;  // a ramp over stream count, at --rate
  std::string json_path, plots_dir;
  int wait_ms = 15000;
  double warmup_s = 0;  // a step before the measured ones, reported apart
  std::string command;
};

std::string UtcNow() {
  const std::time_t t = std::time(nullptr);
  char buf[32];
  std::strftime(buf, sizeof(buf), "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&t));
  return buf;
}

std::string HostName() {
  char buf[256] = {0};
  if (gethostname(buf, sizeof(buf) - 1) != 0) return "unknown";
  return buf;
}

// The run's settings as the command line that reproduces them.
std::string Describe(const LoadgenArgs& a) {
  std::ostringstream o;
  o << "pn4d loadgen --streams " << a.opt.streams << " --duration " << a.opt.duration_s
    << " --format " << a.format;
  if (a.lidar) {
    o << " --lidar";
  } else {
    o << " --points " << a.pool.points;
  }
  if (a.do_ramp) {
    o << " --ramp --ramp-start " << a.ramp.start_hz << " --ramp-factor " << a.ramp.factor
      << " --ramp-max " << a.ramp.max_hz << " --p99-target-ms " << a.ramp.p99_target_ms;
  } else if (!a.ramp_streams.empty()) {
    o << " --rate " << a.opt.rate_hz << " --ramp-streams ";
    for (size_t i = 0; i < a.ramp_streams.size(); ++i) o << (i ? "," : "") << a.ramp_streams[i];
    o << " --p99-target-ms " << a.ramp.p99_target_ms;
  } else {
    o << " --rate " << a.opt.rate_hz;
  }
  if (a.opt.window_s > 0) o << " --window-s " << a.opt.window_s;
  if (a.warmup_s > 0) o << " --warmup-s " << a.warmup_s;
  return o.str();
}

int Run(LoadgenArgs& a) {
  if (!a.ramp_streams.empty()) {
    if (a.do_ramp) {
      std::cerr << "pn4d loadgen: --ramp (over rate) and --ramp-streams (over stream count) "
                   "exclude each other\n";
      return 2;
    }
    for (size_t i = 0; i < a.ramp_streams.size(); ++i) {
      if (a.ramp_streams[i] < 1 || (i > 0 && a.ramp_streams[i] <= a.ramp_streams[i - 1])) {
        std::cerr << "pn4d loadgen: --ramp-streams: expected ascending counts >= 1, e.g. "
                     "8,16,32,64\n";
        return 2;
      }
    }
    a.opt.streams = a.ramp_streams.back();
  }
  a.pool.format =
      a.format == "native" ? clients::LoadFormat::kNative : clients::LoadFormat::kPointCloud2;
  a.pool.source = a.lidar ? clients::LoadSource::kLidar : clients::LoadSource::kSynth4D;
  std::unique_ptr<clients::LoadFramePool> pool;
  Status st = clients::LoadFramePool::Create(a.pool, &pool);
  std::unique_ptr<clients::Client> client;
  if (st.ok()) {
    clients::ClientOptions options = a.flags.ToOptions("pn4d-loadgen");
    if (a.pool.format == clients::LoadFormat::kNative)
      options.max_frame_points = pool->max_points();
    st = clients::Client::Create(options, &client);
  }
  std::unique_ptr<clients::LoadGenerator> gen;
  if (st.ok()) st = clients::LoadGenerator::Create(client.get(), pool.get(), a.opt, &gen);
  if (st.ok()) st = gen->WaitForService(a.wait_ms);
  if (!st.ok()) {
    std::cerr << "pn4d loadgen: " << st.ToString() << "\n";
    return 1;
  }
  std::cerr << "loadgen: " << a.opt.streams << " streams, " << a.format << ", "
            << (a.lidar ? "lidar" : "synth4d") << " frames of " << pool->mean_points()
            << " points (mean)\n";
  const bool tty = isatty(STDERR_FILENO);
  auto progress = [tty](const std::string& phase, int64_t sent, int64_t accounted, int64_t total) {
    std::fprintf(stderr, "%s  %-14s sent %lld/%lld, accounted %lld%s", tty ? "\r" : "",
                 phase.c_str(), static_cast<long long>(sent), static_cast<long long>(total),
                 static_cast<long long>(accounted), tty ? "   " : "\n");
    std::fflush(stderr);
  };
  // The warm-up opens every stream's session (a new stream's first frame
  // builds its state) and is reported on its own line: the steps measure a
  // fleet that is already connected.
  clients::StepResult warmup;
  if (a.warmup_s > 0) {
    const double hz = a.do_ramp ? a.ramp.start_hz : a.opt.rate_hz;
    st = gen->RunStep(hz, a.warmup_s, progress, &warmup);
    if (tty) std::fprintf(stderr, "\n");
    if (!st.ok()) {
      std::cerr << "pn4d loadgen: warm-up: " << st.ToString() << "\n";
      return 1;
    }
  }
  clients::RampResult run;
  if (a.do_ramp) {
    st = gen->RunRamp(a.ramp, progress, &run);
  } else if (!a.ramp_streams.empty()) {
    st = gen->RunStreamRamp(a.ramp_streams, a.ramp.p99_target_ms, progress, &run);
  } else {
    run.steps.emplace_back();
    st = gen->RunStep(a.opt.rate_hz, a.opt.duration_s, progress, &run.steps.back());
  }
  if (tty) std::fprintf(stderr, "\n");
  if (!st.ok()) {
    std::cerr << "pn4d loadgen: " << st.ToString() << "\n";
    return 1;
  }
  gen.reset();  // stop taking labels before reading the results

  if (a.warmup_s > 0) std::cout << clients::WarmupLine(warmup) << "\n\n";
  std::cout << clients::StepsMarkdown(run.steps) << "\n";
  const size_t detail =
      run.capacity_step >= 0 ? static_cast<size_t>(run.capacity_step) : run.steps.size() - 1;
  std::cout << "Per-stage latency at " << run.steps[detail].offered_hz << " frames/s offered:\n\n"
            << clients::StagesMarkdown(run.steps[detail]) << "\n";
  int64_t lost = 0, silent_streams = 0;
  for (const auto& r : run.steps) {
    lost += r.lost;
    silent_streams += r.streams - r.streams_with_labels;
    std::cout << "accounting @" << r.offered_hz << " fps: sent " << r.sent << " = labelled "
              << r.labelled << " + refused " << r.refused_total() << " + dropped "
              << (r.dropped_queue_full + r.dropped_duplicate + r.dropped_shutdown)
              << " (queue full " << r.dropped_queue_full << ", duplicate " << r.dropped_duplicate
              << ", shutdown " << r.dropped_shutdown << ") + lost " << r.lost << " (seq gaps seen "
              << r.seq_gaps << "); streams with labels " << r.streams_with_labels << "/"
              << r.streams << "\n";
  }
  if (!a.ramp_streams.empty()) {
    if (run.capacity_step >= 0) {
      const auto& knee = run.steps[static_cast<size_t>(run.capacity_step)];
      std::cout << "knee: " << knee.streams << " streams x " << a.opt.rate_hz << " Hz ("
                << knee.offered_hz << " frames/s), the most with p99 <= " << a.ramp.p99_target_ms
                << " ms and no drops at every count up to it\n";
    } else {
      std::cout << "knee: none — " << a.ramp_streams.front()
                << " streams already failed p99 <= " << a.ramp.p99_target_ms
                << " ms with no drops\n";
    }
  }
  if (a.do_ramp) {
    if (run.capacity_step >= 0) {
      std::cout << "capacity: " << run.capacity_hz << " frames/s (" << a.opt.streams << " x "
                << run.steps[static_cast<size_t>(run.capacity_step)].rate_hz
                << " Hz) with p99 <= " << a.ramp.p99_target_ms << " ms and no drops\n";
    } else {
      std::cout << "capacity: none — the first step already failed p99 <= " << a.ramp.p99_target_ms
                << " ms with no drops\n";
    }
  }
  if (!a.json_path.empty()) {
    clients::LoadRunInfo info;
    info.command = a.command;
    info.format = a.format;
    info.source = a.lidar ? "lidar" : "synth4d";
    info.mean_points = pool->mean_points();
    info.duration_s = a.opt.duration_s;
    info.date_utc = UtcNow();
    info.host = HostName();
    info.ramp = a.do_ramp || !a.ramp_streams.empty();
    info.p99_target_ms = a.ramp.p99_target_ms;
    if (a.warmup_s > 0) info.warmup = &warmup;
    std::ofstream f(a.json_path);
    f << clients::ReportJson(info, run);
    if (!f) {
      std::cerr << "pn4d loadgen: cannot write " << a.json_path << "\n";
      return 1;
    }
  }
  if (!a.plots_dir.empty()) {
    if (Status p = clients::WritePlots(a.plots_dir, run); !p.ok()) {
      std::cerr << "pn4d loadgen: " << p.ToString() << "\n";
      return 1;
    }
  }
  // Silent loss is the one failure a load test must never pass over.
  if (lost != 0 || silent_streams != 0) {
    std::cerr << "pn4d loadgen: " << lost << " frames lost, " << silent_streams
              << " streams without labels\n";
    return 3;
  }
  return 0;
}

Registration reg([](CLI::App& app) {
  auto a = std::make_shared<LoadgenArgs>();
  CLI::App* cmd = app.add_subcommand(
      "loadgen",
      "Load-test pn4d-serve: M robots at R Hz (or a ramp); latency percentiles, drops, capacity");
  clients::AddClientFlags(cmd, &a->flags);
  cmd->add_option("-m,--streams", a->opt.streams, "Simulated robots (streams)")
      ->check(CLI::Range(1, 100000))
      ->capture_default_str();
  cmd->add_option("-r,--rate", a->opt.rate_hz, "Frames per second per stream")
      ->check(CLI::Range(0.01, 100000.0))
      ->capture_default_str();
  cmd->add_option("-d,--duration", a->opt.duration_s, "Seconds per step")
      ->check(CLI::Range(0.1, 86400.0))
      ->capture_default_str();
  cmd->add_option("-p,--points", a->pool.points, "Synth4D points per frame")
      ->check(CLI::Range(1, 1000000))
      ->capture_default_str();
  cmd->add_flag("--lidar", a->lidar,
                "Synth4D LiDAR scans (every return, 50k-130k points) instead of --points");
  cmd->add_option("--pool-frames", a->pool.frames, "Distinct frames generated and cycled")
      ->check(CLI::Range(1, 10000))
      ->capture_default_str();
  cmd->add_option("--seed", a->pool.seed, "Synth4D seed")->capture_default_str();
  cmd->add_option("--format", a->format, "native (PointFrame) or pointcloud2 (ROS 2)")
      ->check(CLI::IsMember({"native", "pointcloud2"}))
      ->capture_default_str();
  cmd->add_option("--topic", a->opt.cloud_topic,
                  "PointCloud2 ROS topic (the service needs --pointcloud2 <topic> "
                  "--frame-id-streams)")
      ->capture_default_str();
  cmd->add_option("--stream-prefix", a->opt.stream_prefix, "Stream id prefix")
      ->capture_default_str();
  cmd->add_option("--window-s", a->opt.window_s,
                  "Also report end-to-end latency per window of this many seconds of send time "
                  "(JSON \"windows\"; 0: off), to time a recovery")
      ->check(CLI::Range(0.0, 3600.0))
      ->capture_default_str();
  cmd->add_option("--warmup-s", a->warmup_s,
                  "First send this many seconds at --rate (--ramp-start with --ramp) on every "
                  "stream, reported apart: the steps then measure streams whose sessions exist")
      ->check(CLI::Range(0.0, 3600.0))
      ->capture_default_str();
  cmd->add_option("--drain-timeout", a->opt.drain_timeout_s,
                  "Seconds to wait for the last labels of a step")
      ->check(CLI::Range(0.1, 600.0))
      ->capture_default_str();
  cmd->add_option("--wait-ms", a->wait_ms, "How long to wait for the service to match")
      ->capture_default_str();
  cmd->add_flag("--ramp", a->do_ramp, "Ramp the per-stream rate until a step fails");
  cmd->add_option("--ramp-streams", a->ramp_streams,
                  "Ramp over stream count at --rate: one step per count, e.g. "
                  "8,16,32,64,128,256; reports p99 per count and the knee")
      ->delimiter(',');
  cmd->add_option("--ramp-start", a->ramp.start_hz, "First ramp rate per stream (Hz)")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  cmd->add_option("--ramp-factor", a->ramp.factor, "Rate multiplier between steps")
      ->check(CLI::Range(1.01, 10.0))
      ->capture_default_str();
  cmd->add_option("--ramp-max", a->ramp.max_hz, "Highest ramp rate per stream (Hz)")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  cmd->add_option("--p99-target-ms", a->ramp.p99_target_ms,
                  "Ramp: a step passes with p99 end-to-end at most this and no drops")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  cmd->add_option("--failures-to-stop", a->ramp.failures_to_stop,
                  "Ramp: consecutive failing steps that end it")
      ->check(CLI::Range(1, 100))
      ->capture_default_str();
  cmd->add_option("--ramp-refine", a->ramp.refine_steps,
                  "Steps that bisect between the highest passing and lowest failing rate")
      ->check(CLI::Range(0, 20))
      ->capture_default_str();
  cmd->add_option("--json", a->json_path, "Write the JSON report here");
  cmd->add_option("--plots", a->plots_dir, "Write gnuplot data, script and PNGs to this folder");
  cmd->callback([a]() {
    a->command = Describe(*a);
    SetExitCode(Run(*a));
  });
});

}  // namespace
}  // namespace pn4d::cli
