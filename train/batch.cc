#include "train/batch.h"

#include <ATen/ATen.h>

#include <algorithm>
#include <cmath>
#include <random>

namespace pn4d::train {

Status MakeBatch(const std::vector<datasets::Episode>& episodes, const std::vector<int64_t>& index,
                 const BatchOptions& options, uint64_t seed, Batch* batch) {
  const int64_t b_count = static_cast<int64_t>(index.size());
  int steps = options.clip_frames;
  for (int64_t i : index) {
    const int t = episodes[i].num_frames();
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
  std::mt19937_64 rng(seed);
  for (int64_t b = 0; b < b_count; ++b) {
    const datasets::Episode& source = episodes[index[b]];
    const int offset = std::uniform_int_distribution<int>(0, source.num_frames() - steps)(rng);
    datasets::Episode clip;
    clip.frames.assign(source.frames.begin() + offset, source.frames.begin() + offset + steps);
    if (with_points) {
      clip.point_labels.assign(source.point_labels.begin() + offset,
                               source.point_labels.begin() + offset + steps);
    }
    clip.action_labels.assign(source.action_labels.begin() + offset,
                              source.action_labels.begin() + offset + steps);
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
                                       std::to_string(offset + t) + " has no finite point");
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

}  // namespace pn4d::train
