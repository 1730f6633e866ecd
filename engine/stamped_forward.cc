#include "engine/stamped_forward.h"

#include <algorithm>
#include <cmath>
#include <string>

namespace pn4d {

Status StampedForward::Create(const Model* model, const WindowOptions& options,
                              int64_t step_period_ns, std::unique_ptr<StampedForward>* out) {
  if (step_period_ns < 0) {
    return Status::InvalidArgument("step period of " + std::to_string(step_period_ns) +
                                   " ns; expected 0 (every frame) or more");
  }
  std::unique_ptr<WindowedForward> windows;
  PN4D_RETURN_IF_ERROR(WindowedForward::Create(model, options, &windows));
  // A frame's point labels are of its own points: none can be interpolated.
  const int64_t period = options.request.point_labels ? 0 : step_period_ns;
  out->reset(new StampedForward(std::move(windows), period));
  return Status::Ok();
}

Status StampedForward::Push(const float* xyz, int num_points, int64_t stamp_ns) {
  int invalid = 0;
  for (int i = 0; i < num_points; ++i) {
    const float* p = xyz + 3 * static_cast<ptrdiff_t>(i);
    invalid += !(std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2]));
  }
  if (num_points <= 0 || invalid == num_points) {
    return Status::InvalidArgument("frame " + std::to_string(pushed_) + ": " +
                                   std::to_string(num_points) +
                                   " points, none of them finite; expected at least one");
  }
  // The gate is asked only once the frame is known to be valid, so that a
  // refused frame leaves its phase as it was.
  StepRateGate gate = gate_;
  const bool step = gate.Admit(stamp_ns, period_ns_);
  if (step) {
    PN4D_RETURN_IF_ERROR(
        windows_->Push(xyz, num_points).WithContext("frame " + std::to_string(pushed_)));
  }
  gate_ = gate;
  pending_.push_back({pushed_, stamp_ns, step, num_points, invalid});
  ++pushed_;
  Drain(false);
  return Status::Ok();
}

Status StampedForward::Finish() {
  PN4D_RETURN_IF_ERROR(windows_->Finish());
  Drain(true);
  return Status::Ok();
}

void StampedForward::TakeReady(std::vector<FrameOutput>* out) {
  for (FrameOutput& f : ready_) out->push_back(std::move(f));
  ready_.clear();
}

FrameOutput StampedForward::Between(const FrameOutput& next, int64_t next_stamp_ns, int64_t index,
                                    int64_t stamp_ns, int points_in, int points_invalid) const {
  FrameOutput f;
  f.frame_index = index;
  f.stepped = false;
  f.points_in = points_in;
  f.points_invalid = points_invalid;
  // The weight of the next step: the frame's place between the two stamps.
  double w = 0;
  if (next_stamp_ns > last_stamp_ns_) {
    w = static_cast<double>(stamp_ns - last_stamp_ns_) /
        static_cast<double>(next_stamp_ns - last_stamp_ns_);
    w = std::clamp(w, 0.0, 1.0);
  }
  const float wn = static_cast<float>(w), wl = 1.0f - wn;
  if (last_.feature.size() == next.feature.size())
    f.feature = wl * last_.feature + wn * next.feature;
  if (last_.action_probs.size() > 0 && last_.action_probs.size() == next.action_probs.size()) {
    f.action_probs = wl * last_.action_probs + wn * next.action_probs;
    Eigen::Index best = 0;
    f.action_probs.maxCoeff(&best);
    f.action_label = static_cast<int>(best);
  }
  f.clip_probs = last_.clip_probs;
  f.clip_label = last_.clip_label;
  return f;
}

void StampedForward::Drain(bool finished) {
  scratch_.clear();
  windows_->TakeReady(&scratch_);
  for (FrameOutput& out : scratch_) {
    // `out` is the first stepped pending frame's; the skipped ones before
    // it lie between the last step and it (the first frame always steps).
    size_t next = 0;
    while (!pending_[next].stepped) ++next;
    const Pending p = pending_[next];
    for (size_t k = 0; k < next; ++k) {
      const Pending& q = pending_[k];
      ready_.push_back(
          Between(out, p.stamp_ns, q.index, q.stamp_ns, q.points_in, q.points_invalid));
    }
    pending_.erase(pending_.begin(), pending_.begin() + static_cast<ptrdiff_t>(next) + 1);
    out.frame_index = p.index;
    out.stepped = true;
    last_ = out;
    last_stamp_ns_ = p.stamp_ns;
    have_last_ = true;
    ready_.push_back(std::move(out));
  }
  if (!finished || !have_last_) return;
  // After the last step: its labels, as online.
  for (const Pending& k : pending_) {
    FrameOutput f = last_;
    f.frame_index = k.index;
    f.stepped = false;
    f.points_in = k.points_in;
    f.points_invalid = k.points_invalid;
    f.point_labels.clear();
    f.sampled_points.resize(0, 3);
    ready_.push_back(std::move(f));
  }
  pending_.clear();
}

}  // namespace pn4d
