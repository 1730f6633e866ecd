// pn4d-bench-synth: Synth4D's generation speed, per core: one thread, rates
// over its CPU time (so a busy shared machine does not lower them), with two
// references measured in the same run:
//   frames_per_s        whole episodes (scene, script, geometry, sensor) / time
//   sensor_only_fps     the depth camera alone on one prebuilt frame: the ray
//                       casting floor the generator cannot beat
//   pct_of_sensor_only  the ratio, in percent
//   pct_of_goal         frames_per_s against the 2,000 frames/s per core goal
// plus LiDAR sweeps, and the HDF5 writer and reader (these two in wall time,
// as they wait on the file system).
#include <benchmark/benchmark.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <map>

#include "bench/median_table_reporter.h"
#include "datasets/hoi4d_h5.h"
#include "datasets/synth4d.h"
#include "datasets/synth4d_scene.h"
#include "datasets/synth4d_script.h"
#include "datasets/synth4d_sensor.h"

namespace pn4d::datasets {
namespace {

constexpr int kFrames = 64;
constexpr double kGoalFramesPerSecond = 2000;

Synth4DConfig DepthConfig(int points) {
  Synth4DConfig c;
  c.seed = 1;
  c.frames = kFrames;
  c.points = points;
  return c;
}

// The depth camera alone over prebuilt frames of 16 episodes (so that the
// scene-to-scene spread averages out as it does in the full run): ray casting
// and noise, without planning or geometry building.
void BM_DepthSensorOnly(benchmark::State& state) {
  const int points = static_cast<int>(state.range(0));
  const Synth4DConfig c = DepthConfig(points);
  constexpr int kEpisodes = 16;
  std::vector<std::unique_ptr<DepthCamera>> cameras;
  std::vector<std::vector<Geometry>> geometry(kEpisodes, std::vector<Geometry>(kFrames));
  std::vector<Scene> scenes(kEpisodes);
  for (int e = 0; e < kEpisodes; ++e) {
    Rng scene_rng(DeriveSeed(e, 1)), script_rng(DeriveSeed(e, 2)), sensor_rng(DeriveSeed(e, 3));
    scenes[e] = SampleScene(scene_rng, 2);
    const PlannedEpisode plan = PlanEpisode(scenes[e], e % kNumTasks, kFrames, c.fps, script_rng);
    cameras.push_back(std::make_unique<DepthCamera>(c, scenes[e], sensor_rng));
    for (int f = 0; f < kFrames; ++f) BuildGeometry(scenes[e], plan.states[f], &geometry[e][f]);
  }
  SensorFrame frame;
  Rng noise(6);
  int64_t e = 0;
  for (auto _ : state) {
    const int k = static_cast<int>(e++ % kEpisodes);
    for (int f = 0; f < kFrames; ++f) cameras[k]->Render(geometry[k][f], noise, &frame);
    benchmark::DoNotOptimize(frame.points.data());
  }
  state.counters["frames_per_s"] = benchmark::Counter(
      static_cast<double>(state.iterations()) * kFrames, benchmark::Counter::kIsRate);
  state.counters["points"] = points;
}
BENCHMARK(BM_DepthSensorOnly)
    ->Arg(256)
    ->Arg(1024)
    ->Arg(2048)
    ->Arg(4096)
    ->Unit(benchmark::kMillisecond);

void BM_Synth4DDepth(benchmark::State& state) {
  const int points = static_cast<int>(state.range(0));
  std::unique_ptr<Synth4D> gen;
  if (!Synth4D::Create(DepthConfig(points), &gen).ok()) state.SkipWithError("config");
  Episode e;
  int64_t index = 0;
  for (auto _ : state) {
    if (!gen->Generate(index++, &e).ok()) state.SkipWithError("generate");
    benchmark::DoNotOptimize(e.frames.back().data());
  }
  const double frames = static_cast<double>(state.iterations()) * kFrames;
  state.counters["frames_per_s"] = benchmark::Counter(frames, benchmark::Counter::kIsRate);
  state.counters["points"] = points;
}
BENCHMARK(BM_Synth4DDepth)
    ->Arg(256)
    ->Arg(1024)
    ->Arg(2048)
    ->Arg(4096)
    ->Unit(benchmark::kMillisecond);

void BM_Synth4DLidar(benchmark::State& state) {
  Synth4DConfig c;
  c.sensor = SensorMode::kLidar;
  c.points = 0;
  c.frames = 9;
  std::unique_ptr<Synth4D> gen;
  if (!Synth4D::Create(c, &gen).ok()) state.SkipWithError("config");
  Episode e;
  int64_t index = 0, points = 0;
  for (auto _ : state) {
    if (!gen->Generate(index++, &e).ok()) state.SkipWithError("generate");
    for (const PointCloud& f : e.frames) points += f.rows();
  }
  state.counters["frames_per_s"] = benchmark::Counter(
      static_cast<double>(state.iterations()) * c.frames, benchmark::Counter::kIsRate);
  state.counters["points"] =
      static_cast<double>(points) / (static_cast<double>(state.iterations()) * c.frames);
}
BENCHMARK(BM_Synth4DLidar)->Unit(benchmark::kMillisecond)->Iterations(3);

std::string TempPath() {
  return (std::filesystem::temp_directory_path() /
          ("pn4d_bench_" + std::to_string(::getpid()) + ".h5"))
      .string();
}

void BM_Hoi4dWrite(benchmark::State& state) {
  std::unique_ptr<Synth4D> gen;
  (void)Synth4D::Create(DepthConfig(1024), &gen);
  Episode e;
  (void)gen->Generate(0, &e);
  Hoi4dWriter::Options o;
  o.frames = kFrames;
  o.points = 1024;
  o.classes = gen->classes();
  const std::string path = TempPath();
  std::unique_ptr<Hoi4dWriter> w;
  if (!Hoi4dWriter::Create(path, o, &w).ok()) state.SkipWithError("create");
  for (auto _ : state) {
    if (!w->Append(e).ok()) state.SkipWithError("append");
  }
  (void)w->Close();
  std::filesystem::remove(path);
  state.counters["frames_per_s"] = benchmark::Counter(
      static_cast<double>(state.iterations()) * kFrames, benchmark::Counter::kIsRate);
}
BENCHMARK(BM_Hoi4dWrite)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_Hoi4dRead(benchmark::State& state) {
  std::unique_ptr<Synth4D> gen;
  (void)Synth4D::Create(DepthConfig(1024), &gen);
  Hoi4dWriter::Options o;
  o.frames = kFrames;
  o.points = 1024;
  o.classes = gen->classes();
  const std::string path = TempPath();
  {
    std::unique_ptr<Hoi4dWriter> w;
    (void)Hoi4dWriter::Create(path, o, &w);
    Episode e;
    for (int i = 0; i < 16; ++i) {
      (void)gen->Generate(i, &e);
      (void)w->Append(e);
    }
  }
  std::unique_ptr<Hoi4dReader> r;
  if (!Hoi4dReader::Open(path, &r).ok()) state.SkipWithError("open");
  Episode e;
  int64_t i = 0;
  for (auto _ : state) {
    if (!r->Read(i++ % 16, &e).ok()) state.SkipWithError("read");
  }
  r.reset();
  std::filesystem::remove(path);
  state.counters["frames_per_s"] = benchmark::Counter(
      static_cast<double>(state.iterations()) * kFrames, benchmark::Counter::kIsRate);
}
BENCHMARK(BM_Hoi4dRead)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace pn4d::datasets

// Google Benchmark's console table as it runs, then one markdown table with
// the same-run references, ready for docs/design/datasets.md.
class MarkdownReporter : public pn4d::bench::MedianTableReporter {
 protected:
  void PrintTable(const std::vector<Run>& rows) override {
    std::printf(
        "\n| case | points/frame | frames/s (1 core) | sensor-only frames/s | %% of sensor-only | "
        "%% of 2,000 goal |\n");
    std::printf("|---|---:|---:|---:|---:|---:|\n");
    std::map<int, double> sensor_only;
    for (const Run& r : rows) {
      if (r.benchmark_name().rfind("BM_DepthSensorOnly", 0) == 0) {
        sensor_only[static_cast<int>(Counter(r, "points"))] = Counter(r, "frames_per_s");
      }
    }
    for (const Run& r : rows) {
      const double fps = Counter(r, "frames_per_s");
      const int points = static_cast<int>(Counter(r, "points"));
      if (r.benchmark_name().rfind("BM_Synth4DDepth", 0) == 0 && sensor_only.count(points)) {
        const double sensor = sensor_only[points];
        std::printf(
            "| %s | %d | %.0f | %.0f | %.0f | %s |\n", r.benchmark_name().c_str(), points, fps,
            sensor, 100 * fps / sensor,
            points == 1024
                ? std::to_string(static_cast<int>(100 * fps / pn4d::datasets::kGoalFramesPerSecond))
                      .c_str()
                : "-");
      } else if (r.benchmark_name().rfind("BM_DepthSensorOnly", 0) != 0) {
        std::printf("| %s | %s | %.0f | - | - | - |\n", r.benchmark_name().c_str(),
                    points > 0 ? std::to_string(points).c_str() : "1024", fps);
      }
    }
    std::printf("\nbuild: %s, Eigen %d.%d.%d; one thread per case\n", __VERSION__,
                EIGEN_WORLD_VERSION, EIGEN_MAJOR_VERSION, EIGEN_MINOR_VERSION);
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
