// StreamOwnership: which streams this replica serves, and at which rank
// (docs/design/fleet.md). Outside a fleet it serves every stream at rank 0.
// In a fleet it serves the streams for which its rank over the live
// replica set is below the replication (rendezvous order, the balanced
// assignment's overrides first when the set carries them:
// common/rendezvous.h), and nothing until the main loop has given it a
// settled set. After a change it keeps serving the
// streams it served before for `grace_ns` more, or longer (SetGraceEnd):
// the overlap that lets a moving stream's new owner start before the old
// one stops.
//
// Thread-safety: SetMembers from one thread (the main loop); everything
// else from any thread. The view is immutable and swapped atomically, so a
// reader sees one whole view, old or new.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <set>
#include <string>
#include <string_view>
#include <vector>

namespace pn4d::service {

class StreamOwnership {
 public:
  // Every stream, rank 0: a single service.
  StreamOwnership() = default;
  // A fleet replica named `self`. `handover_window_ns`: how long after a
  // change the streams that moved may still be on their way (at least the
  // grace): a change within it of the one before looks for their states
  // under the set before both (PreviousOwnerOf).
  StreamOwnership(std::string self, int replication, int64_t grace_ns,
                  int64_t handover_window_ns = 0);

  // This replica's rank for `stream_id` at `now_ns` (steady clock): under
  // the current set, or during the grace under the previous one; -1 when
  // it does not serve the stream.
  int Rank(std::string_view stream_id, int64_t now_ns) const;
  bool Serves(std::string_view stream_id, int64_t now_ns) const {
    return Rank(stream_id, now_ns) >= 0;
  }
  // Whether it serves `stream_id` under the current set alone.
  bool ServesNow(std::string_view stream_id) const;
  // Its rank under the current set alone; -1 when it does not serve it.
  int RankNow(std::string_view stream_id) const;
  // Whether `replica` is in the current set or leaving it cleanly.
  bool Present(const std::string& replica) const;

  // Where this replica gets the state of `stream_id` it serves since the
  // last change of the set: the first of its replicas under the current set
  // that also served it before (with replication 2, the warm one), or else
  // the one that was rank 0 before. Its id, whether it is still live, and
  // when the set changed (steady ns). False when this replica served the
  // stream before too, or before the first set. When the set before lasted
  // less than the hand-over window (a join, then a restart) and this
  // replica served the stream under it only, the live replica that served
  // it before that.
  struct PreviousOwner {
    std::string replica;
    bool live = false;  // or leaving cleanly: either way it hands its streams over
    int64_t changed_ns = 0;
  };
  bool PreviousOwnerOf(std::string_view stream_id, PreviousOwner* out) const;

  // The replica that serves `stream_id` now (rank 0 under the current set),
  // or "" with an empty set.
  std::string OwnerOf(std::string_view stream_id) const;

  // Replaces the live set at `now_ns`; returns whether it changed.
  // `leaving` are replicas that stopped cleanly: they hand their streams
  // over, as live ones do.
  bool SetMembers(std::vector<std::string> members, int64_t now_ns,
                  std::vector<std::string> leaving = {});
  // The set as given, with its overrides (balanced assignment): what a
  // change is named by in notices.
  std::vector<std::string> members() const;
  // Its replica ids alone.
  std::vector<std::string> replicas() const;
  // The set before the last change while that change is in its grace at
  // `now_ns`, else empty.
  std::vector<std::string> PreviousInGrace(int64_t now_ns) const;
  // Steady ns of the last change (0 before the first set).
  int64_t changed_ns() const;
  // Whether the last change is in its grace at `now_ns`: after a change,
  // until changed_ns + grace_ns, or until the end SetGraceEnd gave it.
  bool InGrace(int64_t now_ns) const;
  int64_t grace_end_ns() const;
  // The set before the one before the last change, while the last change
  // is in its grace and carries streams (SetCarried), else empty.
  std::vector<std::string> EarlierInGrace(int64_t now_ns) const;
  // Streams this replica still has to hand over from the change before the
  // last (their new owners had not heard them yet): it goes on serving
  // them through the last change's grace, at their rank under the set
  // before that change, as the set before the one before. Main loop, after
  // SetMembers; the next change forgets them.
  void SetCarried(const std::vector<std::string>& streams);
  // Moves the end of the last change's grace to `end_ns`, never before
  // changed_ns + grace_ns (FleetController: the overlap lasts until the
  // streams' new owners hear their frames). Main loop, as SetMembers.
  void SetGraceEnd(int64_t end_ns);

  bool in_fleet() const { return in_fleet_; }
  const std::string& self() const { return self_; }
  int replication() const { return replication_; }
  int64_t grace_ns() const { return grace_ns_; }

 private:
  struct View {
    std::vector<std::string> current;
    std::vector<std::string> previous;
    // The set before `previous`, when `previous` lasted less than the
    // hand-over window.
    std::vector<std::string> earlier;
    std::vector<std::string> leaving;
    std::set<std::string, std::less<>> carried;  // served under `earlier` in the grace
    bool has_previous = false;
    int64_t changed_ns = 0;
    int64_t grace_end_ns = 0;
  };
  int RankIn(std::string_view stream_id, const std::vector<std::string>& set) const;
  // PreviousOwnerOf against `previous` as the set before the change.
  bool PreviousOwnerIn(std::string_view stream_id, const View& view,
                       const std::vector<std::string>& previous, PreviousOwner* out) const;

  bool in_fleet_ = false;
  std::string self_;
  int replication_ = 1;
  int64_t grace_ns_ = 0;
  int64_t window_ns_ = 0;
  std::atomic<std::shared_ptr<const View>> view_{std::make_shared<const View>()};
};

}  // namespace pn4d::service
