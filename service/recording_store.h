// RecordingStore: every stream's frames, as the model saw them (resampled to
// its N points), and their labels, written to a ROS 2 bag (rosbag2 sqlite3,
// datasets/rosbag2_sqlite.h) off the online path. A stream "S" becomes two
// topics: /pn4d_store/<S>/points (sensor_msgs/msg/PointCloud2, frame_id S)
// and /pn4d_store/<S>/labels (pn4d_msgs/msg/FrameLabels), where <S> is S with
// every character outside [A-Za-z0-9_] replaced by '_' (and, if that changed
// it, a hash suffix, so two streams never share a topic).
//
// Workers call Record, which takes the frame by shared pointer (no copy of
// its points) and a copy of its label, and never blocks: it pushes onto a
// bounded lock-free queue, and a full queue counts the frame as not
// recorded. One writer thread resamples, serialises and writes in
// transactions of `batch_messages`, and applies retention every
// `prune_interval_ms`. docs/design/recording.md has the invariants.
//
// Record, the counters and the accessors are safe from any thread; Open,
// Start and Stop from one.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <string>
#include <thread>
#include <unordered_map>

#include "concurrentqueue/blockingconcurrentqueue.h"
#include "datasets/rosbag2_sqlite.h"
#include "pn4d/proto/serve_config.pb.h"
#include "pn4d_labels.h"
#include "service/frame.h"

namespace pn4d::service {

struct RecordingOptions {
  std::string dir;     // the bag directory: created, or appended to when it holds a bag
  int num_points = 0;  // the online model's N
  int batch_messages = 256;
  int queue_capacity = 4096;  // frames waiting for the writer
  int64_t max_age_ns = 0;     // 0: no limit
  int64_t max_bytes_per_topic = 0;
  int64_t max_bytes_per_stream = 0;  // a stream's clouds and labels together
  int64_t max_total_bytes = 0;
  int64_t prune_interval_ns = 1'000'000'000;
  int64_t commit_interval_ns = 200'000'000;  // a partial batch is committed after this long
  int nice = 10;  // niceness added to the writer thread (Linux nices threads one by one)
};

// RecordingOptions from a validated config's `recording` and the model's N.
RecordingOptions RecordingOptionsFromConfig(const proto::RecordingConfig& config, int num_points);
// The topic prefix of a stream's two topics ("/pn4d_store/<S>").
std::string StoreTopicPrefix(const std::string& stream_id);

class RecordingStore {
 public:
  static Status Open(const RecordingOptions& options, std::unique_ptr<RecordingStore>* out);
  ~RecordingStore();

  void Start();
  // Writes what is queued, commits, applies retention, writes
  // metadata.yaml, closes the bag.
  Status Stop();

  // Queues one labelled frame: `frame` was stepped as frame `frame_index`
  // of a session seeded `sample_seed`. False (counted) when the queue is full.
  bool Record(SharedFrame frame, uint64_t sample_seed, const msg::FrameLabels& label);

  uint64_t frames_recorded() const { return recorded_.load(std::memory_order_relaxed); }
  uint64_t frames_not_recorded() const { return not_recorded_.load(std::memory_order_relaxed); }
  // Payload bytes in the store (written, less what retention deleted).
  uint64_t store_bytes() const { return store_bytes_.load(std::memory_order_relaxed); }
  // The longest a frame of the last committed batch waited from Record to
  // its commit.
  uint64_t write_lag_ns() const { return write_lag_ns_.load(std::memory_order_relaxed); }
  uint64_t retention_messages_deleted() const { return deleted_.load(std::memory_order_relaxed); }
  uint64_t retention_bytes_deleted() const { return deleted_bytes_.load(); }
  const std::string& dir() const { return options_.dir; }

 private:
  struct Item {
    SharedFrame frame;
    uint64_t sample_seed = 0;
    msg::FrameLabels label;
    int64_t queued_steady_ns = 0;
  };
  struct StreamTopics {
    int64_t points = 0;
    int64_t labels = 0;
  };

  explicit RecordingStore(const RecordingOptions& options) : options_(options) {}
  void WriterLoop();
  Status Write(const Item& item);
  Status CommitBatch();
  Status Prune();

  const RecordingOptions options_;
  std::unique_ptr<datasets::Rosbag2Writer> bag_;
  moodycamel::BlockingConcurrentQueue<Item> queue_;
  std::atomic<int> queued_{0};
  std::atomic<bool> stop_{false};
  std::thread writer_;
  Status writer_status_;  // the writer thread's first error; read after join
  // Writer thread only.
  std::unordered_map<std::string, StreamTopics> topics_;
  int64_t oldest_uncommitted_ns_ = 0;
  int64_t last_commit_ns_ = 0;
  int64_t last_prune_ns_ = 0;

  std::atomic<uint64_t> recorded_{0}, not_recorded_{0}, store_bytes_{0}, write_lag_ns_{0},
      deleted_{0}, deleted_bytes_{0};
};

}  // namespace pn4d::service
