// Training configs: the shipped ones parse, and mistakes are named.
#include <gtest/gtest.h>

#include <filesystem>

#include "train/train_config.h"

namespace pn4d::train {
namespace {

constexpr const char* kMinimal = R"(
  model: "tiny"
  data { synth4d { train_episodes: 4 val_episodes: 2 } }
)";

TEST(TrainConfigTest, EveryShippedConfigParsesAndResolves) {
  int seen = 0;
  for (const auto& entry : std::filesystem::directory_iterator("config/train")) {
    if (entry.path().extension() != ".textproto") continue;
    ++seen;
    TrainConfig c;
    Status s = LoadTrainConfig(entry.path().string(), &c);
    ASSERT_TRUE(s.ok()) << s.ToString();
    ModelConfig m;
    s = ResolveModelConfig(c, 12, 6, 9, &m);
    EXPECT_TRUE(s.ok()) << entry.path() << ": " << s.ToString();
  }
  EXPECT_GT(seen, 0);
}

TEST(TrainConfigTest, DefaultsAreFilled) {
  TrainConfig c;
  ASSERT_TRUE(ParseTrainConfig(kMinimal, "t", &c).ok());
  EXPECT_EQ(c.optim().epochs(), 20);
  EXPECT_DOUBLE_EQ(c.pretrain().mask_ratio(), 0.5);
  EXPECT_EQ(c.pretrain().decoder_layers(), 4);
  EXPECT_EQ(c.threads(), 1);
}

TEST(TrainConfigTest, AnUnknownFieldIsNamedWithItsLine) {
  TrainConfig c;
  Status s = ParseTrainConfig(std::string(kMinimal) + "\noptim { learning_rate: 0.1 }\n",
                              "bad.textproto", &c);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("bad.textproto"), std::string::npos) << s.message();
  EXPECT_NE(s.message().find("learning_rate"), std::string::npos) << s.message();
  EXPECT_NE(s.message().find("line 5"), std::string::npos) << s.message();
}

TEST(TrainConfigTest, AnOutOfRangeValueNamesTheField) {
  TrainConfig c;
  Status s = ParseTrainConfig(std::string(kMinimal) + "pretrain { mask_ratio: 1.5 }", "t", &c);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("pretrain.mask_ratio"), std::string::npos) << s.message();
  s = ParseTrainConfig("model: \"tiny\"", "t", &c);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("'data'"), std::string::npos) << s.message();
}

TEST(TrainConfigTest, AugmentationKeepsTheDefaultsOfUnsetFieldsAndHonoursAZero) {
  TrainConfig c;
  Status s = ParseTrainConfig(
      "data { synth4d { train_episodes: 4 val_episodes: 2 } augment: true "
      "augmentation { jitter_sigma: 0 scale_max: 1.5 } }",
      "t", &c);
  ASSERT_TRUE(s.ok()) << s.ToString();
  const datasets::AugmentOptions defaults;
  const datasets::AugmentOptions o = AugmentOptionsOf(c.data().augmentation());
  EXPECT_FLOAT_EQ(o.jitter_sigma, 0.0f);
  EXPECT_FLOAT_EQ(o.scale_max, 1.5f);
  EXPECT_FLOAT_EQ(o.flip_probability, defaults.flip_probability);
  EXPECT_FLOAT_EQ(o.jitter_clip, defaults.jitter_clip);
  EXPECT_FLOAT_EQ(o.scale_min, defaults.scale_min);
}

TEST(TrainConfigTest, BadAugmentationAndClassWeightsNameTheField) {
  const std::pair<const char*, const char*> cases[] = {
      {"data { synth4d { train_episodes: 4 val_episodes: 2 } augmentation { flip_probability: 2 } "
       "}",
       "data.augmentation.flip_probability"},
      {"data { synth4d { train_episodes: 4 val_episodes: 2 } augmentation { jitter_sigma: -1 } }",
       "data.augmentation.jitter_sigma"},
      {"data { synth4d { train_episodes: 4 val_episodes: 2 } augmentation { scale_min: 1.3 } }",
       "scale_min <= scale_max"},
      {"data { synth4d { train_episodes: 4 val_episodes: 2 } } optim { class_weight_power: -0.5 }",
       "optim.class_weight_power"},
      {"data { synth4d { train_episodes: 4 val_episodes: 2 } } optim { ema_decay: 1 }",
       "optim.ema_decay"},
      {"data { synth4d { train_episodes: 4 val_episodes: 2 } } optim { smoothing_weight: -0.1 }",
       "optim.smoothing_weight"},
      {"data { synth4d { train_episodes: 4 val_episodes: 2 } } optim { smoothing_tau: -1 }",
       "optim.smoothing_tau"},
      {"data { synth4d { train_episodes: 4 val_episodes: 2 } } optim { "
       "smoothing_reference_frames: -1 }",
       "optim.smoothing_reference_frames"},
      {"task: TASK_ACTION_RECOGNITION data { synth4d { train_episodes: 4 val_episodes: 2 } } "
       "optim { smoothing_weight: 0.15 }",
       "0 unless task is TASK_ACTION_SEGMENTATION"},
      {"data { synth4d { train_episodes: 4 val_episodes: 2 extra_train_episodes: -1 } }",
       "data.synth4d.extra_train_episodes"},
  };
  for (const auto& [text, field] : cases) {
    TrainConfig c;
    Status s = ParseTrainConfig(text, "t", &c);
    ASSERT_FALSE(s.ok()) << text;
    EXPECT_NE(s.message().find(field), std::string::npos) << s.message();
  }
}

TEST(TrainConfigTest, TheModelIsThePresetWithTheRunsOverrides) {
  TrainConfig c;
  ASSERT_TRUE(
      ParseTrainConfig(
          std::string(kMinimal) + "layers: \"TTMM\" direction: DIRECTION_BIDIRECTIONAL", "t", &c)
          .ok());
  ModelConfig m;
  ASSERT_TRUE(ResolveModelConfig(c, 7, 0, 0, &m).ok());
  EXPECT_EQ(m.layers(), "TTMM");
  EXPECT_EQ(m.direction(), proto::DIRECTION_BIDIRECTIONAL);
  EXPECT_EQ(m.heads().action_seg_classes(), 7);
  c.set_model("no_such_preset");
  Status s = ResolveModelConfig(c, 7, 0, 0, &m);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("'model'"), std::string::npos) << s.message();
}

}  // namespace
}  // namespace pn4d::train
