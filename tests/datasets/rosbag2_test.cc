// ROS 2 bags in rosbag2's sqlite3 layout: the schema as the sqlite3 CLI sees
// it against rosbag2 Iron's DDL, CDR bytes against a layout worked out by
// hand from the CDR rules, round trips of clouds and labels, retention
// against a brute-force model of its limits, and a writer killed with
// SIGKILL mid-batch.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <set>

#include "datasets/ros_cdr.h"
#include "datasets/rosbag2_sqlite.h"

namespace pn4d::datasets {
namespace {

namespace fs = std::filesystem;

std::string TempDir(const std::string& name) {
  const fs::path p =
      fs::temp_directory_path() / ("pn4d_rosbag2_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(p);
  return p.string();
}

// The sqlite3 CLI's output for `sql` over `db`.
std::string Sqlite3Cli(const std::string& db, const std::string& sql) {
  const std::string cmd = "sqlite3 -batch '" + db + "' \"" + sql + "\" 2>&1";
  FILE* p = ::popen(cmd.c_str(), "r");
  EXPECT_NE(p, nullptr);
  std::string out;
  char buf[4096];
  size_t n;
  while ((n = std::fread(buf, 1, sizeof(buf), p)) > 0) out.append(buf, n);
  EXPECT_EQ(::pclose(p), 0) << cmd << "\n" << out;
  return out;
}

PointCloud Cloud(int n, float base) {
  PointCloud c(n, 3);
  for (int i = 0; i < n; ++i) c.row(i) << base + 0.5f * i, -1.25f * i, 3.0f + i;
  return c;
}

TEST(Rosbag2, SchemaAsTheSqlite3CliSeesItIsRosbag2s) {
  const std::string dir = TempDir("schema");
  std::unique_ptr<Rosbag2Writer> w;
  ASSERT_TRUE(Rosbag2Writer::Create(dir, {}, &w).ok());
  int64_t points = 0, labels = 0;
  ASSERT_TRUE(
      w->AddTopic("/robot/points", kPointCloud2Type, OfferedQosYaml(BagQos::kSensorData), &points)
          .ok());
  ASSERT_TRUE(
      w->AddTopic("/robot/labels", kFrameLabelsType, OfferedQosYaml(BagQos::kReliable), &labels)
          .ok());
  for (int t = 0; t < 3; ++t) {
    ASSERT_TRUE(w->Write(points, 100 + t,
                         SerializePointCloud2(PointCloud2FromXyz(Cloud(4, t), "robot", 100 + t)))
                    .ok());
  }
  ASSERT_TRUE(w->Close().ok());
  const std::string db = dir + "/" + fs::path(dir).filename().string() + "_0.db3";
  ASSERT_TRUE(fs::exists(db));
  ASSERT_TRUE(fs::exists(dir + "/metadata.yaml"));

  // rosbag2 Iron/Jazzy (schema version 4): table, column, declared type,
  // NOT NULL, primary key, from rosbag2_storage_sqlite3's initialize().
  const std::map<std::string, std::string> expected = {
      {"schema", "schema_version|INTEGER|0|1\nros_distro|TEXT|1|0\n"},
      {"metadata", "id|INTEGER|0|1\nmetadata_version|INTEGER|1|0\nmetadata|TEXT|1|0\n"},
      {"topics",
       "id|INTEGER|0|1\nname|TEXT|1|0\ntype|TEXT|1|0\nserialization_format|TEXT|1|0\n"
       "offered_qos_profiles|TEXT|1|0\ntype_description_hash|TEXT|1|0\n"},
      {"message_definitions",
       "id|INTEGER|0|1\ntopic_type|TEXT|1|0\nencoding|TEXT|1|0\n"
       "encoded_message_definition|TEXT|1|0\ntype_description_hash|TEXT|1|0\n"},
      {"messages", "id|INTEGER|0|1\ntopic_id|INTEGER|1|0\ntimestamp|INTEGER|1|0\ndata|BLOB|1|0\n"},
  };
  EXPECT_EQ(Sqlite3Cli(db, "SELECT name FROM sqlite_master WHERE type='table' ORDER BY name;"),
            "message_definitions\nmessages\nmetadata\nschema\ntopics\n");
  for (const auto& [table, columns] : expected) {
    EXPECT_EQ(Sqlite3Cli(db, "SELECT name, type, \\\"notnull\\\", pk FROM pragma_table_info('" +
                                 table + "');"),
              columns)
        << table;
  }
  EXPECT_EQ(Sqlite3Cli(db, "SELECT name, tbl_name FROM sqlite_master WHERE type='index';"),
            "timestamp_idx|messages\n");
  EXPECT_EQ(Sqlite3Cli(db, "SELECT schema_version, ros_distro FROM schema;"), "4|iron\n");
  EXPECT_EQ(Sqlite3Cli(db, "PRAGMA journal_mode;"), "wal\n");
  EXPECT_EQ(Sqlite3Cli(db, "SELECT id, name, type, serialization_format FROM topics;"),
            "1|/robot/points|sensor_msgs/msg/PointCloud2|cdr\n"
            "2|/robot/labels|pn4d_msgs/msg/FrameLabels|cdr\n");
  EXPECT_EQ(Sqlite3Cli(db, "SELECT topic_id, timestamp, hex(substr(data, 1, 4)) FROM messages;"),
            "1|100|00010000\n1|101|00010000\n1|102|00010000\n");
  EXPECT_EQ(Sqlite3Cli(db, "SELECT metadata_version FROM metadata;"), "8\n");

  std::ifstream f(dir + "/metadata.yaml");
  const std::string yaml((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  EXPECT_NE(yaml.find("rosbag2_bagfile_information:\n  version: 8\n"), std::string::npos);
  EXPECT_NE(yaml.find("storage_identifier: sqlite3"), std::string::npos);
  EXPECT_NE(yaml.find("message_count: 3\n"), std::string::npos);
  EXPECT_NE(yaml.find("duration:\n    nanoseconds: 2\n"), std::string::npos);
  EXPECT_NE(yaml.find("nanoseconds_since_epoch: 100\n"), std::string::npos);
  EXPECT_NE(yaml.find("name: \"/robot/labels\"\n        type: \"pn4d_msgs/msg/FrameLabels\""),
            std::string::npos);
  EXPECT_NE(yaml.find("relative_file_paths:\n    - " + fs::path(db).filename().string()),
            std::string::npos);
  fs::remove_all(dir);
}

// The CDR bytes of a 2-point cloud, worked out from the CDR rules (4-byte
// encapsulation, then every primitive aligned to its size from byte 4).
TEST(RosCdr, PointCloud2BytesFollowTheCdrLayout) {
  PointCloud pts(2, 3);
  pts << 1, 2, 3, 4, 5, 6;
  const std::vector<uint8_t> b = SerializePointCloud2(PointCloud2FromXyz(pts, "ab", 7'000'000'009));
  std::vector<uint8_t> want = {0, 1, 0, 0,                  // CDR little endian
                               7, 0, 0, 0,                  // stamp.sec
                               9, 0, 0, 0,                  // stamp.nanosec
                               3, 0, 0, 0, 'a', 'b', 0, 0,  // frame_id "ab\0" + 1 pad
                               1, 0, 0, 0,                  // height
                               2, 0, 0, 0,                  // width
                               3, 0, 0, 0};                 // 3 fields
  for (int k = 0; k < 3; ++k) {
    const uint8_t name[] = {2, 0, 0, 0, static_cast<uint8_t>('x' + k), 0, 0, 0};  // "x\0" + 2 pad
    want.insert(want.end(), name, name + 8);
    const uint8_t rest[] = {static_cast<uint8_t>(4 * k), 0, 0, 0, 7, 0, 0, 0, 1, 0, 0, 0};
    want.insert(want.end(), rest, rest + 12);  // offset, datatype + 3 pad, count
  }
  const uint8_t tail[] = {0,  0, 0, 0,   // is_bigendian + 3 pad
                          12, 0, 0, 0,   // point_step
                          24, 0, 0, 0,   // row_step
                          24, 0, 0, 0};  // 24 data bytes follow
  want.insert(want.end(), tail, tail + sizeof(tail));
  const size_t data_at = want.size();
  want.resize(data_at + 24);
  std::memcpy(want.data() + data_at, pts.data(), 24);
  want.push_back(1);  // is_dense
  EXPECT_EQ(b, want);

  RosPointCloud2 back;
  ASSERT_TRUE(DeserializePointCloud2(b.data(), b.size(), &back).ok());
  PointCloud xyz;
  ASSERT_TRUE(XyzFromPointCloud2(back, &xyz).ok());
  EXPECT_EQ(xyz, pts);
  EXPECT_EQ(back.stamp_ns(), 7'000'000'009);
  EXPECT_EQ(back.frame_id, "ab");

  // Every truncation is refused, never overread.
  for (size_t n = 0; n < b.size(); ++n) {
    EXPECT_FALSE(DeserializePointCloud2(b.data(), n, &back).ok()) << n;
  }
}

TEST(RosCdr, FrameLabelsRoundTripEveryField) {
  RosFrameLabels m;
  m.stream_id = "robot-7";
  m.seq = 1234567890123ull;
  m.source_stamp_ns = -5;
  m.episode_id = 9;
  m.status = 2;
  m.status_detail = "seq went back";
  m.dropped_queue_full = 1;
  m.dropped_duplicate = 2;
  m.dropped_shutdown = 3;
  m.seq_gap = 4;
  m.frame_index = 5;
  m.action_label = 6;
  m.action_name = "grasp";
  m.confidence = 0.75f;
  m.action_probs = {0.125f, 0.75f, 0.125f};
  m.clip_label = 1;
  m.clip_confidence = 0.5f;
  m.point_labels = {1, 2, 3};
  m.labelled_xyz = {1, 2, 3, 4, 5, 6, 7, 8, 9};
  m.feature = {-1, 1};
  m.points_in = 100;
  m.points_invalid = 7;
  m.latency = {11, 12, 13, 14, 15, 16, 17};
  m.served_by = "r0";
  m.stepped = true;
  const std::vector<uint8_t> b = SerializeFrameLabels(m);
  // stream_id "robot-7\0" (4 + 8 bytes) puts seq at body offset 12, padded to 16.
  ASSERT_GE(b.size(), 28u);
  uint64_t seq;
  std::memcpy(&seq, b.data() + 4 + 16, 8);
  EXPECT_EQ(seq, m.seq);
  RosFrameLabels r;
  ASSERT_TRUE(DeserializeFrameLabels(b.data(), b.size(), &r).ok());
  EXPECT_EQ(SerializeFrameLabels(r), b);
  EXPECT_EQ(r.stream_id, m.stream_id);
  EXPECT_EQ(r.action_probs, m.action_probs);
  EXPECT_EQ(r.point_labels, m.point_labels);
  EXPECT_EQ(r.latency.publish_ns, 17u);
  EXPECT_EQ(r.served_by, "r0");
  EXPECT_TRUE(r.stepped);
  for (size_t n = 0; n < b.size(); ++n) {
    EXPECT_FALSE(DeserializeFrameLabels(b.data(), n, &r).ok()) << n;
  }
}

TEST(RosCdr, CloudsWithPaddingRowsAndBigEndianDecode) {
  // Organised 2 x 2, point_step 16 (x y z intensity), row padding 4 bytes,
  // big endian: the layout a LiDAR driver may publish.
  RosPointCloud2 c;
  c.height = 2;
  c.width = 2;
  c.point_step = 16;
  c.row_step = 36;
  c.is_bigendian = true;
  c.fields = {{"z", 8, 7, 1}, {"x", 0, 7, 1}, {"intensity", 12, 7, 1}, {"y", 4, 7, 1}};
  c.data.assign(72, 0);
  auto put_be = [&](size_t at, float v) {
    uint8_t b[4];
    std::memcpy(b, &v, 4);
    for (int i = 0; i < 4; ++i) c.data[at + i] = b[3 - i];
  };
  for (int r = 0; r < 2; ++r) {
    for (int col = 0; col < 2; ++col) {
      for (int k = 0; k < 3; ++k) put_be(r * 36 + col * 16 + 4 * k, 10.f * r + col + 0.1f * k);
    }
  }
  PointCloud xyz;
  ASSERT_TRUE(XyzFromPointCloud2(c, &xyz).ok());
  ASSERT_EQ(xyz.rows(), 4);
  EXPECT_FLOAT_EQ(xyz(3, 0), 11.f);
  EXPECT_FLOAT_EQ(xyz(3, 2), 11.2f);
  EXPECT_FLOAT_EQ(xyz(1, 1), 1.1f);
  c.fields[1].datatype = 8;
  const Status st = XyzFromPointCloud2(c, &xyz);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message().find("field 'x' has datatype 8, expected FLOAT32 (7)"), std::string::npos)
      << st.message();
}

TEST(Rosbag2, MessagesReadBackInTimeOrderWithFilters) {
  const std::string dir = TempDir("read");
  std::unique_ptr<Rosbag2Writer> w;
  BagWriterOptions opt;
  opt.batch_messages = 7;
  ASSERT_TRUE(Rosbag2Writer::Create(dir, opt, &w).ok());
  int64_t a = 0, b = 0;
  ASSERT_TRUE(w->AddTopic("/a", kPointCloud2Type, OfferedQosYaml(BagQos::kSensorData), &a).ok());
  ASSERT_TRUE(w->AddTopic("/b", kPointCloud2Type, OfferedQosYaml(BagQos::kSensorData), &b).ok());
  int64_t again = 0;
  ASSERT_TRUE(w->AddTopic("/a", kPointCloud2Type, "", &again).ok());
  EXPECT_EQ(again, a);
  EXPECT_FALSE(w->AddTopic("/a", kFrameLabelsType, "", &again).ok());
  for (int t = 0; t < 50; ++t) {
    // Written out of time order on purpose: reads come back by timestamp.
    const int64_t stamp = 1000 + (t * 37) % 50;
    const RosPointCloud2 c = PointCloud2FromXyz(Cloud(3, stamp), "s", stamp);
    ASSERT_TRUE(w->Write(t % 2 ? b : a, stamp, SerializePointCloud2(c)).ok());
  }
  ASSERT_TRUE(w->Close().ok());

  std::unique_ptr<Rosbag2Reader> r;
  ASSERT_TRUE(Rosbag2Reader::Open(dir, &r).ok());
  EXPECT_EQ(r->schema_version(), 4);
  ASSERT_EQ(r->topics().size(), 2u);
  ASSERT_NE(r->FindTopic("/b"), nullptr);
  BagReadFilter f;
  f.topic_ids = {a};
  f.from_ns = 1010;
  f.to_ns = 1029;
  std::vector<int64_t> stamps;
  ASSERT_TRUE(r->Read(f, [&](const BagMessage& m) {
                 RosPointCloud2 c;
                 PN4D_RETURN_IF_ERROR(DeserializePointCloud2(m.data.data(), m.data.size(), &c));
                 PointCloud xyz;
                 PN4D_RETURN_IF_ERROR(XyzFromPointCloud2(c, &xyz));
                 EXPECT_EQ(xyz, Cloud(3, m.timestamp_ns));
                 EXPECT_EQ(c.stamp_ns(), m.timestamp_ns);
                 EXPECT_EQ(m.topic_id, a);
                 stamps.push_back(m.timestamp_ns);
                 return Status::Ok();
               }).ok());
  // Topic /a holds the even t; stamp(t) = 1000 + 37t mod 50 is even iff t is.
  std::vector<int64_t> want;
  for (int64_t s = 1010; s <= 1029; s += 2) want.push_back(s);
  EXPECT_EQ(stamps, want);
  int64_t n = 0;
  ASSERT_TRUE(r->Count(BagReadFilter{}, &n).ok());
  EXPECT_EQ(n, 50);
  fs::remove_all(dir);
}

TEST(Rosbag2, RefusesWhatIsNotABag) {
  std::unique_ptr<Rosbag2Reader> r;
  Status st = Rosbag2Reader::Open("/nonexistent/bag", &r);
  EXPECT_EQ(st.code(), Status::Code::kNotFound);
  const std::string dir = TempDir("notabag");
  fs::create_directories(dir);
  std::ofstream(dir + "/x.db3") << "not sqlite";
  st = Rosbag2Reader::Open(dir, &r);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message().find("x.db3"), std::string::npos) << st.message();
  std::unique_ptr<Rosbag2Writer> w;
  st = Rosbag2Writer::Create(dir, {}, &w);
  EXPECT_EQ(st.code(), Status::Code::kInvalidArgument);
  fs::remove_all(dir);
}

// Retention against a brute-force model: per topic keep the newest messages
// whose payload fits, then over all topics; age first.
TEST(Rosbag2, RetentionDeletesExactlyWhatItsLimitsSay) {
  struct Msg {
    int64_t id, topic, stamp, bytes;
  };
  std::mt19937 rng(7);
  for (int trial = 0; trial < 8; ++trial) {
    const std::string dir = TempDir("retention" + std::to_string(trial));
    std::unique_ptr<Rosbag2Writer> w;
    ASSERT_TRUE(Rosbag2Writer::Create(dir, {}, &w).ok());
    // Namespaces: /s0 holds /s0/t0 and /s0/t1, /s1 holds /s1/t2, "" holds /t3.
    const char* names[4] = {"/s0/t0", "/s0/t1", "/s1/t2", "/t3"};
    const int namespace_of[4] = {0, 0, 1, 2};
    int64_t topics[4];
    std::map<int64_t, int> ns_of_topic;
    for (int k = 0; k < 4; ++k) {
      ASSERT_TRUE(w->AddTopic(names[k], kPointCloud2Type, "", &topics[k]).ok());
      ns_of_topic[topics[k]] = namespace_of[k];
    }
    std::vector<Msg> model;
    for (int i = 0; i < 300; ++i) {
      const int64_t topic = topics[rng() % 4];
      const int64_t stamp = 1'000 + static_cast<int64_t>(rng() % 500);  // ties happen
      const int64_t bytes = 1 + static_cast<int64_t>(rng() % 200);
      ASSERT_TRUE(w->Write(topic, stamp, std::vector<uint8_t>(bytes, 0x5a)).ok());
      model.push_back({i + 1, topic, stamp, bytes});
    }
    BagRetention lim;
    lim.max_age_ns = trial % 2 ? 300 : 0;
    // Trials 4..7 add the namespace limit, tight enough to bind on /s0
    // (two topics of about 7.5 kB each) after the per-topic one.
    lim.max_bytes_per_topic = trial % 3 ? (trial < 4 ? 5'000 + 1'000 * trial : 4'000) : 0;
    lim.max_bytes_per_namespace = trial >= 4 ? 3'000 + 500 * trial : 0;
    lim.max_total_bytes = trial >= 2 && trial % 2 == 0 ? 9'000 + 2'000 * (trial >= 4) : 0;
    const int64_t now = 1'500;

    // The model: newest first, by (stamp, id) descending.
    std::sort(model.begin(), model.end(), [](const Msg& x, const Msg& y) {
      return x.stamp != y.stamp ? x.stamp > y.stamp : x.id > y.id;
    });
    std::vector<Msg> kept;
    for (const Msg& m : model) {
      if (lim.max_age_ns == 0 || m.stamp >= now - lim.max_age_ns) kept.push_back(m);
    }
    if (lim.max_bytes_per_topic) {
      std::map<int64_t, int64_t> newer;
      std::vector<Msg> next;
      for (const Msg& m : kept) {
        newer[m.topic] += m.bytes;
        if (newer[m.topic] <= lim.max_bytes_per_topic) next.push_back(m);
      }
      kept = next;
    }
    if (lim.max_bytes_per_namespace) {
      std::map<int, int64_t> newer;
      std::vector<Msg> next;
      for (const Msg& m : kept) {
        newer[ns_of_topic[m.topic]] += m.bytes;
        if (newer[ns_of_topic[m.topic]] <= lim.max_bytes_per_namespace) next.push_back(m);
      }
      kept = next;
    }
    if (lim.max_total_bytes) {
      int64_t newer = 0;
      std::vector<Msg> next;
      for (const Msg& m : kept) {
        newer += m.bytes;
        if (newer <= lim.max_total_bytes) next.push_back(m);
      }
      kept = next;
    }
    std::set<int64_t> want;
    int64_t kept_bytes = 0, all_bytes = 0;
    for (const Msg& m : kept) {
      want.insert(m.id);
      kept_bytes += m.bytes;
    }
    for (const Msg& m : model) all_bytes += m.bytes;

    BagPruneResult res;
    ASSERT_TRUE(w->Prune(lim, now, &res).ok());
    EXPECT_EQ(res.messages_deleted, static_cast<int64_t>(model.size() - kept.size())) << trial;
    EXPECT_EQ(res.bytes_deleted, all_bytes - kept_bytes) << trial;
    int64_t payload = 0;
    ASSERT_TRUE(w->PayloadBytes(&payload).ok());
    EXPECT_EQ(payload, kept_bytes);
    ASSERT_TRUE(w->Close().ok());
    std::unique_ptr<Rosbag2Reader> r;
    ASSERT_TRUE(Rosbag2Reader::Open(dir, &r).ok());
    std::set<int64_t> have;
    ASSERT_TRUE(r->Read({}, [&](const BagMessage& m) {
                   have.insert(m.id);
                   return Status::Ok();
                 }).ok());
    EXPECT_EQ(have, want) << "trial " << trial;
    fs::remove_all(dir);
  }
}

// A child writes clouds nonstop in batches of 16 and reports each commit on
// a pipe; the parent kills it with SIGKILL mid-stream. The bag opens, holds
// every reported batch, only whole batches, each message intact.
TEST(Rosbag2, KillNineLeavesEveryCommittedBatch) {
  const std::string dir = TempDir("kill9");
  constexpr int kBatch = 16;
  int fds[2];
  ASSERT_EQ(::pipe(fds), 0);
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    ::close(fds[0]);
    std::unique_ptr<Rosbag2Writer> w;
    BagWriterOptions opt;
    opt.batch_messages = kBatch;
    int64_t topic = 0;
    if (!Rosbag2Writer::Create(dir, opt, &w).ok() ||
        !w->AddTopic("/points", kPointCloud2Type, "", &topic).ok()) {
      ::_exit(2);
    }
    for (int64_t t = 0;; ++t) {
      const RosPointCloud2 c = PointCloud2FromXyz(Cloud(64, static_cast<float>(t)), "s", t);
      if (!w->Write(topic, t, SerializePointCloud2(c)).ok()) ::_exit(3);
      if (w->messages_pending() == 0) {
        const int64_t done = w->messages_committed();
        if (::write(fds[1], &done, sizeof(done)) != sizeof(done)) ::_exit(4);
      }
    }
  }
  ::close(fds[1]);
  int64_t reported = 0, done = 0;
  while (reported < 40 * kBatch && ::read(fds[0], &done, sizeof(done)) == sizeof(done)) {
    reported = done;
  }
  ASSERT_EQ(::kill(child, SIGKILL), 0);
  int status = 0;
  ::waitpid(child, &status, 0);
  ::close(fds[0]);
  ASSERT_TRUE(WIFSIGNALED(status)) << "the writer exited by itself: " << status;
  EXPECT_TRUE(fs::exists(dir + "/" + fs::path(dir).filename().string() + "_0.db3-wal"));

  std::unique_ptr<Rosbag2Reader> r;
  const Status st = Rosbag2Reader::Open(dir, &r);
  ASSERT_TRUE(st.ok()) << st.ToString();
  int64_t n = 0, next = 0;
  ASSERT_TRUE(r->Read({}, [&](const BagMessage& m) {
                 RosPointCloud2 c;
                 PN4D_RETURN_IF_ERROR(DeserializePointCloud2(m.data.data(), m.data.size(), &c));
                 PointCloud xyz;
                 PN4D_RETURN_IF_ERROR(XyzFromPointCloud2(c, &xyz));
                 EXPECT_EQ(m.timestamp_ns, next);
                 EXPECT_EQ(xyz, Cloud(64, static_cast<float>(next)));
                 ++next;
                 ++n;
                 return Status::Ok();
               }).ok());
  EXPECT_GE(n, reported);
  EXPECT_EQ(n % kBatch, 0) << "a partial batch survived";
  EXPECT_EQ(Sqlite3Cli(r->db_path(), "PRAGMA integrity_check;"), "ok\n");
  fs::remove_all(dir);
}

}  // namespace
}  // namespace pn4d::datasets
