// The ray caster against independent references: closed-form hits on simple
// shapes, and the grouped, culled Cast against a brute-force loop over every
// primitive.
#include "datasets/raycast.h"

#include <gtest/gtest.h>

#include <cmath>

#include "datasets/rng.h"

namespace pn4d::datasets {
namespace {

Primitive Sphere(const Vec3& c, float r, int label) {
  Primitive p;
  p.kind = Primitive::Kind::kSphere;
  p.a = c;
  p.radius = r;
  p.label = label;
  return p;
}

TEST(Raycast, ClosedFormHits) {
  Vec3 n;
  const Vec3 o(0, 0, 0), d(0, 0, 1);
  EXPECT_NEAR(Intersect(Sphere(Vec3(0, 0, 5), 1, 0), o, d, 0, &n), 4.0f, 1e-5);
  EXPECT_NEAR(n.z(), -1.0f, 1e-5);

  Primitive box;
  box.kind = Primitive::Kind::kBox;
  box.a = Vec3(0, 0, 3);
  box.half = Vec3(1, 1, 0.5f);
  EXPECT_NEAR(Intersect(box, o, d, 0, &n), 2.5f, 1e-5);
  // Rotated 45 degrees about x: the ray meets an edge-on face at z = 3 - sqrt(2)/2 * ...
  box.rotation = Eigen::AngleAxisf(0.78539816f, Vec3::UnitX()).toRotationMatrix();
  box.half = Vec3(1, 0.5f, 0.5f);
  EXPECT_NEAR(Intersect(box, o, d, 0, &n), 3.0f - std::sqrt(0.5f), 1e-5);

  Primitive cyl;
  cyl.kind = Primitive::Kind::kCylinder;
  cyl.a = Vec3(0, 0, 4);
  cyl.half = Vec3(0.5f, 0.5f, 1);
  EXPECT_NEAR(Intersect(cyl, o, d, 0, &n), 3.0f, 1e-5);                           // bottom cap
  EXPECT_NEAR(Intersect(cyl, Vec3(-3, 0, 4), Vec3(1, 0, 0), 0, &n), 2.5f, 1e-5);  // side

  Primitive cap;
  cap.kind = Primitive::Kind::kCapsule;
  cap.a = Vec3(-1, 0, 2);
  cap.b = Vec3(1, 0, 2);
  cap.radius = 0.25f;
  EXPECT_NEAR(Intersect(cap, o, d, 0, &n), 1.75f, 1e-5);                           // body
  EXPECT_NEAR(Intersect(cap, Vec3(-3, 0, 2), Vec3(1, 0, 0), 0, &n), 1.75f, 1e-5);  // end cap

  Primitive plane;
  plane.kind = Primitive::Kind::kPlane;
  plane.a = Vec3(0, 0, 1);
  plane.radius = 7;
  EXPECT_NEAR(Intersect(plane, o, d, 0, &n), 7.0f, 1e-5);
  EXPECT_TRUE(std::isinf(Intersect(plane, o, Vec3(1, 0, 0), 0, &n)));
}

TEST(Raycast, OcclusionReturnsTheNearestSurfaceOnly) {
  Geometry g;
  g.BeginGroup();
  g.Add(Sphere(Vec3(0, 0, 10), 1, 7));  // far
  g.BeginGroup();
  g.Add(Sphere(Vec3(0, 0, 5), 1, 3));  // near, hides the far one
  g.Finish();
  const Hit h = g.Cast(Vec3::Zero(), Vec3(0, 0, 1), 0, 100);
  EXPECT_EQ(h.label, 3);
  EXPECT_NEAR(h.t, 4.0f, 1e-5);
  EXPECT_FALSE(g.Cast(Vec3::Zero(), Vec3(1, 0, 0), 0, 100).valid());
  // A maximum range that stops short of every surface: no return.
  EXPECT_FALSE(g.Cast(Vec3::Zero(), Vec3(0, 0, 1), 0, 3).valid());
}

TEST(Raycast, GroupedCastEqualsBruteForce) {
  Rng rng(42);
  Geometry g;
  std::vector<Primitive> all;
  for (int group = 0; group < 6; ++group) {
    g.BeginGroup();
    const Vec3 centre(rng.Uniform(-1, 1), rng.Uniform(-1, 1), rng.Uniform(2, 4));
    for (int k = 0; k < 4; ++k) {
      Primitive p;
      p.label = static_cast<int>(all.size());
      const Vec3 c = centre + Vec3(rng.Uniform(-0.3f, 0.3f), rng.Uniform(-0.3f, 0.3f),
                                   rng.Uniform(-0.3f, 0.3f));
      switch (k) {
        case 0:
          p = Sphere(c, rng.Uniform(0.05f, 0.2f), p.label);
          break;
        case 1:
          p.kind = Primitive::Kind::kBox;
          p.a = c;
          p.half =
              Vec3(rng.Uniform(0.05f, 0.2f), rng.Uniform(0.05f, 0.2f), rng.Uniform(0.05f, 0.2f));
          p.rotation =
              Eigen::AngleAxisf(rng.Uniform(-3, 3), Vec3(1, 2, 3).normalized()).toRotationMatrix();
          break;
        case 2:
          p.kind = Primitive::Kind::kCylinder;
          p.a = c;
          p.half = Vec3(0.1f, 0.1f, 0.2f);
          p.rotation = Eigen::AngleAxisf(rng.Uniform(-3, 3), Vec3::UnitY()).toRotationMatrix();
          break;
        default:
          p.kind = Primitive::Kind::kCapsule;
          p.a = c;
          p.b = c + Vec3(0.2f, 0.1f, -0.1f);
          p.radius = 0.05f;
          break;
      }
      g.Add(p);
      all.push_back(p);
    }
  }
  g.Finish();
  int hits = 0;
  for (int i = 0; i < 20000; ++i) {
    const Vec3 o(rng.Uniform(-0.2f, 0.2f), rng.Uniform(-0.2f, 0.2f), 0);
    const Vec3 d = Vec3(rng.Uniform(-0.5f, 0.5f), rng.Uniform(-0.5f, 0.5f), 1).normalized();
    float best = std::numeric_limits<float>::infinity();
    int label = -1;
    for (const Primitive& p : all) {
      Vec3 n;
      const float t = Intersect(p, o, d, 0, &n);
      if (t < best) {
        best = t;
        label = p.label;
      }
    }
    const Hit h = g.Cast(o, d, 0, std::numeric_limits<float>::infinity());
    ASSERT_EQ(h.label, label) << "ray " << i;
    if (label >= 0) {
      ++hits;
      EXPECT_NEAR(h.t, best, 1e-5);
    }
  }
  EXPECT_GT(hits, 500);  // the comparison covered real hits, not only misses
}

}  // namespace
}  // namespace pn4d::datasets
