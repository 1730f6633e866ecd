#include "service/fleet_membership.h"

#include <fastdds/dds/core/LoanableSequence.hpp>
#include <fastdds/dds/publisher/qos/DataWriterQos.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/qos/DataReaderQos.hpp>

#include <algorithm>

namespace pn4d::service {
namespace dds = eprosima::fastdds::dds;
using eprosima::fastrtps::types::ReturnCode_t;

namespace {

FASTDDS_SEQUENCE(ReplicaSeq, msg::ReplicaAnnounce);

// Replicas one fleet can hold (live and departed instances together).
constexpr int kMaxReplicas = 1024;

// Reliable, transient local, one sample per replica: a replica that starts
// late still reads every announcement made before it. The failure detector
// is the participant's discovery lease (fleet.lease_ms, wire/participant.h):
// Fast DDS 2.9 turns an instance NOT_ALIVE when its writer is unmatched,
// which a lapsed participant lease does, but not when only a writer's
// liveliness lapses. So the endpoints keep DDS's default (infinite)
// liveliness and its liveliness protocol stays idle.
template <typename Qos>
void MembershipQos(Qos* q) {
  q->reliability().kind = dds::RELIABLE_RELIABILITY_QOS;
  q->durability().kind = dds::TRANSIENT_LOCAL_DURABILITY_QOS;
  q->history().kind = dds::KEEP_LAST_HISTORY_QOS;
  q->history().depth = 1;
  // One instance per replica: Fast DDS's default of 10 instances would
  // hide the 11th replica from some of the others.
  q->resource_limits().max_instances = kMaxReplicas;
  q->resource_limits().max_samples_per_instance = 1;
  q->resource_limits().max_samples = kMaxReplicas;
}

}  // namespace

class FleetMembership::WriterListener : public dds::DataWriterListener {
 public:
  explicit WriterListener(std::atomic<bool>* matched) : matched_(matched) {}
  void on_publication_matched(dds::DataWriter*,
                              const dds::PublicationMatchedStatus& info) override {
    const auto reader = eprosima::fastrtps::rtps::iHandle2GUID(info.last_subscription_handle);
    {
      std::lock_guard lock(mu_);
      if (info.current_count_change > 0) {
        ++readers_of_[reader.guidPrefix];
      } else if (info.current_count_change < 0) {
        auto it = readers_of_.find(reader.guidPrefix);
        if (it != readers_of_.end() && --it->second == 0) readers_of_.erase(it);
      }
    }
    if (info.current_count_change > 0) matched_->store(true, std::memory_order_release);
  }

  // Whether a reader of participant `p` is matched to this writer.
  bool Matched(const eprosima::fastrtps::rtps::GuidPrefix_t& p) {
    std::lock_guard lock(mu_);
    return readers_of_.count(p) > 0;
  }

 private:
  std::atomic<bool>* matched_;
  std::mutex mu_;  // Fast DDS's listener thread against the main loop
  std::map<eprosima::fastrtps::rtps::GuidPrefix_t, int> readers_of_;
};

FleetMembership::FleetMembership(msg::ReplicaAnnounce self) : self_(std::move(self)) {}

int64_t FleetMembership::StartedNs(const std::string& replica_id) const {
  auto it = started_ns_.find(replica_id);
  return it == started_ns_.end() ? 0 : it->second;
}

void FleetMembership::RefreshIfMatched() {
  if (writer_ == nullptr || left_ || !matched_.exchange(false, std::memory_order_acq_rel)) return;
  writer_->write(&self_);
}

Status FleetMembership::Start(dds::DomainParticipant* participant, dds::Publisher* publisher,
                              dds::Subscriber* subscriber, const wire::EndpointNames& names) {
  dds::Topic* topic = participant->create_topic(names.topic, names.type, dds::TOPIC_QOS_DEFAULT);
  if (topic == nullptr) return Status::IoError("cannot create DDS topic " + names.topic);
  dds::DataWriterQos wq = dds::DATAWRITER_QOS_DEFAULT;
  MembershipQos(&wq);
  // Readers acknowledge on a heartbeat: at Fast DDS's 3 s period a
  // starting replica would wait up to 3 s to learn that its peers have its
  // announcement (NotYetSeenBy). A few samples, so the traffic is small.
  wq.reliable_writer_qos().times.heartbeatPeriod = eprosima::fastrtps::Duration_t(0, 100'000'000);
  writer_listener_ = std::make_unique<WriterListener>(&matched_);
  writer_ = publisher->create_datawriter(topic, wq, writer_listener_.get(),
                                         dds::StatusMask::publication_matched());
  dds::DataReaderQos rq = dds::DATAREADER_QOS_DEFAULT;
  MembershipQos(&rq);
  reader_ = subscriber->create_datareader(topic, rq);
  if (writer_ == nullptr || reader_ == nullptr) {
    return Status::IoError("cannot create the fleet membership endpoints on " + names.topic);
  }
  if (!writer_->write(&self_)) {
    return Status::IoError("cannot announce replica '" + self_.replica_id() + "' on " +
                           names.topic);
  }
  return Status::Ok();
}

std::vector<std::string> FleetMembership::Live(std::vector<std::string>* mismatched,
                                               std::vector<std::string>* leaving) {
  std::vector<std::string> live;
  if (mismatched) mismatched->clear();
  if (leaving) leaving->clear();
  if (reader_ == nullptr) return live;
  // read, not take: an instance keeps its one sample, and its instance
  // state says whether its writer is alive (ALIVE), stopped cleanly
  // (NOT_ALIVE_DISPOSED) or died (NOT_ALIVE_NO_WRITERS). Loaned: no copy.
  ReplicaSeq data;
  dds::SampleInfoSeq infos;
  if (reader_->read(data, infos, dds::LENGTH_UNLIMITED, dds::ANY_SAMPLE_STATE, dds::ANY_VIEW_STATE,
                    dds::ANY_INSTANCE_STATE) == ReturnCode_t::RETCODE_OK) {
    for (dds::LoanableCollection::size_type i = 0; i < infos.length(); ++i) {
      if (infos[i].instance_state == dds::NOT_ALIVE_DISPOSED_INSTANCE_STATE) {
        // The disposal replaces the instance's one sample and carries no
        // data: the id comes from the sample seen before it.
        auto known = ids_by_instance_.find(infos[i].instance_handle);
        if (leaving && known != ids_by_instance_.end()) leaving->push_back(known->second);
        continue;
      }
      if (!infos[i].valid_data) continue;
      const msg::ReplicaAnnounce& r = data[i];
      ids_by_instance_[infos[i].instance_handle] = r.replica_id();
      started_ns_[r.replica_id()] = r.started_ns();
      participant_of_[r.replica_id()] =
          eprosima::fastrtps::rtps::iHandle2GUID(infos[i].publication_handle).guidPrefix;
      if (infos[i].instance_state != dds::ALIVE_INSTANCE_STATE || !r.serving()) continue;
      live.push_back(r.replica_id());
      if (mismatched && r.model_fingerprint() != self_.model_fingerprint()) {
        mismatched->push_back(r.replica_id());
      }
    }
    reader_->return_loan(data, infos);
  }
  std::sort(live.begin(), live.end());
  live.erase(std::unique(live.begin(), live.end()), live.end());
  return live;
}

std::vector<std::string> FleetMembership::NotYetSeenBy(const std::vector<std::string>& ids) {
  std::vector<std::string> pending;
  if (writer_ == nullptr) return ids;
  // Every matched reader has the last announcement: then a matched peer
  // has it too.
  const bool acked = writer_->wait_for_acknowledgments(eprosima::fastrtps::Duration_t(0, 0)) ==
                     ReturnCode_t::RETCODE_OK;
  auto* listener = static_cast<WriterListener*>(writer_listener_.get());
  for (const std::string& id : ids) {
    if (id == self_.replica_id()) continue;
    auto it = participant_of_.find(id);
    if (!acked || it == participant_of_.end() || !listener->Matched(it->second)) {
      pending.push_back(id);
    }
  }
  return pending;
}

Status FleetMembership::StartServing() {
  self_.serving(true);
  if (writer_ == nullptr || !writer_->write(&self_)) {
    return Status::IoError("cannot announce replica '" + self_.replica_id() + "' as serving");
  }
  return Status::Ok();
}

void FleetMembership::Leave() {
  if (writer_ == nullptr) return;
  left_ = true;
  writer_->dispose(&self_, dds::HANDLE_NIL);
}

}  // namespace pn4d::service
