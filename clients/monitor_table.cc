#include "clients/monitor_table.h"

#include <cstdio>

namespace pn4d::clients {

const char* LabelStatusName(int status) {
  switch (status) {
    case msg::STATUS_OK:
      return "ok";
    case msg::STATUS_SESSION_RESET_EPISODE:
      return "reset(episode)";
    case msg::STATUS_SESSION_RESET_SEQ:
      return "reset(seq)";
    case msg::STATUS_INVALID_INPUT:
      return "invalid";
    case msg::STATUS_REJECTED_SESSION_LIMIT:
      return "session-limit";
    case msg::STATUS_END_OF_SESSION_IDLE:
      return "ended(idle)";
    case msg::STATUS_END_OF_SESSION_SHUTDOWN:
      return "ended(shutdown)";
    case msg::STATUS_MODEL_ERROR:
      return "model-error";
    case msg::STATUS_SESSION_RESET_FAILOVER:
      return "failover";
    case msg::STATUS_END_OF_SESSION_MOVED:
      return "moved";
  }
  return "?";
}

std::string FormatMonitorTable(const msg::Telemetry& t,
                               const std::map<std::string, LastLabel>& last) {
  std::string out;
  char line[512];
  const auto& tot = t.total();
  std::snprintf(line, sizeof(line),
                "%s  report %llu%s  sessions %u  run queue %u  workers %u  in %llu  processed %llu"
                "  dropped %llu  invalid %llu  e2e p50 %.2f ms p99 %.2f ms\n",
                t.service_id().c_str(), static_cast<unsigned long long>(t.report_index()),
                t.final_report() ? " (final)" : "", t.sessions_active(), t.run_queue_depth(),
                t.workers(), static_cast<unsigned long long>(tot.frames_in()),
                static_cast<unsigned long long>(tot.frames_processed()),
                static_cast<unsigned long long>(tot.dropped_queue_full() + tot.dropped_duplicate() +
                                                tot.dropped_shutdown()),
                static_cast<unsigned long long>(tot.rejected_invalid()),
                tot.end_to_end().p50_us() / 1000.0, tot.end_to_end().p99_us() / 1000.0);
  out += line;
  if (!t.fleet_members().empty()) {
    // A fleet replica: the set it serves by and the streams that moved.
    std::string members;
    for (const auto& m : t.fleet_members()) members += (members.empty() ? "" : ", ") + m;
    std::snprintf(line, sizeof(line),
                  "fleet: %s  streams handed over %llu  adopted %llu  frames of other replicas "
                  "%llu\n",
                  members.c_str(), static_cast<unsigned long long>(t.streams_handed_over()),
                  static_cast<unsigned long long>(t.streams_adopted()),
                  static_cast<unsigned long long>(t.frames_not_served()));
    out += line;
    if (t.streams_taken_over() + t.states_copied() > 0) {
      std::snprintf(line, sizeof(line),
                    "standby: streams taken over %llu  labels recovered %llu  states copied %llu\n",
                    static_cast<unsigned long long>(t.streams_taken_over()),
                    static_cast<unsigned long long>(t.labels_recovered()),
                    static_cast<unsigned long long>(t.states_copied()));
      out += line;
    }
  }
  std::snprintf(line, sizeof(line), "%-24s %-20s %6s %9s %9s %7s %7s %9s %9s %5s\n", "stream",
                "label", "conf", "in", "done", "dropped", "invalid", "p50 ms", "p99 ms", "queue");
  out += line;
  for (const auto& s : t.streams()) {
    std::string label = "-";
    float conf = s.last_confidence();
    auto it = last.find(s.stream_id());
    if (it != last.end()) {
      label = it->second.status == msg::STATUS_OK || it->second.action_label >= 0
                  ? it->second.action_name
                  : LabelStatusName(it->second.status);
      if (label.empty()) label = std::to_string(it->second.action_label);
      conf = it->second.confidence;
    } else if (s.last_action_label() >= 0) {
      label = std::to_string(s.last_action_label());
    }
    std::snprintf(
        line, sizeof(line), "%-24.24s %-20.20s %6.2f %9llu %9llu %7llu %7llu %9.2f %9.2f %5u\n",
        s.stream_id().c_str(), label.c_str(), conf, static_cast<unsigned long long>(s.frames_in()),
        static_cast<unsigned long long>(s.frames_processed()),
        static_cast<unsigned long long>(s.dropped_queue_full() + s.dropped_duplicate() +
                                        s.dropped_shutdown()),
        static_cast<unsigned long long>(s.rejected_invalid()), s.end_to_end().p50_us() / 1000.0,
        s.end_to_end().p99_us() / 1000.0, s.queue_depth());
    out += line;
  }
  return out;
}

void StreamMoves::Observe(const msg::FrameLabels& label, int64_t received_ns) {
  if (label.served_by().empty()) return;
  const msg::LabelStatus st = label.status();
  if (st == msg::STATUS_END_OF_SESSION_IDLE || st == msg::STATUS_END_OF_SESSION_SHUTDOWN ||
      st == msg::STATUS_END_OF_SESSION_MOVED) {
    return;  // notices: the next frame label says who took over
  }
  Last& last = last_[label.stream_id()];
  if (!last.served_by.empty() && last.served_by != label.served_by()) {
    Move m;
    m.stream_id = label.stream_id();
    m.from = last.served_by;
    m.to = label.served_by();
    m.gap_ms = 1e-6 * static_cast<double>(received_ns - last.received_ns);
    m.how = st == msg::STATUS_SESSION_RESET_FAILOVER                      ? "history lost"
            : label.status_detail().find("snapshot") != std::string::npos ? "from a snapshot"
                                                                          : "with its state";
    recent_.push_back(std::move(m));
    if (recent_.size() > keep_) recent_.erase(recent_.begin());
    ++total_;
  }
  last.served_by = label.served_by();
  last.received_ns = received_ns;
}

std::string FormatFleet(const std::map<std::string, msg::Telemetry>& latest_by_replica,
                        const StreamMoves& moves) {
  std::string out;
  char line[512];
  for (const auto& [id, t] : latest_by_replica) {
    if (t.fleet_members().empty()) continue;
    std::snprintf(line, sizeof(line),
                  "replica %-12s streams %4u  handed over %llu  adopted %llu  taken over %llu\n",
                  id.c_str(), static_cast<unsigned>(t.sessions_active()),
                  static_cast<unsigned long long>(t.streams_handed_over()),
                  static_cast<unsigned long long>(t.streams_adopted()),
                  static_cast<unsigned long long>(t.streams_taken_over()));
    out += line;
  }
  if (out.empty()) return out;
  std::snprintf(line, sizeof(line), "moves seen: %llu\n",
                static_cast<unsigned long long>(moves.total()));
  out += line;
  for (const auto& m : moves.recent()) {
    std::snprintf(line, sizeof(line), "  %-24s %s -> %s after %.0f ms (%s)\n", m.stream_id.c_str(),
                  m.from.c_str(), m.to.c_str(), m.gap_ms, m.how.c_str());
    out += line;
  }
  return out;
}

}  // namespace pn4d::clients
