// Rendezvous (highest-random-weight) hashing: which replica owns a stream.
// Every replica that sees the same live set computes the same owner, with no
// coordinator: the weight of (stream, replica) is a hash of both, and the
// replica of highest weight owns the stream; the next highest is its standby.
// When a replica leaves, only its own streams move (each to its own next in
// rank); when one joins, it takes about 1/N of the streams, from every other
// replica alike. docs/design/fleet.md. Pure functions, thread-safe.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace pn4d {

// The weight of `replica` for `stream`: a 64-bit mix of both ids. Stable
// across processes, machines and releases (it decides ownership on the
// wire), so never change it without a fleet-wide upgrade.
uint64_t RendezvousWeight(std::string_view stream, std::string_view replica);

// `replicas` ordered by weight for `stream`, highest first (ties, which need
// a 64-bit collision, by id). Rank 0 is the owner, rank 1 the standby.
std::vector<std::string> RendezvousOrder(std::string_view stream,
                                         const std::vector<std::string>& replicas);

// The rank of `replica` for `stream` among `replicas` (0 = owner), or -1
// when it is not in the set.
int RendezvousRank(std::string_view stream, std::string_view replica,
                   const std::vector<std::string>& replicas);

// Balanced assignment (fleet.assignment ASSIGNMENT_BALANCED,
// docs/design/fleet.md "Balanced assignment"): rendezvous with bounded
// loads over the streams the fleet serves. A set of replica ids may carry
// overrides after its replicas: entries that start with kAssignmentMark
// (no replica id can: ids are printable ASCII), each a chunk of at most
// kAssignmentChunk characters of (stream, replica) pairs. A stream with an
// override is owned by that replica when it is in the set; its other
// replicas follow in rendezvous order. Without overrides a set means what
// it always meant.
inline constexpr char kAssignmentMark = '\x03';
inline constexpr size_t kAssignmentChunk = 250;  // a DDS filter parameter holds 255

bool IsAssignmentEntry(std::string_view entry);
// The replica ids of `set`, its overrides left out.
std::vector<std::string> ReplicasOf(const std::vector<std::string>& set);
// The replica an override in `set` names for `stream` ("" when none does,
// or when it names a replica not in the set).
std::string_view OverrideOf(std::string_view stream, const std::vector<std::string>& set);
// RendezvousOrder over the replicas of `set`, the override's replica first.
std::vector<std::string> AssignmentOrder(std::string_view stream,
                                         const std::vector<std::string>& set);
// The rank of `replica` in AssignmentOrder, or -1 when it is not in the set.
int AssignmentRank(std::string_view stream, std::string_view replica,
                   const std::vector<std::string>& set);
// The overrides that balance `streams` over `replicas`: each replica
// serves floor(S / N) streams, and S mod N of them one more. Streams go in
// a fixed pseudo-random order (a hash of each id), each to the first
// replica in its rendezvous order that still has room: below floor(S / N),
// or at it while fewer than S mod N replicas have taken one more. Every replica that has the same
// two lists computes the same entries, whatever their order. Empty when no stream needs one.
std::vector<std::string> BalancedOverrides(const std::vector<std::string>& replicas,
                                           const std::vector<std::string>& streams);

}  // namespace pn4d
