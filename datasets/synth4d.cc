#include "datasets/synth4d.h"

#include <algorithm>
#include <cstdio>
#include <string>

#include "datasets/rng.h"
#include "datasets/synth4d_scene.h"
#include "datasets/synth4d_script.h"
#include "datasets/synth4d_sensor.h"

namespace pn4d::datasets {
namespace {

// Sub-streams of an episode's seed. The scene and the sensor do not depend
// on the task, so two configs that differ only in their tasks show the same
// scene from the same viewpoint for the same episode.
enum Stream : uint64_t {
  kSceneStream = 1,
  kTaskStream,
  kScriptStream,
  kSensorStream,
  kFrameStream
};

constexpr int kMaxScriptLength = 9;

// Shortest form of a number ("9", "0.5"), for messages.
std::string Num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%g", v);
  return buf;
}

Status Range(const char* field, double value, double lo, double hi) {
  if (value < lo || value > hi) {
    return Status::InvalidArgument("Synth4D config: " + std::string(field) + " is " + Num(value) +
                                   ", expected [" + Num(lo) + ", " + Num(hi) + "]");
  }
  return Status::Ok();
}

}  // namespace

Status Synth4DConfig::Validate() const {
  PN4D_RETURN_IF_ERROR(Range("frames", frames, kMaxScriptLength, 100000));
  PN4D_RETURN_IF_ERROR(Range("fps", fps, 0.5, 1000));
  PN4D_RETURN_IF_ERROR(Range("points", points, sensor == SensorMode::kLidar ? 0 : 1, 1 << 22));
  PN4D_RETURN_IF_ERROR(Range("depth_noise_m", depth_noise_m, 0, 0.1));
  PN4D_RETURN_IF_ERROR(Range("dropout", dropout, 0, 0.9));
  PN4D_RETURN_IF_ERROR(Range("outliers", outliers, 0, 0.5));
  PN4D_RETURN_IF_ERROR(Range("image_width", image_width, 8, 4096));
  PN4D_RETURN_IF_ERROR(Range("image_height", image_height, 8, 4096));
  PN4D_RETURN_IF_ERROR(Range("lidar_rings", lidar_rings, 1, 512));
  PN4D_RETURN_IF_ERROR(Range("lidar_azimuth_steps", lidar_azimuth_steps, 16, 8192));
  for (const std::string& t : tasks) {
    const auto& names = Synth4DTaskNames();
    if (std::find(names.begin(), names.end(), t) == names.end()) {
      std::string known;
      for (const std::string& n : names) known += (known.empty() ? "" : ", ") + n;
      return Status::InvalidArgument("Synth4D config: unknown task '" + t + "', expected one of " +
                                     known);
    }
  }
  return Status::Ok();
}

Status Synth4D::Create(const Synth4DConfig& config, std::unique_ptr<Synth4D>* out) {
  PN4D_RETURN_IF_ERROR(config.Validate());
  std::vector<int> tasks;
  const auto& names = Synth4DTaskNames();
  if (config.tasks.empty()) {
    for (int t = 0; t < kNumTasks; ++t) tasks.push_back(t);
  } else {
    for (int t = 0; t < kNumTasks; ++t) {
      if (std::find(config.tasks.begin(), config.tasks.end(), names[t]) != config.tasks.end()) {
        tasks.push_back(t);
      }
    }
  }
  out->reset(new Synth4D(config, std::move(tasks)));
  return Status::Ok();
}

ClassNames Synth4D::classes() const {
  return {Synth4DActionNames(), Synth4DTaskNames(), Synth4DPointNames()};
}

Status Synth4D::Generate(int64_t index, Episode* out) const {
  if (index < 0) {
    return Status::InvalidArgument("Synth4D: episode index " + std::to_string(index) +
                                   ", expected >= 0");
  }
  const uint64_t seed = DeriveSeed(config_.seed, static_cast<uint64_t>(index));
  Rng task_rng(DeriveSeed(seed, kTaskStream));
  const int task = tasks_[task_rng.Below(tasks_.size())];
  Rng scene_rng(DeriveSeed(seed, kSceneStream));
  Scene scene = SampleScene(scene_rng, 1);
  if (task == kStack) {
    // Stacking needs a flat-topped second object (box, cylinder or mug) as
    // scene.objects[1]. If the scene has none, one is drawn from a stream of
    // its own, so the rest of the scene stays what the seed made it.
    auto flat = [](const SceneObject& o) {
      return o.shape == kBox || o.shape == kCylinder || o.shape == kMug;
    };
    auto it = std::find_if(scene.objects.begin() + 1, scene.objects.end(), flat);
    if (it != scene.objects.end()) {
      std::iter_swap(scene.objects.begin() + 1, it);
    } else {
      Rng extra(DeriveSeed(seed, kSceneStream + 100));
      SceneObject base;
      base.shape = base.primitive = kBox;
      base.size = Vec3(extra.Uniform(0.05f, 0.08f), extra.Uniform(0.05f, 0.08f),
                       extra.Uniform(0.04f, 0.1f));
      base.yaw = extra.Uniform(-3.14159f, 3.14159f);
      base.position =
          scene.objects[0].position.x() > 0 ? Vec3(-0.15f, 0.08f, 0) : Vec3(0.15f, 0.08f, 0);
      // In place of a round second object, or as a new one.
      if (scene.objects.size() >= 2) {
        base.position = scene.objects[1].position;
        scene.objects[1] = base;
      } else {
        scene.objects.push_back(base);
      }
    }
  }
  Rng script_rng(DeriveSeed(seed, kScriptStream));
  const PlannedEpisode plan = PlanEpisode(scene, task, config_.frames, config_.fps, script_rng);

  Rng sensor_rng(DeriveSeed(seed, kSensorStream));
  const bool lidar = config_.sensor == SensorMode::kLidar;
  std::unique_ptr<DepthCamera> camera;
  std::unique_ptr<Lidar> spinner;
  if (lidar) {
    spinner = std::make_unique<Lidar>(config_, scene, sensor_rng);
  } else {
    camera = std::make_unique<DepthCamera>(config_, scene, sensor_rng);
  }

  out->id = index;
  out->clip_label = task;
  out->action_labels = plan.actions;
  out->frames.assign(static_cast<size_t>(config_.frames), PointCloud());
  out->point_labels.assign(static_cast<size_t>(config_.frames), {});
  out->lidar.clear();
  if (lidar) out->lidar.resize(static_cast<size_t>(config_.frames));
  Geometry geometry;
  SensorFrame frame;
  for (int f = 0; f < config_.frames; ++f) {
    BuildGeometry(scene, plan.states[static_cast<size_t>(f)], &geometry);
    Rng frame_rng(DeriveSeed(seed, kFrameStream + static_cast<uint64_t>(f)));
    if (lidar) {
      spinner->Render(geometry, frame_rng, &frame);
      out->lidar[static_cast<size_t>(f)] = std::move(frame.lidar);
    } else {
      camera->Render(geometry, frame_rng, &frame);
    }
    out->frames[static_cast<size_t>(f)] = std::move(frame.points);
    out->point_labels[static_cast<size_t>(f)] = std::move(frame.labels);
  }
  out->centers = FrameCenters(out->frames);
  return Status::Ok();
}

}  // namespace pn4d::datasets
