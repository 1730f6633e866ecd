#include "common/rendezvous.h"

#include <algorithm>

namespace pn4d {
namespace {

uint64_t Fnv1a(uint64_t h, std::string_view s) {
  for (unsigned char c : s) {
    h ^= c;
    h *= 1099511628211ull;
  }
  return h;
}

// SplitMix64's finaliser: FNV-1a alone leaves the high bits of similar ids
// correlated, which would skew the ranking of "robot-1", "robot-2", ...
uint64_t Mix(uint64_t z) {
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  return z ^ (z >> 31);
}

}  // namespace

uint64_t RendezvousWeight(std::string_view stream, std::string_view replica) {
  // The stream's length first, so that ("ab", "c") and ("a", "bc") differ.
  uint64_t h = 1469598103934665603ull;
  const uint64_t length = stream.size();
  h = Fnv1a(h, std::string_view(reinterpret_cast<const char*>(&length), sizeof(length)));
  h = Fnv1a(h, stream);
  h = Fnv1a(h, replica);
  return Mix(h);
}

std::vector<std::string> RendezvousOrder(std::string_view stream,
                                         const std::vector<std::string>& replicas) {
  std::vector<std::pair<uint64_t, const std::string*>> weighted;
  weighted.reserve(replicas.size());
  for (const std::string& r : replicas) weighted.emplace_back(RendezvousWeight(stream, r), &r);
  std::sort(weighted.begin(), weighted.end(), [](const auto& a, const auto& b) {
    return a.first != b.first ? a.first > b.first : *a.second < *b.second;
  });
  std::vector<std::string> order;
  order.reserve(weighted.size());
  for (const auto& w : weighted) order.push_back(*w.second);
  return order;
}

int RendezvousRank(std::string_view stream, std::string_view replica,
                   const std::vector<std::string>& replicas) {
  bool present = false;
  for (const std::string& r : replicas) present = present || r == replica;
  if (!present) return -1;
  const uint64_t mine = RendezvousWeight(stream, replica);
  int rank = 0;
  for (const std::string& r : replicas) {
    if (r == replica) continue;
    const uint64_t w = RendezvousWeight(stream, r);
    if (w > mine || (w == mine && r < replica)) ++rank;
  }
  return rank;
}

}  // namespace pn4d
