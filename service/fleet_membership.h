// FleetMembership: this replica's presence on the fleet's membership topic
// and its view of the others (docs/design/fleet.md). It writes one
// ReplicaAnnounce instance, keyed by its replica id; it reads every
// replica's instance and counts as live those DDS reports ALIVE. A killed
// replica's instance goes NOT_ALIVE_NO_WRITERS when its participant's lease
// (fleet.lease_ms) lapses; one that stops disposes its instance first, so
// the survivors take its streams at once. No coordinator: every replica
// reads the same topic.
//
// Thread-safety: Start, Live and Leave from one thread (the main loop).
#pragma once

#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>

#include <cstdint>
#include <fastdds/dds/publisher/DataWriterListener.hpp>

#include <atomic>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <vector>

#include "common/status.h"
#include "pn4d_fleet.h"
#include "wire/topic_names.h"

namespace pn4d::service {

class FleetMembership {
 public:
  // `self` is written as is (its replica_id must be unique in the fleet).
  // Its writer's listener lives here: destroy it after the participant
  // (DdsService deletes the participant first).
  explicit FleetMembership(msg::ReplicaAnnounce self);

  // Creates the topic, the writer (announcing this replica) and the reader.
  Status Start(eprosima::fastdds::dds::DomainParticipant* participant,
               eprosima::fastdds::dds::Publisher* publisher,
               eprosima::fastdds::dds::Subscriber* subscriber, const wire::EndpointNames& names);

  // From announcing to serving: writes `serving: true` (after settling).
  Status StartServing();

  // Of `ids` (replicas read by Live), those that may not have this
  // replica's announcement yet: their membership reader has not matched
  // this replica's writer, or some matched reader has not acknowledged its
  // last announcement. Empty: every one of them has it, so each counts
  // this replica within one sample's delivery once it serves. Discovery is
  // not symmetric (across hosts one side can match seconds before the
  // other); a replica that served before its peers knew it would label
  // what they still label (docs/design/fleet.md, "Joining"). Main loop.
  std::vector<std::string> NotYetSeenBy(const std::vector<std::string>& ids);

  // The replica ids DDS reports alive and serving now, sorted (this one
  // once it serves and its own announcement has come back).
  // Replicas whose model fingerprint differs from ours are listed in
  // `mismatched` (they still count: they own streams either way).
  // Replicas that left by disposing their instance (a clean stop: they hand
  // their streams over) are listed in `leaving`.
  std::vector<std::string> Live(std::vector<std::string>* mismatched = nullptr,
                                std::vector<std::string>* leaving = nullptr);

  // Disposes this replica's instance: the others drop it from their set as
  // soon as the disposal reaches them, without waiting for the lease.
  void Leave();

  const std::string& replica_id() const { return self_.replica_id(); }
  // This replica's own started_ns (wall clock).
  int64_t started_ns() const { return self_.started_ns(); }

  // Writes the announcement again when a reader matched since the last
  // call. A peer that lost this replica (its lease lapsed: a partition) and
  // finds it again keeps the last sample it had of it as NOT_ALIVE, and
  // Fast DDS does not deliver an old sample twice: only a new write makes
  // the instance ALIVE there again. Main loop.
  void RefreshIfMatched();

  // When the process announcing `replica_id` started (its `started_ns`),
  // from the last announcement read of it; 0 when none was. A replica that
  // comes back with the same one was cut off, not restarted. Main loop.
  int64_t StartedNs(const std::string& replica_id) const;

 private:
  class WriterListener;
  msg::ReplicaAnnounce self_;
  bool left_ = false;
  std::atomic<bool> matched_{false};
  std::unique_ptr<eprosima::fastdds::dds::DataWriterListener> writer_listener_;
  eprosima::fastdds::dds::DataWriter* writer_ = nullptr;
  eprosima::fastdds::dds::DataReader* reader_ = nullptr;
  std::map<eprosima::fastdds::dds::InstanceHandle_t, std::string> ids_by_instance_;
  std::map<std::string, int64_t> started_ns_;
  // The participant each replica announces from (its writer's GUID prefix).
  std::map<std::string, eprosima::fastrtps::rtps::GuidPrefix_t> participant_of_;
};

}  // namespace pn4d::service
