// A plain Cyclone DDS participant (no credentials: Debian's Cyclone DDS
// 0.10.2 has no security plugins) against a secure pn4d-serve, over UDP
// loopback inside this test's network namespace: it matches nothing,
// receives no label, and its PointCloud2 frames reach no session, while a
// secure Fast DDS robot is served (docs/design/security.md).
#include <dds/dds.h>
#include <gtest/gtest.h>
#include <signal.h>

#include <atomic>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <thread>

#include "clients/client.h"
#include "cyclone_sensor_msgs.h"
#include "pn4d_msgs_frame_labels.h"
#include "tests/service/cyclone/ros_node.h"
#include "tests/service/serve_process.h"
#include "tests/service/test_model.h"

namespace pn4d::service {
namespace {

using testing::RandomPoints;

TEST(CycloneSecurity, PlainCycloneParticipantMatchesNothingAndGetsNoLabel) {
  const std::string pki = ::testing::TempDir() + "/cyclone_pki";
  std::filesystem::remove_all(pki);
  const std::vector<std::string> mk = {"/bin/bash",
                                       std::string(PN4D_SOURCE_DIR) + "/scripts/pki.sh", pki};
  ASSERT_EQ(testing::RunToExit(mk, ::testing::TempDir() + "/cyclone_pki.log", 60000), 0);
  const std::string model_path = testing::WriteRandomModel("tiny", false, 23);
  const int domain = testing::TestDomain() + 5;
  testing::ServeProcess serve(
      {"--model", model_path, "--domain", std::to_string(domain), "--dds-profiles",
       testing::ProfilesFile(), "--dds-profile", "pn4d_loopback", "--pointcloud2", "cyclone/points",
       "--ros-naming", "--security", pki},
      ::testing::TempDir() + "/cyclone_secure_serve.log");

  // The control: a secure Fast DDS robot (ROS naming, UDP loopback) is served.
  clients::ClientOptions co;
  co.domain_id = domain;
  co.profiles_file = testing::ProfilesFile();
  co.profile = "pn4d_loopback";
  co.topics.set_ros_naming(true);
  co.security.dir = pki;
  co.security.identity = "robot-1";
  std::unique_ptr<clients::Client> robot;
  ASSERT_TRUE(clients::Client::Create(co, &robot).ok());
  std::atomic<int> robot_labels{0};
  ASSERT_TRUE(robot->SubscribeLabels([&](const msg::FrameLabels&) { ++robot_labels; }).ok());
  ASSERT_TRUE(robot->WaitForService(20000)) << serve.Log();

  testing::CycloneRosNode node;
  ASSERT_NO_FATAL_FAILURE(testing::MakeCycloneRosNode(domain, &node));
  const dds_entity_t participant = node.participant, writer = node.writer, reader = node.reader;

  sensor_msgs_msg_dds__PointField_ fields[3];
  const char* names[] = {"x", "y", "z"};
  for (int k = 0; k < 3; ++k) {
    fields[k].name = const_cast<char*>(names[k]);
    fields[k].offset = 4 * k;
    fields[k].datatype = 7;
    fields[k].count = 1;
  }
  int cyclone_labels = 0;
  // Five seconds of frames from both: the robot's are labelled, Cyclone's
  // go nowhere.
  for (int t = 0; t < 50; ++t) {
    std::vector<float> xyz = RandomPoints(70 + t, 500);
    sensor_msgs_msg_dds__PointCloud2_ m{};
    m.header.frame_id = const_cast<char*>("lidar");
    m.height = 1;
    m.width = 500;
    m.fields._length = m.fields._maximum = 3;
    m.fields._buffer = fields;
    m.point_step = 12;
    m.row_step = 12 * 500;
    m.data._length = m.data._maximum = static_cast<uint32_t>(xyz.size() * 4);
    m.data._buffer = reinterpret_cast<uint8_t*>(xyz.data());
    m.is_dense = true;
    ASSERT_EQ(dds_write(writer, &m), DDS_RETCODE_OK);
    msg::PointFrame f;
    f.stream_id("robot-1");
    f.seq(t);
    f.xyz(xyz);
    ASSERT_TRUE(robot->PublishFrame(f).ok());
    void* samples[8] = {nullptr};
    dds_sample_info_t infos[8];
    const int n = dds_take(reader, samples, infos, 8, 8);
    for (int i = 0; i < n; ++i) cyclone_labels += infos[i].valid_data ? 1 : 0;
    if (n > 0) dds_return_loan(reader, samples, n);
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  dds_publication_matched_status_t pub;
  dds_subscription_matched_status_t sub;
  dds_get_publication_matched_status(writer, &pub);
  dds_get_subscription_matched_status(reader, &sub);
  EXPECT_EQ(pub.total_count, 0u);
  EXPECT_EQ(sub.total_count, 0u);
  EXPECT_EQ(cyclone_labels, 0);
  EXPECT_GT(robot_labels.load(), 40) << serve.Log();
  dds_delete(participant);
  robot.reset();
  EXPECT_EQ(serve.Stop(SIGTERM, 15000), 0) << serve.Log();
  // Every frame the service took in was the robot's (50 sent).
  const std::string log = serve.Log();
  const size_t at = log.find("final: ");
  ASSERT_NE(at, std::string::npos) << log;
  EXPECT_LE(std::stoi(log.substr(at + 7)), 50) << log;
}

}  // namespace
}  // namespace pn4d::service
