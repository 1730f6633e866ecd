// Ray casting against the analytic primitives Synth4D scenes are built from:
// planes, oriented boxes, spheres, capped cylinders and capsules. Primitives
// are grouped (one object, the hand, the room) behind a bounding sphere so a
// ray skips a whole group with one test. A Geometry is rebuilt per frame and
// then only read: Cast is const and safe from several threads.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <limits>
#include <vector>

namespace pn4d::datasets {

using Vec3 = Eigen::Vector3f;
using Mat3 = Eigen::Matrix3f;

struct Primitive {
  enum class Kind { kPlane, kBox, kSphere, kCylinder, kCapsule };
  Kind kind = Kind::kSphere;
  // Plane: a = unit normal, radius = offset d (points x with n.x = d).
  // Box / cylinder: a = centre, rotation = local-to-world, half = half extents
  //   (cylinder: half.x = radius, half.z = half height, axis = local z).
  // Sphere: a = centre, radius. Capsule: segment a-b, radius.
  Vec3 a = Vec3::Zero();
  Vec3 b = Vec3::Zero();
  Mat3 rotation = Mat3::Identity();
  Vec3 half = Vec3::Zero();
  float radius = 0;
  int label = 0;              // semantic class of the points it returns
  float reflectivity = 0.5f;  // LiDAR intensity scale
};

struct Hit {
  float t = std::numeric_limits<float>::infinity();  // distance along the unit ray
  Vec3 normal = Vec3::Zero();
  int label = -1;
  float reflectivity = 0;
  bool valid() const { return label >= 0; }
};

class Geometry {
 public:
  // Starts a new group; the primitives added until the next BeginGroup
  // belong to it. A group of planes is unbounded.
  void BeginGroup();
  void Add(const Primitive& p);
  void Clear();
  // Computes the bounding spheres; call after the last Add, before Cast.
  void Finish();

  // Nearest hit with t in (t_min, t_max) along origin + t * dir (dir unit).
  Hit Cast(const Vec3& origin, const Vec3& dir, float t_min, float t_max) const;

 private:
  struct Group {
    size_t begin = 0;
    size_t end = 0;
    Vec3 centre = Vec3::Zero();
    float radius = std::numeric_limits<float>::infinity();
  };
  std::vector<Primitive> primitives_;
  std::vector<Group> groups_;
};

// Single-primitive intersection: the entry distance t > t_min, or +inf.
float Intersect(const Primitive& p, const Vec3& origin, const Vec3& dir, float t_min, Vec3* normal);

}  // namespace pn4d::datasets
