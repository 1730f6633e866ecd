#include "engine/windowed_forward.h"

#include <string>

namespace pn4d {

Status WindowedForward::Create(const Model* model, const WindowOptions& options,
                               std::unique_ptr<WindowedForward>* out) {
  if (options.window < 1) {
    return Status::InvalidArgument("window of " + std::to_string(options.window) +
                                   " frames; expected at least 1");
  }
  if (options.overlap < 0 || options.overlap >= options.window || options.overlap % 2 != 0) {
    return Status::InvalidArgument("overlap of " + std::to_string(options.overlap) +
                                   " frames; expected an even number in [0, window " +
                                   std::to_string(options.window) + ")");
  }
  out->reset(new WindowedForward(model, options));
  return Status::Ok();
}

Status WindowedForward::Push(const float* xyz, int num_points) {
  if (finished_) return Status::InvalidArgument("WindowedForward: Push after Finish");
  PointCloud cloud;
  ResampleInfo info;
  const Status st = ResampleFrame(xyz, num_points, model_->config().num_points(),
                                  FrameSeed(options_.sample_seed, pushed_), &cloud, &info);
  if (!st.ok()) return st.WithContext("frame " + std::to_string(pushed_));
  buffer_.push_back(std::move(cloud));
  info_.push_back(info);
  ++pushed_;
  const int w = options_.window, half = options_.overlap / 2;
  if (static_cast<int>(buffer_.size()) < w) return Status::Ok();
  PN4D_RETURN_IF_ERROR(RunWindow(w - half));
  // The next window starts `overlap` frames before this one's end and
  // labels from its own frame half on: the cut falls mid-overlap.
  const int drop = w - options_.overlap;
  buffer_.erase(buffer_.begin(), buffer_.begin() + drop);
  info_.erase(info_.begin(), info_.begin() + drop);
  buffer_start_ += drop;
  emit_from_ = half;
  return Status::Ok();
}

Status WindowedForward::Finish() {
  if (finished_) return Status::Ok();
  finished_ = true;
  const int left = static_cast<int>(buffer_.size());
  if (windows_ > 0 && left == options_.overlap) {
    // Nothing followed the last full window: its tail labels the end.
    Emit(&tail_, tail_clip_);
  } else if (left > emit_from_) {
    PN4D_RETURN_IF_ERROR(RunWindow(left));
  }
  tail_.clear();
  if (clip_frames_ > 0 && clip_sum_.size() > 0) {
    clip_probs_ = clip_sum_ / static_cast<float>(clip_frames_);
    Eigen::Index best = 0;
    clip_probs_.maxCoeff(&best);
    clip_label_ = static_cast<int>(best);
  }
  buffer_.clear();
  info_.clear();
  return Status::Ok();
}

Status WindowedForward::RunWindow(int emit_to) {
  const std::vector<PointCloud> frames(buffer_.begin(), buffer_.end());
  SequenceOutput out;
  PN4D_RETURN_IF_ERROR(
      model_->Forward(frames, options_.request, options_.run, &out, options_.sample_seed)
          .WithContext("window at frame " + std::to_string(buffer_start_)));
  ++windows_;
  for (size_t t = 0; t < out.frames.size(); ++t) {
    out.frames[t].frame_index = buffer_start_ + static_cast<int64_t>(t);
    out.frames[t].points_in = info_[t].points_in;
    out.frames[t].points_invalid = info_[t].points_invalid;
  }
  std::vector<FrameOutput> head(std::make_move_iterator(out.frames.begin() + emit_from_),
                                std::make_move_iterator(out.frames.begin() + emit_to));
  tail_.assign(std::make_move_iterator(out.frames.begin() + emit_to),
               std::make_move_iterator(out.frames.end()));
  tail_clip_ = out.clip_probs;
  Emit(&head, out.clip_probs);
  return Status::Ok();
}

void WindowedForward::Emit(std::vector<FrameOutput>* frames, const Vec& clip_probs) {
  const auto n = static_cast<int64_t>(frames->size());
  if (n == 0) return;
  if (clip_probs.size() > 0) {
    if (clip_sum_.size() == 0) clip_sum_ = Vec::Zero(clip_probs.size());
    clip_sum_ += clip_probs * static_cast<float>(n);
    clip_frames_ += n;
  }
  for (FrameOutput& f : *frames) ready_.push_back(std::move(f));
  frames->clear();
}

void WindowedForward::TakeReady(std::vector<FrameOutput>* out) {
  for (FrameOutput& f : ready_) out->push_back(std::move(f));
  ready_.clear();
}

}  // namespace pn4d
