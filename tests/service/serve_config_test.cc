#include "service/serve_config.h"

#include <gtest/gtest.h>

#include "engine/random_model.h"
#include "tests/engine/test_util.h"
#include "wire/qos.h"

namespace pn4d::service {
namespace {

Status ParseFillValidate(const std::string& text, proto::ServeConfig* c) {
  PN4D_RETURN_IF_ERROR(ParseServeConfig(text, "test", c));
  FillServeDefaults(c);
  return ValidateServeConfig(*c);
}

TEST(ServeConfig, ShippedConfigIsValidAndDocumentsTheDefaults) {
  proto::ServeConfig shipped;
  ASSERT_TRUE(LoadServeConfig("config/serve.textproto", &shipped).ok());
  FillServeDefaults(&shipped);
  const Status st = ValidateServeConfig(shipped);
  ASSERT_TRUE(st.ok()) << st.ToString();
  // The shipped file states every default: filling defaults into a bare
  // config with the same model gives the same pipeline and batch settings.
  proto::ServeConfig bare;
  bare.set_model(shipped.model());
  FillServeDefaults(&bare);
  EXPECT_EQ(bare.pipeline().DebugString(), shipped.pipeline().DebugString());
  EXPECT_EQ(bare.batch().DebugString(), shipped.batch().DebugString());
  EXPECT_EQ(bare.telemetry_period_ms(), shipped.telemetry_period_ms());
  EXPECT_EQ(bare.drain_timeout_ms(), shipped.drain_timeout_ms());
  EXPECT_EQ(bare.input_qos().DebugString(), shipped.input_qos().DebugString());
  EXPECT_EQ(bare.labels_qos().DebugString(), shipped.labels_qos().DebugString());
  EXPECT_EQ(bare.telemetry_qos().DebugString(), shipped.telemetry_qos().DebugString());
  EXPECT_EQ(bare.fleet().DebugString(), shipped.fleet().DebugString());
  EXPECT_EQ(bare.metrics().DebugString(), shipped.metrics().DebugString());
}

// The online model publishes through its file's label hysteresis unless
// pipeline.label_filter turns it off; the offline one never has one.
TEST(ServeConfig, TheLabelFilterDecidesTheOnlineModelsMargin) {
  proto::ServeConfig c;
  ASSERT_TRUE(ParseFillValidate("model: \"m.pn4d\"", &c).ok());
  EXPECT_EQ(c.pipeline().label_filter(), proto::LABEL_FILTER_MODEL);
  proto::ModelFile file = RandomModelFile(pn4d::testing::SmallConfig("MT"), 3);
  file.mutable_metadata()->set_label_margin(0.3);
  std::unique_ptr<Model> m;
  ASSERT_TRUE(Model::FromModelFile(file, &m, ModelLoadOptions(c, true)).ok());
  EXPECT_FLOAT_EQ(m->label_margin(), 0.3);
  EXPECT_EQ(ModelLoadOptions(c, true).precision, Precision::kFp32);

  ASSERT_TRUE(ParseFillValidate("model: \"m.pn4d\" precision: PRECISION_BF16 "
                                "pipeline { label_filter: LABEL_FILTER_NONE }",
                                &c)
                  .ok());
  LoadOptions online = ModelLoadOptions(c, true);
  EXPECT_EQ(online.precision, Precision::kBf16);
  online.precision = Precision::kFp32;  // whatever this CPU has
  ASSERT_TRUE(Model::FromModelFile(file, &m, online).ok());
  EXPECT_EQ(m->label_margin(), 0);
  // The offline model's options never set a margin of their own.
  EXPECT_LT(ModelLoadOptions(c, false).label_margin, 0);
  EXPECT_EQ(ModelLoadOptions(c, false).precision, Precision::kBf16);
}

TEST(ServeConfig, MetricsOffByDefaultAndChecked) {
  proto::ServeConfig c;
  ASSERT_TRUE(ParseFillValidate("model: \"m\"", &c).ok());
  EXPECT_EQ(c.metrics().port(), 0);  // off
  EXPECT_EQ(c.metrics().address(), "0.0.0.0");
  ASSERT_TRUE(
      ParseFillValidate("model: \"m\" metrics { port: 9464 address: \"127.0.0.1\" }", &c).ok());
  Status st = ParseFillValidate("model: \"m\" metrics { port: 70000 }", &c);
  EXPECT_NE(st.message().find("metrics.port"), std::string::npos) << st.message();
  st = ParseFillValidate("model: \"m\" metrics { port: 9464 address: \"localhost\" }", &c);
  EXPECT_NE(st.message().find("metrics.address: 'localhost', expected an IPv4 address"),
            std::string::npos)
      << st.message();
}

TEST(ServeConfig, FleetDefaultsAndLimits) {
  proto::ServeConfig c;
  ASSERT_TRUE(
      ParseFillValidate("model: \"m\" service_id: \"box-3\" fleet { enabled: true }", &c).ok());
  EXPECT_EQ(c.fleet().replica_id(), "box-3");  // the service id names the replica
  EXPECT_EQ(c.fleet().lease_ms(), 1000);
  EXPECT_EQ(c.fleet().settle_ms(), 1000);  // the lease
  // Long enough to hear a robot's next DDS announcement (every 3 s at Fast
  // DDS's default lease) before taking streams from serving replicas.
  EXPECT_EQ(c.fleet().join_discovery_ms(), 3500);
  EXPECT_EQ(c.fleet().replication(), 1);
  EXPECT_EQ(c.fleet().snapshot_every_frames(), 64);
  EXPECT_EQ(c.fleet().standby_retain_frames(), 128);
  // A warm standby needs no snapshots.
  ASSERT_TRUE(ParseFillValidate("model: \"m\" fleet { replication: 2 }", &c).ok());
  EXPECT_EQ(c.fleet().snapshot_every_frames(), -1);
  Status st = ParseFillValidate("model: \"m\" fleet { replication: 3 }", &c);
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message().find("fleet.replication: 3, expected 1 (one replica per stream) or 2"),
            std::string::npos)
      << st.message();
  st = ParseFillValidate("model: \"m\" fleet { lease_ms: 10 }", &c);
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message().find("fleet.lease_ms: 10, expected 100..600000"), std::string::npos)
      << st.message();
  st = ParseFillValidate("model: \"m\" fleet { replica_id: \"r\\n1\" }", &c);
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message().find("fleet.replica_id: byte 1 is 0x0a, expected printable ASCII"),
            std::string::npos)
      << st.message();
  // "*" addresses every replica in the fleet's notices.
  st = ParseFillValidate("model: \"m\" fleet { replica_id: \"*\" }", &c);
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message().find("fleet.replica_id: \"*\" addresses every replica"), std::string::npos)
      << st.message();
  // Rendezvous unless asked; the balanced assignment at replication 1 only.
  ASSERT_TRUE(ParseFillValidate("model: \"m\" fleet { enabled: true }", &c).ok());
  EXPECT_EQ(c.fleet().assignment(), proto::ASSIGNMENT_RENDEZVOUS);
  ASSERT_TRUE(ParseFillValidate("model: \"m\" fleet { assignment: ASSIGNMENT_BALANCED }", &c).ok());
  st = ParseFillValidate("model: \"m\" fleet { assignment: ASSIGNMENT_BALANCED replication: 2 }",
                         &c);
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message().find("ASSIGNMENT_BALANCED with replication 2; the balanced assignment "
                              "is built for replication 1 only"),
            std::string::npos)
      << st.message();
}

TEST(ServeConfig, SampleBoundLimitsHaveDefaultsAndRanges) {
  proto::ServeConfig c;
  ASSERT_TRUE(ParseFillValidate("model: \"m\"", &c).ok());
  EXPECT_EQ(c.pipeline().max_point_step(), 64);
  EXPECT_EQ(c.batch().max_total_points(), 4 << 20);
  Status st = ParseFillValidate("model: \"m\" batch { max_total_points: 300000000 }", &c);
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message().find("batch.max_total_points: 300000000, expected 1..268435456"),
            std::string::npos)
      << st.message();
  st = ParseFillValidate("model: \"m\" pipeline { max_point_step: 8 }", &c);
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message().find("pipeline.max_point_step: 8, expected 12..4096"), std::string::npos)
      << st.message();
}

TEST(ServeConfig, PrewarmSessionsDefaultsToAtMost64AndIsBoundedByMaxSessions) {
  proto::ServeConfig c;
  ASSERT_TRUE(ParseFillValidate("model: \"m\"", &c).ok());
  EXPECT_EQ(c.pipeline().prewarm_sessions(), 64);
  ASSERT_TRUE(ParseFillValidate("model: \"m\" pipeline { max_sessions: 8 }", &c).ok());
  EXPECT_EQ(c.pipeline().prewarm_sessions(), 8);
  ASSERT_TRUE(ParseFillValidate("model: \"m\" pipeline { prewarm_sessions: -1 }", &c).ok());
  EXPECT_EQ(c.pipeline().prewarm_sessions(), -1);
  const Status st =
      ParseFillValidate("model: \"m\" pipeline { max_sessions: 8 prewarm_sessions: 9 }", &c);
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message().find(
                "pipeline.prewarm_sessions: 9, expected -1 (none) to pipeline.max_sessions (8)"),
            std::string::npos)
      << st.message();
}

TEST(ServeConfig, InvalidValueNamesTheField) {
  proto::ServeConfig c;
  const Status st = ParseFillValidate("model: \"m\" pipeline { workers: -3 }", &c);
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message().find("pipeline.workers"), std::string::npos) << st.message();
}

TEST(ServeConfig, MissingModelIsRefused) {
  proto::ServeConfig c;
  const Status st = ParseFillValidate("", &c);
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message().find("model"), std::string::npos);
}

TEST(ServeConfig, UnknownFieldIsRefusedWithItsLine) {
  proto::ServeConfig c;
  const Status st = ParseServeConfig("model: \"m\"\npipeline { wrokers: 2 }\n", "cfg", &c);
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message().find("line 2"), std::string::npos) << st.message();
  EXPECT_NE(st.message().find("wrokers"), std::string::npos) << st.message();
}

TEST(ServeConfig, QosDepthZeroIsRefused) {
  proto::ServeConfig c;
  const Status st = ParseFillValidate("model: \"m\" labels_qos { reliable: true }", &c);
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message().find("labels_qos.depth"), std::string::npos) << st.message();
}

TEST(ServeConfig, NackSuppressionOutOfRangeIsRefusedWithItsUnit) {
  proto::ServeConfig c;
  const Status st = ParseFillValidate(
      "model: \"m\" labels_qos { reliable: true depth: 32 nack_suppression_us: -1 }", &c);
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message().find("labels_qos.nack_suppression_us: -1"), std::string::npos)
      << st.message();
  EXPECT_NE(st.message().find("microseconds"), std::string::npos) << st.message();
}

// Unset, a reliable writer suppresses resend requests for
// kDefaultNackSuppressionUs; 0, given, is Fast DDS's own timing and is kept.
TEST(ServeConfig, ReliableWritersTakeTheNackSuppressionGivenOrTheDefault) {
  const auto nack_ns = [](const proto::DdsQos& q) {
    return static_cast<int64_t>(
        wire::WriterQos(q, 16).reliable_writer_qos().times.nackSupressionDuration.to_ns());
  };
  proto::ServeConfig c;
  ASSERT_TRUE(ParseFillValidate("model: \"m\"", &c).ok());
  EXPECT_EQ(nack_ns(c.labels_qos()), int64_t{wire::kDefaultNackSuppressionUs} * 1000);
  EXPECT_EQ(nack_ns(c.telemetry_qos()), int64_t{wire::kDefaultNackSuppressionUs} * 1000);
  ASSERT_TRUE(ParseFillValidate("model: \"m\" labels_qos { reliable: true depth: 32 "
                                "nack_suppression_us: 0 }",
                                &c)
                  .ok());
  EXPECT_EQ(nack_ns(c.labels_qos()), 0);
  EXPECT_FALSE(ParseFillValidate("model: \"m\" labels_qos { reliable: true depth: 32 "
                                 "nack_suppression_us: 1500000 }",
                                 &c)
                   .ok());
  ASSERT_TRUE(ParseFillValidate("model: \"m\" labels_qos { reliable: true depth: 32 "
                                "nack_suppression_us: 250 }",
                                &c)
                  .ok());
  EXPECT_EQ(nack_ns(c.labels_qos()), 250'000);
}

TEST(ServeConfig, ProfilesFileNeedsAProfileName) {
  proto::ServeConfig c;
  const Status st = ParseFillValidate("model: \"m\" dds_profiles_file: \"x.xml\"", &c);
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message().find("dds_participant_profile"), std::string::npos);
}

}  // namespace
}  // namespace pn4d::service
