// StampedForward: the offline forward over a stamped sequence at the rate
// the model was trained at (Model::frame_rate_hz). The online path steps a
// faster stream at that rate (engine/step_rate.h); a bidirectional model
// trained at 15 Hz sees a 30 Hz sequence as twice as long, with half the
// motion per frame, which its training did not cover. So the frames that a
// StepRateGate admits at the model's period go through the offline model
// (in windows: engine/windowed_forward.h), and each frame in between is
// labelled from the two stepped frames around it: their action (and
// feature) vectors interpolated at its stamp, the label their arg max.
// Offline, the next step is known; online it is not, so there a skipped
// frame keeps the last step's labels.
//
// Every frame gets exactly one output, in order, with frame_index its
// position in the whole sequence and `stepped` false where it was labelled
// between steps. The frames after the last step keep its labels.
//
// Stamps <= 0 (unstamped frames), a period of 0 (a model that records no
// rate, or STEP_RATE_EVERY_FRAME) and a request for point labels (a frame's
// point labels are of its own points) step every frame: then this is
// exactly WindowedForward.
//
// Not thread-safe: one object per sequence, used by one thread at a time.
#pragma once

#include <cstdint>
#include <deque>
#include <memory>
#include <vector>

#include "engine/step_rate.h"
#include "engine/windowed_forward.h"

namespace pn4d {

class StampedForward {
 public:
  // `step_period_ns`: StepRateGate::PeriodNs(model->frame_rate_hz()), or 0
  // to step every frame. The window options are checked as
  // WindowedForward::Create checks them.
  static Status Create(const Model* model, const WindowOptions& options, int64_t step_period_ns,
                       std::unique_ptr<StampedForward>* out);

  // Adds the next frame (`num_points` rows of x y z), source-stamped
  // `stamp_ns`. A frame with no finite point is refused (InvalidArgument
  // naming its index), stepped or not, and not added.
  Status Push(const float* xyz, int num_points, int64_t stamp_ns);
  // Runs the last window; the frames after the last step become final.
  Status Finish();
  // Moves the outputs that became final since the last call, in frame
  // order, into `out` (appended).
  void TakeReady(std::vector<FrameOutput>* out);

  // After Finish: as WindowedForward's, over the stepped frames.
  const Vec& clip_probs() const { return windows_->clip_probs(); }
  int clip_label() const { return windows_->clip_label(); }
  int64_t frames_pushed() const { return pushed_; }
  int64_t frames_stepped() const { return windows_->frames_pushed(); }
  int64_t windows_run() const { return windows_->windows_run(); }
  int64_t step_period_ns() const { return period_ns_; }

 private:
  StampedForward(std::unique_ptr<WindowedForward> windows, int64_t period_ns)
      : windows_(std::move(windows)), period_ns_(period_ns) {}
  // Matches the window's new outputs with the pending frames, labelling the
  // skipped frames before each stepped one; at the end, those after the last.
  void Drain(bool finished);
  FrameOutput Between(const FrameOutput& next, int64_t next_stamp_ns, int64_t index,
                      int64_t stamp_ns, int points_in, int points_invalid) const;

  struct Pending {
    int64_t index = 0;
    int64_t stamp_ns = 0;
    bool stepped = false;
    int points_in = 0;
    int points_invalid = 0;
  };
  std::unique_ptr<WindowedForward> windows_;
  const int64_t period_ns_;
  StepRateGate gate_;
  std::deque<Pending> pending_;  // pushed, not yet final
  bool have_last_ = false;       // the last stepped frame's output, once one is final
  FrameOutput last_;
  int64_t last_stamp_ns_ = 0;
  int64_t pushed_ = 0;
  std::vector<FrameOutput> scratch_;
  std::vector<FrameOutput> ready_;
};

}  // namespace pn4d
