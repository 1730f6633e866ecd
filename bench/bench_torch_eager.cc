// pn4d-bench-torch: the engine against the "no pn4d" alternative — the
// trainer's libtorch model (train/network.h) run eagerly on the same
// weights (one random model file of a preset, loaded by both), at the same
// thread count, in the same run, so the ratio is in the output:
//   online step, batch 1: the engine's Model::Step against libtorch doing
//     what a user of the trainer's model would do per new frame: extract the
//     new frame, then the temporal stack over the cached features of the
//     last W frames (the attention window; this truncates Mamba's history,
//     so it is generous to libtorch) — and, as the exact alternative, over
//     every frame so far (t = 150);
//   offline 150-frame clip: Model::Forward (bidirectional) against
//     Extract + Temporal + heads over [1, 150, N, 3].
// Each case is the median of --reps after a warm-up; at 1 thread in this
// thread's CPU time (other processes on a shared machine do not count, as in
// pn4d-bench-engine), at more threads in wall time.
// Prints a markdown table and, with --json, a JSON copy.
#include <ATen/ATen.h>
#include <ATen/Parallel.h>
#include <time.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <functional>
#include <memory>
#include <random>
#include <vector>

#include "engine/model.h"
#include "engine/random_model.h"
#include "train/model_io.h"
#include "train/network.h"
#include "train/runtime.h"

namespace {

using pn4d::Status;

// Milliseconds on this thread's CPU clock (threads == 1) or the wall clock.
double NowMs(int threads) {
  if (threads == 1) {
    timespec ts;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return 1e3 * static_cast<double>(ts.tv_sec) + 1e-6 * static_cast<double>(ts.tv_nsec);
  }
  return std::chrono::duration<double, std::milli>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

int g_threads = 1;  // set once from --threads before any timing

double MedianMs(int reps, const std::function<void()>& fn) {
  fn();  // warm up
  std::vector<double> ms;
  for (int i = 0; i < reps; ++i) {
    const double t0 = NowMs(g_threads);
    fn();
    ms.push_back(NowMs(g_threads) - t0);
  }
  std::sort(ms.begin(), ms.end());
  return ms[ms.size() / 2];
}

// A table-top-sized random cloud (about 1 m across) of n points.
pn4d::PointCloud RandomCloud(int n, std::mt19937* rng) {
  std::uniform_real_distribution<float> u(-0.5f, 0.5f);
  pn4d::PointCloud c(n, 3);
  for (int i = 0; i < n; ++i) c.row(i) << u(*rng), u(*rng), 0.3f * u(*rng) + 0.8f;
  return c;
}

at::Tensor ToTensor(const std::vector<pn4d::PointCloud>& frames) {
  const int64_t t = static_cast<int64_t>(frames.size()), n = frames[0].rows();
  at::Tensor x = at::empty({1, t, n, 3}, at::kFloat);
  for (int64_t i = 0; i < t; ++i) {
    std::memcpy(x[0][i].data_ptr<float>(), frames[static_cast<size_t>(i)].data(),
                sizeof(float) * static_cast<size_t>(n * 3));
  }
  return x;
}

struct Row {
  std::string name;
  double engine_ms, torch_ms;
};

int Fail(const std::string& m) {
  std::fprintf(stderr, "pn4d-bench-torch: %s\n", m.c_str());
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"pn4d-bench-torch: engine vs libtorch eager (the trainer's model), same weights"};
  std::string preset = "small", json_path;
  int threads = 1, reps = 21, clip_reps = 5, clip_frames = 150;
  app.add_option("--preset", preset, "Model preset (config/models/<name>.textproto)")
      ->capture_default_str();
  app.add_option("--threads", threads, "Threads for both (OpenMP / at::set_num_threads)")
      ->check(CLI::Range(1, 256))
      ->capture_default_str();
  app.add_option("--reps", reps, "Timed repetitions of the online step")
      ->check(CLI::Range(1, 100000))
      ->capture_default_str();
  app.add_option("--clip-reps", clip_reps, "Timed repetitions of the offline clip")
      ->check(CLI::Range(1, 1000))
      ->capture_default_str();
  app.add_option("--clip-frames", clip_frames, "Frames of the offline clip")
      ->check(CLI::Range(2, 10000))
      ->capture_default_str();
  app.add_option("--json", json_path, "Also write the table as JSON here");
  CLI11_PARSE(app, argc, argv);

  g_threads = threads;
  // The baseline gets the same runtime settings as the trainer: a fair
  // libtorch, not one slowed by a second BLAS pool or page faults.
  pn4d::train::UseCachingAllocator();
  pn4d::train::SetComputeThreads(threads);
  at::set_num_interop_threads(1);
  c10::InferenceMode inference;

  pn4d::ModelConfig online_cfg;
  if (Status s = pn4d::LoadPreset(preset, &online_cfg); !s.ok()) return Fail(s.ToString());
  online_cfg.set_direction(pn4d::proto::DIRECTION_CAUSAL);
  pn4d::ModelConfig offline_cfg = online_cfg;
  offline_cfg.set_direction(pn4d::proto::DIRECTION_BIDIRECTIONAL);
  const pn4d::proto::ModelFile online_file = pn4d::RandomModelFile(online_cfg, 1);
  const pn4d::proto::ModelFile offline_file = pn4d::RandomModelFile(offline_cfg, 1);
  std::unique_ptr<pn4d::Model> engine_online, engine_offline;
  std::unique_ptr<pn4d::train::Network> torch_online, torch_offline;
  for (Status s : {pn4d::Model::FromModelFile(online_file, &engine_online),
                   pn4d::Model::FromModelFile(offline_file, &engine_offline),
                   pn4d::train::NetworkFromModelFile(online_file, &torch_online),
                   pn4d::train::NetworkFromModelFile(offline_file, &torch_offline)}) {
    if (!s.ok()) return Fail(s.ToString());
  }
  const int n = online_cfg.num_points();
  const int window = online_cfg.attention().window();
  std::mt19937 rng(3);
  std::vector<pn4d::PointCloud> frames;
  for (int t = 0; t < std::max(clip_frames, 150); ++t) frames.push_back(RandomCloud(n, &rng));
  const pn4d::RunOptions ro{threads};
  std::vector<Row> rows;

  // Online step, steady state: the engine's session and libtorch's feature
  // cache both already hold `window` frames (t = 150 for the exact case).
  {
    pn4d::OnlineSession session = engine_online->NewSession(1);
    pn4d::FrameOutput out;
    for (int t = 0; t < 150; ++t) {
      if (Status s =
              engine_online->Step(&session, frames[static_cast<size_t>(t)].data(), n, {}, ro, &out);
          !s.ok()) {
        return Fail(s.ToString());
      }
    }
    size_t next = 0;
    const double engine_ms = MedianMs(reps, [&] {
      const auto& f = frames[next++ % frames.size()];
      Status s = engine_online->Step(&session, f.data(), n, {}, ro, &out);
      if (!s.ok()) std::abort();
    });

    const at::Tensor all =
        ToTensor(std::vector<pn4d::PointCloud>(frames.begin(), frames.begin() + 150));
    at::Tensor history = torch_online->Extract(all, false, false).features;  // [1, 150, d]
    auto torch_step = [&](int64_t span) {
      at::Tensor x = all.narrow(1, static_cast<int64_t>(next++ % 150), 1);
      at::Tensor f = torch_online->Extract(x, false, false).features;  // [1, 1, d]
      at::Tensor h =
          torch_online->Temporal(at::cat({history.narrow(1, 150 - span + 1, span - 1), f}, 1));
      at::Tensor seg = at::softmax(torch_online->ActionSegLogits(h.narrow(1, span - 1, 1)), 2);
      at::Tensor rec =
          at::softmax(torch_online->ActionRecLogits(h, true).narrow(1, span - 1, 1), 2);
      (void)seg.data_ptr<float>();
      (void)rec.data_ptr<float>();
    };
    const double torch_window_ms = MedianMs(reps, [&] { torch_step(window); });
    const double torch_full_ms = MedianMs(std::max(3, reps / 4), [&] { torch_step(150); });
    rows.push_back({"online step, batch 1 (libtorch: temporal over the last W=" +
                        std::to_string(window) + " frames)",
                    engine_ms, torch_window_ms});
    rows.push_back({"online step, batch 1 (libtorch: temporal over all 150 frames, exact)",
                    engine_ms, torch_full_ms});
  }

  // Offline clip.
  {
    std::vector<pn4d::PointCloud> clip(frames.begin(), frames.begin() + clip_frames);
    pn4d::SequenceOutput seq;
    const double engine_ms = MedianMs(clip_reps, [&] {
      if (!engine_offline->Forward(clip, {}, ro, &seq, 1).ok()) std::abort();
    });
    const at::Tensor x = ToTensor(clip);
    const double torch_ms = MedianMs(clip_reps, [&] {
      auto f = torch_offline->Extract(x, false, false);
      at::Tensor h = torch_offline->Temporal(f.features);
      at::Tensor seg = at::softmax(torch_offline->ActionSegLogits(h), 2);
      at::Tensor rec = at::softmax(torch_offline->ActionRecLogits(h, false), 1);
      (void)seg.data_ptr<float>();
      (void)rec.data_ptr<float>();
    });
    rows.push_back({"offline " + std::to_string(clip_frames) + "-frame clip (bidirectional)",
                    engine_ms, torch_ms});
  }

  std::printf(
      "preset %s, %d thread(s), %d points/frame, median of %d (clip: %d) after a warm-up\n\n",
      preset.c_str(), threads, n, reps, clip_reps);
  std::printf("| case | engine ms | libtorch eager ms | speed-up |\n|---|---:|---:|---:|\n");
  for (const Row& r : rows) {
    std::printf("| %s | %.3f | %.3f | %.2fx |\n", r.name.c_str(), r.engine_ms, r.torch_ms,
                r.torch_ms / r.engine_ms);
  }
  if (!json_path.empty()) {
    std::ofstream j(json_path);
    j << "{\"preset\": \"" << preset << "\", \"threads\": " << threads << ", \"points\": " << n
      << ", \"rows\": [";
    for (size_t i = 0; i < rows.size(); ++i) {
      j << (i ? ", " : "") << "{\"case\": \"" << rows[i].name
        << "\", \"engine_ms\": " << rows[i].engine_ms << ", \"torch_ms\": " << rows[i].torch_ms
        << ", \"speedup\": " << rows[i].torch_ms / rows[i].engine_ms << "}";
    }
    j << "]}\n";
    if (!j) return Fail("cannot write " + json_path);
  }
  return 0;
}
