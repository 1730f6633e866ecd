#include "datasets/raycast.h"

#include <algorithm>
#include <cmath>

namespace pn4d::datasets {
namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();

float IntersectPlane(const Primitive& p, const Vec3& o, const Vec3& d, float t_min, Vec3* n) {
  const float denom = p.a.dot(d);
  if (std::abs(denom) < 1e-9f) return kInf;
  const float t = (p.radius - p.a.dot(o)) / denom;
  if (t <= t_min) return kInf;
  *n = denom < 0 ? p.a : Vec3(-p.a);
  return t;
}

float IntersectSphere(const Vec3& c, float r, const Vec3& o, const Vec3& d, float t_min, Vec3* n) {
  const Vec3 oc = o - c;
  const float b = oc.dot(d);
  const float h = b * b - (oc.squaredNorm() - r * r);
  if (h < 0) return kInf;
  const float s = std::sqrt(h);
  float t = -b - s;
  if (t <= t_min) t = -b + s;  // origin inside: the far side
  if (t <= t_min) return kInf;
  *n = (o + t * d - c) / r;
  return t;
}

float IntersectBox(const Primitive& p, const Vec3& o, const Vec3& d, float t_min, Vec3* n) {
  // Slab test in the box's frame.
  const Vec3 lo = p.rotation.transpose() * (o - p.a);
  const Vec3 ld = p.rotation.transpose() * d;
  float t_near = -kInf, t_far = kInf;
  int axis = 0;
  float sign = 1;
  for (int i = 0; i < 3; ++i) {
    if (std::abs(ld[i]) < 1e-12f) {
      if (std::abs(lo[i]) > p.half[i]) return kInf;
      continue;
    }
    const float inv = 1.0f / ld[i];
    float t0 = (-p.half[i] - lo[i]) * inv;
    float t1 = (p.half[i] - lo[i]) * inv;
    float s = -1;
    if (t0 > t1) {
      std::swap(t0, t1);
      s = 1;
    }
    if (t0 > t_near) {
      t_near = t0;
      axis = i;
      sign = s;
    }
    t_far = std::min(t_far, t1);
    if (t_near > t_far) return kInf;
  }
  if (t_near <= t_min) return kInf;  // origin inside a box never happens in a scene
  Vec3 ln = Vec3::Zero();
  ln[axis] = sign;
  *n = p.rotation * ln;
  return t_near;
}

float IntersectCylinder(const Primitive& p, const Vec3& o, const Vec3& d, float t_min, Vec3* n) {
  const Vec3 lo = p.rotation.transpose() * (o - p.a);
  const Vec3 ld = p.rotation.transpose() * d;
  const float r = p.half.x(), h = p.half.z();
  float best = kInf;
  Vec3 ln = Vec3::Zero();
  // Side: x^2 + y^2 = r^2 with |z| <= h.
  const float a = ld.x() * ld.x() + ld.y() * ld.y();
  if (a > 1e-12f) {
    const float b = lo.x() * ld.x() + lo.y() * ld.y();
    const float c = lo.x() * lo.x() + lo.y() * lo.y() - r * r;
    const float disc = b * b - a * c;
    if (disc >= 0) {
      const float t = (-b - std::sqrt(disc)) / a;
      const float z = lo.z() + t * ld.z();
      if (t > t_min && std::abs(z) <= h) {
        best = t;
        ln = Vec3(lo.x() + t * ld.x(), lo.y() + t * ld.y(), 0) / r;
      }
    }
  }
  // Caps: z = +-h with x^2 + y^2 <= r^2.
  if (std::abs(ld.z()) > 1e-12f) {
    for (float cap : {-h, h}) {
      const float t = (cap - lo.z()) / ld.z();
      if (t <= t_min || t >= best) continue;
      const float x = lo.x() + t * ld.x(), y = lo.y() + t * ld.y();
      if (x * x + y * y <= r * r) {
        best = t;
        ln = Vec3(0, 0, cap > 0 ? 1.0f : -1.0f);
      }
    }
  }
  if (best < kInf) *n = p.rotation * ln;
  return best;
}

float IntersectCapsule(const Primitive& p, const Vec3& o, const Vec3& d, float t_min, Vec3* n) {
  // Infinite cylinder about the segment, then the end spheres for hits
  // beyond the segment's ends.
  const Vec3 ba = p.b - p.a;
  const Vec3 oa = o - p.a;
  const float baba = ba.dot(ba), bard = ba.dot(d), baoa = ba.dot(oa);
  const float rdoa = d.dot(oa), oaoa = oa.dot(oa);
  const float r = p.radius;
  const float a = baba - bard * bard;
  const float b = baba * rdoa - baoa * bard;
  const float c = baba * oaoa - baoa * baoa - r * r * baba;
  const float h = b * b - a * c;
  if (h < 0) return kInf;
  if (a > 1e-12f) {
    const float t = (-b - std::sqrt(h)) / a;
    const float y = baoa + t * bard;
    if (y > 0 && y < baba) {
      if (t <= t_min) return kInf;
      const Vec3 q = o + t * d - p.a;
      *n = (q - ba * (q.dot(ba) / baba)) / r;
      return t;
    }
  }
  Vec3 n0, n1;
  const float t0 = IntersectSphere(p.a, r, o, d, t_min, &n0);
  const float t1 = IntersectSphere(p.b, r, o, d, t_min, &n1);
  if (t0 <= t1) {
    if (t0 < kInf) *n = n0;
    return t0;
  }
  *n = n1;
  return t1;
}

// A sphere holding the primitive, for group culling; planes have none.
bool Bound(const Primitive& p, Vec3* centre, float* radius) {
  switch (p.kind) {
    case Primitive::Kind::kPlane:
      return false;
    case Primitive::Kind::kBox:
      *centre = p.a;
      *radius = p.half.norm();
      return true;
    case Primitive::Kind::kCylinder:
      *centre = p.a;
      *radius = std::sqrt(p.half.x() * p.half.x() + p.half.z() * p.half.z());
      return true;
    case Primitive::Kind::kSphere:
      *centre = p.a;
      *radius = p.radius;
      return true;
    case Primitive::Kind::kCapsule:
      *centre = 0.5f * (p.a + p.b);
      *radius = 0.5f * (p.b - p.a).norm() + p.radius;
      return true;
  }
  return false;
}

}  // namespace

float Intersect(const Primitive& p, const Vec3& origin, const Vec3& dir, float t_min,
                Vec3* normal) {
  switch (p.kind) {
    case Primitive::Kind::kPlane:
      return IntersectPlane(p, origin, dir, t_min, normal);
    case Primitive::Kind::kBox:
      return IntersectBox(p, origin, dir, t_min, normal);
    case Primitive::Kind::kSphere:
      return IntersectSphere(p.a, p.radius, origin, dir, t_min, normal);
    case Primitive::Kind::kCylinder:
      return IntersectCylinder(p, origin, dir, t_min, normal);
    case Primitive::Kind::kCapsule:
      return IntersectCapsule(p, origin, dir, t_min, normal);
  }
  return kInf;
}

void Geometry::BeginGroup() { groups_.push_back({primitives_.size(), primitives_.size()}); }

void Geometry::Add(const Primitive& p) {
  if (groups_.empty()) BeginGroup();
  primitives_.push_back(p);
  groups_.back().end = primitives_.size();
}

void Geometry::Clear() {
  primitives_.clear();
  groups_.clear();
}

void Geometry::Finish() {
  for (Group& g : groups_) {
    // Centre: the mean of the member bounds; radius: the farthest reach.
    Vec3 sum = Vec3::Zero();
    int bounded = 0;
    bool unbounded = false;
    for (size_t i = g.begin; i < g.end; ++i) {
      Vec3 c = Vec3::Zero();
      float r = 0;
      if (!Bound(primitives_[i], &c, &r)) {
        unbounded = true;
        break;
      }
      sum += c;
      ++bounded;
    }
    if (unbounded || bounded == 0) {
      g.radius = kInf;
      continue;
    }
    g.centre = sum / static_cast<float>(bounded);
    float radius = 0;
    for (size_t i = g.begin; i < g.end; ++i) {
      Vec3 c = Vec3::Zero();
      float r = 0;
      Bound(primitives_[i], &c, &r);
      radius = std::max(radius, (c - g.centre).norm() + r);
    }
    g.radius = radius;
  }
}

Hit Geometry::Cast(const Vec3& origin, const Vec3& dir, float t_min, float t_max) const {
  Hit hit;
  hit.t = t_max;
  for (const Group& g : groups_) {
    if (g.radius < kInf) {
      const Vec3 oc = origin - g.centre;
      const float b = oc.dot(dir);
      const float c = oc.squaredNorm() - g.radius * g.radius;
      if (c > 0 && (b > 0 || b * b < c)) continue;  // missed, or the sphere lies behind
      if (c > 0 && -b - std::sqrt(b * b - c) >= hit.t) continue;  // nearer hit already
    }
    for (size_t i = g.begin; i < g.end; ++i) {
      Vec3 n;
      const float t = Intersect(primitives_[i], origin, dir, t_min, &n);
      if (t < hit.t) {
        hit.t = t;
        hit.normal = n;
        hit.label = primitives_[i].label;
        hit.reflectivity = primitives_[i].reflectivity;
      }
    }
  }
  return hit;
}

}  // namespace pn4d::datasets
