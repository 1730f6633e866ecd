#include "train/batch.h"

#include <ATen/ATen.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <numeric>
#include <random>

namespace pn4d::train {

Status MakeBatch(const std::vector<datasets::Episode>& episodes, const std::vector<int64_t>& index,
                 const BatchOptions& options, uint64_t seed, Batch* batch) {
  const int64_t b_count = static_cast<int64_t>(index.size());
  std::mt19937_64 rng(seed);
  // The time warp's speed is the batch's, so that its episodes keep one
  // length; the local variation is each episode's own.
  const bool warp = options.augment && options.augment_options.time_warp_max > 0;
  const float speed = warp ? datasets::DrawTimeWarpSpeed(options.augment_options, rng()) : 1.0f;
  // Warped lengths come in steps of kWarpLengthStep frames, so that the
  // few shapes they make share the trainer's cached blocks.
  constexpr int kWarpLengthStep = 16;
  auto length_of = [&](int64_t i) {
    const int t = episodes[i].num_frames();
    if (!warp) return t;
    const int warped = datasets::WarpedLength(t, speed);
    return std::max(kWarpLengthStep,
                    (warped + kWarpLengthStep / 2) / kWarpLengthStep * kWarpLengthStep);
  };
  int steps = options.clip_frames;
  for (int64_t i : index) {
    const int t = length_of(i);
    if (steps <= 0 || steps > t) steps = t;
  }
  const int n = options.num_points;
  const bool with_points = std::all_of(index.begin(), index.end(),
                                       [&](int64_t i) { return episodes[i].has_point_labels(); });
  Batch out;
  out.points = at::empty({b_count, steps, n, 3}, at::kFloat);
  out.frame_labels = at::empty({b_count, steps}, at::kLong);
  out.clip_labels = at::empty({b_count}, at::kLong);
  if (with_points) out.point_labels = at::empty({b_count, steps, n}, at::kLong);
  for (int64_t b = 0; b < b_count; ++b) {
    const datasets::Episode& source = episodes[index[b]];
    // Source frame of each warped frame (the identity without a warp).
    std::vector<int> source_frame(source.num_frames());
    std::iota(source_frame.begin(), source_frame.end(), 0);
    if (warp) {
      source_frame = datasets::TimeWarpIndices(source.num_frames(), length_of(index[b]),
                                               options.augment_options.time_warp_variation, rng());
    }
    const int offset =
        std::uniform_int_distribution<int>(0, static_cast<int>(source_frame.size()) - steps)(rng);
    datasets::Episode clip;
    for (int t = offset; t < offset + steps; ++t) {
      const int f = source_frame[t];
      clip.frames.push_back(source.frames[f]);
      if (with_points) clip.point_labels.push_back(source.point_labels[f]);
      clip.action_labels.push_back(source.action_labels[f]);
    }
    if (options.augment) datasets::AugmentEpisode(options.augment_options, rng(), &clip);
    float* dst = out.points[b].data_ptr<float>();
    int64_t* labels = with_points ? out.point_labels[b].data_ptr<int64_t>() : nullptr;
    int64_t* frame_labels = out.frame_labels[b].data_ptr<int64_t>();
    for (int t = 0; t < steps; ++t) {
      const PointCloud& f = clip.frames[t];
      std::vector<int> valid;
      for (int p = 0; p < f.rows(); ++p) {
        if (std::isfinite(f(p, 0)) && std::isfinite(f(p, 1)) && std::isfinite(f(p, 2))) {
          valid.push_back(p);
        }
      }
      if (valid.empty()) {
        return Status::InvalidArgument("episode " + std::to_string(source.id) + " frame " +
                                       std::to_string(source_frame[offset + t]) +
                                       " has no finite point");
      }
      // A random subset (or all, topped up with repeats): the engine's rule,
      // with the trainer's own random stream so that labels can follow.
      std::vector<int> chosen;
      if (static_cast<int>(valid.size()) == n) {
        chosen = valid;
      } else if (static_cast<int>(valid.size()) > n) {
        std::shuffle(valid.begin(), valid.end(), rng);
        chosen.assign(valid.begin(), valid.begin() + n);
      } else {
        chosen = valid;
        std::uniform_int_distribution<size_t> pick(0, valid.size() - 1);
        while (static_cast<int>(chosen.size()) < n) chosen.push_back(valid[pick(rng)]);
      }
      for (int k = 0; k < n; ++k) {
        float* p = dst + (static_cast<int64_t>(t) * n + k) * 3;
        p[0] = f(chosen[k], 0);
        p[1] = f(chosen[k], 1);
        p[2] = f(chosen[k], 2);
        if (labels) labels[static_cast<int64_t>(t) * n + k] = clip.point_labels[t][chosen[k]];
      }
      frame_labels[t] = clip.action_labels[t];
    }
    out.clip_labels.data_ptr<int64_t>()[b] = source.clip_label;
  }
  *batch = out;
  return Status::Ok();
}

namespace {

int BatchLength(const datasets::Episode& e, int clip_frames) {
  return clip_frames > 0 ? std::min(e.num_frames(), clip_frames) : e.num_frames();
}

}  // namespace

std::vector<std::vector<int64_t>> EpochBatches(const std::vector<datasets::Episode>& episodes,
                                               const std::vector<int64_t>& order,
                                               int64_t batch_size, int clip_frames) {
  std::vector<std::vector<int64_t>> batches;
  std::map<int, std::vector<int64_t>> filling;
  for (int64_t i : order) {
    std::vector<int64_t>& batch = filling[BatchLength(episodes[i], clip_frames)];
    batch.push_back(i);
    if (static_cast<int64_t>(batch.size()) == batch_size) {
      batches.push_back(std::move(batch));
      batch.clear();
    }
  }
  return batches;
}

int64_t EpochBatchCount(const std::vector<datasets::Episode>& episodes,
                        const std::vector<int64_t>& labelled, int64_t batch_size, int clip_frames) {
  std::map<int, int64_t> count;
  for (int64_t i : labelled) ++count[BatchLength(episodes[i], clip_frames)];
  int64_t batches = 0;
  for (const auto& [length, n] : count) batches += n / batch_size;
  return batches;
}

}  // namespace pn4d::train
