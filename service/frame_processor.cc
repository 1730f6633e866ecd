#include "service/frame_processor.h"

#include <algorithm>
#include <chrono>
#include <utility>

#include "common/clock.h"

namespace pn4d::service {

namespace {

// Where a frame stands against the last frame its stream stepped.
struct SequenceCheck {
  bool duplicate = false;                    // same seq again: dropped, no label
  msg::LabelStatus status = msg::STATUS_OK;  // or the reset the frame causes
  std::string reset_detail;                  // why the session resets; empty when it does not
  uint64_t seq_gap = 0;                      // seq numbers skipped before this frame
};

// The engine call and the steady-clock times around it.
struct TimedStep {
  Status status;
  int64_t start_steady_ns = 0;
  int64_t end_steady_ns = 0;
};

SequenceCheck CheckSequence(const Session::WorkerState& worker, const Frame& frame) {
  SequenceCheck check;
  if (!worker.has_last) return check;
  if (frame.episode_id != worker.last_episode) {
    check.status = msg::STATUS_SESSION_RESET_EPISODE;
    check.reset_detail = "episode " + std::to_string(worker.last_episode) + " -> " +
                         std::to_string(frame.episode_id);
  } else if (frame.seq < worker.last_seq) {
    check.status = msg::STATUS_SESSION_RESET_SEQ;
    check.reset_detail =
        "seq " + std::to_string(worker.last_seq) + " -> " + std::to_string(frame.seq);
  } else if (frame.seq == worker.last_seq) {
    check.duplicate = true;
  } else if (!frame.seq_is_stamp) {
    check.seq_gap = frame.seq - worker.last_seq - 1;
  }
  return check;
}

// A duplicate gets no label of its own; the stream's next label reports it.
void CountDuplicate(Session* session) {
  ++session->worker.pending_dropped_duplicate;
  session->counters.dropped_duplicate.fetch_add(1, std::memory_order_relaxed);
}

// Resets the engine state and history if the check says so, counts resets
// and gaps, and makes `frame` the stream's last frame.
void AdvanceSequence(Session* session, const Frame& frame, const SequenceCheck& check) {
  Session::WorkerState& worker = session->worker;
  if (check.status != msg::STATUS_OK) {
    worker.engine.Reset();
    worker.step_gate.Reset();
    worker.has_last_output = false;
    session->ClearHistory();
    session->counters.session_resets.fetch_add(1, std::memory_order_relaxed);
  }
  if (check.seq_gap > 0) {
    session->counters.seq_gaps.fetch_add(check.seq_gap, std::memory_order_relaxed);
  }
  worker.has_last = true;
  worker.last_seq = frame.seq;
  worker.last_episode = frame.episode_id;
  worker.last_source_stamp_ns = frame.source_stamp_ns;
}

// Starts the label afresh with what is known before the step: the frame's
// identity, the drops it reports (taken, so the next label starts from
// zero), and its latency up to the step.
// Every field of `label` back to its default, its strings and sequences
// emptied but keeping their capacity: the workers reuse one label per
// frame without allocating (docs/design/admission.md).
void ResetKeepingCapacity(msg::FrameLabels* label) {
  std::string stream_id = std::move(label->stream_id());
  std::string status_detail = std::move(label->status_detail());
  std::string action_name = std::move(label->action_name());
  std::string served_by = std::move(label->served_by());
  std::vector<float> action_probs = std::move(label->action_probs());
  std::vector<int32_t> point_labels = std::move(label->point_labels());
  std::vector<float> labelled_xyz = std::move(label->labelled_xyz());
  std::vector<float> feature = std::move(label->feature());
  *label = msg::FrameLabels();
  auto keep = [](auto* buffer, auto* field) {
    buffer->clear();
    *field = std::move(*buffer);
  };
  keep(&stream_id, &label->stream_id());
  keep(&status_detail, &label->status_detail());
  keep(&action_name, &label->action_name());
  keep(&served_by, &label->served_by());
  keep(&action_probs, &label->action_probs());
  keep(&point_labels, &label->point_labels());
  keep(&labelled_xyz, &label->labelled_xyz());
  keep(&feature, &label->feature());
}

void FillLabelHeader(Session* session, const Frame& frame, uint64_t seq_gap, int64_t now_steady_ns,
                     msg::FrameLabels* label) {
  ResetKeepingCapacity(label);
  label->stream_id(frame.stream_id);
  label->seq(frame.seq);
  label->source_stamp_ns(frame.source_stamp_ns);
  label->episode_id(frame.episode_id);
  label->seq_gap(seq_gap);
  label->dropped_queue_full(
      session->pending_dropped_queue_full.exchange(0, std::memory_order_relaxed));
  label->dropped_duplicate(session->worker.pending_dropped_duplicate);
  session->worker.pending_dropped_duplicate = 0;
  label->latency().received_ns(frame.received_wall_ns);
  label->latency().decode_ns(frame.decode_ns);
  const int64_t queue_wait_ns = now_steady_ns - frame.received_steady_ns;
  label->latency().queue_wait_ns(queue_wait_ns > 0 ? static_cast<uint64_t>(queue_wait_ns) : 0);
}

TimedStep StepEngine(const Model& model, OnlineSession* engine, const Frame& frame,
                     bool want_point_labels, FrameOutput* output) {
  TimedStep step;
  step.start_steady_ns = SteadyNs();
  step.status = model.Step(engine, frame.xyz.data(), frame.points(), StepRequest{want_point_labels},
                           RunOptions{1}, output);
  step.end_steady_ns = SteadyNs();
  return step;
}

// The whole call as the service measured it, and the engine's own split.
void FillStepLatency(const TimedStep& step, const FrameOutput& output,
                     msg::LatencyBreakdown* latency) {
  latency->step_ns(static_cast<uint64_t>(step.end_steady_ns - step.start_steady_ns));
  latency->extract_ns(static_cast<uint64_t>(std::max<int64_t>(output.extract_ns, 0)));
  latency->temporal_ns(static_cast<uint64_t>(std::max<int64_t>(output.temporal_ns, 0)));
}

void FillModelError(Session* session, const Status& step_status, msg::FrameLabels* label) {
  session->counters.model_errors.fetch_add(1, std::memory_order_relaxed);
  label->status(msg::STATUS_MODEL_ERROR);
  label->status_detail(step_status.ToString());
  label->action_label(-1);
  label->clip_label(-1);
}

// The per-frame action head and the running clip head, with their
// confidences; a head the model lacks leaves its label at -1.
void FillClassHeads(const Model& model, const FrameOutput& output, msg::FrameLabels* label) {
  label->frame_index(static_cast<uint64_t>(output.frame_index));
  label->points_in(static_cast<uint32_t>(output.points_in));
  label->points_invalid(static_cast<uint32_t>(output.points_invalid));
  label->action_label(output.action_label);
  if (output.action_label >= 0) {
    const std::vector<std::string>& action_names = model.action_classes();
    if (output.action_label < static_cast<int>(action_names.size())) {
      label->action_name(action_names[output.action_label]);
    }
    label->confidence(output.action_probs[output.action_label]);
    label->action_probs().assign(output.action_probs.data(),
                                 output.action_probs.data() + output.action_probs.size());
  }
  label->clip_label(output.clip_label);
  if (output.clip_label >= 0) label->clip_confidence(output.clip_probs[output.clip_label]);
}

// Per-point labels (with the points they label) and the temporal feature,
// each only when the frame or the service asked for it.
void FillRequestedOutputs(const FrameOutput& output, bool want_point_labels, bool want_feature,
                          msg::FrameLabels* label) {
  if (want_point_labels && !output.point_labels.empty()) {
    label->point_labels().assign(output.point_labels.begin(), output.point_labels.end());
    label->labelled_xyz().assign(output.sampled_points.data(),
                                 output.sampled_points.data() + output.sampled_points.size());
  }
  if (want_feature) {
    label->feature().assign(output.feature.data(), output.feature.data() + output.feature.size());
  }
}

// What telemetry reads of the stream's latest processed frame.
void RecordProcessed(Session* session, const msg::FrameLabels& label) {
  session->counters.frames_processed.fetch_add(1, std::memory_order_relaxed);
  session->last_action_label.store(label.action_label(), std::memory_order_relaxed);
  session->last_confidence.store(label.confidence(), std::memory_order_relaxed);
}

}  // namespace

FrameProcessor::FrameProcessor(const Model& model, const ProcessorOptions& opt)
    : model_(model),
      options_(opt),
      step_period_ns_(opt.rate_aware ? StepRateGate::PeriodNs(model.frame_rate_hz()) : 0) {}

void FrameProcessor::FillFromLastStep(Session* session, const Frame& frame, bool want_feature,
                                      msg::FrameLabels* label) const {
  const FrameOutput& last = session->worker.last_output;
  FillClassHeads(model_, last, label);
  label->points_in(static_cast<uint32_t>(frame.points()));
  label->points_invalid(0);
  // Per-point labels belong to the points of the frame they were computed
  // on: a frame that is not stepped has none.
  FillRequestedOutputs(last, /*want_point_labels=*/false, want_feature, label);
  label->stepped(false);
  RecordProcessed(session, *label);
}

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

bool FrameProcessor::Process(Session* session, const Frame& frame, int64_t now_steady_ns,
                             msg::FrameLabels* label) const {
  SequenceCheck sequence = CheckSequence(session->worker, frame);
  if (sequence.duplicate) {
    CountDuplicate(session);
    return false;
  }
  AdvanceSequence(session, frame, sequence);
  FillLabelHeader(session, frame, sequence.seq_gap, now_steady_ns, label);

  const bool want_point_labels = options_.always_point_labels || frame.want_point_labels;
  const bool want_feature = options_.always_feature || frame.want_feature;
  Session::WorkerState& worker = session->worker;
  if (!worker.step_gate.Admit(frame.source_stamp_ns, step_period_ns_) && worker.has_last_output) {
    label->status(sequence.status);
    FillFromLastStep(session, frame, want_feature, label);
    label->latency().publish_ns(0);
    return true;
  }
  // This worker's, reused: the engine refills it field by field.
  thread_local FrameOutput output;
  const TimedStep step =
      StepEngine(model_, &session->worker.engine, frame, want_point_labels, &output);
  FillStepLatency(step, output, &label->latency());
  if (!step.status.ok()) {
    FillModelError(session, step.status, label);
    return true;
  }
  label->status(sequence.status);
  label->status_detail(std::move(sequence.reset_detail));
  FillClassHeads(model_, output, label);
  FillRequestedOutputs(output, want_point_labels, want_feature, label);
  label->stepped(true);
  RecordProcessed(session, *label);
  KeepLastStep(session, &output);
  label->latency().publish_ns(static_cast<uint64_t>(SteadyNs() - step.end_steady_ns));
  return true;
}

void FrameProcessor::KeepLastStep(Session* session, FrameOutput* output) const {
  if (step_period_ns_ <= 0) return;
  // What the frames until the next step are labelled with.
  output->point_labels.clear();
  output->sampled_points.resize(0, 3);
  // Swapped: the caller's (reused) output keeps the previous step's
  // buffers, of the same sizes, for the next step.
  std::swap(session->worker.last_output, *output);
  session->worker.has_last_output = true;
}

void FrameProcessor::ProcessBatch(std::span<BatchSlot> slots) const {
  const size_t n = slots.size();
  // This worker's, reused from batch to batch (no allocation once they
  // have grown to the largest batch).
  thread_local std::vector<SequenceCheck> checks;
  thread_local std::vector<FrameOutput> outputs;
  thread_local std::vector<BatchedFrame> frames;
  thread_local std::vector<size_t> stepped;
  checks.clear();
  checks.resize(n);
  if (outputs.size() < n) outputs.resize(n);
  frames.clear();
  stepped.clear();
  for (size_t i = 0; i < n; ++i) {
    BatchSlot& slot = slots[i];
    checks[i] = CheckSequence(slot.session->worker, *slot.frame);
    slot.labelled = !checks[i].duplicate;
    if (checks[i].duplicate) {
      CountDuplicate(slot.session);
      continue;
    }
    AdvanceSequence(slot.session, *slot.frame, checks[i]);
    FillLabelHeader(slot.session, *slot.frame, checks[i].seq_gap, slot.now_steady_ns, slot.label);
    Session::WorkerState& worker = slot.session->worker;
    if (!worker.step_gate.Admit(slot.frame->source_stamp_ns, step_period_ns_) &&
        worker.has_last_output) {
      slot.label->status(checks[i].status);
      FillFromLastStep(slot.session, *slot.frame,
                       options_.always_feature || slot.frame->want_feature, slot.label);
      slot.label->latency().publish_ns(0);
      continue;
    }
    const bool want_point_labels = options_.always_point_labels || slot.frame->want_point_labels;
    frames.push_back(BatchedFrame{&slot.session->worker.engine, slot.frame->xyz.data(),
                                  slot.frame->points(), StepRequest{want_point_labels}, &outputs[i],
                                  Status::Ok()});
    stepped.push_back(i);
  }
  if (frames.empty()) return;
  TimedStep batch;
  batch.start_steady_ns = SteadyNs();
  batch.status = model_.StepBatch(frames, RunOptions{1});
  batch.end_steady_ns = SteadyNs();
  for (size_t k = 0; k < stepped.size(); ++k) {
    BatchSlot& slot = slots[stepped[k]];
    FrameOutput& output = outputs[stepped[k]];
    TimedStep step = batch;
    if (step.status.ok()) step.status = frames[k].status;
    FillStepLatency(step, output, &slot.label->latency());
    if (!step.status.ok()) {
      FillModelError(slot.session, step.status, slot.label);
      continue;
    }
    const bool want_point_labels = options_.always_point_labels || slot.frame->want_point_labels;
    const bool want_feature = options_.always_feature || slot.frame->want_feature;
    slot.label->status(checks[stepped[k]].status);
    slot.label->status_detail(std::move(checks[stepped[k]].reset_detail));
    FillClassHeads(model_, output, slot.label);
    FillRequestedOutputs(output, want_point_labels, want_feature, slot.label);
    slot.label->stepped(true);
    RecordProcessed(slot.session, *slot.label);
    KeepLastStep(slot.session, &output);
    slot.label->latency().publish_ns(static_cast<uint64_t>(SteadyNs() - step.end_steady_ns));
  }
}

}  // namespace pn4d::service
