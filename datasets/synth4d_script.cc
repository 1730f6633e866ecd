#include "datasets/synth4d_script.h"

#include <algorithm>
#include <cmath>

#include "datasets/synth4d_classes.h"

namespace pn4d::datasets {
namespace {

constexpr float kPi = 3.14159265358979f;

struct Step {
  int action = kIdle;
  float seconds = 1;
  FrameState from;
  FrameState to;
  float arc = 0;           // height of the hand's arc (reach, retract)
  int rotate_object = -1;  // rotate: the hand turns about this object's axis
};

float YawToward(const Vec3& from, const Vec3& to) {
  const Vec3 d = to - from;
  return std::atan2(-d.x(), d.y());
}

FrameState Interpolate(const Step& s, float u) {
  const float e = Ease(u);
  FrameState out = s.from;
  out.hand_yaw = s.from.hand_yaw + e * (s.to.hand_yaw - s.from.hand_yaw);
  out.closure = s.from.closure + e * (s.to.closure - s.from.closure);
  for (size_t i = 0; i < out.objects.size(); ++i) {
    out.objects[i].position =
        s.from.objects[i].position + e * (s.to.objects[i].position - s.from.objects[i].position);
    out.objects[i].yaw = s.from.objects[i].yaw + e * (s.to.objects[i].yaw - s.from.objects[i].yaw);
  }
  if (s.rotate_object >= 0) {
    // The hand keeps its grip: its offset from the object turns with it.
    const ObjectPose& o0 = s.from.objects[s.rotate_object];
    const float turn = out.objects[s.rotate_object].yaw - o0.yaw;
    const Vec3 offset = s.from.hand_position - o0.position;
    out.hand_position = out.objects[s.rotate_object].position +
                        Eigen::AngleAxisf(turn, Vec3::UnitZ()).toRotationMatrix() * offset;
  } else {
    out.hand_position = s.from.hand_position + e * (s.to.hand_position - s.from.hand_position);
    // sin(pi e) is symmetric under e -> 1 - e, so the arc keeps the mirror.
    out.hand_position.z() += s.arc * std::sin(kPi * e);
  }
  return out;
}

// Moves the hand and the object it holds by `delta`.
FrameState Carry(FrameState s, int object, const Vec3& delta) {
  s.hand_position += delta;
  s.objects[object].position += delta;
  return s;
}

std::vector<int> Script(int task) {
  switch (task) {
    case kPickAndPlace:
    case kStack:
      return {kIdle, kReach, kGrasp, kLift, kCarry, kPlace, kRelease, kRetract, kIdle};
    case kPushTask:
      return {kIdle, kReach, kPush, kRetract, kIdle};
    case kPullTask:
      return {kIdle, kReach, kPull, kRetract, kIdle};
    case kRotateTask:
      return {kIdle, kReach, kGrasp, kRotate, kRelease, kRetract, kIdle};
    case kInspect:
      return {kIdle, kReach, kGrasp, kLift, kHold, kPlace, kRelease, kRetract, kIdle};
    default:
      return {kIdle};
  }
}

float DrawSeconds(int action, Rng& rng) {
  switch (action) {
    case kIdle:
      return rng.Uniform(0.3f, 1.0f);
    case kReach:
    case kRetract:
    case kCarry:
    case kPush:
    case kPull:
    case kRotate:
      return rng.Uniform(0.8f, 1.6f);
    case kGrasp:
    case kRelease:
      return rng.Uniform(0.4f, 0.8f);
    case kLift:
    case kPlace:
      return rng.Uniform(0.5f, 1.0f);
    case kHold:
      return rng.Uniform(0.5f, 1.2f);
    default:
      return 1.0f;
  }
}

// Keeps a pushed or carried object on the table, away from its edges.
Vec3 ClampToTable(const Scene& scene, const Vec3& p) {
  (void)scene;  // the workspace is well inside every table the scene sampler draws
  return Vec3(std::clamp(p.x(), -0.25f, 0.25f), std::clamp(p.y(), -0.2f, 0.22f), p.z());
}

std::vector<Step> BuildSteps(const Scene& scene, int task, Rng& rng) {
  const std::vector<int> script = Script(task);
  const SceneObject& target = scene.objects[0];

  FrameState rest;
  rest.hand_position = scene.hand_rest;
  rest.hand_yaw = scene.hand_rest_yaw;
  rest.closure = 0.3f;
  for (const SceneObject& o : scene.objects) rest.objects.push_back({o.position, o.yaw});

  const float approach_yaw = YawToward(scene.hand_rest, target.position);
  const Vec3 forward = HandForward(approach_yaw);
  const bool press = task == kPushTask || task == kPullTask;
  // The hand over the target: open and hovering, ready to grasp (it settles
  // onto the object as it closes); or pressing on it, for push and pull.
  FrameState grip = rest;
  grip.hand_yaw = approach_yaw;
  grip.hand_position = PalmAboveObject(target, rest.objects[0], approach_yaw);
  grip.closure = 0.75f;
  FrameState pre = grip;
  pre.closure = press ? 0.4f : 0.0f;
  if (!press) pre.hand_position.z() += 0.02f;
  // High enough to carry the object over every other one.
  float tallest = 0;
  for (const SceneObject& o : scene.objects) tallest = std::max(tallest, o.height());
  const float lift = std::max(0.08f, 0.04f + tallest) + rng.Uniform(0.0f, 0.06f);
  const FrameState up = Carry(grip, 0, Vec3(0, 0, lift));

  // Where the object goes: somewhere else in the workspace, or onto the
  // second object for stacking.
  Vec3 goal;
  if (task == kStack) {
    goal = scene.objects[1].position + Vec3(0, 0, scene.objects[1].height());
  } else {
    goal = target.position;
    for (int attempt = 0; attempt < 32; ++attempt) {
      const float angle = rng.Uniform(-kPi, kPi), dist = rng.Uniform(0.12f, 0.22f);
      goal =
          ClampToTable(scene, target.position + dist * Vec3(std::cos(angle), std::sin(angle), 0));
      bool clear = (goal - target.position).norm() > 0.1f;
      for (size_t i = 1; i < scene.objects.size(); ++i) {
        clear = clear && (goal - scene.objects[i].position).head<2>().norm() > 0.14f;
      }
      if (clear) break;
    }
  }
  const FrameState over =
      Carry(up, 0, Vec3(goal.x(), goal.y(), target.position.z() + lift) - up.objects[0].position);
  const FrameState down = Carry(over, 0, goal - over.objects[0].position);
  FrameState open_after = down;  // released: open, lifted off as in `pre`
  open_after.closure = 0.0f;
  open_after.hand_position.z() += 0.02f;

  float turn = rng.Uniform(0.8f, 1.8f) * (rng.Bernoulli(0.5f) ? 1.0f : -1.0f);
  FrameState turned = grip;
  turned.objects[0].yaw += turn;
  turned.hand_yaw += turn;
  FrameState turned_open = turned;
  turned_open.closure = 0.0f;
  turned_open.hand_position.z() += 0.02f;

  const float slide = rng.Uniform(0.1f, 0.18f);
  const Vec3 push_goal = ClampToTable(scene, target.position + slide * forward);
  const Vec3 pull_goal = ClampToTable(scene, target.position - slide * forward);
  const FrameState pushed = Carry(pre, 0, push_goal - target.position);
  const FrameState pulled = Carry(pre, 0, pull_goal - target.position);

  FrameState final_rest = rest;  // where the hand returns, objects where they ended
  const float arc = rng.Uniform(0.02f, 0.06f);

  std::vector<Step> steps;
  FrameState current = rest;
  for (size_t k = 0; k < script.size(); ++k) {
    Step s;
    s.action = script[k];
    s.seconds = DrawSeconds(s.action, rng);
    s.from = current;
    switch (s.action) {
      case kIdle:
        s.to = current;
        break;
      case kReach:
        s.to = pre;
        s.arc = arc;
        break;
      case kGrasp:
        s.to = grip;
        break;
      case kLift:
        s.to = up;
        break;
      case kCarry:
        s.to = over;
        break;
      case kHold:
        s.to = current;
        break;
      case kPlace:
        s.to = task == kInspect ? grip : down;
        break;
      case kRelease:
        s.to = task == kRotateTask ? turned_open : (task == kInspect ? pre : open_after);
        break;
      case kRotate:
        s.to = turned;
        s.rotate_object = 0;
        break;
      case kPush:
        s.to = pushed;
        break;
      case kPull:
        s.to = pulled;
        break;
      case kRetract:
        final_rest.objects = current.objects;
        s.to = final_rest;
        s.arc = arc;
        break;
      default:
        s.to = current;
        break;
    }
    current = s.to;
    steps.push_back(s);
  }
  return steps;
}

}  // namespace

int ScriptLength(int task) { return static_cast<int>(Script(task).size()); }

PlannedEpisode PlanEpisode(const Scene& scene, int task, int frames, double fps, Rng& rng) {
  std::vector<Step> steps = BuildSteps(scene, task, rng);
  const int k = static_cast<int>(steps.size());
  // Fit the script to the episode: pad the opening and closing idles, or
  // play everything faster.
  double total = 0;
  for (const Step& s : steps) total += s.seconds;
  const double length = frames / fps;
  if (total < length) {
    const float share = rng.Uniform(0.2f, 0.8f);
    steps.front().seconds += static_cast<float>((length - total) * share);
    steps.back().seconds += static_cast<float>((length - total) * (1 - share));
    total = length;
  }
  std::vector<int> bounds(k + 1, 0);
  double cumulative = 0;
  for (int i = 0; i < k; ++i) {
    cumulative += steps[i].seconds;
    bounds[i + 1] = static_cast<int>(std::lround(cumulative / total * frames));
  }
  bounds[k] = frames;
  // Every action gets at least one frame.
  for (int i = 1; i <= k; ++i) bounds[i] = std::max(bounds[i], bounds[i - 1] + 1);
  bounds[k] = frames;
  for (int i = k - 1; i >= 0; --i) bounds[i] = std::min(bounds[i], bounds[i + 1] - 1);

  PlannedEpisode out;
  out.states.reserve(frames);
  out.actions.reserve(frames);
  for (int i = 0; i < k; ++i) {
    const int n = bounds[i + 1] - bounds[i];
    for (int j = 0; j < n; ++j) {
      // Frame centres: frame j of n sits at u = (j + 0.5) / n, so the frames
      // of two mirrored actions of equal length coincide exactly.
      const float u = (static_cast<float>(j) + 0.5f) / static_cast<float>(n);
      out.states.push_back(Interpolate(steps[i], u));
      out.actions.push_back(steps[i].action);
    }
  }
  return out;
}

}  // namespace pn4d::datasets
