// The content filter through which a fleet replica reads only the native
// frames of the streams it serves (docs/design/fleet.md). A custom Fast DDS
// filter class: its expression is the replica's id, its parameters the
// replication and the live replica set; it passes a frame when the
// replica's rendezvous rank for the frame's stream_id is below the
// replication. It reads stream_id straight from the serialised sample (the
// first field of PointFrame), so rejecting a frame costs no decode.
//
// Where it runs: always on the replica's reader. On a writer's side too
// when the writer's participant has the filter class registered, as every
// pn4d client's does: then a robot sends each frame only to the replicas
// that serve its stream. A writer without it (a ROS 2 node) sends every
// frame to every replica, which drops the unowned ones on arrival.
//
// Thread-safety: RegisterFleetFilter once per participant before creating
// the topic; the filter itself is called by Fast DDS from its own threads.
#pragma once

#include <fastdds/rtps/common/SerializedPayload.h>
#include <fastdds/dds/domain/DomainParticipant.hpp>

#include <string>
#include <string_view>
#include <vector>

#include "common/status.h"

namespace pn4d::wire {

inline constexpr char kFleetFilterClass[] = "PN4D_FLEET_RANK";
// The filter of the fleet's state topic: expression a replica id, no
// parameters; it passes a StreamState whose to_replica (its third field) is
// that replica, so a writer sends each state to its addressee only.
inline constexpr char kAddresseeFilterClass[] = "PN4D_TO_REPLICA";
// It passes too a notice addressed to that replica (docs/design/fleet.md,
// "Moving a stream with its state"): to_replica is the replica's id and this mark. A
// replica from before the notices reads its own id alone, and so skips
// them.
inline constexpr char kNoticeMark = '\x01';
inline std::string NoticeAddressee(const std::string& replica) { return replica + kNoticeMark; }
// A notice to every replica (the streams each serves, for the balanced
// assignment): "*" is no replica id (ids are names: ValidatePrintableAscii
// allows it, so serve_config refuses it as fleet.replica_id).
inline constexpr char kEveryReplica[] = "*";

// Registers both filter classes on `participant` (idempotent).
Status RegisterFleetFilter(eprosima::fastdds::dds::DomainParticipant* participant);

// The filter's parameters: the replication, the live replicas, and, while
// a change of the set is in its grace, "|" and the set before it, and "|"
// and the one before that when it still carries streams (a frame passes
// when it passes under any). A filter from before the second set reads
// both as one set.
std::vector<std::string> FleetFilterParameters(int replication,
                                               const std::vector<std::string>& members,
                                               const std::vector<std::string>& previous = {},
                                               const std::vector<std::string>& earlier = {});

// The first CDR string of a serialised sample (PointFrame's stream_id), or
// false when the payload is too short or malformed.
bool LeadingCdrString(const eprosima::fastrtps::rtps::SerializedPayload_t& payload,
                      std::string_view* out);
// The `index`-th (from 0) of the strings a serialised sample starts with.
bool LeadingCdrStringAt(const eprosima::fastrtps::rtps::SerializedPayload_t& payload, int index,
                        std::string_view* out);

}  // namespace pn4d::wire
