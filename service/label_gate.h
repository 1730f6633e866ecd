// LabelGate: with replication 2, which replica's labels a subscriber gets
// (docs/design/fleet.md, "Replication 2: a warm standby").
//
// Both replicas of a stream step every frame. The primary (rank 0)
// publishes its labels; the standby (rank 1) keeps its last
// `retain_frames` labels instead, and watches the labels topic to learn
// the last seq each stream's primary published. When the standby becomes
// the primary (the old one died, or stopped and ended the stream with
// END_OF_SESSION_MOVED), it publishes first the labels it retained that
// no subscriber saw, then goes live. Its state was stepped from the same
// frames, so those labels are bit-identical to the ones the old primary
// would have sent: a subscriber sees one label per frame across the
// failover, and no frame of the lease window is lost.
//
// A live stream goes silent (Demote) when it hands its primacy to a new
// replica at a frame boundary: labels up to that frame are its own, the
// rest the new primary's.
//
// Thread-safety: Route, Demote and Forget from the workers (one at a time
// per stream, as the pipeline runs them); Observe from the DDS listener
// thread (lock-free: it only queues); Tick from the main loop. `write` is
// called with the gate's lock held, so that a stream's labels go out in
// order; it must not call back into the gate.
#pragma once

#include <concurrentqueue/concurrentqueue.h>

#include <cstdint>
#include <deque>
#include <functional>
#include <mutex>
#include <string>
#include <unordered_map>
#include <vector>

#include "pn4d_labels.h"
#include "service/stream_ownership.h"

namespace pn4d::service {

class LabelGate {
 public:
  using Write = std::function<bool(const msg::FrameLabels& label)>;

  // `promote_after_ns`: a standby that is rank 0 and has seen no label of
  // the stream from another replica for this long promotes itself even
  // without a sign that the old primary is gone.
  LabelGate(const StreamOwnership* ownership, size_t retain_frames, int64_t promote_after_ns,
            Write write);

  // A label this replica made: published now, or retained while the stream
  // is silent. Returns false when a write failed.
  bool Route(const msg::FrameLabels& label, int64_t now_ns);
  // A label read from the labels topic (any replica's; this one's are
  // ignored by `served_by`).
  void Observe(const msg::FrameLabels& label, int64_t now_ns);
  // From the next label on, the stream is silent (its primacy moved).
  void Demote(const std::string& stream_id);
  // The stream's session ended here.
  void Forget(const std::string& stream_id);
  // Promotes the silent streams whose conditions hold. Main loop.
  void Tick(int64_t now_ns);

  uint64_t promotions() const;
  uint64_t labels_recovered() const;  // retained labels published at a promotion
  // Whether the stream is live here now; false when unknown. Tests.
  bool IsLive(const std::string& stream_id) const;

 private:
  struct Entry {
    bool live = false;
    std::deque<msg::FrameLabels> retained;
    bool has_delivered = false;
    uint64_t last_delivered_seq = 0;  // the last frame label any replica published
    std::string last_publisher;       // of another replica's labels
    int64_t last_other_ns = 0;        // when one was last seen
    bool moved_seen = false;          // the publisher ended it with END_OF_SESSION_MOVED
    // Promoted while its own labels were behind the last one published: its
    // frame labels up to that seq are dropped (the other replica's went out).
    bool catching_up = false;
  };
  struct Observation {
    std::string stream_id;
    std::string served_by;
    uint64_t seq = 0;
    bool frame_label = false;
    bool moved = false;
    int64_t now_ns = 0;
  };

  // Everything below with mu_ held.
  void DrainObservationsLocked();
  Entry& EntryLocked(const msg::FrameLabels& label, int64_t now_ns);
  bool MayPromoteLocked(const std::string& stream_id, const Entry& e, int64_t now_ns) const;
  bool PromoteLocked(const std::string& stream_id, Entry* e);
  bool WriteLocked(const msg::FrameLabels& label, Entry* e);

  const StreamOwnership* ownership_;
  const size_t retain_frames_;
  const int64_t promote_after_ns_;
  Write write_;
  moodycamel::ConcurrentQueue<Observation> observed_;
  mutable std::mutex mu_;
  std::unordered_map<std::string, Entry> entries_;
  uint64_t promotions_ = 0;
  uint64_t recovered_ = 0;
};

}  // namespace pn4d::service
