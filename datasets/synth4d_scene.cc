#include "datasets/synth4d_scene.h"

#include <algorithm>
#include <cmath>

#include "datasets/synth4d_classes.h"

namespace pn4d::datasets {
namespace {

constexpr float kPi = 3.14159265358979f;

Mat3 RotZ(float yaw) { return Eigen::AngleAxisf(yaw, Vec3::UnitZ()).toRotationMatrix(); }

// Reflectivities (LiDAR intensity) per class: matte walls, bright hand, etc.
float Reflectivity(int label) {
  switch (label) {
    case kBackground:
      return 0.35f;
    case kTable:
      return 0.55f;
    case kHand:
      return 0.8f;
    case kClutter:
      return 0.45f;
    default:
      return 0.65f;
  }
}

SceneObject SampleObject(Rng& rng, int shape) {
  SceneObject o;
  o.shape = shape;
  o.primitive = shape;
  switch (shape) {
    case kBox:
      o.size =
          Vec3(rng.Uniform(0.03f, 0.065f), rng.Uniform(0.03f, 0.065f), rng.Uniform(0.05f, 0.13f));
      break;
    case kCylinder:
      o.size = Vec3(rng.Uniform(0.03f, 0.055f), 0, rng.Uniform(0.08f, 0.17f));
      break;
    case kSphere: {
      const float r = rng.Uniform(0.035f, 0.06f);
      o.size = Vec3(r, 0, 2 * r);
      break;
    }
    case kBottle:
      o.size = Vec3(rng.Uniform(0.03f, 0.045f), 0, rng.Uniform(0.16f, 0.25f));
      break;
    case kMug:
      o.size = Vec3(rng.Uniform(0.04f, 0.05f), 0, rng.Uniform(0.09f, 0.11f));
      break;
    default:
      break;
  }
  o.yaw = rng.Uniform(-kPi, kPi);
  return o;
}

bool FarFrom(const std::vector<SceneObject>& others, const Vec3& p, float gap) {
  for (const SceneObject& o : others) {
    if ((o.position.head<2>() - p.head<2>()).norm() < gap) return false;
  }
  return true;
}

void AddShape(const SceneObject& o, const ObjectPose& pose, int label, const Mat3& tilt,
              Geometry* g) {
  g->BeginGroup();
  const Mat3 r = tilt * RotZ(pose.yaw);
  const Vec3 base = tilt * pose.position;
  const Vec3 up = tilt.col(2);
  Primitive p;
  p.label = label;
  p.reflectivity = Reflectivity(label);
  const float h = o.height();
  switch (o.primitive) {
    case kBox:
      p.kind = Primitive::Kind::kBox;
      p.a = base + up * (h / 2);
      p.rotation = r;
      p.half = Vec3(o.size.x(), o.size.y(), h / 2);
      g->Add(p);
      break;
    case kCylinder:
      p.kind = Primitive::Kind::kCylinder;
      p.a = base + up * (h / 2);
      p.rotation = r;
      p.half = Vec3(o.size.x(), o.size.x(), h / 2);
      g->Add(p);
      break;
    case kSphere:
      p.kind = Primitive::Kind::kSphere;
      p.a = base + up * o.size.x();
      p.radius = o.size.x();
      g->Add(p);
      break;
    case kBottle: {
      // Body, shoulder and neck.
      const float body = 0.62f * h;
      p.kind = Primitive::Kind::kCylinder;
      p.a = base + up * (body / 2);
      p.rotation = r;
      p.half = Vec3(o.size.x(), o.size.x(), body / 2);
      g->Add(p);
      Primitive shoulder = p;
      shoulder.kind = Primitive::Kind::kSphere;
      shoulder.a = base + up * body;
      shoulder.radius = 0.92f * o.size.x();
      g->Add(shoulder);
      Primitive neck = p;
      const float neck_h = h - body;
      neck.a = base + up * (body + neck_h / 2);
      neck.half = Vec3(0.38f * o.size.x(), 0.38f * o.size.x(), neck_h / 2);
      g->Add(neck);
      break;
    }
    case kMug: {
      p.kind = Primitive::Kind::kCylinder;
      p.a = base + up * (h / 2);
      p.rotation = r;
      p.half = Vec3(o.size.x(), o.size.x(), h / 2);
      g->Add(p);
      // The handle: three capsules in a C on the local +x side.
      const float rr = o.size.x();
      const Vec3 pts[4] = {Vec3(rr - 0.004f, 0, 0.22f * h), Vec3(rr + 0.026f, 0, 0.3f * h),
                           Vec3(rr + 0.026f, 0, 0.72f * h), Vec3(rr - 0.004f, 0, 0.8f * h)};
      for (int i = 0; i < 3; ++i) {
        Primitive c = p;
        c.kind = Primitive::Kind::kCapsule;
        c.a = base + r * pts[i];
        c.b = base + r * pts[i + 1];
        c.radius = 0.0065f;
        g->Add(c);
      }
      break;
    }
    default:
      break;
  }
}

void AddHand(const FrameState& s, const Mat3& tilt, Geometry* g) {
  g->BeginGroup();
  const Mat3 r = tilt * RotZ(s.hand_yaw);
  const Vec3 o = tilt * s.hand_position;
  auto to_world = [&](const Vec3& local) -> Vec3 { return o + r * local; };
  Primitive p;
  p.label = kHand;
  p.reflectivity = Reflectivity(kHand);

  p.kind = Primitive::Kind::kBox;
  p.a = o;
  p.rotation = r;
  p.half = Vec3(0.042f, 0.048f, kPalmHalfThickness);
  g->Add(p);

  p.kind = Primitive::Kind::kCapsule;
  p.radius = 0.027f;
  p.a = to_world(Vec3(0, -0.065f, 0.008f));
  p.b = to_world(Vec3(0, -0.15f, 0.035f));
  g->Add(p);

  // Four fingers: two phalanges each, curling down (towards -z) as the hand
  // closes, and spreading a little when open.
  const float c = std::clamp(s.closure, 0.0f, 1.0f);
  const float curl1 = c * 1.35f, curl2 = c * 1.45f;
  p.radius = 0.0085f;
  for (int i = 0; i < 4; ++i) {
    const float scale = i == 3 ? 0.8f : (i == 1 ? 1.08f : 1.0f);
    const float spread = (1.5f - static_cast<float>(i)) * 0.1f * (1 - c);
    const Vec3 base(0.03f - 0.02f * static_cast<float>(i), 0.05f, 0);
    const Vec3 d1(-std::sin(spread) * std::cos(curl1), std::cos(spread) * std::cos(curl1),
                  -std::sin(curl1));
    const Vec3 d2(-std::sin(spread) * std::cos(curl1 + curl2),
                  std::cos(spread) * std::cos(curl1 + curl2), -std::sin(curl1 + curl2));
    const Vec3 knuckle = base + 0.042f * scale * d1;
    const Vec3 tip = knuckle + 0.034f * scale * d2;
    p.a = to_world(base);
    p.b = to_world(knuckle);
    g->Add(p);
    p.a = p.b;
    p.b = to_world(tip);
    g->Add(p);
  }
  // The thumb (a right hand seen palm-down: on the -x side), swinging under
  // the palm as the hand closes.
  const Vec3 open_dir = Vec3(-0.75f, 0.62f, -0.2f).normalized();
  const Vec3 closed_dir = Vec3(0.35f, 0.55f, -0.76f).normalized();
  const Vec3 d = ((1 - c) * open_dir + c * closed_dir).normalized();
  const Vec3 base(-0.04f, -0.01f, -0.006f);
  const Vec3 joint = base + 0.038f * d;
  const Vec3 d_tip = ((1 - c) * open_dir + c * Vec3(0.7f, 0.3f, -0.65f).normalized()).normalized();
  p.radius = 0.0095f;
  p.a = to_world(base);
  p.b = to_world(joint);
  g->Add(p);
  p.a = p.b;
  p.b = to_world(joint + 0.03f * d_tip);
  g->Add(p);
}

}  // namespace

Vec3 PalmAboveObject(const SceneObject& object, const ObjectPose& pose, float hand_yaw) {
  // Slightly behind the object's centre, so the curled fingers close over
  // its far side.
  return pose.position - 0.012f * HandForward(hand_yaw) +
         Vec3(0, 0, object.height() + kPalmHalfThickness + 0.004f);
}

Scene SampleScene(Rng& rng, int min_objects) {
  Scene s;
  const float tilt_x = rng.Uniform(-0.035f, 0.035f), tilt_y = rng.Uniform(-0.035f, 0.035f);
  s.tilt = (Eigen::AngleAxisf(tilt_x, Vec3::UnitX()) * Eigen::AngleAxisf(tilt_y, Vec3::UnitY()))
               .toRotationMatrix();
  s.table_half_x = rng.Uniform(0.45f, 0.7f);
  s.table_half_y = rng.Uniform(0.3f, 0.45f);
  s.table_thickness = rng.Uniform(0.025f, 0.05f);
  s.floor_z = -rng.Uniform(0.7f, 0.8f);
  s.room_half_x = rng.Uniform(1.6f, 3.0f);
  s.room_back_y = s.table_half_y + rng.Uniform(0.15f, 0.5f);
  s.room_front_y = -rng.Uniform(2.0f, 3.0f);
  s.ceiling_z = s.floor_z + rng.Uniform(2.4f, 2.8f);

  const int count = std::max(min_objects, 1 + static_cast<int>(rng.Below(3)));
  for (int i = 0; i < count; ++i) {
    SceneObject o = SampleObject(rng, kBox + static_cast<int>(rng.Below(5)));
    // The workspace: the middle of the table, objects at least 15 cm apart.
    for (int attempt = 0; attempt < 32; ++attempt) {
      o.position = Vec3(rng.Uniform(-0.16f, 0.16f), rng.Uniform(-0.05f, 0.12f), 0);
      if (FarFrom(s.objects, o.position, 0.15f)) break;
    }
    s.objects.push_back(o);
  }
  const int clutter = 1 + static_cast<int>(rng.Below(3));
  for (int i = 0; i < clutter; ++i) {
    SceneObject o;
    o.shape = kClutter;
    // Shapes no interacted object has, so that shape can tell clutter from
    // a box or a cylinder: flat and wide (books, trays) or tall and slim.
    if (rng.Bernoulli(0.5f)) {
      o.primitive = kBox;
      o.size =
          Vec3(rng.Uniform(0.07f, 0.12f), rng.Uniform(0.07f, 0.12f), rng.Uniform(0.015f, 0.04f));
    } else {
      o.primitive = kCylinder;
      o.size = Vec3(rng.Uniform(0.015f, 0.025f), 0, rng.Uniform(0.2f, 0.3f));
    }
    o.yaw = rng.Uniform(-kPi, kPi);
    // Along the table's back or side edges, away from the workspace.
    const float side = rng.Bernoulli(0.5f) ? 1.0f : -1.0f;
    if (rng.Bernoulli(0.5f)) {
      o.position = Vec3(rng.Uniform(-s.table_half_x + 0.1f, s.table_half_x - 0.1f),
                        s.table_half_y - rng.Uniform(0.08f, 0.12f), 0);
    } else {
      o.position = Vec3(side * (s.table_half_x - rng.Uniform(0.08f, 0.12f)),
                        rng.Uniform(-s.table_half_y + 0.1f, s.table_half_y - 0.1f), 0);
    }
    s.clutter.push_back(o);
  }
  const int background = 1 + static_cast<int>(rng.Below(2));
  for (int i = 0; i < background; ++i) {
    SceneObject o;
    o.shape = kBackground;
    o.primitive = kBox;
    o.size = Vec3(rng.Uniform(0.15f, 0.3f), rng.Uniform(0.15f, 0.3f), rng.Uniform(0.4f, 1.1f));
    const float side = rng.Bernoulli(0.5f) ? 1.0f : -1.0f;
    o.position = Vec3(side * (s.table_half_x + rng.Uniform(0.35f, 0.6f)), rng.Uniform(-0.3f, 0.4f),
                      s.floor_z);
    o.yaw = rng.Uniform(-0.3f, 0.3f);
    s.background.push_back(o);
  }
  // The hand rests on the near side, above the table edge.
  s.hand_rest =
      Vec3(rng.Uniform(-0.1f, 0.1f), -rng.Uniform(0.2f, 0.26f), rng.Uniform(0.15f, 0.22f));
  s.hand_rest_yaw = rng.Uniform(-0.3f, 0.3f);
  return s;
}

void BuildGeometry(const Scene& scene, const FrameState& state, Geometry* g) {
  g->Clear();
  // The room is level (world frame); only the table and what stands on it tilt.
  g->BeginGroup();
  Primitive plane;
  plane.kind = Primitive::Kind::kPlane;
  plane.label = kBackground;
  plane.reflectivity = Reflectivity(kBackground);
  const struct {
    Vec3 n;
    float d;
  } walls[6] = {{Vec3::UnitZ(), scene.floor_z},      {-Vec3::UnitZ(), -scene.ceiling_z},
                {Vec3::UnitY(), scene.room_front_y}, {-Vec3::UnitY(), -scene.room_back_y},
                {Vec3::UnitX(), -scene.room_half_x}, {-Vec3::UnitX(), -scene.room_half_x}};
  for (const auto& w : walls) {
    plane.a = w.n;
    plane.radius = w.d;
    g->Add(plane);
  }

  g->BeginGroup();
  Primitive table;
  table.kind = Primitive::Kind::kBox;
  table.label = kTable;
  table.reflectivity = Reflectivity(kTable);
  table.rotation = scene.tilt;
  table.a = scene.tilt * Vec3(0, 0, -scene.table_thickness / 2);
  table.half = Vec3(scene.table_half_x, scene.table_half_y, scene.table_thickness / 2);
  g->Add(table);
  // Four legs, down to the floor.
  const float leg_len = -scene.floor_z - scene.table_thickness;
  for (int i = 0; i < 4; ++i) {
    Primitive leg = table;
    const float sx = (i & 1) ? 1.0f : -1.0f, sy = (i & 2) ? 1.0f : -1.0f;
    leg.a = scene.tilt * Vec3(sx * (scene.table_half_x - 0.04f), sy * (scene.table_half_y - 0.04f),
                              -scene.table_thickness - leg_len / 2);
    leg.half = Vec3(0.025f, 0.025f, leg_len / 2);
    g->Add(leg);
  }

  for (const SceneObject& o : scene.clutter)
    AddShape(o, {o.position, o.yaw}, kClutter, scene.tilt, g);
  for (const SceneObject& o : scene.background) {
    AddShape(o, {o.position, o.yaw}, kBackground, Mat3::Identity(), g);
  }
  for (size_t i = 0; i < scene.objects.size(); ++i) {
    AddShape(scene.objects[i], state.objects[i], scene.objects[i].shape, scene.tilt, g);
  }
  AddHand(state, scene.tilt, g);
  g->Finish();
}

}  // namespace pn4d::datasets
