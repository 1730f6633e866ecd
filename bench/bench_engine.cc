// pn4d-bench-engine: the engine's speed, each case beside the machine's
// ceiling measured in the same run (a plain Eigen SGEMM at the same thread
// count), so the ratio is in the output:
//   flops_per_frame      model FLOPs of one frame of the case
//   GFLOPs_per_s         achieved, from the case's median time
//   SGEMM_GFLOPs_per_s   the same-run ceiling
//   pct_of_SGEMM         the ratio, in percent
// Models are randomly initialised from the presets (speed does not depend on
// the weights' values). Single-thread cases (and their SGEMM) are timed in
// thread CPU time, so that other processes on a shared machine do not count;
// multi-thread cases in wall time, the latency a caller sees.
#include <benchmark/benchmark.h>
#include <omp.h>

#include <time.h>

#include <chrono>
#include <map>
#include <memory>
#include <random>

#include "bench/malloc_counter.h"
#include "bench/median_table_reporter.h"
#include "common/process_memory.h"
#include "engine/extractor.h"
#include "engine/model.h"
#include "engine/random_model.h"
#include "engine/temporal.h"

namespace pn4d {
namespace {

// Seconds on this thread's CPU clock (threads == 1) or the wall clock.
double Now(int threads) {
  if (threads == 1) {
    timespec ts;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
  }
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

// GFLOP/s of a 1024^3 single-precision GEMM, rows split across `threads`.
double SgemmGflops(int threads) {
  static std::map<int, double> cache;
  if (cache.count(threads)) return cache[threads];
  const int n = 1024;
  Mat a = Mat::Random(n, n), b = Mat::Random(n, n), c(n, n);
  auto run = [&] {
    const int rows = n / threads;
#pragma omp parallel for num_threads(threads)
    for (int t = 0; t < threads; ++t) {
      c.middleRows(t * rows, rows).noalias() = a.middleRows(t * rows, rows) * b;
    }
  };
  run();  // warm up
  double best = 0;
  for (int rep = 0; rep < 5; ++rep) {
    const double t0 = Now(threads);
    run();
    const double s = Now(threads) - t0;
    best = std::max(best, 2.0 * n * n * n / s / 1e9);
  }
  benchmark::DoNotOptimize(c.data());
  return cache[threads] = best;
}

// `name` is a preset, or a preset and "_bf16" for the same model loaded in
// bf16 (docs/design/precision.md): "small" and "small_bf16" are the same
// weights, so their rows compare the precisions within one run.
const Model& GetModel(const std::string& name, proto::Direction dir) {
  static std::map<std::string, std::unique_ptr<Model>> models;
  const std::string key = name + std::to_string(dir);
  auto& m = models[key];
  if (!m) {
    const std::string suffix = "_bf16";
    const bool bf16 = name.size() > suffix.size() &&
                      name.compare(name.size() - suffix.size(), suffix.size(), suffix) == 0;
    const std::string preset = bf16 ? name.substr(0, name.size() - suffix.size()) : name;
    ModelConfig c;
    Status s = LoadPreset(preset, &c);
    if (!s.ok()) throw std::runtime_error(s.ToString());
    c.set_direction(dir);
    s = Model::FromModelFile(RandomModelFile(c, 1), &m,
                             LoadOptions{bf16 ? Precision::kBf16 : Precision::kFp32});
    if (!s.ok()) throw std::runtime_error(s.ToString());
  }
  return *m;
}

// A table-top-sized random cloud (about 1 m across), as Synth4D produces.
PointCloud Cloud(int n, uint64_t seed) {
  std::mt19937 rng(static_cast<uint32_t>(seed));
  std::uniform_real_distribution<float> u(-0.5f, 0.5f);
  PointCloud p(n, 3);
  for (int i = 0; i < n; ++i) {
    for (int k = 0; k < 3; ++k) p(i, k) = u(rng);
  }
  return p;
}

void Report(benchmark::State& state, double flops, int threads, double seconds) {
  const double gflops = flops * static_cast<double>(state.iterations()) / seconds / 1e9;
  const double ceiling = SgemmGflops(threads);
  state.counters["flops_per_frame"] = flops;
  state.counters["GFLOPs_per_s"] = gflops;
  state.counters["SGEMM_GFLOPs_per_s"] = ceiling;
  state.counters["pct_of_SGEMM"] = 100.0 * gflops / ceiling;
  state.counters["ms_per_iter"] = 1e3 * seconds / static_cast<double>(state.iterations());
}

template <typename F>
double Timed(benchmark::State& state, int threads, F&& body) {
  double seconds = 0;
  for (auto _ : state) {
    const double t0 = Now(threads);
    body();
    seconds += Now(threads) - t0;
  }
  return seconds;
}

// Online per-frame step: resample + extract + temporal + heads.
void BM_OnlineStep(benchmark::State& state, const std::string& preset) {
  const int threads = static_cast<int>(state.range(0));
  const Model& model = GetModel(preset, proto::DIRECTION_CAUSAL);
  const int n = model.config().num_points();
  std::vector<PointCloud> frames;
  for (int i = 0; i < 8; ++i) frames.push_back(Cloud(n, i));
  OnlineSession s = model.NewSession(1);
  size_t i = 0;
  FrameOutput out;
  double seconds = Timed(state, threads, [&] {
    const PointCloud& f = frames[i++ % frames.size()];
    Status st = model.Step(&s, f.data(), n, StepRequest{}, RunOptions{threads}, &out);
    benchmark::DoNotOptimize(st);
  });
  Report(state, OnlineFlopsPerFrame(model.config()), threads, seconds);
}

void BM_Extractor(benchmark::State& state, const std::string& preset) {
  const int threads = static_cast<int>(state.range(0));
  const Model& model = GetModel(preset, proto::DIRECTION_CAUSAL);
  const int n = model.config().num_points();
  PointCloud f = Cloud(n, 3);
  Vec feature;
  double seconds = Timed(state, threads, [&] {
    model.extractor().Forward(f, threads, &feature, nullptr);
    benchmark::DoNotOptimize(feature.data());
  });
  Report(state, ExtractorFlopsPerFrame(model.config()), threads, seconds);
}

// Temporal step alone, after the stream has already seen t frames.
void BM_TemporalStep(benchmark::State& state, const std::string& preset) {
  const int64_t t = state.range(0);
  const int threads = 1;
  const Model& model = GetModel(preset, proto::DIRECTION_CAUSAL);
  const int d = model.config().d_model();
  OnlineSession s = model.NewSession();
  Mat x = Mat::Random(16, d);
  RowVec y;
  for (int64_t k = 0; k < t; ++k) {
    model.temporal().Step(x.row(k % 16), &s, &y);
    s.advance();
  }
  int64_t k = 0;
  double seconds = Timed(state, threads, [&] {
    model.temporal().Step(x.row(k++ % 16), &s, &y);
    s.advance();
    benchmark::DoNotOptimize(y.data());
  });
  Report(state, TemporalFlopsPerFrame(model.config()), threads, seconds);
  state.counters["state_bytes"] = static_cast<double>(s.StateBytes());
}

// B sessions, session b at frame (37 b) % 150 of its stream. The positions
// are reached through the temporal stack alone (the extractor does not touch
// the state), batched so that setting up B = 64 stays quick.
std::vector<OnlineSession> SessionsAtPositions(const Model& model, int B) {
  std::vector<OnlineSession> sessions;
  for (int b = 0; b < B; ++b) sessions.push_back(model.NewSession(b));
  const Mat warm = Mat::Random(B, model.config().d_model());
  Mat y;
  for (int t = 0; t < 150; ++t) {
    std::vector<OnlineSession*> behind;
    for (int b = 0; b < B; ++b) {
      if (t < (37 * b) % 150) behind.push_back(&sessions[b]);
    }
    if (behind.empty()) break;
    model.temporal().StepBatch(warm.topRows(static_cast<int>(behind.size())), behind.data(), &y);
    for (OnlineSession* s : behind) s->advance();
  }
  return sessions;
}

// The batched cases' own counters: heap allocations per frame in steady
// state (bench/malloc_counter.h), the batch and frames per second.
void ReportBatch(benchmark::State& state, int B, uint64_t allocations, double seconds) {
  const double frames = static_cast<double>(state.iterations()) * B;
  state.counters["allocs_per_frame"] = static_cast<double>(allocations) / frames;
  state.counters["batch"] = B;
  state.counters["frames_per_s"] = frames / seconds;
}

// B streams stepped together (Model::StepBatch), at 1 thread, the sessions
// at different positions (frame (37 b) % 150 of their streams). Reports
// frames/s per core; with B = 1 in the same run it is the baseline that
// batching is measured against (the table's "x B=1" column).
void BM_StepBatch(benchmark::State& state, const std::string& preset) {
  const int B = static_cast<int>(state.range(0));
  const int threads = 1;
  const Model& model = GetModel(preset, proto::DIRECTION_CAUSAL);
  const int n = model.config().num_points();
  std::vector<PointCloud> frames;
  for (int i = 0; i < 8; ++i) frames.push_back(Cloud(n, i));
  std::vector<OnlineSession> sessions = SessionsAtPositions(model, B);
  std::vector<FrameOutput> outs(B);
  std::vector<BatchedFrame> batch(B);
  size_t i = 0;
  uint64_t allocations = 0;
  double seconds = Timed(state, threads, [&] {
    for (int b = 0; b < B; ++b) {
      const PointCloud& f = frames[(i + b) % frames.size()];
      batch[b] = BatchedFrame{&sessions[b], f.data(), n, StepRequest{}, &outs[b], Status::Ok()};
    }
    ++i;
    const uint64_t allocations_before = bench::thread_allocations;
    Status st = model.StepBatch(batch, RunOptions{threads});
    allocations += bench::thread_allocations - allocations_before;
    benchmark::DoNotOptimize(st);
  });
  Report(state, B * OnlineFlopsPerFrame(model.config()), threads, seconds);
  ReportBatch(state, B, allocations, seconds);
}

// The temporal stack alone over B streams (TemporalStack::StepBatch): the
// part batching is for (memory-bound at B = 1).
void BM_TemporalStepBatch(benchmark::State& state, const std::string& preset) {
  const int B = static_cast<int>(state.range(0));
  const int threads = 1;
  const Model& model = GetModel(preset, proto::DIRECTION_CAUSAL);
  const int d = model.config().d_model();
  std::vector<OnlineSession> sessions = SessionsAtPositions(model, B);
  std::vector<OnlineSession*> ptrs;
  for (auto& s : sessions) ptrs.push_back(&s);
  Mat x = Mat::Random(B, d), y;
  uint64_t allocations = 0;
  double seconds = Timed(state, threads, [&] {
    const uint64_t allocations_before = bench::thread_allocations;
    model.temporal().StepBatch(x, ptrs.data(), &y);
    allocations += bench::thread_allocations - allocations_before;
    for (auto* s : ptrs) s->advance();
    benchmark::DoNotOptimize(y.data());
  });
  Report(state, B * TemporalFlopsPerFrame(model.config()), threads, seconds);
  ReportBatch(state, B, allocations, seconds);
}

// A whole 150-frame clip through a bidirectional (offline) model.
void BM_OfflineClip(benchmark::State& state, const std::string& preset) {
  const int threads = static_cast<int>(state.range(0));
  const Model& model = GetModel(preset, proto::DIRECTION_BIDIRECTIONAL);
  const int n = model.config().num_points();
  std::vector<PointCloud> clip;
  for (int i = 0; i < 150; ++i) clip.push_back(Cloud(n, 100 + i));
  SequenceOutput out;
  double seconds = Timed(state, threads, [&] {
    Status st = model.Forward(clip, StepRequest{}, RunOptions{threads}, &out);
    benchmark::DoNotOptimize(st);
  });
  Report(state, 150 * OnlineFlopsPerFrame(model.config()), threads, seconds);
  state.counters["ms_per_frame"] = 1e3 * seconds / static_cast<double>(state.iterations()) / 150;
}

// A fleet snapshot (docs/design/fleet.md): a session's state serialised
// after 64 frames, as a replica sends it to the stream's standby, and
// restored, as the standby does. Its cost per frame at a snapshot period P
// is ms_per_iter / P, beside BM_OnlineStep of the same run.
void BM_SessionSnapshot(benchmark::State& state, const std::string& preset) {
  const Model& model = GetModel(preset, proto::DIRECTION_CAUSAL);
  const int n = model.config().num_points();
  OnlineSession s = model.NewSession(1);
  FrameOutput out;
  for (int i = 0; i < 64; ++i) {
    PointCloud f = Cloud(n, i);
    if (!model.Step(&s, f.data(), n, StepRequest{}, RunOptions{1}, &out).ok()) {
      state.SkipWithError("step failed");
      return;
    }
  }
  const bool restore = state.range(0) == 1;
  const std::string bytes = s.Serialize();
  OnlineSession copy = model.NewSession(1);
  double seconds = Timed(state, 1, [&] {
    if (restore) {
      Status st = copy.Deserialize(bytes);
      benchmark::DoNotOptimize(st);
    } else {
      std::string b = s.Serialize();
      benchmark::DoNotOptimize(b.data());
    }
  });
  state.counters["state_bytes"] = static_cast<double>(bytes.size());
  state.counters["ms_per_iter"] = 1e3 * seconds / static_cast<double>(state.iterations());
}

// A new stream's session: NewSession and its first step, against a step of
// a session that has run (BM_OnlineStep). pn4d-serve's DDS thread builds
// the session; a worker steps it. Each iteration builds 64 sessions, as a
// fleet of 64 robots that connect at once does, and frees them outside
// the timing; after the first iteration the allocator hands back the
// same memory, as in a service that has run.
void BM_NewSession(benchmark::State& state, const std::string& preset) {
  const Model& model = GetModel(preset, proto::DIRECTION_CAUSAL);
  const int n = model.config().num_points();
  const bool with_step = state.range(0) == 1;
  KeepFreedMemory();  // pn4d-serve's allocator settings: freed states stay mapped
  const PointCloud f = Cloud(n, 0);
  FrameOutput out;
  std::vector<OnlineSession> sessions;
  sessions.reserve(64);
  double seconds = 0;
  for (auto _ : state) {
    const double t0 = Now(1);
    for (int k = 0; k < 64; ++k) {
      sessions.push_back(model.NewSession(static_cast<uint64_t>(k)));
      if (with_step &&
          !model.Step(&sessions.back(), f.data(), n, StepRequest{}, RunOptions{1}, &out).ok()) {
        state.SkipWithError("step failed");
        return;
      }
    }
    seconds += Now(1) - t0;
    state.PauseTiming();
    sessions.clear();
    state.ResumeTiming();
  }
  state.counters["ms_per_session"] =
      1e3 * seconds / (64.0 * static_cast<double>(state.iterations()));
}
BENCHMARK_CAPTURE(BM_NewSession, small, std::string("small"))
    ->Arg(0)
    ->Arg(1)
    ->ArgName("first_step")
    ->Unit(benchmark::kMillisecond);

BENCHMARK_CAPTURE(BM_SessionSnapshot, small, std::string("small"))
    ->Arg(0)
    ->Arg(1)
    ->ArgName("restore")
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_SessionSnapshot, paper, std::string("paper"))
    ->Arg(0)
    ->Arg(1)
    ->ArgName("restore")
    ->Unit(benchmark::kMicrosecond);
// The `small` cases, each twice: "small" and "small_bf16" (the same weights
// loaded in bf16, docs/design/precision.md), with the same arguments, so
// that every precision comparison is within one run.
using PresetBenchmark = void (*)(benchmark::State&, const std::string&);
template <typename Configure>
bool RegisterSmallInBothPrecisions(const char* name, PresetBenchmark fn, Configure configure) {
  for (const char* variant : {"small", "small_bf16"}) {
    configure(benchmark::RegisterBenchmark((std::string(name) + "/" + variant).c_str(), fn,
                                           std::string(variant)));
  }
  return true;
}
void Threads1And2(benchmark::internal::Benchmark* b) {
  b->Arg(1)->Arg(2)->ArgName("threads")->Unit(benchmark::kMillisecond)->UseRealTime();
}
void BatchSizes(benchmark::internal::Benchmark* b) {
  for (int B : {1, 2, 4, 8, 16, 32, 64}) b->Arg(B);
  b->ArgName("B");
}
const bool kRegistered[] = {
    RegisterSmallInBothPrecisions("BM_OnlineStep", BM_OnlineStep, Threads1And2),
    RegisterSmallInBothPrecisions("BM_Extractor", BM_Extractor, Threads1And2),
    RegisterSmallInBothPrecisions("BM_TemporalStep", BM_TemporalStep,
                                  [](benchmark::internal::Benchmark* b) {
                                    b->Arg(1)->Arg(150)->Arg(10000)->ArgName("t")->Unit(
                                        benchmark::kMicrosecond);
                                  }),
    RegisterSmallInBothPrecisions("BM_StepBatch", BM_StepBatch,
                                  [](benchmark::internal::Benchmark* b) {
                                    BatchSizes(b);
                                    b->Unit(benchmark::kMillisecond);
                                  }),
    RegisterSmallInBothPrecisions("BM_TemporalStepBatch", BM_TemporalStepBatch,
                                  [](benchmark::internal::Benchmark* b) {
                                    BatchSizes(b);
                                    b->Unit(benchmark::kMicrosecond);
                                  }),
    RegisterSmallInBothPrecisions("BM_OfflineClip", BM_OfflineClip, Threads1And2),
};
BENCHMARK_CAPTURE(BM_OnlineStep, paper, std::string("paper"))
    ->Arg(1)
    ->Arg(2)
    ->ArgName("threads")
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace
}  // namespace pn4d

// Prints Google Benchmark's console table as it runs, then one markdown table
// (median of the repetitions when there are several) with the machine and
// build, ready for docs/performance.md.
class MarkdownReporter : public pn4d::bench::MedianTableReporter {
 protected:
  // The batched cases again, as frames/s per core and against B = 1 of the
  // same case family in this run.
  static void PrintBatchTable(const std::vector<Run>& rows) {
    std::map<std::string, double> base;
    bool any = false;
    for (const Run& r : rows) {
      if (Counter(r, "batch") == 1) base[Family(r)] = Counter(r, "frames_per_s");
      any = any || Counter(r, "batch") > 0;
    }
    if (!any) return;
    std::printf(
        "\n| batched case | B | frames/s per core | x B=1 | %% of SGEMM | allocs/frame |\n");
    std::printf("|---|---:|---:|---:|---:|---:|\n");
    for (const Run& r : rows) {
      const double b = Counter(r, "batch");
      if (b == 0) continue;
      const double fps = Counter(r, "frames_per_s");
      const double b1 = base.count(Family(r)) ? base[Family(r)] : 0;
      std::printf("| %s | %.0f | %.1f | %.2f | %.1f | %.0f |\n", Family(r).c_str(), b, fps,
                  b1 > 0 ? fps / b1 : 0.0, Counter(r, "pct_of_SGEMM"),
                  Counter(r, "allocs_per_frame"));
    }
  }
  // "BM_StepBatch/small/B:16_median" -> "BM_StepBatch/small".
  static std::string Family(const Run& r) {
    const std::string name = r.benchmark_name();
    return name.substr(0, name.find("/B:"));
  }

  void PrintTable(const std::vector<Run>& rows) override {
    std::printf("\n| case | ms/iter | GFLOP/s | SGEMM GFLOP/s | %% of SGEMM | FLOPs/frame |\n");
    std::printf("|---|---:|---:|---:|---:|---:|\n");
    for (const Run& r : rows) {
      std::printf("| %s | %.3f | %.1f | %.1f | %.1f | %.1fM |\n", r.benchmark_name().c_str(),
                  Counter(r, "ms_per_iter"), Counter(r, "GFLOPs_per_s"),
                  Counter(r, "SGEMM_GFLOPs_per_s"), Counter(r, "pct_of_SGEMM"),
                  Counter(r, "flops_per_frame") / 1e6);
    }
    PrintBatchTable(rows);
    std::printf("\nms/iter: thread CPU time for threads:1 cases, wall time otherwise.\n");
    std::printf("build: %s, Eigen %d.%d.%d, OpenMP %d\n", __VERSION__, EIGEN_WORLD_VERSION,
                EIGEN_MAJOR_VERSION, EIGEN_MINOR_VERSION, _OPENMP);
  }
};

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  MarkdownReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  benchmark::Shutdown();
  return 0;
}
