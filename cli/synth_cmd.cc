// pn4d synth: generates a Synth4D dataset into an HOI4D-layout HDF5 file,
// into a stream recording (an --out ending in .pn4drec) for replay and load
// tests, or into a ROS 2 bag (--bag DIR, rosbag2's sqlite3 layout).
// Episodes are generated on --threads workers and written in order.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <iostream>
#include <memory>
#include <thread>

#include "cli/commands.h"
#include "datasets/hoi4d_h5.h"
#include "datasets/recording.h"
#include "datasets/ros_cdr.h"
#include "datasets/rosbag2_sqlite.h"
#include "datasets/synth4d.h"

namespace pn4d::cli {
namespace {

struct SynthArgs {
  std::string out;
  std::string bag;
  int64_t episodes = 100;
  int64_t first = 0;
  int frames = 64;
  int points = 1024;
  uint64_t seed = 0;
  double fps = 15;
  bool lidar = false;
  std::vector<std::string> tasks;
  float noise = -1, dropout = -1, outliers = -1;
  int threads = 1;
  int deflate = 0;
  bool quiet = false;
};

bool EndsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() &&
         s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

// One line, redrawn in place: a bar, the count, the rate.
class Progress {
 public:
  Progress(int64_t total, bool enabled) : total_(total), enabled_(enabled) {}
  void Update(int64_t done, int64_t frames) {
    if (!enabled_) return;
    const auto now = std::chrono::steady_clock::now();
    if (done != total_ && now - last_ < std::chrono::milliseconds(100)) return;
    last_ = now;
    const double seconds = std::chrono::duration<double>(now - start_).count();
    constexpr int kWidth = 30;
    const int filled = total_ == 0 ? kWidth : static_cast<int>(kWidth * done / total_);
    std::fprintf(stderr, "\r[%s%s] %lld/%lld episodes, %.0f frames/s",
                 std::string(filled, '#').c_str(), std::string(kWidth - filled, ' ').c_str(),
                 static_cast<long long>(done), static_cast<long long>(total_),
                 seconds > 0 ? frames / seconds : 0.0);
    if (done == total_) std::fprintf(stderr, "\n");
  }

 private:
  int64_t total_;
  bool enabled_;
  std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now();
  std::chrono::steady_clock::time_point last_{};
};

// Writes episodes to an HDF5 file or a recording.
class Sink {
 public:
  virtual ~Sink() = default;
  virtual Status Write(const datasets::Episode& e) = 0;
  virtual Status Close() = 0;
};

class H5Sink : public Sink {
 public:
  explicit H5Sink(std::unique_ptr<datasets::Hoi4dWriter> w) : writer_(std::move(w)) {}
  Status Write(const datasets::Episode& e) override { return writer_->Append(e); }
  Status Close() override { return writer_->Close(); }

 private:
  std::unique_ptr<datasets::Hoi4dWriter> writer_;
};

// Each episode becomes one stream, "synth4d-<episode>", its frames stamped
// at the episode's frame rate.
class RecordingSink : public Sink {
 public:
  RecordingSink(std::unique_ptr<datasets::RecordingWriter> w, double fps)
      : writer_(std::move(w)), fps_(fps) {}
  Status Write(const datasets::Episode& e) override {
    for (int f = 0; f < e.num_frames(); ++f) {
      datasets::RecordedFrame r;
      r.stream_id = "synth4d-" + std::to_string(e.id);
      r.seq = static_cast<uint64_t>(f);
      r.stamp_ns = static_cast<int64_t>(f * 1e9 / fps_);
      r.points = e.frames[f];
      if (!e.lidar.empty()) r.lidar = e.lidar[f];
      r.action_label = e.action_labels[f];
      r.clip_label = e.clip_label;
      if (e.has_point_labels()) r.point_labels = e.point_labels[f];
      r.episode_id = e.id;
      PN4D_RETURN_IF_ERROR(writer_->Write(r));
    }
    return Status::Ok();
  }
  Status Close() override { return writer_->Close(); }

 private:
  std::unique_ptr<datasets::RecordingWriter> writer_;
  double fps_;
};

// Each episode becomes one robot of a ROS 2 bag: its frames as
// sensor_msgs/msg/PointCloud2 on /synth4d_<episode>/points (frame_id
// "synth4d-<episode>", the stream id) and its ground truth as
// pn4d_msgs/msg/FrameLabels on /synth4d_<episode>/ground_truth, both stamped
// kBagEpochNs + frame / fps: every episode starts at the same instant, as
// robots recorded side by side.
class BagSink : public Sink {
 public:
  static constexpr int64_t kBagEpochNs = 1'700'000'000'000'000'000;  // 2023-11-14
  BagSink(std::unique_ptr<datasets::Rosbag2Writer> w, double fps,
          const datasets::ClassNames& classes)
      : writer_(std::move(w)), fps_(fps), classes_(classes) {}
  Status Write(const datasets::Episode& e) override {
    const std::string ns = "/synth4d_" + std::to_string(e.id);
    const std::string stream = "synth4d-" + std::to_string(e.id);
    int64_t points = 0, truth = 0;
    PN4D_RETURN_IF_ERROR(writer_->AddTopic(ns + "/points", datasets::kPointCloud2Type,
                                           datasets::OfferedQosYaml(datasets::BagQos::kSensorData),
                                           &points));
    PN4D_RETURN_IF_ERROR(writer_->AddTopic(ns + "/ground_truth", datasets::kFrameLabelsType,
                                           datasets::OfferedQosYaml(datasets::BagQos::kReliable),
                                           &truth));
    for (int f = 0; f < e.num_frames(); ++f) {
      const int64_t stamp = kBagEpochNs + static_cast<int64_t>(f * 1e9 / fps_);
      PN4D_RETURN_IF_ERROR(
          writer_->Write(points, stamp,
                         datasets::SerializePointCloud2(
                             datasets::PointCloud2FromXyz(e.frames[f], stream, stamp))));
      datasets::RosFrameLabels l;
      l.stream_id = stream;
      l.seq = static_cast<uint64_t>(stamp);
      l.source_stamp_ns = stamp;
      l.episode_id = static_cast<uint64_t>(e.id);
      l.frame_index = static_cast<uint64_t>(f);
      l.action_label = e.action_labels[f];
      if (l.action_label < static_cast<int>(classes_.action.size())) {
        l.action_name = classes_.action[l.action_label];
      }
      l.confidence = 1;
      l.clip_label = e.clip_label;
      l.clip_confidence = 1;
      if (e.has_point_labels()) {
        l.point_labels.assign(e.point_labels[f].begin(), e.point_labels[f].end());
      }
      l.points_in = static_cast<uint32_t>(e.frames[f].rows());
      l.served_by = "ground truth";
      PN4D_RETURN_IF_ERROR(writer_->Write(truth, stamp, datasets::SerializeFrameLabels(l)));
    }
    return Status::Ok();
  }
  Status Close() override { return writer_->Close(); }

 private:
  std::unique_ptr<datasets::Rosbag2Writer> writer_;
  double fps_;
  datasets::ClassNames classes_;
};

int Run(const SynthArgs& a) {
  datasets::Synth4DConfig c;
  c.seed = a.seed;
  c.frames = a.frames;
  c.points = a.points;
  c.fps = a.fps;
  c.sensor = a.lidar ? datasets::SensorMode::kLidar : datasets::SensorMode::kDepthCamera;
  c.tasks = a.tasks;
  if (a.noise >= 0) c.depth_noise_m = a.noise;
  if (a.dropout >= 0) c.dropout = a.dropout;
  if (a.outliers >= 0) c.outliers = a.outliers;
  std::unique_ptr<datasets::Synth4D> gen;
  Status s = datasets::Synth4D::Create(c, &gen);
  if (!s.ok()) {
    std::cerr << "pn4d synth: " << s.ToString() << "\n";
    return 2;
  }
  if (a.out.empty() == a.bag.empty()) {
    std::cerr << "pn4d synth: give exactly one of --out F (.h5 or .pn4drec) and --bag DIR\n";
    return 2;
  }
  const bool recording = EndsWith(a.out, ".pn4drec");
  if (!recording && a.bag.empty() && a.points == 0) {
    std::cerr << "pn4d synth: --points 0 (every LiDAR return) needs a recording (--out "
                 "F.pn4drec) or a bag (--bag DIR); HDF5 stores a fixed N per frame\n";
    return 2;
  }
  std::unique_ptr<Sink> sink;
  if (!a.bag.empty()) {
    std::unique_ptr<datasets::Rosbag2Writer> w;
    s = datasets::Rosbag2Writer::Create(a.bag, {}, &w);
    if (s.ok()) sink = std::make_unique<BagSink>(std::move(w), a.fps, gen->classes());
  } else if (recording) {
    std::unique_ptr<datasets::RecordingWriter> w;
    s = datasets::RecordingWriter::Open(a.out, false, &w);
    if (s.ok()) sink = std::make_unique<RecordingSink>(std::move(w), a.fps);
  } else {
    datasets::Hoi4dWriter::Options o;
    o.frames = a.frames;
    o.points = a.points;
    o.classes = gen->classes();
    o.lidar_fields = a.lidar;
    o.deflate_level = a.deflate;
    std::unique_ptr<datasets::Hoi4dWriter> w;
    s = datasets::Hoi4dWriter::Create(a.out, o, &w);
    if (s.ok()) sink = std::make_unique<H5Sink>(std::move(w));
  }
  if (!s.ok()) {
    std::cerr << "pn4d synth: " << s.ToString() << "\n";
    return 1;
  }

  // Workers fill a window of slots ahead of the writer, which drains them in
  // episode order; the window bounds memory.
  const int threads = std::max(1, a.threads);
  const int64_t window = 2 * threads;
  std::vector<datasets::Episode> slots(static_cast<size_t>(window));
  std::vector<std::atomic<int>> ready(static_cast<size_t>(window));
  for (auto& r : ready) r.store(0);
  std::atomic<int64_t> next{0}, written{0};
  std::atomic<bool> failed{false};
  std::vector<Status> errors(static_cast<size_t>(threads));
  auto work = [&](int id) {
    while (!failed.load()) {
      const int64_t i = next.fetch_add(1);
      if (i >= a.episodes) return;
      while (i - written.load() >= window && !failed.load()) std::this_thread::yield();
      const size_t slot = static_cast<size_t>(i % window);
      const Status st = gen->Generate(a.first + i, &slots[slot]);
      if (!st.ok()) {
        errors[static_cast<size_t>(id)] = st;
        failed.store(true);
        return;
      }
      ready[slot].store(1);
    }
  };
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t) pool.emplace_back(work, t);
  Progress progress(a.episodes, !a.quiet);
  Status write_status;
  for (int64_t i = 0; i < a.episodes && !failed.load(); ++i) {
    const size_t slot = static_cast<size_t>(i % window);
    while (ready[slot].load() == 0 && !failed.load()) {
      std::this_thread::sleep_for(std::chrono::microseconds(200));
    }
    if (failed.load()) break;
    write_status = sink->Write(slots[slot]);
    ready[slot].store(0);
    written.store(i + 1);
    if (!write_status.ok()) {
      failed.store(true);
      break;
    }
    progress.Update(i + 1, (i + 1) * a.frames);
  }
  for (auto& t : pool) t.join();
  for (const Status& e : errors) {
    if (!e.ok()) write_status = e;
  }
  const Status closed = sink->Close();
  if (!write_status.ok() || !closed.ok()) {
    std::cerr << "pn4d synth: " << (!write_status.ok() ? write_status : closed).ToString() << "\n";
    return 1;
  }
  if (!a.quiet) {
    std::cerr << "pn4d synth: wrote " << a.episodes << " episodes x " << a.frames << " frames x "
              << (a.points == 0 ? std::string("all") : std::to_string(a.points)) << " points to "
              << (a.bag.empty() ? a.out : a.bag + " (a ROS 2 bag)") << "\n";
  }
  return 0;
}

const Registration kRegistration([](CLI::App& app) {
  auto args = std::make_shared<SynthArgs>();
  CLI::App* cmd = app.add_subcommand(
      "synth",
      "Generate a Synth4D dataset (HOI4D-layout HDF5, a .pn4drec recording, or a ROS 2 bag)");
  cmd->add_option("--out", args->out, "Output file: F.h5, or F.pn4drec for a stream recording");
  cmd->add_option("--bag", args->bag,
                  "Write a ROS 2 bag (rosbag2 sqlite3) into new directory DIR: per episode, "
                  "PointCloud2 on /synth4d_<e>/points and ground truth on "
                  "/synth4d_<e>/ground_truth");
  cmd->add_option("--episodes", args->episodes, "Number of episodes")
      ->check(CLI::Range(1, 100000000));
  cmd->add_option("--first-episode", args->first,
                  "Index of the first episode (a split is a seed and an index range)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--frames", args->frames, "Frames per episode (T)")->check(CLI::Range(9, 100000));
  cmd->add_option("--points", args->points,
                  "Points per frame (N); 0 with --lidar keeps every return (recordings only)")
      ->check(CLI::Range(0, 1 << 22));
  cmd->add_option("--seed", args->seed, "Seed: the same seed gives the same episodes");
  cmd->add_option("--fps", args->fps, "Frame rate")->check(CLI::Range(0.5, 1000.0));
  cmd->add_flag("--lidar", args->lidar,
                "A spinning LiDAR (50k-130k returns per sweep) instead of a depth camera");
  cmd->add_option("--tasks", args->tasks,
                  "Tasks to draw from (pick_and_place stack push pull rotate inspect); default all")
      ->delimiter(',');
  cmd->add_option("--noise", args->noise, "Depth noise sigma at 1 m, metres (default 0.002)");
  cmd->add_option("--dropout", args->dropout, "Fraction of returns dropped (default 0.05)");
  cmd->add_option("--outliers", args->outliers, "Fraction of spurious returns (default 0.005)");
  cmd->add_option("--threads", args->threads, "Generator threads")->check(CLI::Range(1, 256));
  cmd->add_option("--deflate", args->deflate, "HDF5 gzip level, 0 = none")->check(CLI::Range(0, 9));
  cmd->add_flag("--quiet", args->quiet, "No progress bar");
  cmd->callback([args] { SetExitCode(Run(*args)); });
});

}  // namespace
}  // namespace pn4d::cli
