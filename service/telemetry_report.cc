#include "service/telemetry_report.h"

namespace pn4d::service {

void FillLatencyStats(const LatencySummary& s, msg::LatencyStats* out) {
  out->samples(s.samples);
  out->p50_us(s.p50_us);
  out->p90_us(s.p90_us);
  out->p99_us(s.p99_us);
  out->max_us(s.max_us);
}

void AddCounters(const SessionCounters& c, msg::StreamTelemetry* r) {
  auto get = [](const std::atomic<uint64_t>& a) { return a.load(std::memory_order_relaxed); };
  r->frames_in(r->frames_in() + get(c.frames_in));
  r->frames_processed(r->frames_processed() + get(c.frames_processed));
  r->dropped_queue_full(r->dropped_queue_full() + get(c.dropped_queue_full));
  r->dropped_duplicate(r->dropped_duplicate() + get(c.dropped_duplicate));
  r->dropped_shutdown(r->dropped_shutdown() + get(c.dropped_shutdown));
  r->seq_gaps(r->seq_gaps() + get(c.seq_gaps));
  r->session_resets(r->session_resets() + get(c.session_resets));
}

StreamRow ReadStream(Session* s) {
  StreamRow r;
  r.row.stream_id(s->stream_id());
  AddCounters(s->counters, &r.row);
  r.row.rejected_invalid(s->counters.rejected_invalid.load(std::memory_order_relaxed));
  r.row.queue_depth(static_cast<uint32_t>(s->ring.SizeApprox()));
  r.row.last_action_label(s->last_action_label.load(std::memory_order_relaxed));
  r.row.last_confidence(s->last_confidence.load(std::memory_order_relaxed));
  s->latency.end_to_end.DrainNew(&r.end_to_end);
  s->latency.queue_wait.DrainNew(&r.queue_wait);
  s->latency.decode.DrainNew(&r.decode);
  s->latency.extract.DrainNew(&r.extract);
  s->latency.temporal.DrainNew(&r.temporal);
  s->latency.publish.DrainNew(&r.publish);
  return r;
}

void MergeRows(std::vector<StreamRow>* rows, msg::StreamTelemetry* total) {
  std::vector<uint64_t> e2e, queue, decode, extract, temporal, publish;
  auto take = [](std::vector<uint64_t>* from, std::vector<uint64_t>* into, msg::LatencyStats* out) {
    into->insert(into->end(), from->begin(), from->end());
    FillLatencyStats(Summarize(from), out);
  };
  uint32_t depth = total->queue_depth();
  for (StreamRow& r : *rows) {
    msg::StreamTelemetry& t = r.row;
    total->frames_in(total->frames_in() + t.frames_in());
    total->frames_processed(total->frames_processed() + t.frames_processed());
    total->dropped_queue_full(total->dropped_queue_full() + t.dropped_queue_full());
    total->dropped_duplicate(total->dropped_duplicate() + t.dropped_duplicate());
    total->dropped_shutdown(total->dropped_shutdown() + t.dropped_shutdown());
    total->seq_gaps(total->seq_gaps() + t.seq_gaps());
    total->session_resets(total->session_resets() + t.session_resets());
    depth += t.queue_depth();
    take(&r.end_to_end, &e2e, &t.end_to_end());
    take(&r.queue_wait, &queue, &t.queue_wait());
    take(&r.decode, &decode, &t.decode());
    take(&r.extract, &extract, &t.extract());
    take(&r.temporal, &temporal, &t.temporal());
    take(&r.publish, &publish, &t.publish());
  }
  total->queue_depth(depth);
  FillLatencyStats(Summarize(&e2e), &total->end_to_end());
  FillLatencyStats(Summarize(&queue), &total->queue_wait());
  FillLatencyStats(Summarize(&decode), &total->decode());
  FillLatencyStats(Summarize(&extract), &total->extract());
  FillLatencyStats(Summarize(&temporal), &total->temporal());
  FillLatencyStats(Summarize(&publish), &total->publish());
}

}  // namespace pn4d::service
