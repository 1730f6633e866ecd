// Creates the one DomainParticipant of a pn4d process. Profiles are loaded
// from the XML file explicitly and the participant QoS is taken from the
// named profile: a participant made from a hand-built QoS would ignore the
// file's default profile. Safe to call from any thread (Fast DDS's factory is
// thread-safe); the caller owns the participant and deletes it with
// DeleteParticipant.
#pragma once

#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <string>

#include "common/status.h"
#include "wire/security.h"
#include "wire/topic_names.h"

namespace pn4d::wire {

struct ParticipantOptions {
  int domain_id = 0;
  std::string profiles_file;  // empty: Fast DDS built-in defaults (UDPv4 + SHM)
  std::string profile;        // participant profile in that file; required with a file
  std::string name;           // participant name, shown by discovery tools
  // > 0: the participant's discovery lease (announced every third of it),
  // so that peers drop it, and every endpoint it had, this long after it
  // dies. The fleet sets it to its lease; 0 keeps the profile's (20 s).
  int lease_ms = 0;
  // Non-empty: discover through these Fast DDS discovery servers instead of
  // multicast, "IP:PORT;IP:PORT" as ROS 2's ROS_DISCOVERY_SERVER (the
  // server at position i has id i). For networks without multicast.
  std::string discovery_servers;
  // Non-empty: also announce this participant, by unicast, to these peers,
  // "IP[:PORT];IP[:PORT]" (no port: the domain's well-known ports of the
  // first participants on that host). For static set-ups without
  // multicast, and so that peers find each other again after a link that
  // went down comes back.
  std::string initial_peers;
  // The participant has writers that readers filter on (FilteredWriterQos):
  // it gets their flow controller (wire/qos.h).
  bool filtered_writers = false;
  // Set: DDS Security with this PKI directory and identity
  // (docs/design/security.md); unset: a plain participant.
  SecurityOptions security;
};

// Parses `peers` as ParticipantOptions::initial_peers.
Status ParseInitialPeers(const std::string& peers, eprosima::fastrtps::rtps::LocatorList_t* out);

// A Fast DDS discovery server (`pn4d discovery`): server `id` (its GUID
// prefix is Fast DDS's default for that id, so ROS_DISCOVERY_SERVER lists
// name it by position) listening on `listen` ("IP:PORT").
Status CreateDiscoveryServer(int domain_id, int id, const std::string& listen,
                             eprosima::fastdds::dds::DomainParticipant** out);

Status CreateParticipant(const ParticipantOptions& opt,
                         eprosima::fastdds::dds::DomainParticipant** out);

// Registers every pn4d type (and ROS 2's PointCloud2) under the names in
// `names`; frames and labels are keyed only where `names` says so (ROS
// naming registers them unkeyed, as a ROS 2 node does).
Status RegisterTypes(eprosima::fastdds::dds::DomainParticipant* participant,
                     const ServiceNames& names);

// Deletes every entity the participant holds, then the participant.
void DeleteParticipant(eprosima::fastdds::dds::DomainParticipant* participant);

}  // namespace pn4d::wire
