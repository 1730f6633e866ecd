// FleetController: the fleet side of the main loop (docs/design/fleet.md).
// Each tick it reads the membership, settles at start-up, gives the live
// set to StreamOwnership and to the frames' content filter, hands the
// streams that moved away over to their new owners, and releases streams
// whose hand-over did not come. It also decides, for a stream new to this
// replica, whether to hold it for a hand-over (NewStreamPolicy).
//
// Thread-safety: Tick, Leave and counters from the main loop;
// NewStreamPolicy from any thread (it reads StreamOwnership only).
#pragma once

#include <cstdint>
#include <functional>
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
    // (the receiver ignores repeats).
    std::function<void(const std::vector<std::string>& members,
                       const std::vector<std::string>& previous_in_grace)>
        members_changed;
    std::function<bool(const msg::StreamState& state)> publish_state;
    // The cached snapshot of a stream this replica stood by for, or null.
    std::function<std::unique_ptr<msg::StreamState>(const std::string& stream_id)> take_snapshot;
  };

  FleetController(const proto::FleetConfig& config, uint64_t model_fingerprint,
                  FleetMembership* membership, StreamOwnership* ownership, Pipeline* pipeline,
                  Outputs outputs, int64_t start_ns);

  void Tick(int64_t now_ns);

  // SIGTERM: leaves the set, keeps serving through the grace, then hands
  // every stream over; returns when all are handed over or `timeout_ns`
  // passed (what is left is drained as usual).
  void Leave(int64_t timeout_ns);

  Pipeline::NewStream NewStreamPolicy(const std::string& stream_id) const;

  // A worker's snapshot of a stream: addressed to its standby (the next
  // replica in rank) and published. Any thread.
  void PublishSnapshot(msg::StreamState* state) const;

  uint64_t streams_handed_over() const { return handed_over_; }
  // Settled into the membership (after settle_ms): serving. Main loop.
  bool serving() const { return serving_; }

 private:
  void HandOverMovedStreams(int64_t now_ns);

  const proto::FleetConfig config_;
  const uint64_t model_fingerprint_;
  FleetMembership* membership_;
  StreamOwnership* ownership_;
  Pipeline* pipeline_;
  Outputs outputs_;
  const int64_t start_ns_;
  bool serving_ = false;
  bool leaving_ = false;
  uint64_t handed_over_ = 0;
  std::vector<std::string> mismatched_logged_;
};

}  // namespace pn4d::service
