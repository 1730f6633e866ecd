// Synth4D's contract: determinism, shapes and label ranges, the scripts'
// action order, the task filter, LiDAR mode, and the property the data
// exists for: frames of the two members of a mirrored pair can be
// (near-)identical point sets, so a single frame cannot tell them apart.
#include "datasets/synth4d.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <limits>
#include <set>

#include "datasets/synth4d_scene.h"
#include "datasets/synth4d_script.h"

namespace pn4d::datasets {
namespace {

std::unique_ptr<Synth4D> Make(const Synth4DConfig& c) {
  std::unique_ptr<Synth4D> g;
  const Status s = Synth4D::Create(c, &g);
  EXPECT_TRUE(s.ok()) << s.ToString();
  return g;
}

Synth4DConfig Clean(std::vector<std::string> tasks) {
  Synth4DConfig c;
  c.seed = 7;
  c.frames = 48;
  c.points = 512;
  c.depth_noise_m = 0;
  c.dropout = 0;
  c.outliers = 0;
  c.tasks = std::move(tasks);
  return c;
}

// Symmetric mean nearest-neighbour distance, by brute force.
double Chamfer(const PointCloud& a, const PointCloud& b) {
  auto one_way = [](const PointCloud& x, const PointCloud& y) {
    double sum = 0;
    for (Eigen::Index i = 0; i < x.rows(); ++i) {
      float best = std::numeric_limits<float>::infinity();
      for (Eigen::Index j = 0; j < y.rows(); ++j)
        best = std::min(best, (y.row(j) - x.row(i)).squaredNorm());
      sum += std::sqrt(best);
    }
    return sum / static_cast<double>(x.rows());
  };
  return 0.5 * (one_way(a, b) + one_way(b, a));
}

// A plain loop: GCC 12 warns falsely on Eigen's AVX-512 max reduction.
float MaxAbs(const PointCloud& p) {
  float m = 0;
  for (Eigen::Index i = 0; i < p.size(); ++i) m = std::max(m, std::abs(p.data()[i]));
  return m;
}

std::vector<int> FramesOf(const Episode& e, int action) {
  std::vector<int> out;
  for (int f = 0; f < e.num_frames(); ++f) {
    if (e.action_labels[f] == action) out.push_back(f);
  }
  return out;
}

TEST(Synth4D, SameSeedSameEpisode) {
  Synth4DConfig c;
  c.seed = 3;
  c.frames = 24;
  auto g = Make(c);
  Episode a, b, other;
  ASSERT_TRUE(g->Generate(5, &a).ok());
  ASSERT_TRUE(g->Generate(5, &b).ok());
  ASSERT_TRUE(g->Generate(6, &other).ok());
  ASSERT_EQ(a.num_frames(), 24);
  for (int f = 0; f < 24; ++f) EXPECT_EQ(a.frames[f], b.frames[f]);
  EXPECT_EQ(a.action_labels, b.action_labels);
  EXPECT_EQ(a.point_labels, b.point_labels);
  EXPECT_NE(a.frames[0], other.frames[0]);
  // Another generator with the same config agrees (no hidden state).
  Episode c2;
  ASSERT_TRUE(Make(c)->Generate(5, &c2).ok());
  EXPECT_EQ(a.frames[10], c2.frames[10]);
}

TEST(Synth4D, ShapesLabelsAndScale) {
  Synth4DConfig c;
  c.frames = 32;
  c.points = 1024;
  auto g = Make(c);
  const ClassNames names = g->classes();
  EXPECT_EQ(names.action.size(), static_cast<size_t>(kNumActions));
  EXPECT_EQ(names.clip.size(), static_cast<size_t>(kNumTasks));
  EXPECT_EQ(names.point.size(), static_cast<size_t>(kNumPointClasses));
  for (int i = 0; i < 12; ++i) {
    Episode e;
    ASSERT_TRUE(g->Generate(i, &e).ok());
    ASSERT_TRUE(e.Validate(names).ok()) << e.Validate(names).ToString();
    ASSERT_EQ(e.num_frames(), 32);
    ASSERT_TRUE(e.has_point_labels());
    EXPECT_GE(e.clip_label, 0);
    for (int f = 0; f < 32; ++f) {
      ASSERT_EQ(e.frames[f].rows(), 1024);
      EXPECT_TRUE(e.frames[f].allFinite());
      // Metres, within a 2 m box around the table.
      EXPECT_LT(MaxAbs(e.frames[f]), 1.0f);
      EXPECT_TRUE(e.centers.row(f).isApprox(e.frames[f].colwise().mean(), 1e-5f));
      const auto& labels = e.point_labels[f];
      EXPECT_GT(std::count(labels.begin(), labels.end(), kTable), 100);
    }
    // The hand is seen in most frames, the target object in some.
    int hand_frames = 0;
    for (int f = 0; f < 32; ++f) {
      hand_frames += std::count(e.point_labels[f].begin(), e.point_labels[f].end(), kHand) > 10;
    }
    EXPECT_GE(hand_frames, 20) << "episode " << i;
  }
}

TEST(Synth4D, ScriptsFollowTheirTaskAndCoverEveryClass) {
  Synth4DConfig c;
  c.frames = 64;
  c.points = 64;
  auto g = Make(c);
  std::set<int> actions, tasks;
  for (int i = 0; i < 60; ++i) {
    Episode e;
    ASSERT_TRUE(g->Generate(i, &e).ok());
    tasks.insert(e.clip_label);
    std::vector<int> order;
    for (int a : e.action_labels) {
      actions.insert(a);
      if (order.empty() || order.back() != a) order.push_back(a);
    }
    EXPECT_EQ(order.front(), kIdle);
    EXPECT_EQ(order.back(), kIdle);
    if (e.clip_label == kPickAndPlace) {
      EXPECT_EQ(order, (std::vector<int>{kIdle, kReach, kGrasp, kLift, kCarry, kPlace, kRelease,
                                         kRetract, kIdle}));
    }
    if (e.clip_label == kPushTask) {
      EXPECT_EQ(order, (std::vector<int>{kIdle, kReach, kPush, kRetract, kIdle}));
    }
  }
  EXPECT_EQ(actions.size(), static_cast<size_t>(kNumActions));
  EXPECT_EQ(tasks.size(), static_cast<size_t>(kNumTasks));
}

TEST(Synth4D, ShortestEpisodesGiveEveryActionOneFrame) {
  Synth4DConfig c;
  c.frames = 9;  // the longest script has 9 actions
  c.points = 16;
  auto g = Make(c);
  for (int i = 0; i < 30; ++i) {
    Episode e;
    ASSERT_TRUE(g->Generate(i, &e).ok());
    ASSERT_TRUE(e.Validate(g->classes()).ok()) << e.Validate(g->classes()).ToString();
    ASSERT_EQ(e.action_labels.size(), 9u);
  }
}

// A held object moves rigidly with the hand: from the end of grasp to the
// start of release its offset from the palm does not change (and the hand
// does move), for every task that holds something.
TEST(Synth4DScript, HeldObjectMovesWithTheHand) {
  for (int task : {kPickAndPlace, kStack, kRotateTask, kInspect}) {
    for (uint64_t seed = 0; seed < 8; ++seed) {
      Rng scene_rng(seed), script_rng(seed + 100);
      const Scene scene = SampleScene(scene_rng, 2);
      const PlannedEpisode plan = PlanEpisode(scene, task, 96, 15, script_rng);
      int first = -1, last = -1;
      for (int f = 0; f < 96; ++f) {
        const int a = plan.actions[f];
        if (a == kLift || a == kCarry || a == kHold || a == kPlace || a == kRotate) {
          if (first < 0) first = f;
          last = f;
        }
      }
      ASSERT_GE(first, 0);
      const auto& s0 = plan.states[first];
      const Vec3 offset0 = s0.objects[0].position - s0.hand_position;
      float travel = 0, turn = 0;
      for (int f = first; f <= last; ++f) {
        const auto& s = plan.states[f];
        // In the hand's frame: rotate the offset back by the hand's turn.
        const float dyaw = s.hand_yaw - s0.hand_yaw;
        const Vec3 offset = Eigen::AngleAxisf(-dyaw, Vec3::UnitZ()).toRotationMatrix() *
                            (s.objects[0].position - s.hand_position);
        EXPECT_LT((offset - offset0).norm(), 1e-4f) << "task " << task << " frame " << f;
        EXPECT_NEAR(s.objects[0].yaw - s0.objects[0].yaw, dyaw, 1e-5f);
        travel = std::max(travel, (s.hand_position - s0.hand_position).norm());
        turn = std::max(turn, std::abs(dyaw));
      }
      EXPECT_GT(std::max(travel, turn), 0.05f) << "task " << task;
      // The objects not held stay where they were.
      for (size_t k = 1; k < scene.objects.size(); ++k) {
        EXPECT_EQ(plan.states[last].objects[k].position, scene.objects[k].position);
      }
    }
  }
}

TEST(Synth4D, TaskFilter) {
  Synth4DConfig c;
  c.frames = 16;
  c.points = 32;
  c.tasks = {"pull", "rotate"};
  auto g = Make(c);
  for (int i = 0; i < 10; ++i) {
    Episode e;
    ASSERT_TRUE(g->Generate(i, &e).ok());
    EXPECT_TRUE(e.clip_label == kPullTask || e.clip_label == kRotateTask);
  }
  c.tasks = {"juggle"};
  std::unique_ptr<Synth4D> bad;
  const Status s = Synth4D::Create(c, &bad);
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("unknown task 'juggle'"), std::string::npos);
}

TEST(Synth4D, RejectsBadConfig) {
  Synth4DConfig c;
  c.frames = 4;
  std::unique_ptr<Synth4D> g;
  Status s = Synth4D::Create(c, &g);
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("frames is 4, expected [9, 100000]"), std::string::npos)
      << s.message();
  c = Synth4DConfig();
  c.points = 0;  // only LiDAR may keep a variable count
  EXPECT_FALSE(Synth4D::Create(c, &g).ok());
  c.dropout = 2;
  EXPECT_FALSE(Synth4D::Create(c, &g).ok());
}

// Within one inspect episode (the object is put back where it was), the
// second member of each pair retraces the first: reach/retract,
// grasp/release and lift/place pass through the same states in reverse.
TEST(Synth4D, MirroredPairsGiveNearIdenticalFrames) {
  auto g = Make(Clean({"inspect"}));
  const std::pair<int, int> pairs[] = {{kReach, kRetract}, {kGrasp, kRelease}, {kLift, kPlace}};
  int exact[3] = {0, 0, 0};
  for (int i = 0; i < 16; ++i) {
    Episode e;
    ASSERT_TRUE(g->Generate(i, &e).ok());
    for (int p = 0; p < 3; ++p) {
      const std::vector<int> first = FramesOf(e, pairs[p].first);
      const std::vector<int> second = FramesOf(e, pairs[p].second);
      ASSERT_FALSE(first.empty());
      ASSERT_FALSE(second.empty());
      double nearest = std::numeric_limits<double>::infinity();
      for (int a : first) {
        for (int b : second) nearest = std::min(nearest, Chamfer(e.frames[a], e.frames[b]));
      }
      // A frame of the other action is closer than the action's own motion
      // moves in one frame (or than 2 mm, for near-static grasp frames).
      double step = 0;
      for (size_t k = 1; k < first.size(); ++k) {
        step = std::max(step, Chamfer(e.frames[first[k - 1]], e.frames[first[k]]));
      }
      EXPECT_LE(nearest, std::max(step, 0.002)) << "episode " << i << " pair " << p;
      if (nearest < 1e-6) ++exact[p];
    }
  }
  // And sometimes the two are the very same point set.
  for (int p = 0; p < 3; ++p) EXPECT_GT(exact[p], 0) << "pair " << p;
}

// Push and pull of the same scene start from the same contact: their first
// frames are near-identical though the object then moves opposite ways.
TEST(Synth4D, PushAndPullStartTheSame) {
  auto push = Make(Clean({"push"}));
  auto pull = Make(Clean({"pull"}));
  for (int i = 0; i < 6; ++i) {
    Episode a, b;
    ASSERT_TRUE(push->Generate(i, &a).ok());
    ASSERT_TRUE(pull->Generate(i, &b).ok());
    const std::vector<int> fa = FramesOf(a, kPush), fb = FramesOf(b, kPull);
    ASSERT_GT(fa.size(), 2u);
    ASSERT_GT(fb.size(), 2u);
    const double start = Chamfer(a.frames[fa.front()], b.frames[fb.front()]);
    const double travel = Chamfer(a.frames[fa.front()], a.frames[fa.back()]);
    EXPECT_LT(start, 0.002) << "episode " << i;
    EXPECT_GT(travel, 3 * start) << "episode " << i;
  }
}

TEST(Synth4D, SensorNoiseDropoutAndOutliersChangeFrames) {
  Synth4DConfig clean = Clean({"push"});
  Synth4DConfig noisy = clean;
  noisy.depth_noise_m = 0.004f;
  noisy.outliers = 0.05f;
  Episode a, b;
  ASSERT_TRUE(Make(clean)->Generate(0, &a).ok());
  ASSERT_TRUE(Make(noisy)->Generate(0, &b).ok());
  const double d = Chamfer(a.frames[0], b.frames[0]);
  EXPECT_GT(d, 0.0005);
  EXPECT_LT(d, 0.03);
  // Outliers are labelled background; with 5% of them the share of
  // background points rises.
  const auto bg = [](const Episode& e) {
    return std::count(e.point_labels[0].begin(), e.point_labels[0].end(), kBackground);
  };
  EXPECT_GT(bg(b), bg(a) + 10);
}

TEST(Synth4D, LidarModeGivesDenseSweepsWithFields) {
  Synth4DConfig c;
  c.sensor = SensorMode::kLidar;
  c.points = 0;
  c.frames = 9;
  auto g = Make(c);
  Episode e;
  ASSERT_TRUE(g->Generate(0, &e).ok());
  ASSERT_EQ(e.lidar.size(), 9u);
  ASSERT_TRUE(e.Validate(g->classes()).ok()) << e.Validate(g->classes()).ToString();
  for (int f = 0; f < 9; ++f) {
    const Eigen::Index n = e.frames[f].rows();
    EXPECT_GE(n, 50000);
    EXPECT_LE(n, 130000);
    const LidarFields& l = e.lidar[f];
    ASSERT_EQ(l.intensity.size(), static_cast<size_t>(n));
    ASSERT_EQ(l.ring.size(), static_cast<size_t>(n));
    ASSERT_EQ(l.time.size(), static_cast<size_t>(n));
    EXPECT_LT(*std::max_element(l.ring.begin(), l.ring.end()), c.lidar_rings);
    EXPECT_GE(*std::min_element(l.time.begin(), l.time.end()), 0.0f);
    EXPECT_LT(*std::max_element(l.time.begin(), l.time.end()), 0.1f);
    EXPECT_GE(*std::min_element(l.intensity.begin(), l.intensity.end()), 0.0f);
    EXPECT_LE(*std::max_element(l.intensity.begin(), l.intensity.end()), 1.0f);
  }
  // A fixed N in LiDAR mode subsamples the sweep.
  c.points = 4096;
  ASSERT_TRUE(Make(c)->Generate(0, &e).ok());
  EXPECT_EQ(e.frames[0].rows(), 4096);
  EXPECT_EQ(e.lidar[0].ring.size(), 4096u);
}

}  // namespace
}  // namespace pn4d::datasets
