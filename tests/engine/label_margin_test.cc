// The label hysteresis of a causal model (Model::label_margin,
// docs/design/engine.md "The published label"): the published label against
// a brute-force filter over the head's own probabilities, the same through
// Step, StepBatch and Forward, and carried by a session's snapshot.
#include <gtest/gtest.h>

#include <vector>

#include "engine/model_file.h"
#include "engine/random_model.h"
#include "tests/engine/test_util.h"

namespace pn4d {
namespace {

constexpr int kPoints = 60;

// The rule, written out: keep the label published for the frame before
// unless this frame's arg max beats it by at least `margin`.
std::vector<int> BruteForce(const std::vector<Vec>& probs, double margin) {
  std::vector<int> out;
  for (const Vec& p : probs) {
    Eigen::Index top;
    p.maxCoeff(&top);
    int label = static_cast<int>(top);
    if (!out.empty() && p(top) - p(out.back()) < margin) label = out.back();
    out.push_back(label);
  }
  return out;
}

std::vector<FrameOutput> StepAll(const Model& m, const std::vector<PointCloud>& seq) {
  OnlineSession s = m.NewSession(11);
  std::vector<FrameOutput> out;
  for (const auto& f : seq) {
    FrameOutput o;
    EXPECT_TRUE(m.Step(&s, f.data(), kPoints, {}, {}, &o).ok());
    out.push_back(o);
  }
  return out;
}

std::unique_ptr<Model> WithMargin(const ModelConfig& c, double margin) {
  LoadOptions options;
  options.label_margin = margin;
  return testing::RandomModel(c, 8, options);
}

// Frames unlike each other (independent clouds at scales from 0.2 to 2), so
// that even a random model's arg max changes from frame to frame.
std::vector<PointCloud> Frames() {
  std::vector<PointCloud> seq;
  for (int t = 0; t < 40; ++t) {
    seq.push_back(testing::RandomCloud(kPoints, 500 + t, 0.2f + 0.45f * static_cast<float>(t % 5)));
  }
  return seq;
}

// A margin at which this model and sequence both hold labels and switch
// them: the median gap between a frame's arg max and the arg max before.
struct Scenario {
  ModelConfig config = testing::SmallConfig("MTMT", 4);
  std::vector<PointCloud> seq = Frames();
  std::vector<FrameOutput> raw;
  double margin = 0;
  Scenario() {
    raw = StepAll(*WithMargin(config, 0), seq);
    std::vector<float> gaps;
    for (size_t t = 1; t < raw.size(); ++t) {
      if (raw[t].action_label != raw[t - 1].action_label) {
        gaps.push_back(raw[t].action_probs(raw[t].action_label) -
                       raw[t].action_probs(raw[t - 1].action_label));
      }
    }
    std::sort(gaps.begin(), gaps.end());
    EXPECT_GE(gaps.size(), 6u) << "the raw labels must change for the test to mean anything";
    if (!gaps.empty()) margin = gaps[gaps.size() / 2];
  }
};

TEST(LabelMargin, ThePublishedLabelIsTheBruteForceFilterOfTheHeadsOwnProbabilities) {
  Scenario s;
  for (double margin : {0.0, s.margin / 2, s.margin, 2 * s.margin}) {
    auto model = WithMargin(s.config, margin);
    EXPECT_EQ(model->label_margin(), margin);
    const std::vector<FrameOutput> got = StepAll(*model, s.seq);
    std::vector<Vec> probs;
    for (size_t t = 0; t < got.size(); ++t) {
      EXPECT_EQ(got[t].action_probs, s.raw[t].action_probs) << "margin " << margin << " t " << t;
      probs.push_back(got[t].action_probs);
    }
    const std::vector<int> want = BruteForce(probs, margin);
    int held = 0, switched = 0;
    for (size_t t = 0; t < got.size(); ++t) {
      EXPECT_EQ(got[t].action_label, want[t]) << "margin " << margin << " t " << t;
      held += got[t].action_label != s.raw[t].action_label;
      switched += t > 0 && got[t].action_label != got[t - 1].action_label;
    }
    if (margin == 0) {
      EXPECT_EQ(held, 0);
    } else if (margin == s.margin) {
      // The test can fail only if the filter does something here.
      EXPECT_GT(held, 0);
      EXPECT_GT(switched, 0);
    }
  }
}

TEST(LabelMargin, StepBatchAndForwardPublishTheLabelsStepDoes) {
  Scenario s;
  auto model = WithMargin(s.config, s.margin);
  const std::vector<FrameOutput> step = StepAll(*model, s.seq);
  SequenceOutput forward;
  ASSERT_TRUE(model->Forward(s.seq, {}, {}, &forward, 11).ok());
  ASSERT_EQ(forward.frames.size(), step.size());
  for (size_t t = 0; t < step.size(); ++t) {
    EXPECT_EQ(forward.frames[t].action_label, step[t].action_label) << "t " << t;
  }
  // Three streams at different positions, stepped together.
  std::vector<OnlineSession> sessions(3, model->NewSession(11));
  const std::vector<size_t> start = {0, 5, 13};
  for (size_t i = 0; i < sessions.size(); ++i) {
    for (size_t t = 0; t < start[i]; ++t) {
      FrameOutput o;
      ASSERT_TRUE(model->Step(&sessions[i], s.seq[t].data(), kPoints, {}, {}, &o).ok());
    }
  }
  for (size_t k = 0; k + start.back() < s.seq.size(); ++k) {
    std::vector<FrameOutput> outs(sessions.size());
    std::vector<BatchedFrame> batch;
    for (size_t i = 0; i < sessions.size(); ++i) {
      batch.push_back({&sessions[i], s.seq[start[i] + k].data(), kPoints, {}, &outs[i], {}});
    }
    ASSERT_TRUE(model->StepBatch(batch, {}).ok());
    for (size_t i = 0; i < sessions.size(); ++i) {
      EXPECT_EQ(outs[i].action_label, step[start[i] + k].action_label)
          << "stream " << i << " frame " << start[i] + k;
    }
  }
}

TEST(LabelMargin, ASnapshotCarriesThePublishedLabel) {
  Scenario s;
  auto model = WithMargin(s.config, s.margin);
  const std::vector<FrameOutput> want = StepAll(*model, s.seq);
  int cuts_while_held = 0;
  for (size_t cut = 1; cut < s.seq.size(); ++cut) {
    OnlineSession first = model->NewSession(11);
    for (size_t t = 0; t < cut; ++t) {
      FrameOutput o;
      ASSERT_TRUE(model->Step(&first, s.seq[t].data(), kPoints, {}, {}, &o).ok());
    }
    EXPECT_EQ(first.action_label(), want[cut - 1].action_label);
    cuts_while_held += want[cut - 1].action_label != s.raw[cut - 1].action_label;
    OnlineSession restored = model->NewSession(0);
    ASSERT_TRUE(restored.Deserialize(first.Serialize()).ok());
    for (size_t t = cut; t < s.seq.size(); ++t) {
      FrameOutput o;
      ASSERT_TRUE(model->Step(&restored, s.seq[t].data(), kPoints, {}, {}, &o).ok());
      EXPECT_EQ(o.action_label, want[t].action_label) << "cut " << cut << " t " << t;
    }
  }
  // Some cut fell where the published label was not the arg max, where a
  // snapshot without it would restart the filter from the wrong label.
  EXPECT_GT(cuts_while_held, 0);
}

TEST(LabelMargin, ASnapshotFromBeforeTheLabelWasKeptStartsTheFilterAfresh) {
  Scenario s;
  auto model = WithMargin(s.config, s.margin);
  OnlineSession first = model->NewSession(11);
  for (int t = 0; t < 6; ++t) {
    FrameOutput o;
    ASSERT_TRUE(model->Step(&first, s.seq[t].data(), kPoints, {}, {}, &o).ok());
  }
  // A PN4DSES1 snapshot is a PN4DSES2 one without the clip max and the label.
  std::string v1 = first.Serialize();
  ASSERT_EQ(v1.substr(0, 8), "PN4DSES2");
  v1[7] = '1';
  v1.resize(v1.size() - 8 - 16);  // the label, and the 1 x 0 clip max of a mean-pooled head
  OnlineSession restored = model->NewSession(0);
  ASSERT_TRUE(restored.Deserialize(v1).ok());
  EXPECT_EQ(restored.frames_seen(), 6);
  EXPECT_EQ(restored.action_label(), -1);
  // A PN4DSES2 snapshot cut short of its label is corrupt, not a PN4DSES1.
  std::string cut = first.Serialize();
  cut.resize(cut.size() - 8);
  const Status st = restored.Deserialize(cut);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message().find("published label"), std::string::npos) << st.message();
}

TEST(LabelMargin, RefusesAMarginOutsideZeroToOneAndOnABidirectionalModel) {
  const ModelConfig causal = testing::SmallConfig("MT");
  std::unique_ptr<Model> m;
  for (double bad : {1.0, 1.5}) {
    LoadOptions options;
    options.label_margin = bad;
    const Status st = Model::FromModelFile(RandomModelFile(causal, 1), &m, options);
    EXPECT_FALSE(st.ok()) << bad;
    EXPECT_NE(st.message().find("expected a probability margin in [0, 1)"), std::string::npos)
        << st.message();
  }
  proto::ModelFile file = RandomModelFile(causal, 1);
  file.mutable_metadata()->set_label_margin(-0.2);
  Status st = Model::FromModelFile(file, &m);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message().find("metadata.label_margin"), std::string::npos) << st.message();
  // An option of 0 turns the file's margin off.
  file.mutable_metadata()->set_label_margin(0.3);
  LoadOptions off;
  off.label_margin = 0;
  ASSERT_TRUE(Model::FromModelFile(file, &m, off).ok());
  EXPECT_EQ(m->label_margin(), 0);
  ASSERT_TRUE(Model::FromModelFile(file, &m).ok());
  EXPECT_FLOAT_EQ(m->label_margin(), 0.3);

  proto::ModelFile offline =
      RandomModelFile(testing::SmallConfig("MT", 4, proto::DIRECTION_BIDIRECTIONAL), 1);
  offline.mutable_metadata()->set_label_margin(0.3);
  st = Model::FromModelFile(offline, &m);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message().find("causal (online) models"), std::string::npos) << st.message();
}

}  // namespace
}  // namespace pn4d
