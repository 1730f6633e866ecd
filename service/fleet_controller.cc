#include "service/fleet_controller.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <thread>

#include "common/clock.h"
#include "common/rendezvous.h"
#include "wire/fleet_filter.h"

namespace pn4d::service {
namespace {

std::string Join(const std::vector<std::string>& ids) {
  std::string out;
  for (const auto& id : ReplicasOf(ids)) out += (out.empty() ? "" : ", ") + id;
  return out.empty() ? "none" : out;
}

std::vector<std::string> Minus(const std::vector<std::string>& a,
                               const std::vector<std::string>& b) {
  std::vector<std::string> out;
  for (const auto& x : a) {
    if (std::find(b.begin(), b.end(), x) == b.end()) out.push_back(x);
  }
  return out;
}

constexpr int64_t kMs = 1'000'000;
// How long a starting replica waits for its peers to discover it, in leases.
constexpr int64_t kUnseenWaitLeases = 10;
// How much later than this replica another one may see the same change: a
// main-loop tick (20 ms) and the sample's delivery, with room to spare.
constexpr int64_t kTickMarginMs = 100;
// Balanced assignment: how long the streams the fleet serves must stand
// still before the assignment follows them: the lists' delivery and a
// main-loop tick on every replica, with room.
constexpr int64_t kStreamsSettleMs = 3 * kTickMarginMs;
// At most this many override entries in a set: three sets of 16 replicas
// and 16 entries each, the replication and two bars make 99 of the 100
// parameters a Fast DDS filter takes.
constexpr size_t kMaxOverrideChunks = 16;

// The notices' stream ids: a control character first, which no frame's
// stream id has (ValidateStreamId), then the addressee, so that the notices
// to different peers are instances of their own (the state topic keeps one
// sample per instance).
// (The escapes stand alone: "\x02f" would be one character, 0x2f.)
constexpr char kDonePrefix[] =
    "\x01"
    "hand-over done, to ";
constexpr char kHeardPrefix[] =
    "\x02"
    "frames heard, to ";
// To every replica, one instance per sender (balanced assignment).
constexpr char kStreamsPrefix[] =
    "\x03"
    "streams served, from ";

// A notice's lines (where a state's bytes go): the set it was sent under,
// an empty line, then its streams. Ids have no line break (ValidateStreamId;
// replica ids likewise, serve_config.cc).
std::vector<uint8_t> NoticeLines(const std::vector<std::string>& members,
                                 const std::vector<std::string>& streams) {
  std::string out;
  for (const auto& id : members) out += id + "\n";
  out += "\n";
  for (const auto& id : streams) out += id + "\n";
  return std::vector<uint8_t>(out.begin(), out.end());
}

void ParseNoticeLines(const std::vector<uint8_t>& bytes, std::vector<std::string>* members,
                      std::vector<std::string>* streams) {
  std::vector<std::string>* into = members;
  std::string line;
  for (uint8_t c : bytes) {
    if (c != '\n') {
      line.push_back(static_cast<char>(c));
      continue;
    }
    if (line.empty()) {
      into = streams;
    } else {
      into->push_back(std::move(line));
    }
    line.clear();
  }
  if (!line.empty()) into->push_back(std::move(line));
  std::sort(members->begin(), members->end());
}

// Counts a copy in flight while any copy of the callback that sends it
// lives: the worker runs it and drops it, or a session that ends drops it
// unrun; either way the count goes down after.
struct CopyInFlight {
  explicit CopyInFlight(std::shared_ptr<std::atomic<int>> n) : count(std::move(n)) {
    count->fetch_add(1, std::memory_order_relaxed);
  }
  ~CopyInFlight() { count->fetch_sub(1, std::memory_order_release); }
  CopyInFlight(const CopyInFlight&) = delete;
  CopyInFlight& operator=(const CopyInFlight&) = delete;
  std::shared_ptr<std::atomic<int>> count;
};

}  // namespace

msg::StreamState FleetController::HandOverDoneNotice(const std::string& from, const std::string& to,
                                                     const std::vector<std::string>& members) {
  msg::StreamState notice;
  notice.stream_id(kDonePrefix + to);
  notice.from_replica(from);
  notice.to_replica(wire::NoticeAddressee(to));
  notice.engine_state(NoticeLines(members, {}));
  return notice;
}

msg::StreamState FleetController::FramesHeardNotice(const std::string& from, const std::string& to,
                                                    const std::vector<std::string>& members,
                                                    const std::vector<std::string>& streams) {
  msg::StreamState notice;
  notice.stream_id(kHeardPrefix + to);
  notice.from_replica(from);
  notice.to_replica(wire::NoticeAddressee(to));
  notice.engine_state(NoticeLines(members, streams));
  return notice;
}

msg::StreamState FleetController::StreamsServedNotice(const std::string& from,
                                                      const std::vector<std::string>& streams) {
  msg::StreamState notice;
  notice.stream_id(kStreamsPrefix + from);
  notice.from_replica(from);
  notice.to_replica(wire::NoticeAddressee(wire::kEveryReplica));
  notice.engine_state(NoticeLines({}, streams));
  return notice;
}

bool FleetController::IsNotice(const msg::StreamState& state) {
  return !state.stream_id().empty() && static_cast<unsigned char>(state.stream_id()[0]) < 0x20;
}

void FleetController::OnNotice(const msg::StreamState& notice) {
  std::vector<std::string> members, streams;
  ParseNoticeLines(notice.engine_state(), &members, &streams);
  const std::string& from = notice.from_replica();
  std::lock_guard lock(notices_mu_);
  if (notice.stream_id().rfind(kDonePrefix, 0) == 0) {
    spdlog::debug("fleet: replica '{}' has handed over every stream it had, for members {}", from,
                  Join(members));
    done_[from] = std::move(members);
  } else if (notice.stream_id().rfind(kStreamsPrefix, 0) == 0) {
    if (membership_ != nullptr && from == membership_->replica_id()) return;  // its own, back
    served_by_peer_[from] = std::move(streams);
  } else if (notice.stream_id().rfind(kHeardPrefix, 0) == 0) {
    spdlog::debug("fleet: replica '{}' hears the frames of {} stream(s) it waits for from here",
                  from, streams.size());
    Heard& h = heard_[from];
    h.members = std::move(members);
    h.streams = std::set<std::string>(streams.begin(), streams.end());
  } else {
    spdlog::warn("fleet: a notice of a kind this replica does not know, from '{}'; ignored", from);
  }
}

bool FleetController::HandOverDoneBy(const std::string& replica) const {
  std::lock_guard lock(notices_mu_);
  auto it = done_.find(replica);
  return it != done_.end() && it->second == ownership_->members();
}

FleetController::FleetController(const proto::FleetConfig& config, FleetMembership* membership,
                                 StreamOwnership* ownership, Pipeline* pipeline, Outputs outputs,
                                 int64_t start_ns)
    : config_(config),
      membership_(membership),
      ownership_(ownership),
      pipeline_(pipeline),
      outputs_(std::move(outputs)),
      start_ns_(start_ns) {}

void FleetController::Tick(int64_t now) {
  membership_->RefreshIfMatched();
  if (outputs_.frames_heard) {
    const uint64_t heard = outputs_.frames_heard();
    if (heard != heard_count_) {
      heard_count_ = heard;
      last_heard_ns_ = now;
    }
  }
  std::vector<std::string> mismatched, leaving;
  std::vector<std::string> live = membership_->Live(&mismatched, &leaving);
  for (const auto& id : mismatched) {
    if (std::find(mismatched_logged_.begin(), mismatched_logged_.end(), id) !=
        mismatched_logged_.end()) {
      continue;
    }
    spdlog::warn(
        "fleet: replica '{}' serves another model (fingerprint differs): streams that "
        "move between it and '{}' start fresh",
        id, membership_->replica_id());
    mismatched_logged_.push_back(id);
  }
  const std::string& self = membership_->replica_id();
  live.erase(std::remove(live.begin(), live.end(), self), live.end());
  // Balanced assignment: the lists of the fleet's streams settle while it
  // waits to serve, so that it starts with the overrides its peers have.
  if (!serving_) TrackAssignment(live, now);
  if (!serving_ && !leaving_) {
    if (now < start_ns_ + config_.settle_ms() * kMs) return;
    // Not before every replica it sees has matched it and read its
    // announcement: one that had not would go on labelling the streams
    // this one takes (docs/design/fleet.md, "Joining"). A peer that never
    // does (a one-way link) is waited for kUnseenWaitLeases leases.
    const std::vector<std::string> unseen = membership_->NotYetSeenBy(live);
    if (!unseen.empty()) {
      if (now < start_ns_ + (config_.settle_ms() + kUnseenWaitLeases * config_.lease_ms()) * kMs) {
        if (!unseen_logged_) {
          spdlog::info("fleet: replica '{}' waits until {} discover it", self, Join(unseen));
          unseen_logged_ = true;
        }
        return;
      }
      spdlog::warn(
          "fleet: {} have not discovered replica '{}' after {} ms; it serves anyway, and the "
          "streams it takes may be labelled twice until they do",
          Join(unseen), self, config_.settle_ms() + kUnseenWaitLeases * config_.lease_ms());
    }
    // Joining a running fleet, it takes streams from the others: their
    // frames must reach it by then, so it waits until it has heard every
    // robot's next DDS announcement (docs/design/fleet.md, "Settling"). A
    // fleet that starts together discovers the robots alike, and nothing
    // moves: its replicas serve at once.
    const int64_t join_ns = config_.join_discovery_ms() * kMs;
    const bool running = std::any_of(live.begin(), live.end(), [&](const std::string& id) {
      return membership_->StartedNs(id) < membership_->started_ns() - join_ns;
    });
    if (running && now < start_ns_ + join_ns) {
      if (!discovery_logged_) {
        spdlog::info(
            "fleet: replica '{}' joins {} once it has heard the robots' DDS announcements ({} ms "
            "after its start, fleet.join_discovery_ms)",
            self, Join(live), config_.join_discovery_ms());
        discovery_logged_ = true;
      }
      return;
    }
    // Balanced assignment: not before every peer's list of streams has come
    // and the known streams have settled, or it would start from overrides
    // its peers do not have (a peer sends its list when it matches this
    // replica's state reader, and every half lease).
    if (config_.assignment() == proto::ASSIGNMENT_BALANCED && !live.empty()) {
      bool listed = true;
      {
        std::lock_guard lock(notices_mu_);
        for (const std::string& id : live) listed = listed && served_by_peer_.count(id) > 0;
      }
      const bool settled = listed && streams_seen_ == streams_settled_;
      const int64_t limit =
          start_ns_ + (config_.settle_ms() + kUnseenWaitLeases * config_.lease_ms()) * kMs;
      if (!settled && now < limit) return;
      if (!settled && !lists_logged_) {
        spdlog::warn(
            "fleet: replica '{}' has not had every peer's list of streams after {} ms; it serves "
            "anyway, and its first overrides may differ from theirs",
            self, config_.settle_ms() + kUnseenWaitLeases * config_.lease_ms());
        lists_logged_ = true;
      }
    }
    // The fleet as it was before this replica: the streams it takes from
    // the others are then held for their state (NewStreamPolicy).
    if (!live.empty()) ownership_->SetMembers(WithAssignment(live, now), now);
    if (Status st = membership_->StartServing(); !st.ok()) {
      spdlog::error("fleet: {}", st.message());
      return;
    }
    serving_ = true;
    spdlog::info("fleet: replica '{}' serving, with {}", self, Join(live));
  }
  const std::vector<std::string> before = ownership_->members();
  if (!leaving_) live.push_back(self);
  SendStreamsServed(now);
  if (ownership_->SetMembers(WithAssignment(live, now), now, leaving)) {
    const std::vector<std::string> after = ownership_->members();
    const std::vector<std::string> before_ids = ReplicasOf(before), after_ids = ReplicasOf(after);
    if (config_.assignment() == proto::ASSIGNMENT_BALANCED) {
      spdlog::info(
          "fleet: members {} (joined: {}; left: {}), {} stream(s) known, {} override "
          "chunk(s)",
          Join(after), Join(Minus(after_ids, before_ids)), Join(Minus(before_ids, after_ids)),
          streams_settled_.size(), after.size() - after_ids.size());
    } else {
      spdlog::info("fleet: members {} (joined: {}; left: {})", Join(after),
                   Join(Minus(after_ids, before_ids)), Join(Minus(before_ids, after_ids)));
    }
    PlanMoves(before, after);
    ReclaimFromHealedPeers(before, after, leaving, now);
    // A notice names the set it was sent for; those of another set say
    // nothing about this one (one may already name it: its sender saw the
    // change first).
    {
      std::lock_guard lock(notices_mu_);
      for (auto it = done_.begin(); it != done_.end();) {
        it = it->second == after ? std::next(it) : done_.erase(it);
      }
      for (auto it = heard_.begin(); it != heard_.end();) {
        it = it->second.members == after ? std::next(it) : heard_.erase(it);
      }
    }
    heard_sent_.clear();
    // The streams of the change before that are still waiting for their
    // new owners to hear them: served on through this grace, or their
    // frames would fall between (a join, then a restart, seen under ASan).
    std::vector<std::string> carried;
    for (const auto& [stream, replicas] : awaiting_) carried.push_back(stream);
    ownership_->SetCarried(carried);
    AwaitNewOwners(now);
    EndHoldsForDeparted(before, after, leaving);
    // The replicas this one holds streams for may now keep serving them
    // longer (their overlap starts again with this change): so may it wait.
    pipeline_->ExtendHolds(now + HoldNs());
  }
  TickQuarantine(now);
  // Every tick: a session a worker or a producer holds right now is
  // dropped at the next.
  if (config_.assignment() == proto::ASSIGNMENT_BALANCED) DropHeldMovedAway();
  // Leaving, the filter stays as it was: this replica drops the frames it
  // no longer serves itself, and a filter update while peers are also
  // going away can deadlock inside Fast DDS 2.9 (docs/design/fleet.md).
  if (outputs_.members_changed && !leaving_) {
    outputs_.members_changed(ownership_->members(), ownership_->PreviousInGrace(now),
                             ownership_->EarlierInGrace(now));
  }
  SendFramesHeard(now);
  EndGraceOnceHeard(now);
  HandOverMovedStreams(now);
  SendPlannedCopies(now);
  SendHandOverDone(now);
  ApplyHandOverDone(now);
  if (outputs_.tick_labels) outputs_.tick_labels(now);
  pipeline_->ReleaseExpiredHolds(now);
}

void FleetController::PlanMoves(const std::vector<std::string>& before,
                                const std::vector<std::string>& after) {
  plans_.clear();
  moving_to_warm_.clear();
  if (before.empty()) return;
  const std::string& self = membership_->replica_id();
  const size_t r = static_cast<size_t>(config_.replication());
  auto holders = [r](const std::string& stream, const std::vector<std::string>& set) {
    std::vector<std::string> order = AssignmentOrder(stream, set);
    order.resize(std::min(order.size(), r));
    return order;
  };
  auto contains = [](const std::vector<std::string>& v, const std::string& x) {
    return std::find(v.begin(), v.end(), x) != v.end();
  };
  for (const std::string& stream : pipeline_->StreamIds()) {
    const std::vector<std::string> old_holders = holders(stream, before);
    if (!contains(old_holders, self)) continue;  // it waits for this stream's state itself
    const std::vector<std::string> new_holders = holders(stream, after);
    // The state's source: the first replica of the stream, now, that also
    // served it before (the same rule PreviousOwnerOf applies on the other
    // side). None: a plain move (HandOverMovedStreams).
    std::string source;
    for (const std::string& id : new_holders) {
      if (contains(old_holders, id)) {
        source = id;
        break;
      }
    }
    if (source.empty()) continue;
    if (!contains(new_holders, self)) {
      moving_to_warm_.insert(stream);
      continue;
    }
    if (source != self) continue;
    Plan plan;
    for (const std::string& id : new_holders) {
      if (!contains(old_holders, id)) plan.copy_to.push_back(id);
    }
    plan.demote = old_holders[0] == self && new_holders[0] != self;
    if (!plan.copy_to.empty() || plan.demote) plans_[stream] = std::move(plan);
  }
}

void FleetController::TickQuarantine(int64_t now) {
  if (!quarantined_) return;
  if (quarantine_hearing_ns_ == 0) {
    if (heard_count_ != quarantine_heard_) quarantine_hearing_ns_ = now;
    return;
  }
  if (now < quarantine_hearing_ns_ + config_.lease_ms() * kMs) return;
  quarantined_ = false;
  if (outputs_.pause_intake) outputs_.pause_intake(false);
  spdlog::info(
      "fleet: replica '{}' has heard frames for {} ms and its lost peers are still away: "
      "they are gone, and it serves as members {}",
      membership_->replica_id(), config_.lease_ms(), Join(ownership_->members()));
}

void FleetController::ReclaimFromHealedPeers(const std::vector<std::string>& before_set,
                                             const std::vector<std::string>& after_set,
                                             const std::vector<std::string>& leaving, int64_t now) {
  const std::string& self = membership_->replica_id();
  const std::vector<std::string> before = ReplicasOf(before_set), after = ReplicasOf(after_set);
  const int64_t stale_ns = config_.lease_ms() * kMs;
  // Cut off, a replica hears nothing for the lease before its peers lapse.
  const bool deaf = now - last_heard_ns_ >= stale_ns / 2;
  std::vector<std::string> lapsed;
  for (const std::string& id : Minus(before, after)) {
    if (id == self) continue;
    departed_started_[id] = membership_->StartedNs(id);
    const bool clean = std::find(leaving.begin(), leaving.end(), id) != leaving.end();
    departed_deaf_[id] = deaf && !clean;
    if (!clean) lapsed.push_back(id);
  }
  const bool alone = after.size() == 1 && after[0] == self;
  if (deaf && alone && !lapsed.empty() && !quarantined_ && !leaving_) {
    // Every peer's lease ran out while no frame came here either: it may be
    // the one cut off. If so, robots that find it again before its peers
    // do would have it label their frames a second time (it believes the
    // others gone); so it admits none until they come back or it has heard
    // frames for a lease without them. (A replica that keeps a peer does
    // not wait: the two of them cannot both be cut off alone.)
    quarantined_ = true;
    quarantine_heard_ = heard_count_;
    quarantine_hearing_ns_ = 0;
    if (outputs_.pause_intake) outputs_.pause_intake(true);
    spdlog::warn(
        "fleet: replica '{}' lost {} while hearing no frame: it may be cut off; it serves no "
        "stream until they come back, or until it has heard frames for {} ms without them",
        self, Join(lapsed), config_.lease_ms());
  }
  std::vector<std::string> healed;
  bool healed_deaf = false;
  for (const std::string& id : Minus(after, before)) {
    auto it = departed_started_.find(id);
    if (it != departed_started_.end() && it->second != 0 &&
        it->second == membership_->StartedNs(id)) {
      healed.push_back(id);
      healed_deaf = healed_deaf || departed_deaf_[id];
    }
    departed_started_.erase(id);
    departed_deaf_.erase(id);
  }
  // Peers that restarted meanwhile come back as new replicas, so a
  // quarantined replica counts any peer's return: it was cut off either way.
  const bool back_while_quarantined = quarantined_ && after.size() > 1;
  if (healed.empty() && !back_while_quarantined) return;
  if (!healed.empty()) {
    spdlog::info("fleet: {} back from a partition (the same process as before)", Join(healed));
  }
  if ((healed_deaf || back_while_quarantined) && !leaving_) {
    // It heard no robot either: its participant still holds the robots
    // whose lease outlasted the partition (ROS 2's default is 20 s), while
    // they dropped it after its own, and Fast DDS 2.9 does not rematch
    // such a pair: their frames would never reach it again. A new process
    // is a new participant, which every peer discovers afresh; meanwhile
    // the others serve its streams, and then hand them over as to any
    // joining replica. Its own sessions heard nothing and are stale.
    spdlog::warn(
        "fleet: replica '{}' heard no frame when it lost {}: it was cut off, and its DDS "
        "participant may keep stale discovery state of the robots; it restarts to rejoin as a "
        "new replica",
        self, Join(healed.empty() ? Minus(after, before) : healed));
    for (const std::string& stream : pipeline_->StreamIds()) {
      pipeline_->DiscardIfStale(stream, stale_ns, now);
    }
    rejoin_ = true;
    return;
  }
  // Across the partition, the others served this replica's streams as if it
  // were gone: by rank over the set without it. A stream that heard no frame
  // here for a lease went to them; its session here is stale.
  // (Under the balanced assignment, by this set's overrides as far as they
  // name the others: theirs were computed without this replica.)
  std::vector<std::string> others = after_set;
  others.erase(std::remove(others.begin(), others.end(), self), others.end());
  for (const std::string& stream : pipeline_->StreamIds()) {
    if (ownership_->RankNow(stream) != 0 || ReplicasOf(others).empty()) continue;
    const std::string interim = AssignmentOrder(stream, others)[0];
    if (std::find(healed.begin(), healed.end(), interim) == healed.end()) continue;
    if (!pipeline_->DiscardIfStale(stream, stale_ns, now)) continue;
    spdlog::info(
        "fleet: stream '{}' was served by '{}' across the partition; waiting for its state", stream,
        interim);
    std::lock_guard lock(reclaim_mu_);
    reclaim_[stream] = Reclaim{interim, now};
  }
}

void FleetController::SendPlannedCopies(int64_t now) {
  // After the grace, as a hand-over: by then the new replicas admit the
  // stream's frames, so none falls between the copy and their first.
  if (plans_.empty() || ownership_->InGrace(now)) return;
  for (auto& [stream, plan] : plans_) {
    auto done = [self = membership_->replica_id(), publish = outputs_.publish_state,
                 demote = outputs_.demote_labels, copied = copied_, stream, plan,
                 in_flight =
                     std::make_shared<CopyInFlight>(copies_in_flight_)](msg::StreamState* state) {
      state->from_replica(self);
      for (const std::string& to : plan.copy_to) {
        state->to_replica(to);
        if (publish && publish(*state)) {
          copied->fetch_add(1);
          spdlog::info("fleet: stream '{}' state copied to '{}' after seq {}", stream, to,
                       state->last_seq());
        } else {
          spdlog::warn("fleet: stream '{}': its state could not be copied to '{}'", stream, to);
        }
      }
      // Labels after this frame are the new primary's.
      if (plan.demote && demote) demote(stream);
    };
    pipeline_->RequestState(stream, std::move(done));
  }
  plans_.clear();
}

int64_t FleetController::HoldNs(const proto::FleetConfig& config) {
  return (config.handover_grace_ms() + 2 * config.handover_timeout_ms() + 2 * config.lease_ms()) *
         kMs;
}

void FleetController::EndHoldsForDeparted(const std::vector<std::string>& before,
                                          const std::vector<std::string>& after,
                                          const std::vector<std::string>& leaving) {
  for (const std::string& id : Minus(ReplicasOf(before), ReplicasOf(after))) {
    // One leaving cleanly still hands its streams over.
    if (std::find(leaving.begin(), leaving.end(), id) != leaving.end()) continue;
    size_t restored = 0;
    for (const auto& [stream, from] : pipeline_->HeldStreams()) {
      if (from != id || !outputs_.take_snapshot) continue;
      if (std::unique_ptr<msg::StreamState> snapshot = outputs_.take_snapshot(stream)) {
        pipeline_->Adopt(std::move(snapshot));
        ++restored;
      }
    }
    const size_t fresh = pipeline_->EndHoldsFrom(
        id, "replica '" + id +
                "', which served this stream, left the fleet before handing it over: its history "
                "is lost");
    if (restored + fresh > 0) {
      spdlog::warn(
          "fleet: replica '{}' left the fleet while this one waited for {} of its streams: {} go "
          "on from their last snapshot, {} start fresh",
          id, restored + fresh, restored, fresh);
    }
  }
}

void FleetController::AwaitNewOwners(int64_t now) {
  awaiting_.clear();
  const std::string& self = ownership_->self();
  for (const std::string& stream : pipeline_->StreamIds()) {
    // A stream that sent nothing lately (paused, or slower than a lease)
    // gives its new owner nothing to hear: it moves after the grace alone.
    if (now - pipeline_->LastInputNs(stream) > config_.lease_ms() * kMs) continue;
    std::vector<std::string> wait_for;
    if (!ownership_->ServesNow(stream) && moving_to_warm_.count(stream) == 0) {
      const std::string to = ownership_->OwnerOf(stream);
      if (!to.empty() && to != self) wait_for.push_back(to);
    }
    if (auto it = plans_.find(stream); it != plans_.end()) {
      for (const std::string& id : it->second.copy_to) wait_for.push_back(id);
    }
    if (!wait_for.empty()) awaiting_[stream] = std::move(wait_for);
  }
  if (!awaiting_.empty()) {
    ownership_->SetGraceEnd(ownership_->changed_ns() +
                            (config_.handover_grace_ms() + config_.handover_timeout_ms()) * kMs);
  }
}

void FleetController::EndGraceOnceHeard(int64_t now) {
  if (awaiting_.empty()) return;
  const int64_t changed = ownership_->changed_ns();
  if (!ownership_->InGrace(now)) {
    // The longest overlap ran out: what the new owners have not heard by
    // now is handed over anyway; the frames between are labelled by
    // neither replica, and the receiver's next label counts them as its
    // seq_gap.
    const auto& [stream, replicas] = *awaiting_.begin();
    spdlog::warn(
        "fleet: {} stream(s) moving away (such as '{}', to {}) were not heard by their new "
        "replicas within {} ms of the change; handed over anyway",
        awaiting_.size(), stream, Join(replicas), (now - changed) / kMs);
    awaiting_.clear();
    return;
  }
  {
    const std::vector<std::string> members = ownership_->members();
    std::lock_guard lock(notices_mu_);
    for (auto it = awaiting_.begin(); it != awaiting_.end();) {
      std::vector<std::string>& replicas = it->second;
      replicas.erase(std::remove_if(replicas.begin(), replicas.end(),
                                    [&](const std::string& id) {
                                      auto h = heard_.find(id);
                                      return h != heard_.end() && h->second.members == members &&
                                             h->second.streams.count(it->first) > 0;
                                    }),
                     replicas.end());
      it = replicas.empty() ? awaiting_.erase(it) : std::next(it);
    }
  }
  if (!awaiting_.empty() || now < changed + ownership_->grace_ns()) return;
  // Every new replica hears its streams, and the grace has run: the
  // overlap ends now.
  if (now > changed + ownership_->grace_ns() + kTickMarginMs * kMs) {
    spdlog::info("fleet: the moving streams' new replicas heard them {} ms after the change",
                 (now - changed) / kMs);
  }
  ownership_->SetGraceEnd(now);
}

void FleetController::SendFramesHeard(int64_t now) {
  // Streams are held for a replica's state only within HoldNs of a change
  // (a partition's reclaim, shorter still): no table scan every tick.
  if (!serving_ || !outputs_.publish_state || now >= ownership_->changed_ns() + HoldNs()) return;
  std::map<std::string, std::vector<std::string>> by_source;
  for (auto& [stream, from] : pipeline_->HeldStreams()) {
    if (from.empty() || heard_sent_[from].count(stream) > 0) continue;
    by_source[from].push_back(stream);
  }
  if (by_source.empty()) return;
  const std::string& self = ownership_->self();
  const std::vector<std::string> members = ownership_->members();
  for (auto& [from, streams] : by_source) {
    std::set<std::string>& sent = heard_sent_[from];
    sent.insert(streams.begin(), streams.end());
    // All of this change's, as the notice replaces the one before.
    const std::vector<std::string> all(sent.begin(), sent.end());
    if (!outputs_.publish_state(FramesHeardNotice(self, from, members, all))) {
      spdlog::warn("fleet: the frames-heard notice to '{}' could not be sent", from);
    }
  }
}

void FleetController::SendHandOverDone(int64_t now) {
  const int64_t changed = ownership_->changed_ns();
  if (!serving_ || !outputs_.publish_state || done_sent_for_ns_ == changed ||
      ownership_->InGrace(now)) {
    return;
  }
  // Not before the last stream that moved away is handed over and the last
  // copy sent: a notice that overtook a state would have its addressee
  // start that stream fresh. The states go on the same reliable writer,
  // before it, so they arrive before it too.
  if (!plans_.empty() || copies_in_flight_->load(std::memory_order_acquire) > 0) return;
  for (const std::string& stream : pipeline_->StreamIds()) {
    if (!ownership_->ServesNow(stream)) return;
  }
  const std::string& self = membership_->replica_id();
  const std::vector<std::string> members = ownership_->members();
  for (const std::string& peer : ReplicasOf(members)) {
    if (peer == self) continue;
    if (!outputs_.publish_state(HandOverDoneNotice(self, peer, members))) {
      spdlog::warn("fleet: the hand-over-done notice to '{}' could not be sent", peer);
    }
  }
  done_sent_for_ns_ = changed;
}

void FleetController::ApplyHandOverDone(int64_t now) {
  // Holds last at most HoldNs after the change; a session made while a
  // notice was being applied is caught by the next tick's pass.
  if (now >= ownership_->changed_ns() + HoldNs()) return;
  std::vector<std::string> done_by;
  {
    const std::vector<std::string> members = ownership_->members();
    std::lock_guard lock(notices_mu_);
    for (const auto& [id, set] : done_) {
      if (set == members) done_by.push_back(id);
    }
  }
  for (const std::string& id : done_by) {
    if (const size_t n = pipeline_->EndHoldsFrom(id); n > 0) {
      spdlog::info(
          "fleet: replica '{}' has handed over every stream it had: {} stream(s) held for it are "
          "new to the fleet, and start now",
          id, n);
    }
  }
}

void FleetController::HandOverMovedStreams(int64_t now) {
  if (ownership_->InGrace(now)) return;
  for (const std::string& stream : pipeline_->StreamIds()) {
    if (ownership_->ServesNow(stream)) continue;
    const std::string to = ownership_->OwnerOf(stream);
    const bool warm = moving_to_warm_.count(stream) > 0;
    msg::StreamState state;
    const Pipeline::HandOverOutcome outcome =
        pipeline_->HandOver(stream,
                            "moved to replica '" + (to.empty() ? std::string("none") : to) +
                                (warm ? "', which stood by for it" : "' with its state"),
                            &state);
    if (outcome != Pipeline::HandOverOutcome::kHandedOver) continue;
    if (warm) {
      // Its standby stepped every frame too: it needs no state, only this
      // end of the session (LabelGate promotes it on that label).
      moving_to_warm_.erase(stream);
      ++handed_over_;
      spdlog::info("fleet: stream '{}' handed over to '{}', which stood by for it, after seq {}",
                   stream, to, state.last_seq());
      continue;
    }
    state.from_replica(membership_->replica_id());
    state.to_replica(to);
    if (to.empty()) {
      spdlog::info("fleet: stream '{}' ended here: no live replica is left to take it", stream);
      continue;
    }
    if (!outputs_.publish_state || !outputs_.publish_state(state)) {
      spdlog::warn("fleet: stream '{}' ended here; its state could not be handed over to '{}'",
                   stream, to);
      continue;
    }
    ++handed_over_;
    spdlog::info("fleet: stream '{}' handed over to '{}' after seq {}", stream, to,
                 state.last_seq());
  }
}

void FleetController::Leave(int64_t timeout_ns) {
  if (!serving_) return;
  leaving_ = true;
  membership_->Leave();
  const int64_t start = SteadyNs();
  spdlog::info("fleet: replica '{}' leaving; handing its streams over", membership_->replica_id());
  for (;;) {
    const int64_t now = SteadyNs();
    Tick(now);
    const bool grace_over = !ownership_->InGrace(now);
    if ((grace_over && pipeline_->StreamIds().empty()) || now - start > timeout_ns) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
}

void FleetController::DropHeldMovedAway() {
  for (const auto& [stream, from] : pipeline_->HeldStreams()) {
    if (ownership_->ServesNow(stream)) continue;
    if (pipeline_->DropHeld(stream)) {
      spdlog::info(
          "fleet: stream '{}' moved away again before its state came from '{}'; dropped here, "
          "'{}' labels it",
          stream, from, ownership_->OwnerOf(stream));
    }
  }
}

std::vector<std::string> FleetController::WithAssignment(std::vector<std::string> replicas,
                                                         int64_t now) {
  if (config_.assignment() != proto::ASSIGNMENT_BALANCED) return replicas;
  TrackAssignment(replicas, now);
  replicas.insert(replicas.end(), overrides_.begin(), overrides_.end());
  return replicas;
}

void FleetController::TrackAssignment(std::vector<std::string> replicas, int64_t now) {
  if (config_.assignment() != proto::ASSIGNMENT_BALANCED) return;
  std::sort(replicas.begin(), replicas.end());
  // The streams the fleet serves: this replica's, and those the live peers
  // last said they serve. One stays known for a lease after the last list
  // that named it, so that a stream on its way between two replicas (the
  // old owner's list without it, the new one's not yet with it) does not
  // leave the set and move the others meanwhile.
  for (const std::string& id : pipeline_->StreamIds()) known_streams_[id] = now;
  {
    std::lock_guard lock(notices_mu_);
    for (auto it = served_by_peer_.begin(); it != served_by_peer_.end();) {
      if (!std::binary_search(replicas.begin(), replicas.end(), it->first) &&
          !ownership_->Present(it->first)) {
        it = served_by_peer_.erase(it);
        continue;
      }
      for (const std::string& id : it->second) known_streams_[id] = now;
      ++it;
    }
  }
  const int64_t linger_ns = config_.lease_ms() * kMs;
  std::vector<std::string> streams;
  for (auto it = known_streams_.begin(); it != known_streams_.end();) {
    if (now - it->second > linger_ns) {
      it = known_streams_.erase(it);
    } else {
      streams.push_back(it->first);
      ++it;
    }
  }
  const int64_t settle_ns = kStreamsSettleMs * kMs;
  // The overrides follow the streams once they have stood still for
  // kStreamsSettleMs: the lists of a fleet's streams reach each replica in
  // their own order, and a replica that balanced over each partial set in
  // turn would pass through assignments no other replica had. A stream's
  // new owner asks the owner of its own assignment before for the state,
  // so it would ask a replica that never had the stream.
  bool changed = false;
  if (streams != streams_seen_) {
    streams_seen_ = streams;
    streams_seen_ns_ = now;
  } else if (streams != streams_settled_ && now - streams_seen_ns_ >= settle_ns) {
    streams_settled_ = streams;
    changed = true;
  }
  // The replicas: at once when none left (a join: every replica sees it
  // and rebalances in the same change); after a loss, only once the set
  // has stood still for the longest a hand-over takes (HoldNs), so that the
  // lost replica's streams have moved before the others do. Until then the overrides stay those of
  // the set before, and the ones that name a replica gone are void: its streams go to their next in
  // rendezvous order, their standbys, as without the balance, and the others stay where they are.
  if (replicas != replicas_seen_) {
    replicas_seen_ = replicas;
    replicas_seen_ns_ = now;
  }
  if (replicas != replicas_settled_ &&
      (std::includes(replicas.begin(), replicas.end(), replicas_settled_.begin(),
                     replicas_settled_.end()) ||
       now - replicas_seen_ns_ >= HoldNs())) {
    replicas_settled_ = replicas;
    changed = true;
  }
  if (!changed) return;
  overrides_ = BalancedOverrides(replicas_settled_, streams_settled_);
  if (overrides_.size() > kMaxOverrideChunks) {
    // The frames' filter takes the set, and in a grace the two before it,
    // as at most 100 parameters: a filter that refused them would keep
    // this replica from the frames of the streams it takes. Every replica
    // decides this alike from the same sets.
    if (!overflow_logged_) {
      spdlog::warn(
          "fleet: balancing {} stream(s) over {} replica(s) would move more than the frames' "
          "filter can name ({} parameters of overrides); the streams stay at their rendezvous "
          "owners",
          streams_settled_.size(), replicas_settled_.size(), kMaxOverrideChunks);
      overflow_logged_ = true;
    }
    overrides_.clear();
  }
}

void FleetController::SendStreamsServed(int64_t now) {
  if (config_.assignment() != proto::ASSIGNMENT_BALANCED || !outputs_.publish_state) return;
  std::vector<std::string> streams = pipeline_->StreamIds();
  std::sort(streams.begin(), streams.end());
  // On every change, and every half lease (or half the settling, if
  // shorter; at least 100 ms): a replica that joins has every peer's list
  // before it serves, and one that missed a list has it again soon.
  const int64_t period_ns =
      std::max<int64_t>(100, std::min(config_.lease_ms(), config_.settle_ms()) / 2) * kMs;
  const uint64_t matched = outputs_.state_readers_matched ? outputs_.state_readers_matched() : 0;
  if (streams == streams_sent_ && now < streams_sent_ns_ + period_ns && matched == state_matched_) {
    return;
  }
  if (!outputs_.publish_state(StreamsServedNotice(membership_->replica_id(), streams))) {
    spdlog::warn("fleet: the list of the streams this replica serves could not be sent");
    return;
  }
  streams_sent_ = std::move(streams);
  streams_sent_ns_ = now;
  state_matched_ = matched;
}

Pipeline::NewStream FleetController::NewStreamPolicy(const std::string& stream_id) const {
  Pipeline::NewStream policy;
  {
    std::lock_guard lock(reclaim_mu_);
    auto it = reclaim_.find(stream_id);
    if (it != reclaim_.end()) {
      const Reclaim r = it->second;
      reclaim_.erase(it);
      const int64_t wait = (config_.handover_grace_ms() + config_.handover_timeout_ms()) * kMs;
      if (SteadyNs() < r.since_ns + wait) {
        policy.hold_until_ns = r.since_ns + wait;
        policy.hold_from = r.from;
        policy.failover = "replica '" + r.from +
                          "', which served the stream across a partition, handed no state over";
        return policy;
      }
    }
  }
  StreamOwnership::PreviousOwner previous;
  if (!ownership_->PreviousOwnerOf(stream_id, &previous)) return policy;
  const int64_t now = SteadyNs();
  const int64_t wait_ns = HoldNs();
  // Past the longest a hand-over may take, a stream is new to the fleet (a
  // paused one is handed over anyway: Adopt opens it).
  if (now >= previous.changed_ns + wait_ns) return policy;
  if (previous.live) {
    // A stream that moved here may send its first frame late: its robot's
    // writer passes its frames here once it has this replica's new filter,
    // which took over 300 ms under load (ctest beside other fleet tests).
    // So until its previous owner says it has handed over every stream it
    // had (its notice), a stream is held for that owner's state; a stream
    // the owner never had starts then, as new.
    if (HandOverDoneBy(previous.replica)) {
      spdlog::debug("fleet: new stream '{}': '{}', its replica before, has handed over all it had",
                    stream_id, previous.replica);
      return policy;
    }
    spdlog::debug("fleet: new stream '{}': held for the state of '{}'", stream_id,
                  previous.replica);
    policy.hold_until_ns = previous.changed_ns + wait_ns;
    policy.hold_from = previous.replica;
    policy.failover = "replica '" + previous.replica + "' handed no state over within " +
                      std::to_string(wait_ns / kMs) +
                      " ms; this replica started the stream without its history";
  } else if (outputs_.take_snapshot && (policy.restore = outputs_.take_snapshot(stream_id))) {
    // Its last snapshot came here: the stream goes on from it.
  } else if (now < previous.changed_ns + (config_.handover_grace_ms() + kTickMarginMs) * kMs) {
    // A dead owner sends no notice: a stream that first comes within the
    // grace (sensors run at 5 Hz or faster) is taken for one it served.
    policy.failover = "replica '" + previous.replica +
                      "', which served this stream, left the fleet without handing it over: its "
                      "history is lost";
  }
  return policy;
}

void FleetController::PublishSnapshot(msg::StreamState* state) const {
  const std::vector<std::string> order = AssignmentOrder(state->stream_id(), ownership_->members());
  if (order.size() < 2 || order[0] != membership_->replica_id()) return;  // no standby
  state->from_replica(membership_->replica_id());
  state->to_replica(order[1]);
  if (outputs_.publish_state) outputs_.publish_state(*state);
}

}  // namespace pn4d::service
