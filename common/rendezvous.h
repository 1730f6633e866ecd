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

}  // namespace pn4d
