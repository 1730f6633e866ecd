#include "service/stream_ownership.h"

#include <algorithm>

#include "common/rendezvous.h"

namespace pn4d::service {

StreamOwnership::StreamOwnership(std::string self, int replication, int64_t grace_ns,
                                 int64_t handover_window_ns)
    : in_fleet_(true),
      self_(std::move(self)),
      replication_(replication),
      grace_ns_(grace_ns),
      window_ns_(std::max(grace_ns, handover_window_ns)) {}

int StreamOwnership::RankIn(std::string_view stream_id, const std::vector<std::string>& set) const {
  const int rank = AssignmentRank(stream_id, self_, set);
  return rank >= 0 && rank < replication_ ? rank : -1;
}

int StreamOwnership::Rank(std::string_view stream_id, int64_t now_ns) const {
  if (!in_fleet_) return 0;
  const std::shared_ptr<const View> v = view_.load(std::memory_order_acquire);
  const int rank = RankIn(stream_id, v->current);
  if (rank >= 0 || !v->has_previous || now_ns >= v->grace_end_ns) return rank;
  const int before = RankIn(stream_id, v->previous);
  if (before >= 0 || v->earlier.empty() || v->carried.find(stream_id) == v->carried.end()) {
    return before;
  }
  return RankIn(stream_id, v->earlier);
}

bool StreamOwnership::ServesNow(std::string_view stream_id) const {
  if (!in_fleet_) return true;
  return RankIn(stream_id, view_.load(std::memory_order_acquire)->current) >= 0;
}

int StreamOwnership::RankNow(std::string_view stream_id) const {
  if (!in_fleet_) return 0;
  return RankIn(stream_id, view_.load(std::memory_order_acquire)->current);
}

bool StreamOwnership::Present(const std::string& replica) const {
  const std::shared_ptr<const View> v = view_.load(std::memory_order_acquire);
  return std::find(v->current.begin(), v->current.end(), replica) != v->current.end() ||
         std::find(v->leaving.begin(), v->leaving.end(), replica) != v->leaving.end();
}

bool StreamOwnership::PreviousOwnerOf(std::string_view stream_id, PreviousOwner* out) const {
  if (!in_fleet_) return false;
  const std::shared_ptr<const View> v = view_.load(std::memory_order_acquire);
  if (!v->has_previous || v->previous.empty()) return false;
  if (PreviousOwnerIn(stream_id, *v, v->previous, out)) return true;
  // It served the stream under the set before, but that set lasted less
  // than a grace, and the stream has no session here: its state never came
  // (its first frame here came after this change), so it is still with the
  // stream's replica under the set before that one.
  if (v->earlier.empty()) return false;
  return PreviousOwnerIn(stream_id, *v, v->earlier, out) && out->live;
}

bool StreamOwnership::PreviousOwnerIn(std::string_view stream_id, const View& view,
                                      const std::vector<std::string>& previous,
                                      PreviousOwner* out) const {
  const View* v = &view;
  const size_t r = static_cast<size_t>(replication_);
  std::vector<std::string> before = AssignmentOrder(stream_id, previous);
  before.resize(std::min(before.size(), r));
  if (std::find(before.begin(), before.end(), self_) != before.end()) return false;
  std::vector<std::string> now = AssignmentOrder(stream_id, v->current);
  now.resize(std::min(now.size(), r));
  for (const std::string& id : now) {
    if (id != self_ && std::find(before.begin(), before.end(), id) != before.end()) {
      out->replica = id;
      out->live = true;
      out->changed_ns = v->changed_ns;
      return true;
    }
  }
  out->replica = before[0];
  out->live = std::find(v->current.begin(), v->current.end(), out->replica) != v->current.end() ||
              std::find(v->leaving.begin(), v->leaving.end(), out->replica) != v->leaving.end();
  out->changed_ns = v->changed_ns;
  return true;
}

std::string StreamOwnership::OwnerOf(std::string_view stream_id) const {
  const std::shared_ptr<const View> v = view_.load(std::memory_order_acquire);
  if (v->current.empty()) return "";
  const std::vector<std::string> order = AssignmentOrder(stream_id, v->current);
  return order.empty() ? "" : order[0];
}

bool StreamOwnership::SetMembers(std::vector<std::string> members, int64_t now_ns,
                                 std::vector<std::string> leaving) {
  std::sort(members.begin(), members.end());
  const std::shared_ptr<const View> old = view_.load(std::memory_order_acquire);
  if (old->current == members) return false;
  auto next = std::make_shared<View>();
  next->current = std::move(members);
  next->leaving = std::move(leaving);
  next->previous = old->current;
  // A change within the hand-over window of the one before: the streams
  // that moved then may not have moved yet (PreviousOwnerOf).
  if (old->has_previous && (now_ns < old->grace_end_ns || now_ns < old->changed_ns + window_ns_)) {
    next->earlier = old->previous;
  }
  // The first set has nothing before it: no stream moves, no grace.
  next->has_previous = !old->current.empty();
  next->changed_ns = now_ns;
  next->grace_end_ns = now_ns + grace_ns_;
  view_.store(std::move(next), std::memory_order_release);
  return true;
}

std::vector<std::string> StreamOwnership::PreviousInGrace(int64_t now_ns) const {
  const std::shared_ptr<const View> v = view_.load(std::memory_order_acquire);
  if (!v->has_previous || now_ns >= v->grace_end_ns) return {};
  return v->previous;
}

std::vector<std::string> StreamOwnership::EarlierInGrace(int64_t now_ns) const {
  const std::shared_ptr<const View> v = view_.load(std::memory_order_acquire);
  if (!v->has_previous || now_ns >= v->grace_end_ns || v->carried.empty()) return {};
  return v->earlier;
}

void StreamOwnership::SetCarried(const std::vector<std::string>& streams) {
  const std::shared_ptr<const View> old = view_.load(std::memory_order_acquire);
  if (old->earlier.empty() && streams.empty()) return;
  auto next = std::make_shared<View>(*old);
  next->carried = old->earlier.empty()
                      ? std::set<std::string, std::less<>>()
                      : std::set<std::string, std::less<>>(streams.begin(), streams.end());
  view_.store(std::move(next), std::memory_order_release);
}

bool StreamOwnership::InGrace(int64_t now_ns) const {
  return now_ns < view_.load(std::memory_order_acquire)->grace_end_ns;
}

int64_t StreamOwnership::grace_end_ns() const {
  return view_.load(std::memory_order_acquire)->grace_end_ns;
}

void StreamOwnership::SetGraceEnd(int64_t end_ns) {
  const std::shared_ptr<const View> old = view_.load(std::memory_order_acquire);
  const int64_t end = std::max(end_ns, old->changed_ns + grace_ns_);
  if (end == old->grace_end_ns) return;
  auto next = std::make_shared<View>(*old);
  next->grace_end_ns = end;
  view_.store(std::move(next), std::memory_order_release);
}

int64_t StreamOwnership::changed_ns() const {
  return view_.load(std::memory_order_acquire)->changed_ns;
}

std::vector<std::string> StreamOwnership::members() const {
  return view_.load(std::memory_order_acquire)->current;
}

std::vector<std::string> StreamOwnership::replicas() const {
  return ReplicasOf(view_.load(std::memory_order_acquire)->current);
}

}  // namespace pn4d::service
