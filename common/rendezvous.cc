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

namespace {

// A chunk: the mark, then "\x1e" stream "\x1f" replica for each pair, then
// "\x1e". Stream and replica ids hold no control character.
constexpr char kPairStart = '\x1e';
constexpr char kPairSplit = '\x1f';

}  // namespace

bool IsAssignmentEntry(std::string_view entry) {
  return !entry.empty() && entry[0] == kAssignmentMark;
}

std::vector<std::string> ReplicasOf(const std::vector<std::string>& set) {
  std::vector<std::string> out;
  out.reserve(set.size());
  for (const std::string& e : set) {
    if (!IsAssignmentEntry(e)) out.push_back(e);
  }
  return out;
}

std::string_view OverrideOf(std::string_view stream, const std::vector<std::string>& set) {
  if (stream.empty()) return {};
  for (const std::string& e : set) {
    if (!IsAssignmentEntry(e)) continue;
    const std::string_view chunk(e);
    for (size_t at = chunk.find(stream); at != std::string_view::npos;
         at = chunk.find(stream, at + 1)) {
      const size_t end = at + stream.size();
      if (at == 0 || chunk[at - 1] != kPairStart || end >= chunk.size() || chunk[end] != kPairSplit)
        continue;
      const size_t stop = chunk.find(kPairStart, end + 1);
      const std::string_view replica = chunk.substr(end + 1, stop - end - 1);
      for (const std::string& r : set) {
        if (r == replica) return replica;
      }
      return {};
    }
  }
  return {};
}

std::vector<std::string> AssignmentOrder(std::string_view stream,
                                         const std::vector<std::string>& set) {
  std::vector<std::string> order = RendezvousOrder(stream, ReplicasOf(set));
  const std::string_view owner = OverrideOf(stream, set);
  if (!owner.empty()) {
    auto it = std::find(order.begin(), order.end(), owner);
    std::rotate(order.begin(), it, it + 1);
  }
  return order;
}

int AssignmentRank(std::string_view stream, std::string_view replica,
                   const std::vector<std::string>& set) {
  // No allocation: the frames' filter and the replica's own check call it
  // for every frame. The override's replica leads; the others keep their
  // rendezvous order.
  bool present = false;
  for (const std::string& r : set) present = present || (!IsAssignmentEntry(r) && r == replica);
  if (!present) return -1;
  const std::string_view owner = OverrideOf(stream, set);
  if (owner == replica) return 0;
  const uint64_t mine = RendezvousWeight(stream, replica);
  auto ahead = [&](std::string_view r) {
    const uint64_t w = RendezvousWeight(stream, r);
    return w > mine || (w == mine && r < replica);
  };
  int rank = 0;
  for (const std::string& r : set) {
    if (!IsAssignmentEntry(r) && r != replica && ahead(r)) ++rank;
  }
  if (!owner.empty() && !ahead(owner)) ++rank;
  return rank;
}

std::vector<std::string> BalancedOverrides(const std::vector<std::string>& replicas,
                                           const std::vector<std::string>& streams) {
  if (replicas.empty() || streams.empty()) return {};
  std::vector<std::string> sorted = replicas;
  std::sort(sorted.begin(), sorted.end());
  sorted.erase(std::unique(sorted.begin(), sorted.end()), sorted.end());
  std::vector<std::pair<uint64_t, const std::string*>> order;
  order.reserve(streams.size());
  for (const std::string& s : streams) order.emplace_back(RendezvousWeight(s, "\x03order"), &s);
  std::sort(order.begin(), order.end(), [](const auto& a, const auto& b) {
    return a.first != b.first ? a.first < b.first : *a.second < *b.second;
  });
  order.erase(std::unique(order.begin(), order.end(),
                          [](const auto& a, const auto& b) { return *a.second == *b.second; }),
              order.end());
  // Every replica serves floor(S / N) streams, and S mod N of them one more:
  // the capacities add up to S, so every stream finds a place.
  const size_t floor = order.size() / sorted.size();
  size_t extra = order.size() % sorted.size();
  std::vector<size_t> load(sorted.size(), 0);
  std::vector<std::pair<std::string, std::string>> moved;  // (stream, replica)
  for (const auto& [weight, stream] : order) {
    const std::vector<std::string> prefs = RendezvousOrder(*stream, sorted);
    for (size_t k = 0; k < prefs.size(); ++k) {
      const size_t i = static_cast<size_t>(
          std::lower_bound(sorted.begin(), sorted.end(), prefs[k]) - sorted.begin());
      if (load[i] > floor || (load[i] == floor && extra == 0)) continue;
      if (load[i] == floor) --extra;
      ++load[i];
      if (k > 0) moved.emplace_back(*stream, prefs[k]);
      break;
    }
  }
  std::sort(moved.begin(), moved.end());
  std::vector<std::string> chunks;
  std::string chunk;
  for (const auto& [stream, replica] : moved) {
    std::string pair = std::string(1, kPairStart) + stream + kPairSplit + replica;
    // A pair that no parameter could hold stays with its rendezvous owner.
    if (pair.size() + 2 > kAssignmentChunk) continue;
    if (!chunk.empty() && chunk.size() + pair.size() + 1 > kAssignmentChunk) {
      chunks.push_back(chunk + kPairStart);
      chunk.clear();
    }
    if (chunk.empty()) chunk = std::string(1, kAssignmentMark);
    chunk += pair;
  }
  if (!chunk.empty()) chunks.push_back(chunk + kPairStart);
  return chunks;
}

}  // namespace pn4d
