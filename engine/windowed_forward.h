// WindowedForward: the offline forward over a sequence of any length, in
// overlapping windows, with memory bounded by the window and not by the
// sequence. Full attention costs O(T^2) in the frames of one pass, so a
// sequence longer than `window` frames is cut into windows of `window`
// frames that overlap by `overlap`; each frame's label is taken from the
// window in which it sits furthest from a cut (the first window keeps its
// head, the last its tail, every other one its middle), so every frame gets
// exactly one label and sees at least overlap/2 frames of context on each
// side. docs/design/recording.md measures what that costs against one pass.
//
// Frames are resampled to the model's N points once, on Push, with
// FrameSeed(sample_seed, t) of their position t in the whole sequence; a
// window then sees exactly those points. A sequence of at most `window`
// frames is one pass, equal to Model::Forward(frames, ..., sample_seed).
//
// Not thread-safe: one object per sequence, used by one thread at a time;
// the Model it reads is shared and const.
#pragma once

#include <cstdint>
#include <deque>
#include <memory>
#include <vector>

#include "engine/frame_sampler.h"
#include "engine/model.h"

namespace pn4d {

struct WindowOptions {
  int window = 512;   // frames in one pass
  int overlap = 128;  // frames shared by consecutive windows, in [0, window)
  uint64_t sample_seed = 0;
  StepRequest request;
  RunOptions run;
};

class WindowedForward {
 public:
  // Checks the options: window >= 1, 0 <= overlap < window, an even overlap.
  static Status Create(const Model* model, const WindowOptions& options,
                       std::unique_ptr<WindowedForward>* out);

  // Adds the next frame (`num_points` rows of x y z). Runs a window when
  // `window` frames are buffered. A frame with no finite point is refused
  // (InvalidArgument naming its index) and not added.
  Status Push(const float* xyz, int num_points);
  // Runs the last window over what is left. Push after Finish is refused.
  Status Finish();
  // Moves the labels that became final since the last call, in frame
  // order, into `out` (appended); frame_index is the position in the whole
  // sequence.
  void TakeReady(std::vector<FrameOutput>* out);

  // After Finish: the clip probabilities averaged over the windows, each
  // weighted by the frames it labelled, and their argmax (-1 without the head).
  const Vec& clip_probs() const { return clip_probs_; }
  int clip_label() const { return clip_label_; }
  int64_t frames_pushed() const { return pushed_; }
  int64_t windows_run() const { return windows_; }

 private:
  WindowedForward(const Model* model, const WindowOptions& options)
      : model_(model), options_(options) {}
  // Forward over the buffer; emits local frames [emit_from_, emit_to) and
  // keeps the rest as tail_, the labels of the sequence's end should no
  // frame follow.
  Status RunWindow(int emit_to);
  void Emit(std::vector<FrameOutput>* frames, const Vec& clip_probs);

  const Model* model_;
  const WindowOptions options_;
  std::deque<PointCloud> buffer_;  // resampled frames of the current window
  std::deque<ResampleInfo> info_;
  int emit_from_ = 0;         // first local frame not yet labelled
  int64_t buffer_start_ = 0;  // sequence index of buffer_[0]
  int64_t pushed_ = 0;
  int64_t windows_ = 0;
  bool finished_ = false;
  std::vector<FrameOutput> ready_;
  std::vector<FrameOutput> tail_;
  Vec tail_clip_;
  Vec clip_sum_;
  int64_t clip_frames_ = 0;
  Vec clip_probs_;
  int clip_label_ = -1;
};

}  // namespace pn4d
