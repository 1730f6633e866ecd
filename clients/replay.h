// Replay: M simulated robots, each publishing Synth4D episodes (or a stream
// recording's frames) at R Hz to
// pn4d-serve (native PointFrame or ROS 2 PointCloud2), while the labels that
// come back are matched to the frames by (stream, seq) for the online
// accuracy against ground truth and the client-side latency.
//
// RunReplay owns its robot threads for the duration of the call; the Client
// must not be used by anything else meanwhile. Not reentrant.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "clients/client.h"
#include "datasets/recording.h"
#include "datasets/synth4d.h"

namespace pn4d::clients {

enum class ReplayFormat { kNative, kPointCloud2 };

struct ReplayOptions {
  int robots = 4;
  double rate_hz = 10.0;
  int episodes_per_robot = 1;
  int64_t first_episode = 0;
  ReplayFormat format = ReplayFormat::kNative;
  // Native: stream id of robot i is "<stream_prefix><i>". PointCloud2: all
  // robots publish on ROS topic `cloud_topic` with header.frame_id
  // "<stream_prefix><i>" (run the service with --pointcloud2 <topic>
  // --frame-id-streams).
  std::string stream_prefix = "robot-";
  std::string cloud_topic = "pn4d/points";
  datasets::Synth4DConfig synth;
  // When set, frames come from this stream recording (.pn4drec) instead of
  // Synth4D: robot i replays recorded stream i mod S (S streams in the file),
  // with the recorded ground truth; episodes_per_robot is ignored.
  std::string recording;
  // Or from this ROS 2 bag (rosbag2 sqlite3): each sensor_msgs/msg/PointCloud2
  // topic is a recorded stream, in topic order, its ground truth the
  // pn4d_msgs/msg/FrameLabels topic "<namespace>/ground_truth" beside it
  // (what `pn4d synth --bag` writes).
  std::string bag;
  // With `bag`: publish as the bag's robots did, one robot per PointCloud2
  // topic, each on that topic's own name (ROS topic "/ns/points" ->
  // DDS "rt/ns/points") with its recorded header.frame_id; robots and
  // stream_prefix are then unused. The service subscribes those topics
  // (--pointcloud2 ns/points ...); its stream ids are the topic names
  // ("ns/points"), or with stream_id_from_frame_id the frame ids, as the
  // service's --frame-id-streams.
  bool bag_topics = false;
  bool stream_id_from_frame_id = false;
  // > 0: recorded streams are paced by their recorded timestamps, this many
  // times faster (1 = as recorded) instead of at rate_hz.
  double speed = 0;
  int trailing_wait_ms = 3000;  // after the last frame, wait this long for labels
  int replicas = 1;             // wait for this many service replicas before sending
};

struct StreamReplayStats {
  std::string stream_id;
  int64_t frames_sent = 0;
  int64_t labels = 0;              // labels that answered a sent frame, any status
  int64_t labelled_ok = 0;         // processed (OK or a reset status)
  int64_t correct = 0;             // action label equals ground truth
  int64_t dropped = 0;             // counted by the service in later labels
  int64_t refused = 0;             // invalid / session limit
  std::vector<double> latency_ms;  // publish -> label received, on this host
};

struct ReplayReport {
  std::vector<StreamReplayStats> streams;
  StreamReplayStats total;
  double seconds = 0;
  // Markdown table: stream | sent | labelled | dropped | accuracy | p50 | p99.
  std::string ToMarkdown() const;
};

// `progress` (may be empty) is called about once a second from the calling
// thread with the frames sent so far and the labels received.
Status RunReplay(Client* client, const ReplayOptions& opt,
                 const std::function<void(int64_t sent, int64_t labels)>& progress,
                 ReplayReport* report);

}  // namespace pn4d::clients
