// InstanceReleaser: frees a keyed DataWriter's instance of each stream that
// ended, at a moment when doing so cannot corrupt the writer's history.
//
// Why not unregister_instance at once: Fast DDS 2.9 (StatefulWriter::
// check_acked_status) tells the DataWriter of the changes every reader has
// acknowledged by walking its history backwards with an iterator; for an
// unregistration it removes that instance's earlier changes as well
// (DataWriterHistory::remove_instance_changes). When those are still in the
// history, i.e. in the same acknowledgement as the unregistration, as a
// stream's last label and its unregistration usually are, the removal
// shifts the history under the iterator: later changes are skipped, never
// removed, and their instances never freed. Measured (scripts/churn.sh):
// after ~2,300 distinct streams, the labels writer had no free instance
// and every label of a new stream failed (docs/performance.md, "Stream
// churn"; the design is in docs/design/service.md).
//
// So an ended stream waits here until every change written before it ended
// has been acknowledged by every matched reader (DataWriter::
// wait_for_acknowledgments, the only acknowledgement Fast DDS 2.9 shows
// safely): its earlier changes have then left a volatile writer's
// history, and its unregistration, acknowledged later, removes only
// itself. Under a steady flow of labels some label is always in flight,
// so when streams have waited long enough (Options) the releaser holds
// every write for at most pause_ms (doubling up to pause_max_ms while holds
// time out, and never more than 4% of the time) until the readers have
// acknowledged the last one; the writer's heartbeat period must be well
// under pause_ms for that to succeed. A stream written again before its
// release (it came back) is no longer pending. Writes and unregistrations
// are serialised by one mutex, so an unregistration never follows a change
// that was written after the acknowledgement it relies on.
//
// Thread-safety: Write and Release from any thread; one background thread
// waits and unregisters. The writer outlives the releaser.
#pragma once

#include <fastdds/dds/publisher/DataWriter.hpp>

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <mutex>
#include <string>
#include <thread>
#include <unordered_map>
#include <unordered_set>

namespace pn4d::service {

class InstanceReleaser {
 public:
  struct Options {
    int64_t round_ms = 100;  // a round: a pause, then an unblocked wait this long
    // A round that found a label in flight holds the writes (for at most
    // pause_ms) when this many streams wait, or one has waited this long.
    size_t pause_at_pending = 256;
    int64_t pause_at_age_ms = 10'000;
    int64_t pause_ms = 40;
    int64_t pause_max_ms = 320;  // after holds that timed out, longer ones
  };
  // `unregister(stream_id)` unregisters that stream's instance on `writer`
  // and returns whether it did; it runs on the releaser's thread, with the
  // write mutex held.
  InstanceReleaser(eprosima::fastdds::dds::DataWriter* writer,
                   std::function<bool(const std::string&)> unregister, Options options);
  ~InstanceReleaser();  // stops the thread; pending streams stay registered
  InstanceReleaser(const InstanceReleaser&) = delete;
  InstanceReleaser& operator=(const InstanceReleaser&) = delete;

  // Runs `write` (a write of `stream_id`'s sample on the writer) with the
  // write mutex held; the stream is no longer pending.
  bool Write(const std::string& stream_id, const std::function<bool()>& write);
  // `stream_id` ended: unregister its instance once that is safe (nothing,
  // if nothing of it was written).
  void Release(const std::string& stream_id);

  size_t pending() const;
  // How the writers shared the write mutex: every `Write`, those that found
  // it held (by another worker, or by the releaser's own thread) and how
  // long they waited for it, and how long the writes themselves took. This
  // is the measurement of whether one writer serialises the workers
  // (docs/performance.md, "Publishing").
  struct Contention {
    uint64_t writes = 0;
    uint64_t contended = 0;
    int64_t wait_ns = 0;      // summed over the contended writes
    int64_t max_wait_ns = 0;  // the longest one
    int64_t write_ns = 0;     // inside the mutex, summed over every write
  };
  Contention contention() const;
  uint64_t released() const { return released_.load(std::memory_order_relaxed); }
  uint64_t failed() const { return failed_.load(std::memory_order_relaxed); }
  // Rounds in which a reader still had unacknowledged changes.
  uint64_t rounds_waited() const { return rounds_waited_.load(std::memory_order_relaxed); }
  // Rounds that held the writes, and those of them that timed out.
  uint64_t pauses() const { return pauses_.load(std::memory_order_relaxed); }
  uint64_t pauses_timed_out() const { return pauses_timed_out_.load(std::memory_order_relaxed); }

 private:
  struct Pending {
    uint64_t round;    // the round during which it ended
    int64_t since_ns;  // when it ended
  };
  void Loop();
  void ReleaseBefore(uint64_t round);   // mu_ held
  bool PauseDue(int64_t now_ns) const;  // mu_ held

  eprosima::fastdds::dds::DataWriter* writer_;
  std::function<bool(const std::string&)> unregister_;
  const Options options_;
  int64_t pause_ms_;           // the next hold's bound (the loop's own)
  int64_t next_pause_ns_ = 0;  // no hold before this
  mutable std::mutex mu_;
  std::condition_variable wake_;
  bool stop_ = false;
  uint64_t round_ = 0;
  // Streams with an instance on the writer, not yet released.
  std::unordered_set<std::string> written_;
  std::unordered_map<std::string, Pending> pending_;
  std::atomic<uint64_t> released_{0};
  std::atomic<uint64_t> failed_{0};
  std::atomic<uint64_t> rounds_waited_{0};
  std::atomic<uint64_t> pauses_{0};
  std::atomic<uint64_t> writes_{0};
  std::atomic<uint64_t> contended_{0};
  std::atomic<int64_t> wait_ns_{0};
  std::atomic<int64_t> max_wait_ns_{0};
  std::atomic<int64_t> write_ns_{0};
  std::atomic<uint64_t> pauses_timed_out_{0};
  std::thread thread_;
};

}  // namespace pn4d::service
