#include "service/dds_service.h"

#include <spdlog/spdlog.h>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>

#include <chrono>

#include "common/clock.h"
#include "pn4d_batchPubSubTypes.h"
#include "pn4d_fleetPubSubTypes.h"
#include "pn4d_framesPubSubTypes.h"
#include "pn4d_labelsPubSubTypes.h"
#include "pn4d_telemetryPubSubTypes.h"
#include "sensor_msgs_pointcloud2PubSubTypes.h"
#include "service/fleet_controller.h"
#include "service/frame_from_wire.h"
#include "service/frame_validator.h"
#include "service/sample_bounds.h"
#include "wire/fleet_filter.h"
#include "wire/participant.h"
#include "wire/qos.h"
#include "wire/security.h"

namespace pn4d::service {

namespace dds = eprosima::fastdds::dds;

namespace {

// Unregisters `stream_id`'s instance on `writer` (an InstanceReleaser's
// unregistration); logs why it could not.
template <typename Sample>
bool UnregisterStream(dds::DataWriter* writer, const std::string& stream_id, const char* what,
                      RateLimitedLog* log) {
  Sample key;
  key.stream_id(stream_id);
  const ReturnCode_t rc = writer->unregister_instance(&key, dds::HANDLE_NIL);
  if (rc == ReturnCode_t::RETCODE_OK) return true;
  log->Warn(Problem::kPublish, "stream '" + stream_id + "': its " + what +
                                   " instance could not be released (unregister_instance "
                                   "returned " +
                                   std::to_string(rc()) + ")");
  return false;
}

// Lost and rejected samples are DDS's own drops (a best-effort fragment that
// never came, a reader resource limit): counted and logged, never silent.
class CountingListener : public dds::DataReaderListener {
 public:
  CountingListener(std::atomic<uint64_t>* lost, std::atomic<uint64_t>* rejected,
                   RateLimitedLog* log, std::string topic)
      : lost_(lost), rejected_(rejected), log_(log), topic_(std::move(topic)) {}
  void on_sample_lost(dds::DataReader*, const dds::SampleLostStatus& s) override {
    lost_->fetch_add(static_cast<uint64_t>(s.total_count_change));
    if (!warn_lost_) return;
    log_->Warn(Problem::kDdsSampleLost, "topic " + topic_ + ": " +
                                            std::to_string(s.total_count_change) +
                                            " sample(s) lost in transport");
  }
  void on_sample_rejected(dds::DataReader*, const dds::SampleRejectedStatus& s) override {
    rejected_->fetch_add(static_cast<uint64_t>(s.total_count_change));
    log_->Warn(Problem::kDdsSampleRejected,
               "topic " + topic_ + ": " + std::to_string(s.total_count_change) +
                   " sample(s) rejected by reader resource limits (reason " +
                   std::to_string(static_cast<int>(s.last_reason)) + ")");
  }

 protected:
  std::atomic<uint64_t>* lost_;
  std::atomic<uint64_t>* rejected_;
  RateLimitedLog* log_;
  std::string topic_;
  // A fleet's best-effort frames reader sees every frame the writer
  // filtered out for it as a hole in the writer's sequence: counted, but
  // not worth a warning (docs/design/fleet.md).
  bool warn_lost_ = true;
};

// The take loop of the input readers: takes `reader`'s samples one at a
// time into one reused sample and hands each that carries data to
// `on_sample`, with the clocks read just before its take and, for a sample
// refused for its size, that size (service/sample_bounds.h). The sample is
// this thread's, kept across calls, so that its buffers (which
// FrameFromPointFrame swaps with a recycled frame's) are deserialised into
// without allocating.
template <typename Sample, typename OnSample>
void TakeEachSample(dds::DataReader* reader, OnSample on_sample) {
  thread_local Sample sample;
  dds::SampleInfo info;
  for (;;) {
    const SampleArrival arrival = SampleArrival::Now();
    (void)TakeRefusedSample();
    if (reader->take_next_sample(&sample, &info) != ReturnCode_t::RETCODE_OK) return;
    const RefusedSample refused = TakeRefusedSample();
    // Fast DDS may hand over a sample whose deserialisation failed as
    // valid data: it was counted (samples_malformed) and is skipped.
    if (info.valid_data && !refused.malformed) on_sample(sample, arrival, refused);
  }
}

}  // namespace

class DdsService::FrameListener : public CountingListener {
 public:
  FrameListener(DdsService* svc, const std::string& topic)
      : CountingListener(&svc->samples_lost_, &svc->samples_rejected_, svc->log_, topic),
        svc_(svc) {
    warn_lost_ = svc->ownership_ == nullptr;
  }

  void on_subscription_matched(dds::DataReader*, const dds::SubscriptionMatchedStatus& s) override {
    // When a robot's writer matched: a replica that starts discovers a
    // robot at the robot's next announcement (docs/design/fleet.md).
    spdlog::debug("frames: {} writer(s) matched ({:+d})", s.current_count, s.current_count_change);
  }
  void on_data_available(dds::DataReader* reader) override {
    TakeEachSample<msg::PointFrame>(reader, [this](msg::PointFrame& sample,
                                                   const SampleArrival& arrival,
                                                   const RefusedSample& oversized) {
      if (oversized.oversized()) svc_->samples_oversized_.fetch_add(1);
      if (!svc_->Serves(sample.stream_id(), arrival.steady_ns)) return;
      FramePtr frame;
      const Status st = oversized.oversized()
                            ? OversizedStatus(oversized, "PointFrame",
                                              "pipeline.max_points, pipeline.max_stream_id_length")
                            : FrameFromPointFrame(&sample, svc_->limits_, arrival, &frame);
      if (!st.ok()) {
        svc_->pipeline_->RefuseInvalid(sample.stream_id(), sample.seq(), sample.source_stamp_ns(),
                                       sample.episode_id(), st);
        return;
      }
      svc_->pipeline_->Submit(std::move(frame));
    });
  }

 private:
  DdsService* svc_;
};

class DdsService::Cloud2Listener : public CountingListener {
 public:
  Cloud2Listener(DdsService* svc, const std::string& dds_topic)
      : CountingListener(&svc->samples_lost_, &svc->samples_rejected_, svc->log_, dds_topic),
        svc_(svc),
        topic_stream_id_(wire::StreamIdFromRosTopic(dds_topic)),
        stream_id_from_frame_id_(svc->config_.pointcloud2_stream_id() ==
                                 proto::STREAM_ID_FROM_FRAME_ID) {}

  void on_data_available(dds::DataReader* reader) override {
    TakeEachSample<sensor_msgs::msg::dds_::PointCloud2_>(
        reader, [this](const sensor_msgs::msg::dds_::PointCloud2_& cloud,
                       const SampleArrival& arrival, const RefusedSample& oversized) {
          if (oversized.oversized()) svc_->samples_oversized_.fetch_add(1);
          const std::string& stream_id =
              stream_id_from_frame_id_ ? cloud.header().frame_id() : topic_stream_id_;
          if (!svc_->Serves(stream_id, arrival.steady_ns)) return;
          FramePtr frame;
          const Status st =
              oversized.oversized()
                  ? OversizedStatus(oversized, "PointCloud2",
                                    "pipeline.max_points x pipeline.max_point_step")
                  : FrameFromPointCloud2(cloud, stream_id, svc_->limits_, arrival, &frame);
          if (!st.ok()) {
            const int64_t stamp_ns = PointCloud2StampNs(cloud);
            svc_->pipeline_->RefuseInvalid(stream_id, static_cast<uint64_t>(stamp_ns), stamp_ns, 0,
                                           st.WithContext("topic " + topic_));
            return;
          }
          svc_->pipeline_->Submit(std::move(frame));
        });
  }

 private:
  DdsService* svc_;
  const std::string topic_stream_id_;
  const bool stream_id_from_frame_id_;
};

class DdsService::BatchListener : public CountingListener {
 public:
  BatchListener(DdsService* svc, const std::string& topic)
      : CountingListener(&svc->samples_lost_, &svc->samples_rejected_, svc->log_, topic),
        svc_(svc) {}

  void on_data_available(dds::DataReader* reader) override {
    msg::BatchRequest req;
    dds::SampleInfo info;
    for (;;) {
      (void)TakeRefusedSample();
      if (reader->take_next_sample(&req, &info) != ReturnCode_t::RETCODE_OK) return;
      const RefusedSample refused = TakeRefusedSample();
      if (refused.oversized()) {
        svc_->samples_oversized_.fetch_add(1);
        svc_->batch_->Refuse(req, OversizedStatus(refused, "BatchRequest",
                                                  "batch.max_frames, batch.max_total_points"));
      } else if (info.valid_data && !refused.malformed) {  // a malformed one is only counted
        svc_->batch_->Submit(std::move(req));
      }
      req = msg::BatchRequest();
    }
  }

 private:
  DdsService* svc_;
};

// Streams handed over to this replica (docs/design/fleet.md).
// Replication 2: every label on the topic, for the LabelGate to learn what
// subscribers saw of the streams this replica stands by for.
class DdsService::LabelsListener : public CountingListener {
 public:
  LabelsListener(DdsService* svc, const std::string& topic)
      : CountingListener(&svc->samples_lost_, &svc->samples_rejected_, svc->log_, topic),
        svc_(svc) {}

  void on_data_available(dds::DataReader* reader) override {
    for (;;) {
      dds::SampleInfo info;
      if (reader->take_next_sample(&label_, &info) != ReturnCode_t::RETCODE_OK) return;
      if (info.valid_data) svc_->gate_->Observe(label_, SteadyNs());
    }
  }

 private:
  DdsService* svc_;
  msg::FrameLabels label_;
};

class DdsService::StateListener : public CountingListener {
 public:
  StateListener(DdsService* svc, const std::string& topic)
      : CountingListener(&svc->samples_lost_, &svc->samples_rejected_, svc->log_, topic),
        svc_(svc) {}

  void on_data_available(dds::DataReader* reader) override {
    for (;;) {
      auto state = std::make_unique<msg::StreamState>();
      dds::SampleInfo info;
      if (reader->take_next_sample(state.get(), &info) != ReturnCode_t::RETCODE_OK) return;
      if (!info.valid_data) continue;
      if (state->to_replica() == wire::NoticeAddressee(svc_->ownership_->self()) ||
          state->to_replica() == wire::NoticeAddressee(wire::kEveryReplica)) {
        std::function<void(const msg::StreamState&)> handler;
        {
          std::lock_guard lock(svc_->notice_handler_mu_);
          handler = svc_->notice_handler_;
        }
        if (handler) handler(*state);
        continue;
      }
      if (state->to_replica() != svc_->ownership_->self()) continue;
      // A peer's state names a stream as a frame would; one that could not
      // be a frame's is refused, not given a session.
      if (Status st = ValidateStreamId(state->stream_id(), svc_->limits_); !st.ok()) {
        svc_->log_->Warn(Problem::kInvalidInput, "a state from replica '" + state->from_replica() +
                                                     "' refused: " + st.message());
        continue;
      }
      if (state->snapshot()) {
        // Kept in case the stream's owner dies (FleetController).
        std::lock_guard lock(svc_->snapshots_mu_);
        auto& cache = svc_->snapshots_;
        // A standby never learns that a stream ended: past the instance
        // bound, a snapshot makes room by evicting another (its stream, if it
        // still lives, sends a fresh one within snapshot_every_frames).
        if (cache.size() >= static_cast<size_t>(svc_->max_instances_) &&
            cache.find(state->stream_id()) == cache.end()) {
          cache.erase(cache.begin());
        }
        cache[state->stream_id()] = std::move(state);
        continue;
      }
      // A state of another model is refused there, keeping its sequence
      // bookkeeping (Pipeline::ApplyAdoption).
      svc_->pipeline_->Adopt(std::move(state));
    }
  }

 private:
  DdsService* svc_;
};

DdsService::DdsService(const proto::ServeConfig& config, RateLimitedLog* log)
    : config_(config), log_(log), names_(wire::ResolveNames(config.topics())) {
  limits_.max_points = config.pipeline().max_points();
  limits_.max_stream_id_length = config.pipeline().max_stream_id_length();
  limits_.max_point_step = config.pipeline().max_point_step();
  // Streams the DDS endpoints track: the live sessions plus room for the
  // streams being refused or ended, so refusal labels still go out.
  max_instances_ = std::max(1024, 4 * config.pipeline().max_sessions());
}

DdsService::~DdsService() {
  // No drop is being handled once this returns (wire/security.h).
  wire::SetReceptionDropHandler(nullptr);
  CloseReaders();
  releaser_.reset();  // before their writers go
  state_releaser_.reset();
  wire::DeleteParticipant(participant_);
}

void DdsService::OnReceptionDrop(uint64_t bytes, uint64_t limit) {
  samples_oversized_.fetch_add(1);
  const bool frame = limit == frame_payload_bytes_;
  const bool cloud = limit == cloud_payload_bytes_;
  const std::string what = frame ? "PointFrame" : cloud ? "PointCloud2" : "input";
  const std::string from = frame   ? "pipeline.max_points, pipeline.max_stream_id_length"
                           : cloud ? "pipeline.max_points x pipeline.max_point_step"
                                   : "the input limits";
  log_->Warn(Problem::kDroppedAtReception,
             "a " + what + " sample of " + std::to_string(bytes) +
                 " bytes was dropped by DDS as it arrived, before any allocation: over the "
                 "reception limit of " +
                 std::to_string(limit) + " bytes (twice the bound from " + from +
                 ", and at least 33 MiB); it is not decoded, so no stream gets a label for it");
}

dds::Topic* DdsService::MakeTopic(const std::string& name, const std::string& type) {
  // A topic both read and written here (the fleet's state) is made once.
  if (dds::TopicDescription* known = participant_->lookup_topicdescription(name)) {
    return dynamic_cast<dds::Topic*>(known);
  }
  return participant_->create_topic(name, type, dds::TOPIC_QOS_DEFAULT);
}

uint64_t DdsService::samples_malformed() const { return MalformedSamples() - malformed_at_start_; }

Status DdsService::RegisterBoundedTypes() {
  BatchLimits batch;
  batch.frame = limits_;
  batch.max_frames = config_.batch().max_frames();
  batch.max_total_points = config_.batch().max_total_points();
  const uint32_t frame_bound = PointFrameSampleBound(limits_);
  const uint32_t cloud_bound = PointCloud2SampleBound(limits_);
  const uint32_t batch_bound = BatchRequestSampleBound(batch);
  auto reg = [&](dds::TopicDataType* t, const std::string& name, bool keyed) {
    if (!keyed) t->m_isGetKeyDefined = false;
    return dds::TypeSupport(t).register_type(participant_, name) == ReturnCode_t::RETCODE_OK;
  };
  if (!reg(new BoundedPointFrameType(frame_bound), names_.frames.type, names_.frames.keyed) ||
      !reg(new BoundedPointCloud2Type(cloud_bound), wire::kPointCloud2TypeName, false) ||
      !reg(new BoundedBatchRequestType(batch_bound), names_.batch_request.type, false)) {
    return Status::IoError("cannot register the bounded input types");
  }
  malformed_at_start_ = MalformedSamples();
  // Fast DDS adds 3 bytes of alignment to a reader's payload size.
  frame_payload_bytes_ = static_cast<uint64_t>(ReceptionLimit(frame_bound)) + 3;
  cloud_payload_bytes_ = static_cast<uint64_t>(ReceptionLimit(cloud_bound)) + 3;
  wire::InstallFastDdsLog();
  wire::SetReceptionDropHandler(
      [this](uint64_t bytes, uint64_t limit) { OnReceptionDrop(bytes, limit); });
  spdlog::info("input samples bounded to {} B (frames), {} B (PointCloud2), {} B (batch requests)",
               frame_bound, cloud_bound, batch_bound);
  return Status::Ok();
}

Status DdsService::OpenWriters() {
  wire::ParticipantOptions po;
  po.domain_id = config_.domain_id();
  po.profiles_file = config_.dds_profiles_file();
  po.profile = config_.dds_participant_profile();
  po.discovery_servers = config_.discovery_servers();
  po.initial_peers = config_.initial_peers();
  po.name = config_.service_id();
  po.security.dir = config_.security().dir();
  po.security.identity = config_.security().identity().empty() && !po.security.dir.empty()
                             ? config_.service_id()
                             : config_.security().identity();
  // A replica that dies leaves the fleet when its participant's lease
  // lapses: DDS then unmatches its writers and its membership instance
  // goes NOT_ALIVE (docs/design/fleet.md).
  if (ownership_ != nullptr) {
    po.lease_ms = config_.fleet().lease_ms();
    po.filtered_writers = true;  // states, addressed by a filter (below)
  }
  PN4D_RETURN_IF_ERROR(wire::CreateParticipant(po, &participant_));

  PN4D_RETURN_IF_ERROR(RegisterBoundedTypes());
  PN4D_RETURN_IF_ERROR(wire::RegisterTypes(participant_, names_));
  publisher_ = participant_->create_publisher(dds::PUBLISHER_QOS_DEFAULT);
  subscriber_ = participant_->create_subscriber(dds::SUBSCRIBER_QOS_DEFAULT);
  if (publisher_ == nullptr || subscriber_ == nullptr) {
    return Status::IoError("cannot create the DDS publisher/subscriber");
  }
  auto writer = [&](const wire::EndpointNames& n, const proto::DdsQos& q, int instances,
                    dds::DataWriter** out) -> Status {
    dds::Topic* topic = MakeTopic(n.topic, n.type);
    if (topic == nullptr) return Status::IoError("cannot create DDS topic " + n.topic);
    *out = publisher_->create_datawriter(topic, wire::WriterQos(q, instances));
    if (*out == nullptr) return Status::IoError("cannot create a DDS writer on " + n.topic);
    return Status::Ok();
  };
  {
    dds::Topic* topic = MakeTopic(names_.labels.topic, names_.labels.type);
    if (topic == nullptr) return Status::IoError("cannot create DDS topic " + names_.labels.topic);
    dds::DataWriterQos qos = wire::WriterQos(config_.labels_qos(), max_instances_);
    // Readers acknowledge when the writer heartbeats; the releaser's held
    // writes wait for that (InstanceReleaser::Options::pause_ms).
    qos.reliable_writer_qos().times.heartbeatPeriod = eprosima::fastrtps::Duration_t(0, 20'000'000);
    labels_writer_ = publisher_->create_datawriter(topic, qos);
    if (labels_writer_ == nullptr) {
      return Status::IoError("cannot create a DDS writer on " + names_.labels.topic);
    }
  }
  // Unkeyed labels (ROS naming) have no instances to release. A
  // transient-local writer keeps acknowledged labels in its history, where
  // no unregistration is safe in Fast DDS 2.9 (service/instance_releaser.h):
  // its streams keep their instances, max_instances_ of them.
  if (names_.labels.keyed && !config_.labels_qos().transient_local()) {
    releaser_ = std::make_unique<InstanceReleaser>(
        labels_writer_,
        [this](const std::string& id) {
          return UnregisterStream<msg::FrameLabels>(labels_writer_, id, "labels", log_);
        },
        InstanceReleaser::Options{});
  }
  if (ownership_ != nullptr) {
    PN4D_RETURN_IF_ERROR(wire::RegisterFleetFilter(participant_));
    // One sample per moving stream, reliable so it always arrives.
    proto::DdsQos state_qos;
    state_qos.set_reliable(true);
    state_qos.set_depth(1);
    // Each state goes to its addressee alone (wire::kAddresseeFilterClass,
    // evaluated here): states are over 64 KB, so through the filtered flow
    // controller (wire/qos.h), or UDP could never carry them.
    dds::Topic* state_topic = MakeTopic(names_.stream_state.topic, names_.stream_state.type);
    if (state_topic == nullptr) {
      return Status::IoError("cannot create DDS topic " + names_.stream_state.topic);
    }
    dds::DataWriterQos state_writer_qos = wire::FilteredWriterQos(state_qos, max_instances_);
    // As the labels writer's, for its releaser (below).
    state_writer_qos.reliable_writer_qos().times.heartbeatPeriod =
        eprosima::fastrtps::Duration_t(0, 20'000'000);
    state_writer_ = publisher_->create_datawriter(state_topic, state_writer_qos);
    if (state_writer_ == nullptr) {
      return Status::IoError("cannot create a DDS writer on " + names_.stream_state.topic);
    }
    // Each stream's state instance is freed when it ends here, as its labels'.
    state_releaser_ = std::make_unique<InstanceReleaser>(
        state_writer_,
        [this](const std::string& id) {
          return UnregisterStream<msg::StreamState>(state_writer_, id, "state", log_);
        },
        InstanceReleaser::Options{});
    membership_ = std::make_unique<FleetMembership>(announce_);
    PN4D_RETURN_IF_ERROR(
        membership_->Start(participant_, publisher_, subscriber_, names_.replicas));
  }
  PN4D_RETURN_IF_ERROR(writer(names_.telemetry, config_.telemetry_qos(), 1, &telemetry_writer_));
  {
    // A long answer waits for each chunk's acknowledgement (PublishReply),
    // and a reader acknowledges when the writer heartbeats: at Fast DDS's
    // default 3 s period a 100-chunk answer would idle for minutes.
    dds::Topic* topic = MakeTopic(names_.batch_reply.topic, names_.batch_reply.type);
    if (topic == nullptr)
      return Status::IoError("cannot create DDS topic " + names_.batch_reply.topic);
    dds::DataWriterQos qos = wire::WriterQos(config_.batch_qos(), 1);
    qos.reliable_writer_qos().times.heartbeatPeriod = eprosima::fastrtps::Duration_t(0, 50'000'000);
    reply_writer_ = publisher_->create_datawriter(topic, qos);
    if (reply_writer_ == nullptr) {
      return Status::IoError("cannot create a DDS writer on " + names_.batch_reply.topic);
    }
  }
  return Status::Ok();
}

Status DdsService::OpenReaders(Pipeline* pipeline, BatchService* batch) {
  pipeline_ = pipeline;
  batch_ = batch;
  auto reader = [&](const std::string& topic_name, const std::string& type, const proto::DdsQos& q,
                    int instances, std::unique_ptr<dds::DataReaderListener> listener,
                    bool fleet_filtered = false, bool addressed = false) -> Status {
    // Robots' input has fixed-size payloads (wire::InputReaderQos).
    const bool input = type == names_.frames.type || type == wire::kPointCloud2TypeName;
    dds::Topic* related = MakeTopic(topic_name, type);
    if (related == nullptr) return Status::IoError("cannot create DDS topic " + topic_name);
    dds::TopicDescription* topic = related;
    if (fleet_filtered) {
      // The filter's parameters start empty (serve nothing) and follow the
      // live set (UpdateFleetFilter).
      frames_filter_ = participant_->create_contentfilteredtopic(
          topic_name + "/" + ownership_->self(), related, ownership_->self(),
          wire::FleetFilterParameters(ownership_->replication(), {}), wire::kFleetFilterClass);
      if (frames_filter_ == nullptr) {
        return Status::IoError("cannot create the fleet's content filter on " + topic_name);
      }
      topic = frames_filter_;
    } else if (addressed) {
      // States are addressed to one replica: the addressee filter lets
      // the writer send each only there.
      dds::ContentFilteredTopic* to_me = participant_->create_contentfilteredtopic(
          topic_name + "/to/" + ownership_->self(), related, ownership_->self(), {},
          wire::kAddresseeFilterClass);
      if (to_me == nullptr) {
        return Status::IoError("cannot create the content filter on " + topic_name);
      }
      topic = to_me;
    }
    dds::StatusMask mask = dds::StatusMask::data_available()
                           << dds::StatusMask::sample_lost() << dds::StatusMask::sample_rejected()
                           << dds::StatusMask::subscription_matched();
    dds::DataReader* r = subscriber_->create_datareader(
        topic, input ? wire::InputReaderQos(q, instances) : wire::ReaderQos(q, instances),
        listener.get(), mask);
    if (r == nullptr) return Status::IoError("cannot create a DDS reader on " + topic_name);
    readers_.push_back(r);
    listeners_.push_back(std::move(listener));
    spdlog::info("subscribed to {} ({})", topic_name, type);
    return Status::Ok();
  };
  PN4D_RETURN_IF_ERROR(
      reader(names_.frames.topic, names_.frames.type, config_.input_qos(), max_instances_,
             std::make_unique<FrameListener>(this, names_.frames.topic), ownership_ != nullptr));
  if (ownership_ != nullptr) {
    proto::DdsQos state_qos;
    state_qos.set_reliable(true);
    state_qos.set_depth(1);
    PN4D_RETURN_IF_ERROR(
        reader(names_.stream_state.topic, names_.stream_state.type, state_qos, max_instances_,
               std::make_unique<StateListener>(this, names_.stream_state.topic), false, true));
  }
  if (gate_ != nullptr) {
    PN4D_RETURN_IF_ERROR(reader(names_.labels.topic, names_.labels.type, config_.labels_qos(),
                                max_instances_,
                                std::make_unique<LabelsListener>(this, names_.labels.topic)));
  }
  const bool owned_topics_only =
      ownership_ != nullptr && config_.pointcloud2_stream_id() != proto::STREAM_ID_FROM_FRAME_ID;
  for (const std::string& ros : config_.topics().pointcloud2()) {
    const std::string t = wire::RosTopicName(ros);
    if (owned_topics_only) {
      // A topic is one sensor, one stream: subscribed while this replica
      // serves it (UpdateCloudReaders), so others' frames never reach it.
      if (MakeTopic(t, wire::kPointCloud2TypeName) == nullptr) {
        return Status::IoError("cannot create DDS topic " + t);
      }
      cloud_topics_.push_back(t);
      continue;
    }
    PN4D_RETURN_IF_ERROR(reader(t, wire::kPointCloud2TypeName, config_.input_qos(), 1,
                                std::make_unique<Cloud2Listener>(this, t)));
  }
  PN4D_RETURN_IF_ERROR(reader(names_.batch_request.topic, names_.batch_request.type,
                              config_.batch_qos(), 1,
                              std::make_unique<BatchListener>(this, names_.batch_request.topic)));
  return Status::Ok();
}

void DdsService::UpdateCloudReaders(int64_t now_ns) {
  for (const std::string& t : cloud_topics_) {
    const bool wanted = ownership_->Serves(wire::StreamIdFromRosTopic(t), now_ns);
    auto it = cloud_readers_.find(t);
    if (wanted && it == cloud_readers_.end()) {
      auto listener = std::make_unique<Cloud2Listener>(this, t);
      dds::StatusMask mask = dds::StatusMask::data_available()
                             << dds::StatusMask::sample_lost()
                             << dds::StatusMask::sample_rejected();
      dds::DataReader* r = subscriber_->create_datareader(
          dynamic_cast<dds::Topic*>(participant_->lookup_topicdescription(t)),
          wire::InputReaderQos(config_.input_qos(), 1), listener.get(), mask);
      if (r == nullptr) {
        spdlog::warn("fleet: cannot create a DDS reader on {}; its frames go unlabelled here", t);
        continue;
      }
      spdlog::info("fleet: subscribed to {} (a stream this replica serves)", t);
      cloud_readers_.emplace(t, CloudReader{r, std::move(listener)});
    } else if (!wanted && it != cloud_readers_.end()) {
      it->second.reader->set_listener(nullptr);
      subscriber_->delete_datareader(it->second.reader);
      cloud_readers_.erase(it);
      spdlog::info("fleet: unsubscribed from {} (its stream moved)", t);
    }
  }
}

void DdsService::CloseReaders() {
  if (subscriber_ == nullptr) return;
  for (auto& [t, c] : cloud_readers_) {
    c.reader->set_listener(nullptr);
    subscriber_->delete_datareader(c.reader);
  }
  cloud_readers_.clear();
  for (dds::DataReader* r : readers_) {
    r->set_listener(nullptr);
    subscriber_->delete_datareader(r);
  }
  readers_.clear();
  listeners_.clear();
}

bool DdsService::WriteLabel(const msg::FrameLabels& label) {
  auto write = [&] { return labels_writer_->write(const_cast<msg::FrameLabels*>(&label)); };
  return releaser_ != nullptr ? releaser_->Write(label.stream_id(), write) : write();
}

bool DdsService::PublishLabel(const msg::FrameLabels& label) {
  if (gate_ != nullptr) return gate_->Route(label, SteadyNs());
  return WriteLabel(label);
}

void DdsService::StreamEnded(const std::string& stream_id) {
  if (gate_ != nullptr) gate_->Forget(stream_id);
  // Frees the writer's instance slot once that is safe (InstanceReleaser);
  // labels already written stay queued.
  if (releaser_ != nullptr) releaser_->Release(stream_id);
  if (state_releaser_ != nullptr) state_releaser_->Release(stream_id);
}

void DdsService::EnableFleet(StreamOwnership* ownership, msg::ReplicaAnnounce announce) {
  ownership_ = ownership;
  announce_ = std::move(announce);
  const proto::FleetConfig& f = config_.fleet();
  balanced_ = f.assignment() == proto::ASSIGNMENT_BALANCED;
  if (ownership_->replication() >= 2) {
    gate_ = std::make_unique<LabelGate>(
        ownership_, static_cast<size_t>(f.standby_retain_frames()),
        int64_t{1'000'000} * (f.handover_grace_ms() + f.handover_timeout_ms()),
        [this](const msg::FrameLabels& label) { return WriteLabel(label); });
  }
}

bool DdsService::Serves(const std::string& stream_id, int64_t now_ns) {
  frames_heard_.fetch_add(1, std::memory_order_relaxed);
  if (ownership_ == nullptr) return true;
  // Under the balanced assignment, a stream this replica serves only under
  // the set before a change (its grace) is served only if it has a session
  // here: one it never had is not its to start. A stream can move here at a
  // change and back at the next (a rebalance, then a leave) before its
  // first frame came; started here, it would be labelled both here and by
  // the replica it never left (docs/design/fleet.md, "Balanced assignment").
  if (!intake_paused_.load(std::memory_order_relaxed) && ownership_->Serves(stream_id, now_ns) &&
      (!balanced_ || ownership_->ServesNow(stream_id) || pipeline_->HasSession(stream_id))) {
    return true;
  }
  frames_not_served_.fetch_add(1, std::memory_order_relaxed);
  return false;
}

void DdsService::UpdateFleetFilter(const std::vector<std::string>& members,
                                   const std::vector<std::string>& previous_in_grace,
                                   const std::vector<std::string>& earlier_in_grace) {
  if (frames_filter_ == nullptr) return;
  std::vector<std::string> params = wire::FleetFilterParameters(
      ownership_->replication(), members, previous_in_grace, earlier_in_grace);
  if (params == filter_params_) return;
  if (frames_filter_->set_expression_parameters(params) != ReturnCode_t::RETCODE_OK) {
    spdlog::error(
        "fleet: the frames' content filter refused its parameters; this replica "
        "still drops the frames of other replicas' streams itself");
    return;
  }
  filter_params_ = std::move(params);
}

void DdsService::SetFleetNoticeHandler(std::function<void(const msg::StreamState&)> handler) {
  std::lock_guard lock(notice_handler_mu_);
  notice_handler_ = std::move(handler);
}

std::unique_ptr<msg::StreamState> DdsService::TakeSnapshot(const std::string& stream_id) {
  std::lock_guard lock(snapshots_mu_);
  auto it = snapshots_.find(stream_id);
  if (it == snapshots_.end()) return nullptr;
  std::unique_ptr<msg::StreamState> state = std::move(it->second);
  snapshots_.erase(it);
  return state;
}

uint64_t DdsService::state_readers_matched() const {
  if (state_writer_ == nullptr) return 0;
  dds::PublicationMatchedStatus status;
  if (state_writer_->get_publication_matched_status(status) != ReturnCode_t::RETCODE_OK) return 0;
  return static_cast<uint64_t>(status.total_count);
}

bool DdsService::PublishState(const msg::StreamState& state) {
  if (state_writer_ == nullptr) return false;
  return state_releaser_->Write(state.stream_id(), [&] {
    return state_writer_->write(const_cast<msg::StreamState*>(&state));
  });
}

bool DdsService::PublishReply(const msg::BatchReply& reply) {
  if (!reply_writer_->write(const_cast<msg::BatchReply*>(&reply))) return false;
  // The reply writer keeps the last batch_qos.depth samples: a long answer
  // waits for each chunk's acknowledgement so that none is overwritten
  // unread. A reader that went away costs at most the timeout once per chunk.
  if (!reply.final_chunk()) {
    (void)reply_writer_->wait_for_acknowledgments(eprosima::fastrtps::Duration_t(2, 0));
  }
  return true;
}

bool DdsService::PublishTelemetry(const msg::Telemetry& report) {
  return telemetry_writer_->write(const_cast<msg::Telemetry*>(&report));
}

}  // namespace pn4d::service
