// The clip head fit: a linear softmax recovers separable classes, the
// pooled features are the engine's own running means, and a fitted head
// replaces the file's tensors and marks the head trained, so that the
// engine runs it; an untrained head of any kind is not run (its outputs
// stay empty).
#include "train/clip_head.h"

#include <gtest/gtest.h>

#include <random>

#include "engine/random_model.h"
#include "tests/engine/test_util.h"

namespace pn4d::train {
namespace {

TEST(ClipHeadTest, FitsSeparableClasses) {
  // Three Gaussian blobs in 8 dimensions, well apart.
  std::mt19937 rng(3);
  std::normal_distribution<float> noise(0.0f, 0.3f);
  PooledSamples s;
  s.features = Mat(300, 8);
  for (int i = 0; i < 300; ++i) {
    const int y = i % 3;
    for (int k = 0; k < 8; ++k) s.features(i, k) = (k == y ? 2.0f : 0.0f) + noise(rng);
    s.labels.push_back(y);
  }
  ClipHead head;
  ASSERT_TRUE(FitClipHead(s, 3, {}, &head).ok());
  EXPECT_EQ(head.train_accuracy, 100.0);
  EXPECT_LT(head.train_loss, 0.1);
  // The class of a blob centre is its own.
  for (int y = 0; y < 3; ++y) {
    Vec x = Vec::Zero(8);
    x(y) = 2;
    Vec logits = head.weight * x + head.bias.transpose();
    Eigen::Index top;
    logits.maxCoeff(&top);
    EXPECT_EQ(top, y);
  }
  s.labels[5] = 7;
  EXPECT_FALSE(FitClipHead(s, 3, {}, &head).ok());
}

// Episode 4: 8 random frames of 64 points, of clip class `label`.
datasets::Episode EightFrames(int label) {
  datasets::Episode e;
  e.frames = testing::RandomSequence(8, 64, 2);
  e.clip_label = label;
  e.id = 4;
  return e;
}

TEST(ClipHeadTest, PooledFeaturesAreTheRunningMeansTheEngineSees) {
  const ModelConfig c = testing::SmallConfig("MT");
  auto model = testing::RandomModel(c);
  const datasets::Episode e = EightFrames(2);
  PooledSamples s;
  ASSERT_TRUE(PooledFeatures(*model, {e}, {0.25, 1.0}, 1, &s).ok());
  ASSERT_EQ(s.features.rows(), 2);
  EXPECT_EQ(s.labels, (std::vector<int>{2, 2}));
  OnlineSession session = model->NewSession(4);
  Vec sum = Vec::Zero(c.d_model());
  for (int t = 0; t < 8; ++t) {
    FrameOutput out;
    ASSERT_TRUE(model->Step(&session, e.frames[t].data(), 64, {}, {}, &out).ok());
    sum += out.feature;
    if (t == 1) {
      EXPECT_LT(testing::MaxRelDiff(s.features.row(0), (sum / 2).transpose()), 1e-4);
    }
  }
  EXPECT_LT(testing::MaxRelDiff(s.features.row(1), (sum / 8).transpose()), 1e-4);
}

// A head that pools the max too: the fit's features are the engine's
// running mean and max, and the engine's clip label is the fitted head's
// softmax over them.
TEST(ClipHeadTest, AMeanMaxPoolIsTheEnginesRunningMeanAndMax) {
  const ModelConfig c = testing::SmallConfig("MT");
  proto::ModelFile file = RandomModelFile(c, 9);
  EXPECT_FALSE(SetClipPool("median", &file).ok());
  ASSERT_TRUE(SetClipPool("mean-max", &file).ok());
  std::unique_ptr<Model> model;
  ASSERT_TRUE(Model::FromModelFile(file, &model).ok());
  const int d = c.d_model();
  const datasets::Episode e = EightFrames(1);
  PooledSamples s;
  ASSERT_TRUE(PooledFeatures(*model, {e}, {0.25, 1.0}, 1, &s).ok());
  ASSERT_EQ(s.features.cols(), 2 * d);
  OnlineSession session = model->NewSession(4);
  Vec sum = Vec::Zero(d), max = Vec::Constant(d, -1e30f);
  for (int t = 0; t < 8; ++t) {
    FrameOutput out;
    ASSERT_TRUE(model->Step(&session, e.frames[t].data(), 64, {}, {}, &out).ok());
    sum += out.feature;
    max = max.cwiseMax(out.feature);
    if (t == 1) {
      EXPECT_LT(testing::MaxRelDiff(s.features.row(0).head(d), (sum / 2).transpose()), 1e-4);
      EXPECT_LT(testing::MaxRelDiff(s.features.row(0).tail(d), max.transpose()), 1e-4);
    }
  }
  EXPECT_LT(testing::MaxRelDiff(s.features.row(1).tail(d), max.transpose()), 1e-4);
  // Fit on these samples (two classes' worth), write the head, and read
  // the engine's clip probabilities back.
  s.labels = {0, 1};
  ClipHead head;
  ASSERT_TRUE(FitClipHead(s, c.heads().action_rec_classes(), {}, &head).ok());
  ASSERT_TRUE(SetClipHead(head, &file).ok());
  ASSERT_TRUE(Model::FromModelFile(file, &model).ok());
  SequenceOutput seq;
  ASSERT_TRUE(model->Forward(e.frames, {}, {}, &seq, 4).ok());
  Vec logits = head.weight * s.features.row(1).transpose() + head.bias.transpose();
  Vec want = (logits.array() - logits.maxCoeff()).exp();
  want /= want.sum();
  EXPECT_LT(testing::MaxRelDiff(seq.frames.back().clip_probs, want), 1e-4);
  EXPECT_EQ(seq.frames.back().clip_label, 1);
}

TEST(ClipHeadTest, TheEngineRunsOnlyATrainedClipHead) {
  const ModelConfig c = testing::SmallConfig("MT");
  proto::ModelFile file = RandomModelFile(c, 9);
  const std::vector<PointCloud> frames = testing::RandomSequence(4, 64, 5);
  auto clip_of = [&](const proto::ModelFile& f) {
    std::unique_ptr<Model> m;
    EXPECT_TRUE(Model::FromModelFile(f, &m).ok());
    SequenceOutput out;
    EXPECT_TRUE(m->Forward(frames, {}, {}, &out, 0).ok());
    EXPECT_EQ(m->clip_head_runs(), out.clip_label >= 0);
    return out.clip_label;
  };
  EXPECT_GE(clip_of(file), 0);  // no list: every head runs
  file.mutable_metadata()->add_untrained_heads("action_rec");
  EXPECT_EQ(clip_of(file), -1);
  // A fitted head whose bias picks class 1 whatever the features.
  ClipHead head;
  head.weight = Mat::Zero(3, c.d_model());
  head.bias = RowVec::Zero(3);
  head.bias(1) = 5;
  ASSERT_TRUE(SetClipHead(head, &file).ok());
  EXPECT_TRUE(file.metadata().untrained_heads().empty());
  EXPECT_EQ(clip_of(file), 1);
  // Untrained action and point heads are not run either.
  file.mutable_metadata()->add_untrained_heads("sem_seg");
  file.mutable_metadata()->add_untrained_heads("action_seg");
  {
    std::unique_ptr<Model> m;
    ASSERT_TRUE(Model::FromModelFile(file, &m).ok());
    SequenceOutput out;
    ASSERT_TRUE(m->Forward(frames, {/*point_labels=*/true}, {}, &out, 0).ok());
    EXPECT_TRUE(out.frames[0].point_labels.empty());
    EXPECT_EQ(out.frames[0].action_label, -1);
    EXPECT_EQ(out.clip_label, 1);
  }
  // A head the file does not hold is refused by name.
  file.mutable_metadata()->add_untrained_heads("clip");
  std::unique_ptr<Model> m;
  const Status s = Model::FromModelFile(file, &m);
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.ToString().find("untrained_heads names 'clip'"), std::string::npos) << s.ToString();
}

}  // namespace
}  // namespace pn4d::train
