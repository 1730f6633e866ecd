// FleetController: the fleet side of the main loop (docs/design/fleet.md).
// Each tick it reads the membership, settles at start-up, gives the live
// set to StreamOwnership and to the frames' content filter, hands the
// streams that moved away over to their new owners, and releases streams
// whose hand-over did not come. It also decides, for a stream new to this
// replica, whether to hold it for a hand-over (NewStreamPolicy).
//
// Thread-safety: Tick, Leave and counters from the main loop;
// NewStreamPolicy and OnNotice from any thread.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <vector>

#include "pn4d/proto/serve_config.pb.h"
#include "service/fleet_membership.h"
#include "service/pipeline.h"
#include "service/stream_ownership.h"

namespace pn4d::service {

class FleetController {
 public:
  // Where the controller's decisions go: the frames' filter and the state
  // topic (DdsService in the daemon).
  struct Outputs {
    // Called every tick with the set and, during a grace, the one before
    // and the one before that while it carries streams (the receiver
    // ignores repeats).
    std::function<void(const std::vector<std::string>& members,
                       const std::vector<std::string>& previous_in_grace,
                       const std::vector<std::string>& earlier_in_grace)>
        members_changed;
    std::function<bool(const msg::StreamState& state)> publish_state;
    // The cached snapshot of a stream this replica stood by for, or null.
    std::function<std::unique_ptr<msg::StreamState>(const std::string& stream_id)> take_snapshot;
    // Replication 2 (LabelGate): the stream's labels go silent from the
    // next one on (a worker calls it, at the frame its state was copied
    // at); and the gate's periodic promotions.
    std::function<void(const std::string& stream_id)> demote_labels;
    std::function<void(int64_t now_ns)> tick_labels;
    // How many frame samples this replica's readers have taken so far
    // (DdsService::frames_heard): whether it hears robots.
    std::function<uint64_t()> frames_heard;
    // How many readers the state topic's writer has matched so far
    // (DdsService::state_readers_matched): a new one is a replica that
    // starts, which the balanced assignment's lists go to at once.
    std::function<uint64_t()> state_readers_matched;
    // Stops (true) or restarts admitting frames (DdsService::SetIntakePaused).
    std::function<void(bool paused)> pause_intake;
  };

  // The states it sends carry the model's fingerprint, which the pipeline
  // stamps when it fills them (Pipeline::FillState).
  FleetController(const proto::FleetConfig& config, FleetMembership* membership,
                  StreamOwnership* ownership, Pipeline* pipeline, Outputs outputs,
                  int64_t start_ns);

  void Tick(int64_t now_ns);

  // SIGTERM: leaves the set, keeps serving through the grace, then hands
  // every stream over; returns when all are handed over or `timeout_ns`
  // passed (what is left is drained as usual).
  void Leave(int64_t timeout_ns);

  Pipeline::NewStream NewStreamPolicy(const std::string& stream_id) const;

  // How long a new owner holds a moving stream for its state after a
  // change, at most: the grace, the longest overlap its old owner keeps
  // (timeout), the state's way (timeout), and two leases for an old owner
  // that is alive but slow (a backlogged worker copies a state late). A
  // hold ends sooner when the state comes, when the old owner says it has
  // handed over all it had, or when it leaves the set.
  static int64_t HoldNs(const proto::FleetConfig& config);

  // Notices between replicas (docs/design/fleet.md, "Moving a stream with its state"),
  // on the state topic as StreamStates, so that replicas before them read
  // the topic unchanged; their stream ids start with a control character,
  // which no frame's stream id has. Each names the set it was sent under.
  //
  // Hand-over done: the sender has handed over, after a change, every
  // stream it served that moved away: a stream still held for its state is
  // new to the fleet.
  static msg::StreamState HandOverDoneNotice(const std::string& from, const std::string& to,
                                             const std::vector<std::string>& members);
  // Frames heard: the sender holds these streams for the addressee's state
  // and has their frames, so the addressee may end its overlap.
  static msg::StreamState FramesHeardNotice(const std::string& from, const std::string& to,
                                            const std::vector<std::string>& members,
                                            const std::vector<std::string>& streams);
  // Streams served (balanced assignment): the streams the sender has
  // sessions for, to every replica; each replica's latest replaces its one
  // before.
  static msg::StreamState StreamsServedNotice(const std::string& from,
                                              const std::vector<std::string>& streams);
  static bool IsNotice(const msg::StreamState& state);
  // A peer's notice, from the state topic's listener. Any thread.
  void OnNotice(const msg::StreamState& notice);

  // A worker's snapshot of a stream: addressed to its standby (the next
  // replica in rank) and published. Any thread.
  void PublishSnapshot(msg::StreamState* state) const;

  uint64_t streams_handed_over() const { return handed_over_; }
  // Replication 2: state copies sent to replicas that started serving a
  // stream this one kept (a new standby, or a new primary). Any thread.
  uint64_t states_copied() const { return copied_->load(); }
  // Settled into the membership (after settle_ms): serving. Main loop.
  bool serving() const { return serving_; }
  // Back from a partition in which it heard no robot: its DDS participant
  // may hold stale discovery state of them, so the process restarts as a
  // new replica (docs/design/fleet.md, "Partitions"). The main loop then
  // leaves the fleet, stops and re-executes. Main loop.
  bool rejoin_requested() const { return rejoin_; }

 private:
  // What this replica owes each of its streams after a change of the set.
  struct Plan {
    std::vector<std::string> copy_to;  // new replicas of the stream it is the source for
    bool demote = false;               // it stops being the stream's primary
  };
  void PlanMoves(const std::vector<std::string>& before, const std::vector<std::string>& after);
  // Peers back from a partition (the same process as before they left):
  // the streams they served meanwhile are stale here.
  void ReclaimFromHealedPeers(const std::vector<std::string>& before,
                              const std::vector<std::string>& after,
                              const std::vector<std::string>& leaving, int64_t now_ns);
  // Ends the quarantine of a replica that lost peers while hearing nothing,
  // once it has heard frames for a lease without them coming back.
  void TickQuarantine(int64_t now_ns);
  void HandOverMovedStreams(int64_t now_ns);
  void SendPlannedCopies(int64_t now_ns);
  // Once every stream that moved away is handed over and every planned
  // copy sent, the notice to each peer, once per change.
  void SendHandOverDone(int64_t now_ns);
  // Ends the holds for the peers whose notice names the current set.
  void ApplyHandOverDone(int64_t now_ns);
  // After a change: the streams moving away that had frames lately, and
  // the replicas each waits for (their new owner, or the replicas a copy
  // goes to); the grace lasts until all hear them, at most the timeout.
  void AwaitNewOwners(int64_t now_ns);
  // A replica that died (left, not leaving cleanly) sends no state: the
  // streams held for it go on from their snapshot here, or fresh.
  void EndHoldsForDeparted(const std::vector<std::string>& before,
                           const std::vector<std::string>& after,
                           const std::vector<std::string>& leaving);
  void EndGraceOnceHeard(int64_t now_ns);
  // Tells the replicas this one holds streams for that it hears them.
  void SendFramesHeard(int64_t now_ns);
  int64_t HoldNs() const { return HoldNs(config_); }
  // `replicas` and, under the balanced assignment, the overrides that
  // balance the streams the fleet serves over them (common/rendezvous.h).
  std::vector<std::string> WithAssignment(std::vector<std::string> replicas, int64_t now);
  // Balanced assignment: the streams and replicas the overrides are
  // computed for, settled (docs/design/fleet.md, "Balanced assignment").
  void TrackAssignment(std::vector<std::string> replicas, int64_t now);
  // Balanced assignment, after a change: the streams held here for a state
  // that this replica no longer serves are dropped (Pipeline::DropHeld).
  void DropHeldMovedAway();
  // Balanced assignment: this replica's streams to every peer, when they
  // change and every half lease.
  void SendStreamsServed(int64_t now);
  // Whether `replica`'s notice names the current set. Any thread.
  bool HandOverDoneBy(const std::string& replica) const;

  const proto::FleetConfig config_;
  FleetMembership* membership_;
  StreamOwnership* ownership_;
  Pipeline* pipeline_;
  Outputs outputs_;
  const int64_t start_ns_;
  bool serving_ = false;
  bool unseen_logged_ = false;     // "waits until ... discover it", once
  bool discovery_logged_ = false;  // "joins ... once it has heard the robots", once
  bool leaving_ = false;
  bool rejoin_ = false;
  // When a readers' frame count last grew (steady ns; 0: never), and that
  // count.
  int64_t last_heard_ns_ = 0;
  uint64_t heard_count_ = 0;
  // Lost every peer while it heard nothing: it serves no stream (its intake
  // is paused) until they come back or it has heard frames for a lease.
  bool quarantined_ = false;
  uint64_t quarantine_heard_ = 0;      // heard_count_ when it began
  int64_t quarantine_hearing_ns_ = 0;  // when frames came again; 0: not yet
  uint64_t handed_over_ = 0;
  std::shared_ptr<std::atomic<uint64_t>> copied_ = std::make_shared<std::atomic<uint64_t>>(0);
  std::vector<std::string> mismatched_logged_;
  std::map<std::string, Plan> plans_;
  // Streams whose new primary stood by for them: it has their state.
  std::set<std::string> moving_to_warm_;
  // started_ns of the replicas that left the set, by id, and whether this
  // replica had heard no frame for half a lease when they left (it was cut
  // off, or no robot was sending).
  std::map<std::string, int64_t> departed_started_;
  std::map<std::string, bool> departed_deaf_;
  // Streams whose stale session was discarded: their next session waits
  // for the state of the replica that served them across the partition.
  struct Reclaim {
    std::string from;
    int64_t since_ns = 0;
  };
  // The change (its steady ns) this replica last sent its notices for, and
  // the state copies still to be sent (replication 2: workers send them,
  // and a notice must come after).
  int64_t done_sent_for_ns_ = -1;
  std::shared_ptr<std::atomic<int>> copies_in_flight_ = std::make_shared<std::atomic<int>>(0);
  // The peers' notices, by sender: hand-over done (the set each named),
  // and frames heard.
  struct Heard {
    std::vector<std::string> members;
    std::set<std::string> streams;
  };
  mutable std::mutex notices_mu_;
  std::map<std::string, std::vector<std::string>> done_;
  std::map<std::string, Heard> heard_;
  // Balanced assignment: each peer's latest list (under notices_mu_), the
  // streams known with when a list last named them (main loop), and this
  // replica's list as last sent.
  std::map<std::string, std::vector<std::string>> served_by_peer_;
  std::map<std::string, int64_t> known_streams_;
  // The known streams as last seen (since when), and as last settled: what
  // the overrides balance.
  std::vector<std::string> streams_seen_, streams_settled_;
  int64_t streams_seen_ns_ = 0;
  // The replica set likewise, and the overrides of the settled two.
  std::vector<std::string> replicas_seen_, replicas_settled_, overrides_;
  int64_t replicas_seen_ns_ = 0;
  bool overflow_logged_ = false;  // "would move more than the filter can name", once
  bool lists_logged_ = false;     // "has not had every peer's list", once
  std::vector<std::string> streams_sent_;
  int64_t streams_sent_ns_ = 0;
  uint64_t state_matched_ = 0;  // state_readers_matched when the list last went out
  // Main loop: the streams moving away, and whom each waits for to hear it.
  std::map<std::string, std::vector<std::string>> awaiting_;
  // Main loop: the streams told heard, by the replica told, this change.
  std::map<std::string, std::set<std::string>> heard_sent_;
  mutable std::mutex reclaim_mu_;
  mutable std::map<std::string, Reclaim> reclaim_;  // used once, by NewStreamPolicy
};

}  // namespace pn4d::service
