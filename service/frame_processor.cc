#include "service/frame_processor.h"

#include <algorithm>
#include <chrono>

#include "common/clock.h"

namespace pn4d::service {

FrameProcessor::FrameProcessor(const Model& model, const ProcessorOptions& opt)
    : model_(model), options_(opt) {}

void FrameProcessor::FillStatusLabel(const std::string& stream_id, uint64_t seq, int64_t stamp_ns,
                                     uint64_t episode, msg::LabelStatus status,
                                     const std::string& detail, msg::FrameLabels* label) {
  *label = msg::FrameLabels();
  label->stream_id(stream_id);
  label->seq(seq);
  label->source_stamp_ns(stamp_ns);
  label->episode_id(episode);
  label->status(status);
  label->status_detail(detail);
  label->action_label(-1);
  label->clip_label(-1);
}

bool FrameProcessor::Process(Session* s, const Frame& f, int64_t now_steady_ns,
                             msg::FrameLabels* label) const {
  Session::WorkerState& w = s->worker;
  msg::LabelStatus status = msg::STATUS_OK;
  std::string detail;
  uint64_t gap = 0;
  if (w.has_last && f.episode_id != w.last_episode) {
    status = msg::STATUS_SESSION_RESET_EPISODE;
    detail = "episode " + std::to_string(w.last_episode) + " -> " + std::to_string(f.episode_id);
  } else if (w.has_last && f.seq < w.last_seq) {
    status = msg::STATUS_SESSION_RESET_SEQ;
    detail = "seq " + std::to_string(w.last_seq) + " -> " + std::to_string(f.seq);
  } else if (w.has_last && f.seq == w.last_seq) {
    ++w.pending_dropped_duplicate;
    s->counters.dropped_duplicate.fetch_add(1, std::memory_order_relaxed);
    return false;
  } else if (w.has_last && !f.seq_is_stamp) {
    gap = f.seq - w.last_seq - 1;
  }
  if (status != msg::STATUS_OK) {
    w.engine.Reset();
    s->ClearHistory();
    s->counters.session_resets.fetch_add(1, std::memory_order_relaxed);
  }
  if (gap > 0) s->counters.seq_gaps.fetch_add(gap, std::memory_order_relaxed);
  w.has_last = true;
  w.last_seq = f.seq;
  w.last_episode = f.episode_id;
  w.last_source_stamp_ns = f.source_stamp_ns;

  *label = msg::FrameLabels();
  label->stream_id(f.stream_id);
  label->seq(f.seq);
  label->source_stamp_ns(f.source_stamp_ns);
  label->episode_id(f.episode_id);
  label->seq_gap(gap);
  label->dropped_queue_full(s->pending_dropped_queue_full.exchange(0, std::memory_order_relaxed));
  label->dropped_duplicate(w.pending_dropped_duplicate);
  w.pending_dropped_duplicate = 0;
  label->latency().received_ns(f.received_wall_ns);
  label->latency().decode_ns(f.decode_ns);
  const int64_t wait = now_steady_ns - f.received_steady_ns;
  label->latency().queue_wait_ns(wait > 0 ? static_cast<uint64_t>(wait) : 0);

  const bool want_points = options_.always_point_labels || f.want_point_labels;
  const bool want_feature = options_.always_feature || f.want_feature;
  FrameOutput out;
  const int64_t step_start = SteadyNs();
  const Status st = model_.Step(&w.engine, f.xyz.data(), f.points(), StepRequest{want_points},
                                RunOptions{1}, &out);
  const int64_t step_end = SteadyNs();
  label->latency().step_ns(static_cast<uint64_t>(step_end - step_start));
  label->latency().extract_ns(static_cast<uint64_t>(std::max<int64_t>(out.extract_ns, 0)));
  label->latency().temporal_ns(static_cast<uint64_t>(std::max<int64_t>(out.temporal_ns, 0)));
  if (!st.ok()) {
    s->counters.model_errors.fetch_add(1, std::memory_order_relaxed);
    label->status(msg::STATUS_MODEL_ERROR);
    label->status_detail(st.ToString());
    label->action_label(-1);
    label->clip_label(-1);
    return true;
  }
  label->status(status);
  label->status_detail(detail);
  label->frame_index(static_cast<uint64_t>(out.frame_index));
  label->points_in(static_cast<uint32_t>(out.points_in));
  label->points_invalid(static_cast<uint32_t>(out.points_invalid));
  label->action_label(out.action_label);
  if (out.action_label >= 0) {
    const auto& names = model_.action_classes();
    if (out.action_label < static_cast<int>(names.size()))
      label->action_name(names[out.action_label]);
    label->confidence(out.action_probs[out.action_label]);
    label->action_probs().assign(out.action_probs.data(),
                                 out.action_probs.data() + out.action_probs.size());
  }
  label->clip_label(out.clip_label);
  if (out.clip_label >= 0) label->clip_confidence(out.clip_probs[out.clip_label]);
  if (want_points && !out.point_labels.empty()) {
    label->point_labels().assign(out.point_labels.begin(), out.point_labels.end());
    label->labelled_xyz().assign(out.sampled_points.data(),
                                 out.sampled_points.data() + out.sampled_points.size());
  }
  if (want_feature) {
    label->feature().assign(out.feature.data(), out.feature.data() + out.feature.size());
  }
  s->counters.frames_processed.fetch_add(1, std::memory_order_relaxed);
  s->last_action_label.store(out.action_label, std::memory_order_relaxed);
  s->last_confidence.store(label->confidence(), std::memory_order_relaxed);
  label->latency().publish_ns(static_cast<uint64_t>(SteadyNs() - step_end));
  return true;
}

}  // namespace pn4d::service
