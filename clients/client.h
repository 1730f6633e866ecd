// pn4d::clients::Client: what a robot or a tool needs to talk to pn4d-serve
// over DDS — publish native frames or ROS 2 PointCloud2, receive labels and
// telemetry through callbacks, and make batch requests that wait for their
// reply. One participant per Client.
//
// Thread-safety: Publish* and Batch may be called from any thread. Label and
// telemetry callbacks run on Fast DDS's receive threads, possibly
// concurrently with each other; they must not block for long. Subscribe*
// must be called before the first message is expected, from one thread.
#pragma once

#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>

#include <atomic>
#include <condition_variable>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "common/status.h"
#include "pn4d/proto/wire_config.pb.h"
#include "pn4d_batch.h"
#include "pn4d_frames.h"
#include "pn4d_labels.h"
#include "pn4d_telemetry.h"
#include "sensor_msgs_pointcloud2.h"
#include "wire/security.h"
#include "wire/topic_names.h"

namespace pn4d::clients {

struct ClientOptions {
  int domain_id = 0;
  std::string profiles_file;  // Fast DDS XML; empty: built-in transports
  std::string profile;        // participant profile name in that file
  std::string name = "pn4d-client";
  proto::ServeTopics topics;  // must name topics as the service does
  proto::DdsQos frames_qos;   // depth 0: ROS sensor-data QoS (best effort, keep last 5)
  int labels_depth = 256;     // labels kept per stream until the callback took them
  // Registers the fleet's filter class, so that frames go only to the
  // replicas that serve their stream (docs/design/fleet.md).
  bool fleet_filter = true;
  // The most points one of this client's frames carries (0: not known).
  // Fast DDS 2.9 cannot send a sample over one datagram (about 5,000
  // points) by UDP to a reader that filters on the writer's side: above
  // that, Init turns fleet_filter off and says so, and the replicas filter.
  // Not known (0): PublishFrame says so once, at the first such frame.
  int max_frame_points = 0;
  std::string discovery_servers;  // "IP:PORT;...": discovery servers, not multicast
  std::string initial_peers;      // "IP[:PORT];...": unicast peers (wire/participant.h)
  // The participant's discovery lease (0: Fast DDS's default, 20 s, as a
  // ROS 2 node's): how long peers keep it after they stop hearing it.
  int lease_ms = 0;
  wire::SecurityOptions security;  // set: DDS Security as this identity
  // False for tools that never publish frames (monitor, batch): an
  // operator's permissions do not allow a frames writer.
  bool publish_frames = true;
};

class Client {
 public:
  using LabelCallback = std::function<void(const msg::FrameLabels&)>;
  using TelemetryCallback = std::function<void(const msg::Telemetry&)>;

  static Status Create(const ClientOptions& opt, std::unique_ptr<Client>* out);
  ~Client();

  Status PublishFrame(const msg::PointFrame& frame);
  // Publishes on ROS 2 topic `ros_topic` (DDS topic rt/<ros_topic>).
  Status PublishCloud(const std::string& ros_topic, const sensor_msgs::msg::dds_::PointCloud2_& c);

  Status SubscribeLabels(LabelCallback cb);
  // Deletes the labels reader; when it returns the callback is not running
  // and will not run again.
  void UnsubscribeLabels();
  Status SubscribeTelemetry(TelemetryCallback cb);

  // Publishes `request` (request_id and client_id filled if empty) and
  // hands each reply chunk with its request_id to `on_chunk`, in chunk
  // order, until the final one. `timeout_ms` bounds the wait for each chunk
  // (a long store request sends one per window). An IoError names a
  // missing, late or out-of-order chunk.
  using ChunkCallback = std::function<void(const msg::BatchReply&)>;
  Status BatchChunks(msg::BatchRequest request, int timeout_ms, const ChunkCallback& on_chunk);
  // BatchChunks, with the chunks gathered into one reply: every chunk's
  // labels in order, and the final chunk's status, clip and counts.
  Status Batch(msg::BatchRequest request, int timeout_ms, msg::BatchReply* reply);

  // Waits until the service's frame reader (and, if subscribed, labels
  // writer) have matched ours, plus a grace for the service's side of the
  // match (see kRemoteMatchGrace in client.cc). With `replicas` > 1, waits
  // for that many of each (a fleet: a stream's frames go to its owner
  // only, so a replica not matched yet would miss them). False on timeout.
  bool WaitForService(int timeout_ms, int replicas = 1);
  // The readers matched now on a PointCloud2 topic written with PublishCloud.
  int CloudReadersMatched(const std::string& ros_topic);
  // Same for a PointCloud2 topic written with PublishCloud.
  bool WaitForCloudReader(const std::string& ros_topic, int timeout_ms);

  const wire::ServiceNames& names() const { return names_; }

  class LabelListener;
  class TelemetryListener;
  class ReplyListener;

 private:
  Client() = default;
  Status Init(const ClientOptions& opt);
  eprosima::fastdds::dds::DataWriter* CloudWriter(const std::string& ros_topic, Status* st);
  eprosima::fastdds::dds::Topic* GetTopic(const std::string& name, const std::string& type);
  // With security on, where to look when an endpoint cannot be made.
  std::string NotPermittedHint() const;

  ClientOptions options_;
  // With fleet_filter: the largest frame the filtered writer can send.
  uint32_t max_filtered_frame_bytes_ = 0;
  std::atomic<bool> warned_unfilterable_{false};  // a frame over it was published
  wire::ServiceNames names_;
  eprosima::fastdds::dds::DomainParticipant* participant_ = nullptr;
  eprosima::fastdds::dds::Publisher* publisher_ = nullptr;
  eprosima::fastdds::dds::Subscriber* subscriber_ = nullptr;
  eprosima::fastdds::dds::DataWriter* frames_writer_ = nullptr;
  eprosima::fastdds::dds::DataWriter* request_writer_ = nullptr;
  eprosima::fastdds::dds::DataReader* labels_reader_ = nullptr;
  eprosima::fastdds::dds::DataReader* telemetry_reader_ = nullptr;
  eprosima::fastdds::dds::DataReader* reply_reader_ = nullptr;
  std::vector<std::unique_ptr<eprosima::fastdds::dds::DataReaderListener>> listeners_;

  std::mutex mu_;  // cloud writers, topics, pending replies
  std::map<std::string, eprosima::fastdds::dds::DataWriter*> cloud_writers_;
  std::map<std::string, eprosima::fastdds::dds::Topic*> topics_;
  std::condition_variable reply_cv_;
  // Reply chunks of the requests being waited for, by request_id; chunks of
  // any other request are dropped on arrival.
  std::map<std::string, std::deque<msg::BatchReply>> replies_;
  uint64_t next_request_ = 0;
};

}  // namespace pn4d::clients
