// Second-vendor interop: a Cyclone DDS publisher and subscriber, written the
// way a ROS 2 node's DDS layer writes them (topic "rt/...", type names
// pkg::msg::dds_::T_, sensor-data QoS, XCDR1, no keys), talk to the real
// pn4d-serve (Fast DDS) over UDP loopback inside this test's network
// namespace: PointCloud2 in, FrameLabels out, compared to the engine.
#include <dds/dds.h>
#include <gtest/gtest.h>
#include <signal.h>

#include <chrono>
#include <cstring>
#include <random>
#include <thread>

#include "cyclone_sensor_msgs.h"
#include "pn4d_msgs_frame_labels.h"
#include "service/session.h"
#include "tests/service/cyclone/ros_node.h"
#include "tests/service/serve_process.h"
#include "tests/service/test_model.h"

namespace pn4d::service {
namespace {

using testing::RandomPoints;

TEST(CycloneInterop, RosStylePointCloud2InAndFrameLabelsOut) {
  const std::string model_path = testing::WriteRandomModel("tiny", false, 21);
  auto model = testing::LoadModel(model_path);
  const int domain = testing::TestDomain() + 3;
  testing::ServeProcess serve({"--model", model_path, "--domain", std::to_string(domain),
                               "--dds-profiles", testing::ProfilesFile(), "--dds-profile",
                               "pn4d_loopback", "--pointcloud2", "cyclone/points", "--ros-naming"},
                              ::testing::TempDir() + "/cyclone_serve.log");

  // Cyclone on the namespace's only interface, loopback, with multicast.
  testing::CycloneRosNode node;
  ASSERT_NO_FATAL_FAILURE(testing::MakeCycloneRosNode(domain, &node));
  const dds_entity_t participant = node.participant, writer = node.writer, reader = node.reader;

  // Both directions matched, then a grace for the service's side.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  for (;;) {
    dds_publication_matched_status_t pub;
    dds_subscription_matched_status_t sub;
    dds_get_publication_matched_status(writer, &pub);
    dds_get_subscription_matched_status(reader, &sub);
    if (pub.current_count > 0 && sub.current_count > 0) break;
    ASSERT_LT(std::chrono::steady_clock::now(), deadline)
        << "matched: PointCloud2 writer " << pub.current_count << ", labels reader "
        << sub.current_count << "\n"
        << serve.Log();
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(500));

  constexpr int kFrames = 5;
  std::vector<std::vector<float>> frames;
  sensor_msgs_msg_dds__PointField_ fields[4];
  const char* names[] = {"intensity", "x", "y", "z"};
  for (int k = 0; k < 4; ++k) {
    fields[k].name = const_cast<char*>(names[k]);
    fields[k].offset = 4 * k;
    fields[k].datatype = 7;
    fields[k].count = 1;
  }
  for (int t = 0; t < kFrames; ++t) {
    frames.push_back(RandomPoints(40 + t, 2000));
    std::vector<uint8_t> data(2000 * 16, 0);
    for (int i = 0; i < 2000; ++i) std::memcpy(&data[16 * i + 4], &frames.back()[3 * i], 12);
    sensor_msgs_msg_dds__PointCloud2_ msg{};
    msg.header.stamp.sec = 1000 + t;
    msg.header.frame_id = const_cast<char*>("lidar");
    msg.height = 1;
    msg.width = 2000;
    msg.fields._length = msg.fields._maximum = 4;
    msg.fields._buffer = fields;
    msg.is_bigendian = false;
    msg.point_step = 16;
    msg.row_step = 16 * 2000;
    msg.data._length = msg.data._maximum = static_cast<uint32_t>(data.size());
    msg.data._buffer = data.data();
    msg.is_dense = true;
    ASSERT_EQ(dds_write(writer, &msg), DDS_RETCODE_OK);
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }

  std::vector<std::vector<float>> got;
  std::vector<int64_t> stamps;
  while (got.size() < kFrames &&
         std::chrono::steady_clock::now() < deadline + std::chrono::seconds(10)) {
    void* samples[8] = {nullptr};
    dds_sample_info_t infos[8];
    const int n = dds_take(reader, samples, infos, 8, 8);
    for (int i = 0; i < n; ++i) {
      if (!infos[i].valid_data) continue;
      const auto* l = static_cast<const pn4d_msgs_msg_dds__FrameLabels_*>(samples[i]);
      if (std::string(l->stream_id) != "cyclone/points") continue;
      EXPECT_EQ(l->status, 0u) << l->status_detail;
      got.emplace_back(l->action_probs._buffer, l->action_probs._buffer + l->action_probs._length);
      stamps.push_back(l->source_stamp_ns);
    }
    if (n > 0) dds_return_loan(reader, samples, n);
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_EQ(got.size(), static_cast<size_t>(kFrames)) << serve.Log();
  OnlineSession s = model->NewSession(StreamSeed("cyclone/points"));
  for (int t = 0; t < kFrames; ++t) {
    EXPECT_EQ(stamps[t], (1000 + t) * 1'000'000'000LL);
    FrameOutput out;
    ASSERT_TRUE(model->Step(&s, frames[t].data(), 2000, {}, {1}, &out).ok());
    ASSERT_EQ(got[t].size(), static_cast<size_t>(out.action_probs.size()));
    for (int k = 0; k < out.action_probs.size(); ++k)
      EXPECT_NEAR(got[t][k], out.action_probs[k], 1e-6f);
  }
  dds_delete(participant);
  EXPECT_EQ(serve.Stop(SIGTERM, 15000), 0) << serve.Log();
}

}  // namespace
}  // namespace pn4d::service
