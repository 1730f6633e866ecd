// `pn4d batch --bag` (cli/bag_batch.h) over real bags: 10,000 recorded
// frames get one label each, in order, written to a labels bag that
// deserialises back; a topic that fits one pass equals Model::Forward over
// the same frames, and the first window of a long one does too.
#include "cli/bag_batch.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>

#include "datasets/ros_cdr.h"
#include "datasets/rosbag2_sqlite.h"
#include "tests/engine/test_util.h"

namespace pn4d::cli {
namespace {

namespace fs = std::filesystem;

constexpr int64_t kEpoch = 1'700'000'000'000'000'000;
constexpr int64_t kPeriod = 66'666'667;

TEST(BagBatch, TenThousandFramesOneLabelEachAndOnePassEqualsForward) {
  const fs::path root = fs::temp_directory_path() / ("pn4d_bag_batch_" + std::to_string(getpid()));
  fs::remove_all(root);
  const std::string in = (root / "in").string(), out = (root / "labels").string();
  const auto model =
      testing::RandomModel(testing::SmallConfig("MTMT", 4, proto::DIRECTION_BIDIRECTIONAL));
  const std::vector<PointCloud> long_seq = testing::RandomSequence(10'000, 80, 1);
  const std::vector<PointCloud> short_seq = testing::RandomSequence(300, 80, 2);
  {
    std::unique_ptr<datasets::Rosbag2Writer> w;
    ASSERT_TRUE(datasets::Rosbag2Writer::Create(in, {}, &w).ok());
    int64_t a = 0, b = 0;
    ASSERT_TRUE(w->AddTopic("/robot_a/points", datasets::kPointCloud2Type, "", &a).ok());
    ASSERT_TRUE(w->AddTopic("/robot_b/points", datasets::kPointCloud2Type, "", &b).ok());
    for (size_t t = 0; t < long_seq.size(); ++t) {
      const int64_t stamp = kEpoch + static_cast<int64_t>(t) * kPeriod;
      ASSERT_TRUE(w->Write(a, stamp,
                           datasets::SerializePointCloud2(
                               datasets::PointCloud2FromXyz(long_seq[t], "robot-a", stamp)))
                      .ok());
      if (t < short_seq.size()) {
        ASSERT_TRUE(w->Write(b, stamp,
                             datasets::SerializePointCloud2(
                                 datasets::PointCloud2FromXyz(short_seq[t], "robot-b", stamp)))
                        .ok());
      }
    }
    ASSERT_TRUE(w->Close().ok());
  }

  BagBatchOptions opt;
  opt.bag = in;
  opt.out = out;
  opt.window.window = 512;
  opt.window.overlap = 64;
  std::vector<TopicBatchResult> results;
  int64_t last_progress = 0;
  const Status st = RelabelBag(
      *model, opt, [&](int64_t n) { last_progress = n; }, &results);
  ASSERT_TRUE(st.ok()) << st.ToString();
  ASSERT_EQ(results.size(), 2u);
  EXPECT_EQ(results[0].topic, "/robot_a/points");
  EXPECT_EQ(results[0].frames, 10'000);
  EXPECT_EQ(results[0].labels.size(), 10'000u);
  EXPECT_EQ(results[0].windows, 23);  // starts every 448 frames until one reaches 10,000
  EXPECT_EQ(results[1].frames, 300);
  EXPECT_EQ(results[1].windows, 1);
  EXPECT_EQ(last_progress, 10'300);

  SequenceOutput whole_b, first_a;
  ASSERT_TRUE(model->Forward(short_seq, {}, {}, &whole_b, 0).ok());
  const std::vector<PointCloud> head(long_seq.begin(), long_seq.begin() + 512);
  ASSERT_TRUE(model->Forward(head, {}, {}, &first_a, 0).ok());
  for (int t = 0; t < 300; ++t) {
    EXPECT_EQ(results[1].labels[t], whole_b.frames[t].action_label) << t;
  }
  for (int t = 0; t < 512 - 32; ++t) {
    EXPECT_EQ(results[0].labels[t], first_a.frames[t].action_label) << t;
  }
  EXPECT_EQ(results[1].clip_label, whole_b.clip_label);

  // The labels bag: one FrameLabels per frame, in stamp order, the probs of
  // the one-pass topic equal to Forward's.
  std::unique_ptr<datasets::Rosbag2Reader> r;
  ASSERT_TRUE(datasets::Rosbag2Reader::Open(out, &r).ok());
  const datasets::BagTopic* la = r->FindTopic("/robot_a/points/labels");
  const datasets::BagTopic* lb = r->FindTopic("/robot_b/points/labels");
  ASSERT_NE(la, nullptr);
  ASSERT_NE(lb, nullptr);
  int64_t n = 0;
  datasets::BagReadFilter fa;
  fa.topic_ids = {la->id};
  ASSERT_TRUE(r->Read(fa, [&](const datasets::BagMessage& m) {
                 datasets::RosFrameLabels l;
                 PN4D_RETURN_IF_ERROR(
                     datasets::DeserializeFrameLabels(m.data.data(), m.data.size(), &l));
                 EXPECT_EQ(l.source_stamp_ns, kEpoch + n * kPeriod);
                 EXPECT_EQ(m.timestamp_ns, l.source_stamp_ns);
                 EXPECT_EQ(l.frame_index, static_cast<uint64_t>(n));
                 EXPECT_EQ(l.stream_id, "robot-a");
                 EXPECT_EQ(l.action_label, results[0].labels[n]);
                 ++n;
                 return Status::Ok();
               }).ok());
  EXPECT_EQ(n, 10'000);
  n = 0;
  datasets::BagReadFilter fb;
  fb.topic_ids = {lb->id};
  ASSERT_TRUE(r->Read(fb, [&](const datasets::BagMessage& m) {
                 datasets::RosFrameLabels l;
                 PN4D_RETURN_IF_ERROR(
                     datasets::DeserializeFrameLabels(m.data.data(), m.data.size(), &l));
                 const Vec& p = whole_b.frames[n].action_probs;
                 EXPECT_EQ(l.action_probs, std::vector<float>(p.data(), p.data() + p.size())) << n;
                 ++n;
                 return Status::Ok();
               }).ok());
  EXPECT_EQ(n, 300);
  fs::remove_all(root);
}

TEST(BagBatch, RefusesATopicThatIsNotACloud) {
  const fs::path root = fs::temp_directory_path() / ("pn4d_bag_refuse_" + std::to_string(getpid()));
  fs::remove_all(root);
  const auto model =
      testing::RandomModel(testing::SmallConfig("MT", 4, proto::DIRECTION_BIDIRECTIONAL));
  {
    std::unique_ptr<datasets::Rosbag2Writer> w;
    ASSERT_TRUE(datasets::Rosbag2Writer::Create(root.string(), {}, &w).ok());
    int64_t t = 0;
    ASSERT_TRUE(w->AddTopic("/gt", datasets::kFrameLabelsType, "", &t).ok());
    ASSERT_TRUE(w->Close().ok());
  }
  BagBatchOptions opt;
  opt.bag = root.string();
  std::vector<TopicBatchResult> results;
  Status st = RelabelBag(*model, opt, {}, &results);
  EXPECT_EQ(st.code(), Status::Code::kNotFound);
  EXPECT_NE(st.message().find("no sensor_msgs/msg/PointCloud2 topic"), std::string::npos);
  opt.topics = {"/gt"};
  st = RelabelBag(*model, opt, {}, &results);
  EXPECT_NE(st.message().find("topic '/gt' is pn4d_msgs/msg/FrameLabels, expected "
                              "sensor_msgs/msg/PointCloud2"),
            std::string::npos)
      << st.message();
  fs::remove_all(root);
}

}  // namespace
}  // namespace pn4d::cli
