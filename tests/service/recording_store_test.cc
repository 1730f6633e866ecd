// The recording store behind the real pipeline (no DDS): every labelled
// frame lands in a bag that the sqlite3 CLI opens; its clouds equal the
// points the engine itself says it saw (the labels' labelled_xyz, with
// point labels on) and its labels equal the published ones; retention on
// close keeps exactly the newest clouds that fit.
#include "service/recording_store.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <condition_variable>
#include <cstdio>
#include <filesystem>
#include <map>
#include <mutex>

#include "common/clock.h"
#include "datasets/ros_cdr.h"
#include "datasets/rosbag2_sqlite.h"
#include "service/pipeline.h"
#include "tests/service/test_model.h"

namespace pn4d::service {
namespace {

namespace fs = std::filesystem;

class Sink : public LabelSink {
 public:
  bool PublishLabel(const msg::FrameLabels& label) override {
    std::lock_guard lock(mu_);
    // Processed frames only: an end-of-session label repeats its last seq.
    if (label.status() == msg::STATUS_OK || label.status() == msg::STATUS_SESSION_RESET_EPISODE) {
      labels_[{label.stream_id(), label.seq()}] = label;
    }
    return true;
  }
  void StreamEnded(const std::string&) override {}
  std::map<std::pair<std::string, uint64_t>, msg::FrameLabels> labels() {
    std::lock_guard lock(mu_);
    return labels_;
  }

 private:
  std::mutex mu_;
  std::map<std::pair<std::string, uint64_t>, msg::FrameLabels> labels_;
};

std::string Sqlite3(const std::string& db, const std::string& sql) {
  FILE* p = ::popen(("sqlite3 -batch '" + db + "' \"" + sql + "\"").c_str(), "r");
  std::string out;
  char buf[4096];
  size_t n;
  while ((n = std::fread(buf, 1, sizeof(buf), p)) > 0) out.append(buf, n);
  EXPECT_EQ(::pclose(p), 0);
  return out;
}

FramePtr MakeFrame(const std::string& id, uint64_t seq, uint64_t episode) {
  auto f = std::make_unique<Frame>();
  f->stream_id = id;
  f->seq = seq;
  f->episode_id = episode;
  f->source_stamp_ns = 1'000'000 + static_cast<int64_t>(seq);
  f->xyz = testing::RandomPoints(static_cast<uint32_t>(seq * 31 + id.size()), 700);
  f->received_wall_ns = WallNs();
  f->received_steady_ns = SteadyNs();
  return f;
}

// Runs `frames` frames of each stream through a pipeline recording into `dir`.
std::map<std::pair<std::string, uint64_t>, msg::FrameLabels> RecordThroughPipeline(
    const Model& model, const RecordingOptions& ro, const std::vector<std::string>& streams,
    int frames, RecordingStore** store_out, std::unique_ptr<RecordingStore>* store) {
  EXPECT_TRUE(RecordingStore::Open(ro, store).ok());
  Sink sink;
  RateLimitedLog log(1'000'000'000);
  PipelineOptions po;
  po.workers = 2;
  po.ring_capacity = 256;
  po.processor.always_point_labels = true;  // labels carry the points the model saw
  // Every frame steps, whatever the model's rate: a frame a rate-aware
  // session holds has no point labels to compare the store with.
  po.processor.rate_aware = false;
  Pipeline p(model, po, &sink, &log);
  p.SetRecorder(store->get());
  (*store)->Start();
  p.Start();
  for (int s = 0; s < frames; ++s) {
    for (const std::string& id : streams) {
      // Stream "b" changes episode half way: a reset, frame_index from 0 again.
      EXPECT_EQ(p.Submit(MakeFrame(id, static_cast<uint64_t>(s), id == "b" && s >= frames / 2)),
                SubmitOutcome::kQueued);
    }
  }
  EXPECT_TRUE(p.Drain(20'000'000'000));
  EXPECT_TRUE((*store)->Stop().ok());
  *store_out = store->get();
  return sink.labels();
}

TEST(RecordingStore, EveryLabelledFrameAsTheModelSawItWithItsLabel) {
  const auto model = testing::LoadModel("models/synth4d_tiny_semseg_online.pn4d");
  ASSERT_NE(model, nullptr);
  const fs::path dir = fs::temp_directory_path() / ("pn4d_store_" + std::to_string(getpid()));
  fs::remove_all(dir);
  RecordingOptions ro;
  ro.dir = dir.string();
  ro.num_points = model->config().num_points();
  ro.batch_messages = 16;
  std::unique_ptr<RecordingStore> holder;
  RecordingStore* store = nullptr;
  const auto labels =
      RecordThroughPipeline(*model, ro, {"a", "b", "lidar/front"}, 30, &store, &holder);
  ASSERT_EQ(labels.size(), 90u);
  EXPECT_EQ(store->frames_recorded(), 90u);
  EXPECT_EQ(store->frames_not_recorded(), 0u);

  const std::string db = (dir / (dir.filename().string() + "_0.db3")).string();
  EXPECT_EQ(Sqlite3(db, "SELECT COUNT(*) FROM messages;"), "180\n");
  EXPECT_EQ(Sqlite3(db, "SELECT schema_version FROM schema;"), "4\n");
  EXPECT_EQ(Sqlite3(db, "SELECT SUM(length(data)) FROM messages;"),
            std::to_string(store->store_bytes()) + "\n");
  const std::string slash = StoreTopicPrefix("lidar/front");
  EXPECT_EQ(slash.rfind("/pn4d_store/lidar_front_", 0), 0u) << slash;
  EXPECT_EQ(Sqlite3(db, "SELECT name FROM topics WHERE name LIKE '/pn4d_store/a/%' ORDER BY id;"),
            "/pn4d_store/a/points\n/pn4d_store/a/labels\n");

  std::unique_ptr<datasets::Rosbag2Reader> r;
  ASSERT_TRUE(datasets::Rosbag2Reader::Open(dir.string(), &r).ok());
  for (const std::string id : {"a", "b", "lidar/front"}) {
    const datasets::BagTopic* points = r->FindTopic(StoreTopicPrefix(id) + "/points");
    const datasets::BagTopic* lab = r->FindTopic(StoreTopicPrefix(id) + "/labels");
    ASSERT_NE(points, nullptr);
    ASSERT_NE(lab, nullptr);
    int n = 0;
    datasets::BagReadFilter f;
    f.topic_ids = {points->id};
    ASSERT_TRUE(
        r->Read(f, [&](const datasets::BagMessage& m) {
           datasets::RosPointCloud2 c;
           PN4D_RETURN_IF_ERROR(datasets::DeserializePointCloud2(m.data.data(), m.data.size(), &c));
           PointCloud xyz;
           PN4D_RETURN_IF_ERROR(datasets::XyzFromPointCloud2(c, &xyz));
           EXPECT_EQ(c.frame_id, id);
           const uint64_t seq = static_cast<uint64_t>(c.stamp_ns() - 1'000'000);
           const msg::FrameLabels& sent = labels.at({id, seq});
           EXPECT_EQ(xyz.rows(), model->config().num_points());
           EXPECT_EQ(std::vector<float>(xyz.data(), xyz.data() + xyz.size()), sent.labelled_xyz())
               << id << " seq " << seq;
           EXPECT_EQ(m.timestamp_ns, sent.latency().received_ns());
           ++n;
           return Status::Ok();
         }).ok());
    EXPECT_EQ(n, 30) << id;
    n = 0;
    f.topic_ids = {lab->id};
    ASSERT_TRUE(r->Read(f, [&](const datasets::BagMessage& m) {
                   datasets::RosFrameLabels l;
                   PN4D_RETURN_IF_ERROR(
                       datasets::DeserializeFrameLabels(m.data.data(), m.data.size(), &l));
                   const msg::FrameLabels& sent = labels.at({id, l.seq});
                   EXPECT_EQ(l.stream_id, id);
                   EXPECT_EQ(l.status, static_cast<uint32_t>(sent.status()));
                   EXPECT_EQ(l.frame_index, sent.frame_index());
                   EXPECT_EQ(l.action_label, sent.action_label());
                   EXPECT_EQ(l.action_probs, sent.action_probs());
                   EXPECT_EQ(l.point_labels, sent.point_labels());
                   EXPECT_EQ(l.served_by, sent.served_by());
                   ++n;
                   return Status::Ok();
                 }).ok());
    EXPECT_EQ(n, 30) << id;
  }
  fs::remove_all(dir);
}

// The frames (source stamp less 1 ms, as RecordThroughPipeline stamps them)
// of the clouds stored for stream `id`, in store order.
std::vector<int64_t> StoredCloudFrames(const std::string& dir, const std::string& id) {
  std::unique_ptr<datasets::Rosbag2Reader> r;
  EXPECT_TRUE(datasets::Rosbag2Reader::Open(dir, &r).ok());
  std::vector<int64_t> frames;
  const datasets::BagTopic* topic = r ? r->FindTopic(StoreTopicPrefix(id) + "/points") : nullptr;
  if (topic == nullptr) return frames;
  datasets::BagReadFilter f;
  f.topic_ids = {topic->id};
  EXPECT_TRUE(r->Read(f, [&](const datasets::BagMessage& m) {
                 datasets::RosPointCloud2 c;
                 PN4D_RETURN_IF_ERROR(
                     datasets::DeserializePointCloud2(m.data.data(), m.data.size(), &c));
                 frames.push_back(c.stamp_ns() - 1'000'000);
                 return Status::Ok();
               }).ok());
  return frames;
}

// The options of a retention test's store in a fresh `dir`, and the
// payload size of one stored cloud (every cloud of a one-letter stream has
// it: N points, one frame_id).
RecordingOptions RetentionOptions(const fs::path& dir, const Model& model, int64_t* cloud) {
  fs::remove_all(dir);
  RecordingOptions ro;
  ro.dir = dir.string();
  ro.num_points = model.config().num_points();
  ro.batch_messages = 8;
  *cloud =
      static_cast<int64_t>(datasets::SerializePointCloud2(
                               datasets::PointCloud2FromXyz(PointCloud(ro.num_points, 3), "a", 0))
                               .size());
  return ro;
}

TEST(RecordingStore, RetentionKeepsTheNewestCloudsThatFit) {
  const auto model = testing::LoadModel(testing::WriteRandomModel("tiny", false, 3));
  const fs::path dir = fs::temp_directory_path() / ("pn4d_store_ret_" + std::to_string(getpid()));
  int64_t cloud = 0;
  RecordingOptions ro = RetentionOptions(dir, *model, &cloud);
  // A limit of 7.5 clouds keeps exactly the newest 7 of each stream.
  ro.max_bytes_per_topic = cloud * 15 / 2;
  std::unique_ptr<RecordingStore> holder;
  RecordingStore* store = nullptr;
  RecordThroughPipeline(*model, ro, {"a", "c"}, 40, &store, &holder);
  for (const std::string id : {"a", "c"}) {
    EXPECT_EQ(StoredCloudFrames(dir.string(), id),
              (std::vector<int64_t>{33, 34, 35, 36, 37, 38, 39}))
        << id;
  }
  // 2 x 33 clouds, and the labels the same limit removed.
  EXPECT_GE(store->retention_messages_deleted(), 66u);
  const std::string db = (dir / (dir.filename().string() + "_0.db3")).string();
  EXPECT_EQ(std::to_string(80 * 2 - store->retention_messages_deleted()) + "\n",
            Sqlite3(db, "SELECT COUNT(*) FROM messages;"));
  fs::remove_all(dir);
}

// max_bytes_per_stream holds a stream's clouds and labels together to the
// limit: what is left of each stream is its newest frames, within it, and
// one stream's traffic never deletes another's. (The rule itself is checked
// against a brute-force model in Rosbag2.RetentionDeletesExactlyWhatItsLimitsSay.)
TEST(RecordingStore, PerStreamRetentionCountsCloudsAndLabelsTogether) {
  const auto model = testing::LoadModel(testing::WriteRandomModel("tiny", false, 3));
  const fs::path dir = fs::temp_directory_path() / ("pn4d_store_ps_" + std::to_string(getpid()));
  int64_t cloud = 0;
  RecordingOptions ro = RetentionOptions(dir, *model, &cloud);
  ro.max_bytes_per_stream = cloud * 10;  // clouds and labels: a few frames
  std::unique_ptr<RecordingStore> holder;
  RecordingStore* store = nullptr;
  RecordThroughPipeline(*model, ro, {"a", "c"}, 40, &store, &holder);
  const std::string db = (dir / (dir.filename().string() + "_0.db3")).string();
  for (const std::string id : {"a", "c"}) {
    const std::string prefix = StoreTopicPrefix(id);
    const std::string bytes =
        Sqlite3(db,
                "SELECT SUM(length(data)) FROM messages m JOIN topics t ON m.topic_id = t.id WHERE "
                "t.name LIKE '" +
                    prefix + "/%';");
    EXPECT_LE(std::stoll(bytes), ro.max_bytes_per_stream) << id;
    // Each kept cloud comes with a label (one more label at the cut, at most).
    const int64_t clouds = std::stoll(Sqlite3(
        db, "SELECT COUNT(*) FROM messages m JOIN topics t ON m.topic_id = t.id WHERE t.name = '" +
                prefix + "/points';"));
    const int64_t labels = std::stoll(Sqlite3(
        db, "SELECT COUNT(*) FROM messages m JOIN topics t ON m.topic_id = t.id WHERE t.name = '" +
                prefix + "/labels';"));
    // As many as fit: one frame more would not have.
    const int64_t biggest_label = std::stoll(
        Sqlite3(db,
                "SELECT MAX(length(data)) FROM messages m JOIN topics t ON m.topic_id = t.id WHERE "
                "t.name = '" +
                    prefix + "/labels';"));
    EXPECT_GT(std::stoll(bytes) + cloud + biggest_label, ro.max_bytes_per_stream) << id;
    EXPECT_GE(clouds, 2) << id;
    EXPECT_TRUE(labels == clouds || labels == clouds + 1) << id << ": " << labels << " labels";
    // ... and they are the newest: frames ..., 38, 39 without a hole.
    const std::vector<int64_t> stamps = StoredCloudFrames(dir.string(), id);
    ASSERT_EQ(static_cast<int64_t>(stamps.size()), clouds);
    for (size_t k = 0; k < stamps.size(); ++k) {
      EXPECT_EQ(stamps[k], 40 - clouds + static_cast<int64_t>(k)) << id;
    }
  }
  fs::remove_all(dir);
}

}  // namespace
}  // namespace pn4d::service
