// The `pn4d monitor` view: one text table per telemetry report, one row per
// stream (label, confidence, latency, drops) under a summary line. Pure
// formatting, safe from any thread.
#pragma once

#include <map>
#include <string>
#include <vector>

#include "pn4d_labels.h"
#include "pn4d_telemetry.h"

namespace pn4d::clients {

struct LastLabel {
  std::string action_name;
  int action_label = -1;
  float confidence = 0;
  int status = 0;
};

// `last` holds the latest label seen per stream (may lack some streams).
std::string FormatMonitorTable(const msg::Telemetry& t,
                               const std::map<std::string, LastLabel>& last);

const char* LabelStatusName(int status);

// A fleet seen from the labels topic: every time a stream's labels come
// from another replica than before (a failover or a hand-over), one move,
// with the time between the old replica's last label and the new one's
// first as this subscriber received them. Keeps the last `keep` moves.
// Not thread-safe.
class StreamMoves {
 public:
  struct Move {
    std::string stream_id, from, to;
    double gap_ms = 0;
    std::string how;  // "with its state", "from a snapshot", "history lost"
  };
  explicit StreamMoves(size_t keep = 8) : keep_(keep) {}
  void Observe(const msg::FrameLabels& label, int64_t received_ns);
  const std::vector<Move>& recent() const { return recent_; }
  uint64_t total() const { return total_; }

 private:
  struct Last {
    std::string served_by;
    int64_t received_ns = 0;
  };
  size_t keep_;
  std::map<std::string, Last> last_;
  std::vector<Move> recent_;
  uint64_t total_ = 0;
};

// The fleet lines of the monitor: each replica's latest report (its
// streams and set) and the recent moves. Empty outside a fleet.
std::string FormatFleet(const std::map<std::string, msg::Telemetry>& latest_by_replica,
                        const StreamMoves& moves);

}  // namespace pn4d::clients
