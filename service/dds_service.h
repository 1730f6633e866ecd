// DdsService: the daemon's DDS side. It owns the participant, the readers
// (native PointFrame, each configured PointCloud2 topic, BatchRequest) and
// the writers (FrameLabels, Telemetry, BatchReply). Reader callbacks decode
// and validate, then hand frames to the Pipeline and requests to the
// BatchService; it is the LabelSink and BatchReplySink they publish through.
//
// Thread-safety: OpenWriters, then OpenReaders, then CloseReaders, then
// destruction, from one thread. The sinks and PublishTelemetry may be called
// from any thread (Fast DDS writers are thread-safe).
#pragma once

#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/DataReaderListener.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/ContentFilteredTopic.hpp>
#include <fastdds/dds/topic/Topic.hpp>

#include <atomic>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "pn4d/proto/serve_config.pb.h"
#include "pn4d_telemetry.h"
#include "service/batch_service.h"
#include "service/fleet_membership.h"
#include "service/instance_releaser.h"
#include "service/label_gate.h"
#include "service/label_sink.h"
#include "service/pipeline.h"
#include "service/rate_limited_log.h"
#include "service/stream_ownership.h"
#include "wire/topic_names.h"

namespace pn4d::service {

class DdsService : public LabelSink, public BatchReplySink {
 public:
  DdsService(const proto::ServeConfig& config, RateLimitedLog* log);
  ~DdsService() override;
  // A sample over its reader's reception limit, dropped by DDS as it
  // arrived (wire::SetReceptionDropHandler): counted oversized and logged.
  void OnReceptionDrop(uint64_t bytes, uint64_t limit);

  // Participant, types, topics and writers.
  Status OpenWriters();
  // Readers: from here on, frames and requests flow in. Both must outlive
  // CloseReaders.
  Status OpenReaders(Pipeline* pipeline, BatchService* batch);
  // Deletes the readers; when it returns, no callback is running or will run.
  void CloseReaders();

  bool PublishLabel(const msg::FrameLabels& label) override;
  void StreamEnded(const std::string& stream_id) override;
  bool PublishReply(const msg::BatchReply& reply) override;
  bool PublishTelemetry(const msg::Telemetry& report);

  // Fleet (docs/design/fleet.md), before OpenWriters: frames are read
  // through the fleet's content filter, and only those of streams
  // `ownership` serves are taken; `announce` is this replica's membership
  // sample. Both outlive the service.
  void EnableFleet(StreamOwnership* ownership, msg::ReplicaAnnounce announce);
  FleetMembership* membership() { return membership_.get(); }
  // The frames' filter follows the live set (repeats are ignored). Main loop.
  void UpdateFleetFilter(const std::vector<std::string>& members,
                         const std::vector<std::string>& previous_in_grace,
                         const std::vector<std::string>& earlier_in_grace = {});
  // PointCloud2 topics in a fleet (stream id from the topic): a reader on
  // exactly the topics whose stream this replica serves now (during a
  // grace, also those it served before). Main loop.
  void UpdateCloudReaders(int64_t now_ns);
  // The PointCloud2 topics it has a reader on now. Main loop.
  size_t cloud_readers() const { return cloud_readers_.size(); }
  // A moving stream's state, for its next owner. Any thread.
  bool PublishState(const msg::StreamState& state);
  // How many readers the state writer has ever matched (a replica that
  // starts matches it): 0 outside a fleet. Main loop.
  uint64_t state_readers_matched() const;
  // The latest snapshot of a stream this replica is the standby of, taken
  // out of the cache; null when none came. Any thread.
  std::unique_ptr<msg::StreamState> TakeSnapshot(const std::string& stream_id);
  // Where the peers' notices on the state topic go (FleetController::
  // OnNotice); before it is set, they are dropped (this replica then serves
  // nothing yet). Any thread; `handler` is called from DDS's.
  void SetFleetNoticeHandler(std::function<void(const msg::StreamState&)> handler);
  uint64_t frames_not_served() const { return frames_not_served_.load(); }
  // Every frame sample the readers took (PointFrame or PointCloud2), served
  // here or not: whether this replica hears robots at all. Any thread.
  uint64_t frames_heard() const { return frames_heard_.load(std::memory_order_relaxed); }
  // Paused, the readers drop every frame (counted as not served): a replica
  // that may be cut off from its fleet (FleetController). Any thread.
  void SetIntakePaused(bool paused) { intake_paused_.store(paused, std::memory_order_relaxed); }
  // The labels writer's instance releaser; null for unkeyed or
  // transient-local labels.
  const InstanceReleaser* label_releaser() const { return releaser_.get(); }
  // Replication 2's label arbitration; null otherwise.
  LabelGate* label_gate() { return gate_.get(); }

  uint64_t samples_lost() const { return samples_lost_.load(); }
  uint64_t samples_rejected() const { return samples_rejected_.load(); }
  // Input samples refused before decoding: larger than their type's bound
  // (service/sample_bounds.h), or undecodable.
  uint64_t samples_oversized() const { return samples_oversized_.load(); }
  uint64_t samples_malformed() const;
  const wire::ServiceNames& names() const { return names_; }

  class FrameListener;
  class Cloud2Listener;
  class BatchListener;
  class StateListener;
  class LabelsListener;

 private:
  friend class StateListener;
  friend class LabelsListener;
  friend class FrameListener;
  friend class Cloud2Listener;
  friend class BatchListener;

  eprosima::fastdds::dds::Topic* MakeTopic(const std::string& name, const std::string& type);
  // Whether this replica serves the stream now; counts the frames it drops.
  bool Serves(const std::string& stream_id, int64_t now_ns);
  // A label on the labels writer (through the releaser when there is one).
  bool WriteLabel(const msg::FrameLabels& label);
  // The input types with their sample bounds, registered before the rest.
  Status RegisterBoundedTypes();

  const proto::ServeConfig& config_;
  RateLimitedLog* log_;
  wire::ServiceNames names_;
  FrameLimits limits_;
  int max_instances_;
  Pipeline* pipeline_ = nullptr;
  bool balanced_ = false;  // fleet.assignment ASSIGNMENT_BALANCED
  BatchService* batch_ = nullptr;

  eprosima::fastdds::dds::DomainParticipant* participant_ = nullptr;
  eprosima::fastdds::dds::Publisher* publisher_ = nullptr;
  eprosima::fastdds::dds::Subscriber* subscriber_ = nullptr;
  eprosima::fastdds::dds::DataWriter* labels_writer_ = nullptr;
  std::unique_ptr<InstanceReleaser> releaser_;  // keyed labels only
  eprosima::fastdds::dds::DataWriter* telemetry_writer_ = nullptr;
  eprosima::fastdds::dds::DataWriter* state_writer_ = nullptr;
  std::unique_ptr<InstanceReleaser> state_releaser_;  // with state_writer_
  eprosima::fastdds::dds::ContentFilteredTopic* frames_filter_ = nullptr;
  std::vector<std::string> filter_params_;
  StreamOwnership* ownership_ = nullptr;
  msg::ReplicaAnnounce announce_;
  std::unique_ptr<FleetMembership> membership_;
  std::unique_ptr<LabelGate> gate_;
  std::atomic<uint64_t> frames_not_served_{0};
  std::atomic<uint64_t> frames_heard_{0};
  std::atomic<bool> intake_paused_{false};
  // One snapshot per stream this replica stands by for, at most
  // max_instances_ of them, each StateBytes of the model.
  std::mutex snapshots_mu_;
  std::map<std::string, std::unique_ptr<msg::StreamState>> snapshots_;
  std::mutex notice_handler_mu_;
  std::function<void(const msg::StreamState&)> notice_handler_;
  eprosima::fastdds::dds::DataWriter* reply_writer_ = nullptr;
  std::vector<eprosima::fastdds::dds::DataReader*> readers_;
  struct CloudReader {
    eprosima::fastdds::dds::DataReader* reader = nullptr;
    std::unique_ptr<eprosima::fastdds::dds::DataReaderListener> listener;
  };
  std::vector<std::string> cloud_topics_;  // fleet: subscribed while owned
  std::map<std::string, CloudReader> cloud_readers_;
  std::vector<std::unique_ptr<eprosima::fastdds::dds::DataReaderListener>> listeners_;

  std::atomic<uint64_t> samples_lost_{0};
  std::atomic<uint64_t> samples_rejected_{0};
  std::atomic<uint64_t> samples_oversized_{0};
  uint64_t malformed_at_start_ = 0;
  // Fixed payload sizes of the frames and PointCloud2 readers, as Fast DDS
  // reports them when it drops a larger sample (OnReceptionDrop).
  uint64_t frame_payload_bytes_ = 0;
  uint64_t cloud_payload_bytes_ = 0;
};

}  // namespace pn4d::service
