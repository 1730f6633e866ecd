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

  // A label that answers a frame the service refused or a stream it ended:
  // no classes, the given status and detail.
  // Process for several streams' frames with one engine call
  // (Model::StepBatch): the same labels, each frame's step latency that of
  // the whole batch.
  void ProcessBatch(std::span<BatchSlot> slots) const;

  static void FillStatusLabel(const std::string& stream_id, uint64_t seq, int64_t stamp_ns,
                              uint64_t episode, msg::LabelStatus status, const std::string& detail,
                              msg::FrameLabels* label);

  const Model& model() const { return model_; }

 private:
  const Model& model_;
  const ProcessorOptions options_;
};

}  // namespace pn4d::service
