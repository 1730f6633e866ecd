// What tells "hold" from "carry" in Synth4D, and can it be seen at the
// points the model gets? (issue 20; docs/results.md, "Hold against carry".)
//
// Both classes follow "lift" with the object in the hand; in "carry" the
// hand moves with it, in "hold" it stays. For every ground-truth hold and
// carry frame of the held-out episodes this measures, from the frame's own
// points and their ground-truth point labels (which the model does not
// get; an upper bound on what its points carry):
//   - the object's speed: its points' centroid against k frames before;
//   - the hand's speed, the same way;
//   - the object's motion relative to the hand;
//   - the number of object points;
// at the model's 1,024 points and at a dense 16,384 (the same scripts and
// scenes, sampled denser), and for each the best single threshold between
// the two classes (balanced accuracy: the mean of the two recalls), over
// all their frames and away from the segments' first and last frames.
//
//   pn4d-hold-carry [--episodes N] [--frames T] [--lag K]
#include <CLI/CLI.hpp>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "datasets/synth4d.h"
#include "datasets/synth4d_classes.h"

namespace {

using pn4d::datasets::Episode;
using pn4d::datasets::Synth4D;
using pn4d::datasets::Synth4DConfig;

int IndexOf(const std::vector<std::string>& names, const std::string& name) {
  return static_cast<int>(std::find(names.begin(), names.end(), name) - names.begin());
}

struct Centroid {
  double x = 0, y = 0, z = 0;
  int n = 0;
};

Centroid CentroidOf(const Episode& e, int t, int label) {
  Centroid c;
  const auto& pts = e.frames[t];
  const auto& labels = e.point_labels[t];
  for (int i = 0; i < static_cast<int>(labels.size()); ++i) {
    if (labels[i] != label) continue;
    c.x += pts(i, 0);
    c.y += pts(i, 1);
    c.z += pts(i, 2);
    ++c.n;
  }
  if (c.n > 0) {
    c.x /= c.n;
    c.y /= c.n;
    c.z /= c.n;
  }
  return c;
}

double Distance(const Centroid& a, const Centroid& b) {
  return std::sqrt((a.x - b.x) * (a.x - b.x) + (a.y - b.y) * (a.y - b.y) +
                   (a.z - b.z) * (a.z - b.z));
}

// The object in the hand: of the object classes with points in this frame,
// the one whose centroid is nearest the hand's.
int HeldObject(const Episode& e, int t, int hand, const std::vector<int>& objects) {
  const Centroid h = CentroidOf(e, t, hand);
  int best = -1;
  double best_d = 1e9;
  for (int o : objects) {
    const Centroid c = CentroidOf(e, t, o);
    if (c.n == 0) continue;
    const double d = Distance(c, h);
    if (d < best_d) {
      best_d = d;
      best = o;
    }
  }
  return best;
}

struct Sample {
  bool hold = false;
  bool interior = false;  // not within 2 frames of its segment's ends
  double object_speed = 0, hand_speed = 0, relative = 0;
  int object_points = 0;
};

// The best threshold on one feature: "hold" below it. Balanced accuracy.
double BestBalancedAccuracy(std::vector<std::pair<double, bool>> v) {
  std::sort(v.begin(), v.end());
  int holds = 0, carries = 0;
  for (const auto& [x, h] : v) (h ? holds : carries)++;
  if (holds == 0 || carries == 0) return 0;
  double best = 0;
  int holds_below = 0, carries_below = 0;
  for (size_t i = 0; i <= v.size(); ++i) {
    // Threshold between v[i-1] and v[i]: holds_below of the holds are
    // called hold, carries - carries_below of the carries carry.
    const double acc = 0.5 * (static_cast<double>(holds_below) / holds +
                              static_cast<double>(carries - carries_below) / carries);
    best = std::max(best, acc);
    if (i < v.size()) (v[i].second ? holds_below : carries_below)++;
  }
  return best;
}

double Quantile(std::vector<double> v, double q) {
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  return v[static_cast<size_t>(q * (v.size() - 1))];
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app("Hold against carry in Synth4D: what separates them at 1,024 points");
  int episodes = 80, frames = 128, lag = 2;
  app.add_option("--episodes", episodes, "Held-out episodes, from 504 (seed 2026)")
      ->check(CLI::PositiveNumber);
  app.add_option("--frames", frames, "Frames per episode (T)")->check(CLI::PositiveNumber);
  app.add_option("--lag", lag, "Frames between the two centroids a speed compares")
      ->check(CLI::PositiveNumber);
  CLI11_PARSE(app, argc, argv);

  const auto& actions = pn4d::datasets::Synth4DActionNames();
  const auto& points = pn4d::datasets::Synth4DPointNames();
  const int kHold = IndexOf(actions, "hold"), kCarry = IndexOf(actions, "carry");
  const int kHand = IndexOf(points, "hand");
  std::vector<int> objects;
  for (const char* o : {"box", "cylinder", "sphere", "bottle", "mug"})
    objects.push_back(IndexOf(points, o));

  std::printf(
      "| points | frames (hold / carry) | object points, median | feature | hold: median (p10-p90) "
      "| carry: median (p10-p90) | best threshold, balanced accuracy | away from segment ends |\n");
  std::printf("|---:|---|---:|---|---|---|---:|---:|\n");
  for (int n : {1024, 16384}) {
    Synth4DConfig config;
    config.seed = 2026;
    config.frames = frames;
    config.points = n;
    std::unique_ptr<Synth4D> gen;
    if (const auto st = Synth4D::Create(config, &gen); !st.ok()) {
      std::fprintf(stderr, "pn4d-hold-carry: %s\n", st.ToString().c_str());
      return 2;
    }
    std::vector<Sample> samples;
    for (int i = 0; i < episodes; ++i) {
      Episode e;
      if (const auto st = gen->Generate(504 + i, &e); !st.ok()) {
        std::fprintf(stderr, "pn4d-hold-carry: episode %d: %s\n", 504 + i, st.ToString().c_str());
        return 2;
      }
      const int T = e.num_frames();
      for (int t = lag; t < T; ++t) {
        const int a = e.action_labels[t];
        if (a != kHold && a != kCarry) continue;
        const int obj = HeldObject(e, t, kHand, objects);
        if (obj < 0) continue;
        const Centroid o1 = CentroidOf(e, t, obj), o0 = CentroidOf(e, t - lag, obj);
        const Centroid h1 = CentroidOf(e, t, kHand), h0 = CentroidOf(e, t - lag, kHand);
        if (o0.n == 0 || h0.n == 0 || h1.n == 0) continue;
        Sample s;
        s.hold = a == kHold;
        s.interior =
            t >= 2 && t + 2 < T && e.action_labels[t - 2] == a && e.action_labels[t + 2] == a;
        s.object_speed = Distance(o1, o0) / lag;
        s.hand_speed = Distance(h1, h0) / lag;
        Centroid r1{o1.x - h1.x, o1.y - h1.y, o1.z - h1.z, 1},
            r0{o0.x - h0.x, o0.y - h0.y, o0.z - h0.z, 1};
        s.relative = Distance(r1, r0) / lag;
        s.object_points = o1.n;
        samples.push_back(s);
      }
    }
    int holds = 0, carries = 0;
    std::vector<double> obj_points;
    for (const auto& s : samples) {
      (s.hold ? holds : carries)++;
      obj_points.push_back(s.object_points);
    }
    struct Feature {
      const char* name;
      double Sample::*field;
    };
    for (const Feature& f : {Feature{"object speed (mm/frame)", &Sample::object_speed},
                             Feature{"hand speed (mm/frame)", &Sample::hand_speed},
                             Feature{"object relative to hand (mm/frame)", &Sample::relative}}) {
      std::vector<double> hv, cv;
      std::vector<std::pair<double, bool>> all, interior;
      for (const auto& s : samples) {
        const double x = 1000.0 * (s.*f.field);
        (s.hold ? hv : cv).push_back(x);
        all.emplace_back(x, s.hold);
        if (s.interior) interior.emplace_back(x, s.hold);
      }
      std::printf(
          "| %d | %d / %d | %.0f | %s | %.2f (%.2f-%.2f) | %.2f (%.2f-%.2f) | %.1f%% | %.1f%% |\n",
          n, holds, carries, Quantile(obj_points, 0.5), f.name, Quantile(hv, 0.5),
          Quantile(hv, 0.1), Quantile(hv, 0.9), Quantile(cv, 0.5), Quantile(cv, 0.1),
          Quantile(cv, 0.9), 100.0 * BestBalancedAccuracy(all),
          100.0 * BestBalancedAccuracy(interior));
    }
  }
  return 0;
}
