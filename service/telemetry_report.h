// Building the Telemetry message: one row per stream from its session's
// counters and latency samples, and the totals row that sums them with the
// counters of streams already ended. Called by the telemetry thread only
// (ReadStream drains each recorder's reader cursor).
#pragma once

#include <cstdint>
#include <vector>

#include "pn4d_telemetry.h"
#include "service/latency_recorder.h"
#include "service/session.h"

namespace pn4d::service {

struct StreamRow {
  msg::StreamTelemetry row;
  std::vector<uint64_t> end_to_end, queue_wait, decode, extract, temporal, publish;
};

// Counters, queue depth and the latency samples recorded since the last read.
StreamRow ReadStream(Session* s);

// Adds the cumulative stream counters (all but the ingest-level rejections,
// which the pipeline counts once in its totals) to `row`.
void AddCounters(const SessionCounters& c, msg::StreamTelemetry* row);

// Summarises each row's samples into its latency stats, and adds every row's
// counters and samples into `total` (whose own counters are kept).
void MergeRows(std::vector<StreamRow>* rows, msg::StreamTelemetry* total);

void FillLatencyStats(const LatencySummary& s, msg::LatencyStats* out);

}  // namespace pn4d::service
