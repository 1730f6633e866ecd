// The Synth4D splits by episode index: extra training episodes come after
// the test range, so validation and test are those of a run without them.
#include <gtest/gtest.h>

#include "datasets/synth4d.h"
#include "train/dataset.h"

namespace pn4d::train {
namespace {

std::vector<int64_t> Ids(const std::vector<datasets::Episode>& v) {
  std::vector<int64_t> ids;
  for (const auto& e : v) ids.push_back(e.id);
  return ids;
}

TEST(DatasetTest, ExtraTrainingEpisodesFollowTheTestRange) {
  proto::DataConfig config;
  auto* s = config.mutable_synth4d();
  s->set_seed(7);
  s->set_frames(16);
  s->set_points(64);
  s->set_train_episodes(2);
  s->set_val_episodes(1);
  s->set_test_episodes(1);
  DataSplits without;
  Status status = LoadSplits(config, 64, 2, {}, &without);
  ASSERT_TRUE(status.ok()) << status.ToString();
  s->set_extra_train_episodes(2);
  DataSplits with;
  ASSERT_TRUE(LoadSplits(config, 64, 2, {}, &with).ok());

  EXPECT_EQ(Ids(without.train), (std::vector<int64_t>{0, 1}));
  EXPECT_EQ(Ids(with.train), (std::vector<int64_t>{0, 1, 4, 5}));
  EXPECT_EQ(Ids(with.val), Ids(without.val));
  EXPECT_EQ(Ids(with.test), Ids(without.test));
  EXPECT_EQ(Ids(with.val), (std::vector<int64_t>{2}));
  EXPECT_EQ(Ids(with.test), (std::vector<int64_t>{3}));
  EXPECT_EQ(with.val[0].frames[3], without.val[0].frames[3]);
  EXPECT_NE(with.description.find("extra train [4, 6)"), std::string::npos) << with.description;

  // The extra episodes are the generator's episodes of those indices.
  datasets::Synth4DConfig sc;
  sc.seed = 7;
  sc.frames = 16;
  sc.points = 64;
  std::unique_ptr<datasets::Synth4D> gen;
  ASSERT_TRUE(datasets::Synth4D::Create(sc, &gen).ok());
  datasets::Episode e;
  ASSERT_TRUE(gen->Generate(5, &e).ok());
  EXPECT_EQ(with.train[3].frames[5], e.frames[5]);
  EXPECT_EQ(with.train[3].action_labels, e.action_labels);
}

}  // namespace
}  // namespace pn4d::train
