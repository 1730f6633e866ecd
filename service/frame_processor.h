// FrameProcessor: what a worker does with one frame of a stream it holds —
// the sequence rules (episode change or seq going back resets the session,
// a repeated seq is dropped, a jump is a gap), the engine step, and the
// FrameLabels that answers the frame.
//
// The processor itself is immutable and shared by every worker; each call
// mutates only the Session it is given, which the calling worker must hold.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "engine/model.h"
#include "pn4d_labels.h"
#include "service/frame.h"
#include "service/session.h"

namespace pn4d::service {

struct ProcessorOptions {
  bool always_point_labels = false;
  bool always_feature = false;
  // Step the model at the rate it was trained at (Model::frame_rate_hz),
  // read from the frames' source stamps; frames in between are labelled
  // from the last step (FrameLabels.stepped false). No effect for a model
  // that records no rate.
  bool rate_aware = true;
};

// One stream's frame in a batch (FrameProcessor::ProcessBatch): the calling
// worker holds `session`, which appears once per batch.
struct BatchSlot {
  Session* session = nullptr;
  const Frame* frame = nullptr;
  int64_t now_steady_ns = 0;  // when the worker took the frame off the ring
  msg::FrameLabels* label = nullptr;
  bool labelled = false;  // set: false for a duplicate (as Process returns)
};

class FrameProcessor {
 public:
  FrameProcessor(const Model& model, const ProcessorOptions& opt);

  // Fills `label` for `frame` and returns true, or returns false when the
  // frame is a duplicate (counted in the session; it gets no label of its
  // own, the next label reports it). `now_steady_ns` is when the worker
  // took the frame off the ring.
  bool Process(Session* session, const Frame& frame, int64_t now_steady_ns,
               msg::FrameLabels* label) const;

  // Process for several streams' frames with one engine call
  // (Model::StepBatch): the same labels, each frame's step latency that of
  // the whole batch. Frames a rate-aware session does not step stay out of
  // the engine call.
  void ProcessBatch(std::span<BatchSlot> slots) const;

  // A label that answers a frame the service refused or a stream it ended:
  // no classes, the given status and detail.
  static void FillStatusLabel(const std::string& stream_id, uint64_t seq, int64_t stamp_ns,
                              uint64_t episode, msg::LabelStatus status, const std::string& detail,
                              msg::FrameLabels* label);

  const Model& model() const { return model_; }
  // The step period rate-aware stepping keeps (0: every frame steps).
  int64_t step_period_ns() const { return step_period_ns_; }

 private:
  // Labels `frame` from the stream's last step, without stepping.
  void FillFromLastStep(Session* session, const Frame& frame, bool want_feature,
                        msg::FrameLabels* label) const;
  // Rate-aware sessions: keeps a step's output (less its point labels) to
  // label the frames until the next step.
  void KeepLastStep(Session* session, FrameOutput* output) const;

  const Model& model_;
  const ProcessorOptions options_;
  const int64_t step_period_ns_;
};

}  // namespace pn4d::service
