// ROS 2 bags in rosbag2's sqlite3 storage layout, as rosbag2 Iron and Jazzy
// write it: a bag is a directory holding `<name>_0.db3` (SQLite; tables
// `schema` (version 4), `metadata`, `topics`, `message_definitions`,
// `messages`, index `timestamp_idx`) and `metadata.yaml` (version 8, Iron's
// layout). Messages are opaque serialised blobs here (CDR with its 4-byte
// encapsulation header for ROS 2 messages; datasets/ros_cdr.h makes them).
// docs/design/recording.md says what is followed and what is not.
//
// The writer runs the database in WAL mode with synchronous=NORMAL and groups
// messages into transactions of `batch_messages`: a process killed at any
// point (kill -9) leaves a bag that opens, holding every message of every
// committed batch. metadata.yaml is written by Close (and WriteMetadata);
// readers here never need it, only ROS 2 tools do.
//
// A writer or a reader belongs to one thread at a time. One writer and any
// number of readers (other objects, any threads or processes) may use one bag
// at once: WAL lets readers see the last committed batch while the writer
// appends.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "common/status.h"

struct sqlite3;
struct sqlite3_stmt;

namespace pn4d::datasets {

inline constexpr int kRosbag2SchemaVersion = 4;
inline constexpr int kRosbag2MetadataVersion = 8;

// The offered QoS of a topic, as rosbag2 records it (metadata version 8).
enum class BagQos { kSensorData, kReliable };
std::string OfferedQosYaml(BagQos qos);

struct BagTopic {
  int64_t id = 0;
  std::string name;  // a ROS topic name, "/lidar/front"
  std::string type;  // "sensor_msgs/msg/PointCloud2"
  std::string serialization_format = "cdr";
  std::string offered_qos_profiles;
};

struct BagMessage {
  int64_t id = 0;  // row id: increasing in write order
  int64_t topic_id = 0;
  int64_t timestamp_ns = 0;  // receive time, ns since the epoch
  std::vector<uint8_t> data;
};

// Retention: what Prune deletes. Zero means no limit. Bytes are message
// payload bytes (the blobs), oldest deleted first (by timestamp, then row).
struct BagRetention {
  int64_t max_age_ns = 0;           // messages older than now - max_age_ns
  int64_t max_bytes_per_topic = 0;  // per topic, the newest that fit are kept
  // Then per namespace: the topics whose names agree up to their last '/'
  // ("/ns/a" and "/ns/b" share "/ns"), as one recorded stream's do.
  int64_t max_bytes_per_namespace = 0;
  int64_t max_total_bytes = 0;  // then over all topics
};

struct BagPruneResult {
  int64_t messages_deleted = 0;
  int64_t bytes_deleted = 0;
};

struct BagWriterOptions {
  int batch_messages = 256;         // messages per transaction
  std::string ros_distro = "iron";  // schema.ros_distro and metadata.yaml's ros_distro
};

class Rosbag2Writer {
 public:
  // Creates bag directory `dir` (which must not exist, or be empty) and its
  // `<basename>_0.db3`.
  static Status Create(const std::string& dir, const BagWriterOptions& options,
                       std::unique_ptr<Rosbag2Writer>* out);
  // Opens an existing bag written by this class (or rosbag2, schema 3 or 4)
  // to append to it; its topics are kept.
  static Status OpenAppend(const std::string& dir, const BagWriterOptions& options,
                           std::unique_ptr<Rosbag2Writer>* out);
  ~Rosbag2Writer();  // Close() if not closed; errors are lost, so call Close.

  // The id of topic `name`, created with `type` and `qos_yaml` if new. A
  // topic that exists with another type is InvalidArgument.
  Status AddTopic(const std::string& name, const std::string& type, const std::string& qos_yaml,
                  int64_t* topic_id);
  // Queues a message in the open transaction; commits every batch_messages.
  Status Write(int64_t topic_id, int64_t timestamp_ns, const uint8_t* data, size_t size);
  Status Write(int64_t topic_id, int64_t timestamp_ns, const std::vector<uint8_t>& data) {
    return Write(topic_id, timestamp_ns, data.data(), data.size());
  }
  // Commits the open transaction (if any).
  Status Commit();
  // Deletes what `limits` say at time `now_ns` (commits first).
  Status Prune(const BagRetention& limits, int64_t now_ns, BagPruneResult* result);
  // Writes metadata.yaml and the metadata table's row from the database.
  Status WriteMetadata();
  // Commits, writes the metadata, checkpoints the WAL into the .db3.
  Status Close();

  // Messages this writer wrote and committed, and those in the open batch.
  int64_t messages_committed() const { return committed_; }
  int64_t messages_pending() const { return pending_; }
  const std::string& dir() const { return dir_; }
  const std::string& db_path() const { return db_path_; }
  // Payload bytes of the messages in the store (committed and pending).
  Status PayloadBytes(int64_t* bytes);

 private:
  Rosbag2Writer() = default;
  Status Init(bool create);
  Status Exec(const std::string& sql, const char* what);
  Status Begin();

  std::string dir_, db_path_;
  BagWriterOptions options_;
  sqlite3* db_ = nullptr;
  sqlite3_stmt* insert_ = nullptr;
  bool in_transaction_ = false;
  int64_t pending_ = 0;
  int64_t committed_ = 0;
};

struct BagReadFilter {
  std::vector<int64_t> topic_ids;  // empty: every topic
  int64_t from_ns = INT64_MIN;     // inclusive timestamp range
  int64_t to_ns = INT64_MAX;
};

class Rosbag2Reader {
 public:
  // `path` is a bag directory (holding one .db3) or a .db3 file.
  static Status Open(const std::string& path, std::unique_ptr<Rosbag2Reader>* out);
  ~Rosbag2Reader();

  const std::vector<BagTopic>& topics() const { return topics_; }
  const BagTopic* FindTopic(const std::string& name) const;
  int schema_version() const { return schema_version_; }
  const std::string& db_path() const { return db_path_; }

  // Visits the messages that pass `filter` in (timestamp, row id) order,
  // streaming: one message in memory at a time. A visitor's error stops the
  // read and is returned.
  Status Read(const BagReadFilter& filter,
              const std::function<Status(const BagMessage&)>& visit) const;
  Status Count(const BagReadFilter& filter, int64_t* messages) const;

 private:
  Rosbag2Reader() = default;
  std::string db_path_;
  sqlite3* db_ = nullptr;
  int schema_version_ = 0;
  std::vector<BagTopic> topics_;
};

}  // namespace pn4d::datasets
