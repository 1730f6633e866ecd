// pn4d-bench-capacity: the engine alone, with every core — S streams'
// sessions stepped by T threads (one thread per session at a time, the
// service's scheme, RunOptions::threads = 1) for a fixed time, --batch of a
// thread's sessions per engine call (Model::StepBatch; 1: Model::Step, the
// unbatched service); frames/s is
// the ceiling a service on this engine can reach, so pipeline efficiency =
// service capacity / this. With --long-stream it also steps one session
// 10,000 frames and reports step time and process RSS at frame 150 and
// 10,000 (per-stream cost and memory must stay flat), timed in thread CPU
// time so that other processes on a shared machine do not count.
// Prints markdown tables; --json writes a JSON copy.
#include <time.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <memory>
#include <random>
#include <thread>
#include <vector>

#include "engine/model.h"
#include "engine/random_model.h"

namespace {

using pn4d::Status;
using Clock = std::chrono::steady_clock;

pn4d::PointCloud RandomCloud(int n, std::mt19937* rng) {
  std::uniform_real_distribution<float> u(-0.5f, 0.5f);
  pn4d::PointCloud c(n, 3);
  for (int i = 0; i < n; ++i) c.row(i) << u(*rng), u(*rng), 0.3f * u(*rng) + 0.8f;
  return c;
}

double RssMiB() {
  std::ifstream f("/proc/self/statm");
  long pages_total = 0, pages_rss = 0;
  f >> pages_total >> pages_rss;
  return static_cast<double>(pages_rss) * static_cast<double>(sysconf(_SC_PAGESIZE)) / (1 << 20);
}

double ThreadCpuMs() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return 1e3 * static_cast<double>(ts.tv_sec) + 1e-6 * static_cast<double>(ts.tv_nsec);
}

// This process's CPU time (all threads): on a shared machine, CPU per frame
// is what the engine costs, whatever share of the cores it was given.
double ProcessCpuMs() {
  timespec ts;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return 1e3 * static_cast<double>(ts.tv_sec) + 1e-6 * static_cast<double>(ts.tv_nsec);
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[v.size() / 2];
}

int Fail(const std::string& m) {
  std::fprintf(stderr, "pn4d-bench-capacity: %s\n", m.c_str());
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"pn4d-bench-capacity: engine-alone frames/s with all cores (many sessions)"};
  std::string preset = "small", json_path;
  int threads = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  int streams = 0;
  int batch = 1;
  double seconds = 10;
  bool long_stream = false;
  int long_frames = 10000;
  app.add_option("--preset", preset, "Model preset")->capture_default_str();
  app.add_option("--threads", threads, "Stepping threads (default: all cores)")
      ->check(CLI::Range(1, 1024))
      ->capture_default_str();
  app.add_option("--streams", streams, "Sessions (default: 8 per thread)")
      ->check(CLI::Range(0, 100000));
  app.add_option("--batch", batch, "Sessions per engine call (1: one at a time)")
      ->check(CLI::Range(1, 1024))
      ->capture_default_str();
  app.add_option("--seconds", seconds, "Measured time")
      ->check(CLI::Range(0.5, 3600.0))
      ->capture_default_str();
  app.add_flag("--long-stream", long_stream,
               "Also step one stream --long-frames frames (RSS, step time)");
  app.add_option("--long-frames", long_frames, "Frames of the long stream")
      ->check(CLI::Range(200, 10000000))
      ->capture_default_str();
  app.add_option("--json", json_path, "Also write the results as JSON here");
  std::string precision_name = "fp32";
  app.add_option("--precision", precision_name, "fp32 or bf16 (docs/design/precision.md)")
      ->check(CLI::IsMember({"fp32", "bf16"}))
      ->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  pn4d::LoadOptions load;
  pn4d::ParsePrecision(precision_name, &load.precision);
  if (streams == 0) streams = 8 * threads;

  pn4d::ModelConfig cfg;
  if (Status s = pn4d::LoadPreset(preset, &cfg); !s.ok()) return Fail(s.ToString());
  cfg.set_direction(pn4d::proto::DIRECTION_CAUSAL);
  std::unique_ptr<pn4d::Model> model;
  if (Status s = pn4d::Model::FromModelFile(pn4d::RandomModelFile(cfg, 1), &model, load); !s.ok()) {
    return Fail(s.ToString());
  }
  const int n = cfg.num_points();
  std::mt19937 rng(5);
  std::vector<pn4d::PointCloud> frames;
  for (int i = 0; i < 32; ++i) frames.push_back(RandomCloud(n, &rng));

  // Capacity: thread j owns sessions j, j+T, ...; each turn steps one frame
  // of one of its sessions, round robin.
  std::vector<pn4d::OnlineSession> sessions;
  for (int s = 0; s < streams; ++s) sessions.push_back(model->NewSession(static_cast<uint64_t>(s)));
  std::atomic<bool> stop{false};
  std::vector<int64_t> done(static_cast<size_t>(threads), 0);
  std::vector<std::thread> pool;
  const auto t0 = Clock::now();
  const double cpu0 = ProcessCpuMs();
  for (int j = 0; j < threads; ++j) {
    pool.emplace_back([&, j] {
      std::vector<pn4d::OnlineSession*> mine;
      for (int s = j; s < streams; s += threads) mine.push_back(&sessions[static_cast<size_t>(s)]);
      const int b = std::min<int>(batch, static_cast<int>(mine.size()));
      std::vector<pn4d::FrameOutput> out(static_cast<size_t>(b));
      std::vector<pn4d::BatchedFrame> frames_in(static_cast<size_t>(b));
      int64_t k = 0;
      size_t next = 0;
      while (!stop.load(std::memory_order_relaxed)) {
        for (int i = 0; i < b; ++i) {
          const auto& f = frames[static_cast<size_t>(k++ % 32)];
          frames_in[static_cast<size_t>(i)] = pn4d::BatchedFrame{
              mine[next], f.data(), n, {}, &out[static_cast<size_t>(i)], Status::Ok()};
          next = (next + 1) % mine.size();
        }
        if (!model->StepBatch(frames_in, pn4d::RunOptions{1}).ok()) std::abort();
        done[static_cast<size_t>(j)] += b;
      }
    });
  }
  std::this_thread::sleep_for(std::chrono::duration<double>(seconds));
  stop.store(true);
  for (auto& t : pool) t.join();
  const double wall = std::chrono::duration<double>(Clock::now() - t0).count();
  const double cpu_ms = ProcessCpuMs() - cpu0;
  int64_t total = 0;
  for (int64_t d : done) total += d;
  const double fps = static_cast<double>(total) / wall;
  std::printf("engine alone, preset %s: %d threads, %d sessions, batch %d, %.1f s\n\n",
              preset.c_str(), threads, streams, batch, wall);
  std::printf(
      "| threads | sessions | batch | frames | frames/s | ms/frame/thread | CPU ms/frame |\n"
      "|---:|---:|---:|---:|---:|---:|---:|\n");
  std::printf("| %d | %d | %d | %lld | %.1f | %.3f | %.3f |\n\n", threads, streams, batch,
              static_cast<long long>(total), fps, 1e3 * threads / fps,
              cpu_ms / static_cast<double>(total));

  double ms_150 = 0, ms_long = 0, rss_150 = 0, rss_long = 0;
  if (long_stream) {
    pn4d::OnlineSession s = model->NewSession(99);
    pn4d::FrameOutput out;
    std::vector<double> early, late;
    for (int t = 0; t < long_frames; ++t) {
      const double a = ThreadCpuMs();
      if (!model
               ->Step(&s, frames[static_cast<size_t>(t % 32)].data(), n, {}, pn4d::RunOptions{1},
                      &out)
               .ok()) {
        return Fail("step failed at frame " + std::to_string(t));
      }
      const double ms = ThreadCpuMs() - a;
      if (t >= 100 && t < 150) early.push_back(ms);
      if (t >= long_frames - 50) late.push_back(ms);
      if (t == 149) rss_150 = RssMiB();
    }
    rss_long = RssMiB();
    ms_150 = Median(early);
    ms_long = Median(late);
    std::printf(
        "one stream, 1 thread: median step (thread CPU time) of frames 100-149 vs the last 50 of "
        "%d; process RSS\n\n",
        long_frames);
    std::printf("| frame | step ms (median of 50) | RSS MiB |\n|---:|---:|---:|\n");
    std::printf("| 150 | %.3f | %.1f |\n| %d | %.3f | %.1f |\n", ms_150, rss_150, long_frames,
                ms_long, rss_long);
    std::printf("\nstep time change %+.1f%%, RSS change %+.2f MiB\n",
                100.0 * (ms_long / ms_150 - 1), rss_long - rss_150);
  }
  if (!json_path.empty()) {
    std::ofstream j(json_path);
    j << "{\"preset\": \"" << preset << "\", \"threads\": " << threads << ", \"batch\": " << batch
      << ", \"sessions\": " << streams << ", \"seconds\": " << wall << ", \"frames\": " << total
      << ", \"frames_per_s\": " << fps
      << ", \"cpu_ms_per_frame\": " << cpu_ms / static_cast<double>(total);
    if (long_stream) {
      j << ", \"long_stream\": {\"frames\": " << long_frames << ", \"step_ms_at_150\": " << ms_150
        << ", \"step_ms_at_end\": " << ms_long << ", \"rss_mib_at_150\": " << rss_150
        << ", \"rss_mib_at_end\": " << rss_long << "}";
    }
    j << "}\n";
    if (!j) return Fail("cannot write " + json_path);
  }
  return 0;
}
