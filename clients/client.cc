#include "clients/client.h"

#include <unistd.h>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReaderListener.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>

#include <algorithm>
#include <chrono>
#include <iostream>
#include <thread>

#include "pn4d_batchPubSubTypes.h"
#include "pn4d_framesPubSubTypes.h"
#include "pn4d_labelsPubSubTypes.h"
#include "pn4d_telemetryPubSubTypes.h"
#include "sensor_msgs_pointcloud2PubSubTypes.h"
#include "wire/fleet_filter.h"
#include "wire/participant.h"
#include "wire/qos.h"

namespace pn4d::clients {
namespace dds = eprosima::fastdds::dds;

namespace {

// A PointFrame of `points` points (xyz, no channels) serialised, roughly.
size_t FrameBytes(int points) { return 64 + 128 + 12 * static_cast<size_t>(points); }

}  // namespace

// Enough instances for any fleet a client watches.
constexpr int kClientInstances = 4096;
// Matching is not symmetric: our writer can match the service's reader a
// discovery round before that reader matches our writer, and a reader drops
// samples of writers it has not matched yet. Seen here as up to ~100 ms on
// shared memory; the grace covers a few announcement periods.
constexpr auto kRemoteMatchGrace = std::chrono::milliseconds(500);

class Client::LabelListener : public dds::DataReaderListener {
 public:
  explicit LabelListener(LabelCallback cb) : cb_(std::move(cb)) {}
  void on_data_available(dds::DataReader* reader) override {
    msg::FrameLabels label;
    dds::SampleInfo info;
    while (reader->take_next_sample(&label, &info) == ReturnCode_t::RETCODE_OK) {
      if (info.valid_data) cb_(label);
    }
  }

 private:
  LabelCallback cb_;
};

class Client::TelemetryListener : public dds::DataReaderListener {
 public:
  explicit TelemetryListener(TelemetryCallback cb) : cb_(std::move(cb)) {}
  void on_data_available(dds::DataReader* reader) override {
    msg::Telemetry t;
    dds::SampleInfo info;
    while (reader->take_next_sample(&t, &info) == ReturnCode_t::RETCODE_OK) {
      if (info.valid_data) cb_(t);
    }
  }

 private:
  TelemetryCallback cb_;
};

class Client::ReplyListener : public dds::DataReaderListener {
 public:
  explicit ReplyListener(Client* c) : c_(c) {}
  void on_data_available(dds::DataReader* reader) override {
    msg::BatchReply r;
    dds::SampleInfo info;
    while (reader->take_next_sample(&r, &info) == ReturnCode_t::RETCODE_OK) {
      if (!info.valid_data || r.client_id() != c_->options_.name) continue;
      std::lock_guard lock(c_->mu_);
      auto it = c_->replies_.find(r.request_id());
      if (it == c_->replies_.end()) continue;  // not waited for (any more)
      it->second.push_back(std::move(r));
      c_->reply_cv_.notify_all();
    }
  }

 private:
  Client* c_;
};

Status Client::Create(const ClientOptions& opt, std::unique_ptr<Client>* out) {
  std::unique_ptr<Client> c(new Client());
  PN4D_RETURN_IF_ERROR(c->Init(opt));
  *out = std::move(c);
  return Status::Ok();
}

Client::~Client() {
  for (dds::DataReader* r : {labels_reader_, telemetry_reader_, reply_reader_}) {
    if (r != nullptr) r->set_listener(nullptr);
  }
  wire::DeleteParticipant(participant_);
}

dds::Topic* Client::GetTopic(const std::string& name, const std::string& type) {
  auto it = topics_.find(name);
  if (it != topics_.end()) return it->second;
  dds::Topic* t = participant_->create_topic(name, type, dds::TOPIC_QOS_DEFAULT);
  if (t != nullptr) topics_[name] = t;
  return t;
}

Status Client::Init(const ClientOptions& opt) {
  options_ = opt;
  if (options_.frames_qos.depth() == 0) options_.frames_qos = wire::DefaultInputQos();
  // Replies are matched by client_id: make it unique per process.
  options_.name.append("-").append(std::to_string(getpid()));
  options_.name.append("-").append(std::to_string(reinterpret_cast<uintptr_t>(this) & 0xffff));
  names_ = wire::ResolveNames(opt.topics);
  wire::ParticipantOptions po;
  po.domain_id = opt.domain_id;
  po.profiles_file = opt.profiles_file;
  po.profile = opt.profile;
  po.discovery_servers = opt.discovery_servers;
  po.initial_peers = opt.initial_peers;
  po.lease_ms = opt.lease_ms;
  po.name = options_.name;
  po.security = opt.security;
  PN4D_RETURN_IF_ERROR(wire::CreateParticipant(po, &participant_));
  PN4D_RETURN_IF_ERROR(wire::RegisterTypes(participant_, names_));
  max_filtered_frame_bytes_ = wire::MaxFilteredSampleBytes(participant_->get_qos());
  if (options_.fleet_filter && options_.publish_frames && options_.max_frame_points > 0 &&
      FrameBytes(options_.max_frame_points) > max_filtered_frame_bytes_) {
    std::cerr << "pn4d client: frames of " << options_.max_frame_points << " points ("
              << FrameBytes(options_.max_frame_points) << " B) are over the "
              << max_filtered_frame_bytes_
              << " B that Fast DDS 2.9 sends to readers filtering on the writer's side; "
                 "the fleet's replicas filter these frames themselves (docs/design/fleet.md)\n";
    options_.fleet_filter = false;
  }
  // With the fleet's filter class known here, this robot's frame writer
  // evaluates each replica's filter itself and sends a frame only to the
  // replicas that serve its stream (docs/design/fleet.md).
  if (options_.fleet_filter) PN4D_RETURN_IF_ERROR(wire::RegisterFleetFilter(participant_));
  publisher_ = participant_->create_publisher(dds::PUBLISHER_QOS_DEFAULT);
  subscriber_ = participant_->create_subscriber(dds::SUBSCRIBER_QOS_DEFAULT);
  if (publisher_ == nullptr || subscriber_ == nullptr) {
    return Status::IoError("cannot create a DDS publisher or subscriber");
  }
  if (!options_.publish_frames) return Status::Ok();
  dds::Topic* frames = GetTopic(names_.frames.topic, names_.frames.type);
  frames_writer_ = frames == nullptr
                       ? nullptr
                       : publisher_->create_datawriter(
                             frames, wire::WriterQos(options_.frames_qos, kClientInstances));
  if (frames_writer_ == nullptr) {
    return Status::IoError("cannot create a DDS writer on " + names_.frames.topic +
                           NotPermittedHint());
  }
  return Status::Ok();
}

std::string Client::NotPermittedHint() const {
  if (!options_.security.enabled()) return "";
  return " (with security on: is it in the permissions of identity '" + options_.security.identity +
         "'? see " + options_.security.dir + "/identities/" + options_.security.identity +
         "/permissions.xml)";
}

Status Client::PublishFrame(const msg::PointFrame& frame) {
  if (frames_writer_ == nullptr) {
    return Status::InvalidArgument(
        "this client was made without a frames writer (publish_frames false)");
  }
  if (options_.fleet_filter && !warned_unfilterable_.load(std::memory_order_relaxed)) {
    size_t bytes = 64 + frame.stream_id().size() + 4 * frame.xyz().size();
    for (const auto& c : frame.channels()) bytes += 8 + c.name().size() + 4 * c.values().size();
    // Shared memory carries it to a replica on this host; UDP to another
    // host cannot (wire/qos.h). Said once; the frame is still written.
    if (bytes > max_filtered_frame_bytes_ && !warned_unfilterable_.exchange(true)) {
      std::cerr << "pn4d client: frame seq " << frame.seq() << " of '" << frame.stream_id()
                << "' is " << bytes << " B, over the " << max_filtered_frame_bytes_
                << " B that Fast DDS 2.9 sends over UDP to a reader filtering on the writer's "
                   "side: replicas on other hosts will not receive such frames; publish them "
                   "without the fleet filter (--no-fleet-filter, ClientOptions::fleet_filter "
                   "or max_frame_points; docs/design/fleet.md)\n";
    }
  }
  if (!frames_writer_->write(const_cast<msg::PointFrame*>(&frame))) {
    return Status::IoError("frame seq " + std::to_string(frame.seq()) + " of '" +
                           frame.stream_id() + "' could not be written");
  }
  return Status::Ok();
}

dds::DataWriter* Client::CloudWriter(const std::string& ros_topic, Status* st) {
  std::lock_guard lock(mu_);
  const std::string name = wire::RosTopicName(ros_topic);
  auto it = cloud_writers_.find(name);
  if (it != cloud_writers_.end()) return it->second;
  dds::Topic* t = GetTopic(name, wire::kPointCloud2TypeName);
  dds::DataWriter* w =
      t == nullptr ? nullptr
                   : publisher_->create_datawriter(t, wire::WriterQos(options_.frames_qos, 1));
  if (w == nullptr) {
    *st = Status::IoError("cannot create a PointCloud2 writer on " + name + NotPermittedHint());
    return nullptr;
  }
  cloud_writers_[name] = w;
  return w;
}

Status Client::PublishCloud(const std::string& ros_topic,
                            const sensor_msgs::msg::dds_::PointCloud2_& cloud) {
  Status st;
  dds::DataWriter* w = CloudWriter(ros_topic, &st);
  if (w == nullptr) return st;
  if (!w->write(const_cast<sensor_msgs::msg::dds_::PointCloud2_*>(&cloud))) {
    return Status::IoError("PointCloud2 on " + ros_topic + " could not be written");
  }
  return Status::Ok();
}

Status Client::SubscribeLabels(LabelCallback cb) {
  dds::Topic* t = GetTopic(names_.labels.topic, names_.labels.type);
  proto::DdsQos q = wire::DefaultLabelsQos();
  q.set_depth(options_.labels_depth);
  auto listener = std::make_unique<LabelListener>(std::move(cb));
  labels_reader_ = t == nullptr ? nullptr
                                : subscriber_->create_datareader(
                                      t, wire::ReaderQos(q, kClientInstances), listener.get());
  if (labels_reader_ == nullptr)
    return Status::IoError("cannot subscribe to " + names_.labels.topic + NotPermittedHint());
  listeners_.push_back(std::move(listener));
  return Status::Ok();
}

void Client::UnsubscribeLabels() {
  if (labels_reader_ == nullptr) return;
  labels_reader_->set_listener(nullptr);
  subscriber_->delete_datareader(labels_reader_);
  labels_reader_ = nullptr;
}

Status Client::SubscribeTelemetry(TelemetryCallback cb) {
  dds::Topic* t = GetTopic(names_.telemetry.topic, names_.telemetry.type);
  auto listener = std::make_unique<TelemetryListener>(std::move(cb));
  telemetry_reader_ = t == nullptr
                          ? nullptr
                          : subscriber_->create_datareader(
                                t, wire::ReaderQos(wire::DefaultTelemetryQos(), 1), listener.get());
  if (telemetry_reader_ == nullptr) {
    return Status::IoError("cannot subscribe to " + names_.telemetry.topic + NotPermittedHint());
  }
  listeners_.push_back(std::move(listener));
  return Status::Ok();
}

Status Client::BatchChunks(msg::BatchRequest request, int timeout_ms,
                           const ChunkCallback& on_chunk) {
  {
    std::lock_guard lock(mu_);
    if (request_writer_ == nullptr) {
      dds::Topic* req = GetTopic(names_.batch_request.topic, names_.batch_request.type);
      dds::Topic* rep = GetTopic(names_.batch_reply.topic, names_.batch_reply.type);
      auto listener = std::make_unique<ReplyListener>(this);
      if (req != nullptr && rep != nullptr) {
        reply_reader_ = subscriber_->create_datareader(
            rep, wire::ReaderQos(wire::DefaultBatchQos(), 1), listener.get());
        request_writer_ =
            publisher_->create_datawriter(req, wire::WriterQos(wire::DefaultBatchQos(), 1));
      }
      if (reply_reader_ == nullptr || request_writer_ == nullptr) {
        return Status::IoError("cannot open the batch endpoint " + names_.batch_request.topic +
                               NotPermittedHint());
      }
      listeners_.push_back(std::move(listener));
    }
    if (request.request_id().empty()) {
      std::string id = options_.name;
      id.append("-").append(std::to_string(next_request_++));
      request.request_id(id);
    }
    request.client_id(options_.name);
  }
  // Wait for the service's request reader and reply writer before sending:
  // a reliable sample written before matching is not delivered.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
  for (;;) {
    dds::PublicationMatchedStatus pub;
    dds::SubscriptionMatchedStatus sub;
    request_writer_->get_publication_matched_status(pub);
    reply_reader_->get_subscription_matched_status(sub);
    if (pub.current_count > 0 && sub.current_count > 0) break;
    if (std::chrono::steady_clock::now() > deadline) {
      return Status::IoError("no pn4d-serve batch endpoint on " + names_.batch_request.topic +
                             " within " + std::to_string(timeout_ms) + " ms");
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  const std::string id = request.request_id();
  {
    std::lock_guard lock(mu_);
    replies_[id];  // from now on this request's chunks are kept
  }
  struct Forget {
    Client* c;
    const std::string& id;
    ~Forget() {
      std::lock_guard lock(c->mu_);
      c->replies_.erase(id);
    }
  } forget{this, id};
  if (!request_writer_->write(&request)) {
    return Status::IoError("batch request " + id + " could not be written");
  }
  for (uint32_t next = 0;; ++next) {
    msg::BatchReply chunk;
    {
      std::unique_lock lock(mu_);
      std::deque<msg::BatchReply>& queue = replies_[id];
      const auto wait_until =
          std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
      if (!reply_cv_.wait_until(lock, wait_until, [&] { return !queue.empty(); })) {
        return Status::IoError("no reply chunk " + std::to_string(next) + " to batch request " +
                               id + " within " + std::to_string(timeout_ms) + " ms");
      }
      chunk = std::move(queue.front());
      queue.pop_front();
    }
    if (chunk.chunk() != next) {
      return Status::IoError("batch request " + id + ": reply chunk " +
                             std::to_string(chunk.chunk()) + " arrived where chunk " +
                             std::to_string(next) + " was due (batch_qos too shallow?)");
    }
    on_chunk(chunk);
    if (chunk.final_chunk()) return Status::Ok();
  }
}

Status Client::Batch(msg::BatchRequest request, int timeout_ms, msg::BatchReply* reply) {
  std::vector<msg::BatchFrameLabel> frames;
  PN4D_RETURN_IF_ERROR(BatchChunks(std::move(request), timeout_ms, [&](const msg::BatchReply& c) {
    for (const auto& f : c.frames()) frames.push_back(f);
    if (c.final_chunk()) *reply = c;
  }));
  reply->frames() = std::move(frames);
  return Status::Ok();
}

bool Client::WaitForService(int timeout_ms, int replicas) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
  for (;;) {
    bool ok = true;
    if (frames_writer_ != nullptr) {
      dds::PublicationMatchedStatus pub;
      frames_writer_->get_publication_matched_status(pub);
      ok = pub.current_count >= std::max(replicas, 1);
    }
    if (labels_reader_ != nullptr) {
      dds::SubscriptionMatchedStatus sub;
      labels_reader_->get_subscription_matched_status(sub);
      ok = ok && sub.current_count >= std::max(replicas, 1);
    }
    if (ok) {
      std::this_thread::sleep_for(kRemoteMatchGrace);
      return true;
    }
    if (std::chrono::steady_clock::now() > deadline) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
}

int Client::CloudReadersMatched(const std::string& ros_topic) {
  Status st;
  dds::DataWriter* w = CloudWriter(ros_topic, &st);
  if (w == nullptr) return 0;
  dds::PublicationMatchedStatus pub;
  w->get_publication_matched_status(pub);
  return pub.current_count;
}

bool Client::WaitForCloudReader(const std::string& ros_topic, int timeout_ms) {
  Status st;
  dds::DataWriter* w = CloudWriter(ros_topic, &st);
  if (w == nullptr) return false;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
  for (;;) {
    dds::PublicationMatchedStatus pub;
    w->get_publication_matched_status(pub);
    if (pub.current_count > 0) {
      std::this_thread::sleep_for(kRemoteMatchGrace);
      return true;
    }
    if (std::chrono::steady_clock::now() > deadline) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
}

}  // namespace pn4d::clients
