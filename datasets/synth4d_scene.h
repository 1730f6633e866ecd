// The world of one Synth4D episode: its static layout (room, table, objects,
// clutter, where the hand rests) and the kinematic state of one frame (hand
// pose and closure, object poses), and how the two become ray-castable
// geometry. Internal to the generator; plain values, no shared state.
#pragma once

#include <cmath>
#include <vector>

#include "datasets/raycast.h"
#include "datasets/rng.h"

namespace pn4d::datasets {

// A rigid object standing on the table, in the table frame (z up, the table
// top at z = 0). `position` is the centre of its base.
struct SceneObject {
  int shape = 0;             // PointClass: kBox..kMug, or kClutter / kBackground
  int primitive = 0;         // for clutter and background: the shape it is drawn as
  Vec3 size = Vec3::Zero();  // box: half extents x, y and full height z; others: radius, -, height
  Vec3 position = Vec3::Zero();
  float yaw = 0;
  float height() const { return size.z(); }
};

struct Scene {
  Mat3 tilt = Mat3::Identity();  // table frame -> world frame (the table's slight tilt)
  float table_half_x = 0.6f;
  float table_half_y = 0.4f;
  float table_thickness = 0.03f;
  float floor_z = -0.75f;  // world z of the floor
  float room_half_x = 2.0f;
  float room_back_y = 1.0f;  // wall behind the table
  float room_front_y = -3.0f;
  float ceiling_z = 1.8f;
  std::vector<SceneObject> objects;     // interacted with; objects[0] is the target
  std::vector<SceneObject> clutter;     // on the table, never touched
  std::vector<SceneObject> background;  // on the floor around the table
  Vec3 hand_rest = Vec3::Zero();        // palm centre at rest, table frame
  float hand_rest_yaw = 0;
};

struct ObjectPose {
  Vec3 position = Vec3::Zero();
  float yaw = 0;
};

// The kinematic state of one frame, in the table frame.
struct FrameState {
  Vec3 hand_position = Vec3::Zero();  // palm centre
  float hand_yaw = 0;                 // about z; yaw 0 has the fingers along +y
  float closure = 0;                  // 0 open .. 1 fist
  std::vector<ObjectPose> objects;    // one per Scene::objects
};

// Draws a scene. `min_objects` forces at least that many interacted objects
// (stacking needs two).
Scene SampleScene(Rng& rng, int min_objects);

// The geometry of `scene` in `state`, in the world frame.
void BuildGeometry(const Scene& scene, const FrameState& state, Geometry* geometry);

// Hand geometry helpers shared with the planner.
constexpr float kPalmHalfThickness = 0.012f;
// Where the palm centre sits to grasp (or press on) an object from above.
Vec3 PalmAboveObject(const SceneObject& object, const ObjectPose& pose, float hand_yaw);
// Unit forward direction of a hand with this yaw.
inline Vec3 HandForward(float yaw) { return Vec3(-std::sin(yaw), std::cos(yaw), 0); }

}  // namespace pn4d::datasets
