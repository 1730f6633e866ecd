#include "service/dds_service.h"

#include <spdlog/spdlog.h>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>

#include <chrono>

#include "common/clock.h"
#include "pn4d_batchPubSubTypes.h"
#include "pn4d_framesPubSubTypes.h"
#include "pn4d_labelsPubSubTypes.h"
#include "pn4d_telemetryPubSubTypes.h"
#include "sensor_msgs_pointcloud2PubSubTypes.h"
#include "service/pointcloud2_decoder.h"
#include "wire/participant.h"
#include "wire/qos.h"

namespace pn4d::service {

namespace dds = eprosima::fastdds::dds;

namespace {

// Lost and rejected samples are DDS's own drops (a best-effort fragment that
// never came, a reader resource limit): counted and logged, never silent.
class CountingListener : public dds::DataReaderListener {
 public:
  CountingListener(std::atomic<uint64_t>* lost, std::atomic<uint64_t>* rejected,
                   RateLimitedLog* log, std::string topic)
      : lost_(lost), rejected_(rejected), log_(log), topic_(std::move(topic)) {}
  void on_sample_lost(dds::DataReader*, const dds::SampleLostStatus& s) override {
    lost_->fetch_add(static_cast<uint64_t>(s.total_count_change));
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
};

}  // namespace

class DdsService::FrameListener : public CountingListener {
 public:
  FrameListener(DdsService* svc, const std::string& topic)
      : CountingListener(&svc->samples_lost_, &svc->samples_rejected_, svc->log_, topic),
        svc_(svc) {}

  void on_data_available(dds::DataReader* reader) override {
    msg::PointFrame sample;
    dds::SampleInfo info;
    for (;;) {
      const int64_t wall = WallNs();
      const int64_t start = SteadyNs();
      if (reader->take_next_sample(&sample, &info) != ReturnCode_t::RETCODE_OK) break;
      if (!info.valid_data) continue;
      Status st = ValidateStreamId(sample.stream_id(), svc_->limits_);
      if (st.ok()) st = ValidatePoints(sample.xyz().data(), sample.xyz().size(), svc_->limits_);
      if (!st.ok()) {
        svc_->pipeline_->RefuseInvalid(sample.stream_id(), sample.seq(), sample.source_stamp_ns(),
                                       sample.episode_id(), st);
        continue;
      }
      auto frame = std::make_unique<Frame>();
      frame->stream_id = std::move(sample.stream_id());
      frame->seq = sample.seq();
      frame->source_stamp_ns = sample.source_stamp_ns();
      frame->episode_id = sample.episode_id();
      frame->xyz = std::move(sample.xyz());
      frame->want_point_labels = sample.want_point_labels();
      frame->want_feature = sample.want_feature();
      frame->source = FrameSource::kNative;
      frame->received_wall_ns = wall;
      frame->received_steady_ns = start;
      frame->decode_ns = static_cast<uint64_t>(SteadyNs() - start);
      svc_->pipeline_->Submit(std::move(frame));
      sample = msg::PointFrame();
    }
  }

 private:
  DdsService* svc_;
};

class DdsService::Cloud2Listener : public CountingListener {
 public:
  Cloud2Listener(DdsService* svc, const std::string& dds_topic)
      : CountingListener(&svc->samples_lost_, &svc->samples_rejected_, svc->log_, dds_topic),
        svc_(svc),
        topic_stream_id_(wire::StreamIdFromRosTopic(dds_topic)) {}

  void on_data_available(dds::DataReader* reader) override {
    sensor_msgs::msg::dds_::PointCloud2_ cloud;
    dds::SampleInfo info;
    for (;;) {
      const int64_t wall = WallNs();
      const int64_t start = SteadyNs();
      if (reader->take_next_sample(&cloud, &info) != ReturnCode_t::RETCODE_OK) break;
      if (!info.valid_data) continue;
      const bool from_frame_id =
          svc_->config_.pointcloud2_stream_id() == proto::STREAM_ID_FROM_FRAME_ID;
      const std::string& id = from_frame_id ? cloud.header().frame_id() : topic_stream_id_;
      // No seq in a ROS 2 header: the stamp orders the stream instead.
      const int64_t stamp = static_cast<int64_t>(cloud.header().stamp().sec()) * 1'000'000'000 +
                            cloud.header().stamp().nanosec();
      auto frame = std::make_unique<Frame>();
      Status st = ValidateStreamId(id, svc_->limits_);
      if (st.ok()) st = DecodePointCloud2(cloud, svc_->limits_.max_points, &frame->xyz);
      if (st.ok()) st = ValidatePoints(frame->xyz.data(), frame->xyz.size(), svc_->limits_);
      if (!st.ok()) {
        svc_->pipeline_->RefuseInvalid(id, static_cast<uint64_t>(stamp), stamp, 0,
                                       st.WithContext("topic " + topic_));
        continue;
      }
      frame->stream_id = id;
      frame->seq = static_cast<uint64_t>(stamp);
      frame->seq_is_stamp = true;
      frame->source_stamp_ns = stamp;
      frame->source = FrameSource::kPointCloud2;
      frame->received_wall_ns = wall;
      frame->received_steady_ns = start;
      frame->decode_ns = static_cast<uint64_t>(SteadyNs() - start);
      svc_->pipeline_->Submit(std::move(frame));
    }
  }

 private:
  DdsService* svc_;
  const std::string topic_stream_id_;
};

class DdsService::BatchListener : public CountingListener {
 public:
  BatchListener(DdsService* svc, const std::string& topic)
      : CountingListener(&svc->samples_lost_, &svc->samples_rejected_, svc->log_, topic),
        svc_(svc) {}

  void on_data_available(dds::DataReader* reader) override {
    msg::BatchRequest req;
    dds::SampleInfo info;
    while (reader->take_next_sample(&req, &info) == ReturnCode_t::RETCODE_OK) {
      if (info.valid_data) svc_->batch_->Submit(std::move(req));
      req = msg::BatchRequest();
    }
  }

 private:
  DdsService* svc_;
};

DdsService::DdsService(const proto::ServeConfig& config, RateLimitedLog* log)
    : config_(config), log_(log), names_(wire::ResolveNames(config.topics())) {
  limits_.max_points = config.pipeline().max_points();
  limits_.max_stream_id_length = config.pipeline().max_stream_id_length();
  // Streams the DDS endpoints track: the live sessions plus room for the
  // streams being refused or ended, so refusal labels still go out.
  max_instances_ = std::max(1024, 4 * config.pipeline().max_sessions());
}

DdsService::~DdsService() {
  CloseReaders();
  wire::DeleteParticipant(participant_);
}

dds::Topic* DdsService::MakeTopic(const std::string& name, const std::string& type) {
  return participant_->create_topic(name, type, dds::TOPIC_QOS_DEFAULT);
}

Status DdsService::OpenWriters() {
  wire::ParticipantOptions po;
  po.domain_id = config_.domain_id();
  po.profiles_file = config_.dds_profiles_file();
  po.profile = config_.dds_participant_profile();
  po.name = config_.service_id();
  PN4D_RETURN_IF_ERROR(wire::CreateParticipant(po, &participant_));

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
  PN4D_RETURN_IF_ERROR(
      writer(names_.labels, config_.labels_qos(), max_instances_, &labels_writer_));
  PN4D_RETURN_IF_ERROR(writer(names_.telemetry, config_.telemetry_qos(), 1, &telemetry_writer_));
  PN4D_RETURN_IF_ERROR(writer(names_.batch_reply, config_.batch_qos(), 1, &reply_writer_));
  return Status::Ok();
}

Status DdsService::OpenReaders(Pipeline* pipeline, BatchService* batch) {
  pipeline_ = pipeline;
  batch_ = batch;
  auto reader = [&](const std::string& topic_name, const std::string& type, const proto::DdsQos& q,
                    int instances, std::unique_ptr<dds::DataReaderListener> listener) -> Status {
    dds::Topic* topic = MakeTopic(topic_name, type);
    if (topic == nullptr) return Status::IoError("cannot create DDS topic " + topic_name);
    dds::StatusMask mask = dds::StatusMask::data_available()
                           << dds::StatusMask::sample_lost() << dds::StatusMask::sample_rejected();
    dds::DataReader* r =
        subscriber_->create_datareader(topic, wire::ReaderQos(q, instances), listener.get(), mask);
    if (r == nullptr) return Status::IoError("cannot create a DDS reader on " + topic_name);
    readers_.push_back(r);
    listeners_.push_back(std::move(listener));
    spdlog::info("subscribed to {} ({})", topic_name, type);
    return Status::Ok();
  };
  PN4D_RETURN_IF_ERROR(reader(names_.frames.topic, names_.frames.type, config_.input_qos(),
                              max_instances_,
                              std::make_unique<FrameListener>(this, names_.frames.topic)));
  for (const std::string& ros : config_.topics().pointcloud2()) {
    const std::string t = wire::RosTopicName(ros);
    PN4D_RETURN_IF_ERROR(reader(t, wire::kPointCloud2TypeName, config_.input_qos(), 1,
                                std::make_unique<Cloud2Listener>(this, t)));
  }
  PN4D_RETURN_IF_ERROR(reader(names_.batch_request.topic, names_.batch_request.type,
                              config_.batch_qos(), 1,
                              std::make_unique<BatchListener>(this, names_.batch_request.topic)));
  return Status::Ok();
}

void DdsService::CloseReaders() {
  if (subscriber_ == nullptr) return;
  for (dds::DataReader* r : readers_) {
    r->set_listener(nullptr);
    subscriber_->delete_datareader(r);
  }
  readers_.clear();
  listeners_.clear();
}

bool DdsService::PublishLabel(const msg::FrameLabels& label) {
  return labels_writer_->write(const_cast<msg::FrameLabels*>(&label));
}

void DdsService::StreamEnded(const std::string& stream_id) {
  if (!names_.labels.keyed) return;  // no instances to release
  msg::FrameLabels key;
  key.stream_id(stream_id);
  // Frees the writer's instance slot; labels already written stay queued.
  labels_writer_->unregister_instance(&key, dds::HANDLE_NIL);
}

bool DdsService::PublishReply(const msg::BatchReply& reply) {
  return reply_writer_->write(const_cast<msg::BatchReply*>(&reply));
}

bool DdsService::PublishTelemetry(const msg::Telemetry& report) {
  return telemetry_writer_->write(const_cast<msg::Telemetry*>(&report));
}

}  // namespace pn4d::service
