#include "engine/model_config.h"

#include <gtest/gtest.h>

#include "engine/session_state.h"

namespace pn4d {
namespace {

TEST(Presets, AllLoadAndValidate) {
  for (const char* name : {"tiny", "small", "paper"}) {
    ModelConfig c;
    Status s = LoadPreset(name, &c);
    ASSERT_TRUE(s.ok()) << name << ": " << s.ToString();
    EXPECT_EQ(c.name(), name);
    EXPECT_GT(OnlineFlopsPerFrame(c), 0);
  }
}

TEST(Presets, PaperMatchesThePaper) {
  ModelConfig c;
  ASSERT_TRUE(LoadPreset("paper", &c).ok());
  EXPECT_EQ(c.num_points(), 2048);
  EXPECT_EQ(c.d_model(), 1024);
  EXPECT_EQ(c.layers(), "MTMTMTMTMT");
  EXPECT_EQ(c.attention().num_heads(), 4);
  EXPECT_EQ(c.attention().head_dim(), 1024);
  EXPECT_EQ(c.attention().ffn_dim(), 4096);
  EXPECT_EQ(DtRank(c), 64);
}

TEST(ConfigText, ErrorsNameTheField) {
  ModelConfig c;
  Status s = ParseConfigText("num_points: 0 d_model: 4", "x.textproto", &c);
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("x.textproto"), std::string::npos);
  EXPECT_NE(s.message().find("'num_points'"), std::string::npos) << s.message();
  s = ParseConfigText("num_pints: 3", "y.textproto", &c);
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("num_pints"), std::string::npos) << s.message();
}

TEST(SessionState, BytesFollowFromTheConfig) {
  ModelConfig c;
  ASSERT_TRUE(LoadPreset("small", &c).ok());
  OnlineSession s(c);
  EXPECT_EQ(s.StateBytes(), OnlineSession::StateBytes(c));
  // 5 Mamba layers: d_inner 512 x (3 + 16); 5 attention layers: 2 x 32 x 256; clip pool 256.
  EXPECT_EQ(OnlineSession::StateBytes(c), 4u * (5 * 512 * 19 + 5 * 2 * 32 * 256 + 256));
}

}  // namespace
}  // namespace pn4d
