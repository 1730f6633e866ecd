#include "datasets/augment.h"

#include <algorithm>
#include <cmath>

#include "datasets/rng.h"

namespace pn4d::datasets {

void AugmentEpisode(const AugmentOptions& options, uint64_t seed, Episode* episode) {
  if (episode->frames.empty()) return;
  Rng rng(seed);
  const PointCloud first = FrameCenters({episode->frames.front()});
  const Eigen::RowVector3f centre = first.row(0);
  // The reference code draws flip-or-jitter, then the scale. (Its jitter is
  // computed but never added, a bug; here it is applied as intended.)
  const bool flip = rng.Uniform() < options.flip_probability;
  for (PointCloud& frame : episode->frames) {
    if (flip) {
      frame.col(0) = (2 * centre.x()) - frame.col(0).array();
    } else if (options.jitter_sigma > 0) {
      for (Eigen::Index i = 0; i < frame.rows(); ++i) {
        for (int k = 0; k < 3; ++k) {
          frame(i, k) += std::clamp(options.jitter_sigma * rng.Normal(), -options.jitter_clip,
                                    options.jitter_clip);
        }
      }
    }
  }
  const float scale = rng.Uniform(options.scale_min, options.scale_max);
  for (PointCloud& frame : episode->frames) {
    frame = ((frame.rowwise() - centre) * scale).rowwise() + centre;
  }
  episode->centers = FrameCenters(episode->frames);
}

std::vector<int> TimeWarpIndices(int source_frames, int target_frames, float variation,
                                 uint64_t seed) {
  std::vector<int> out(std::max(0, target_frames), 0);
  if (source_frames <= 1 || target_frames <= 1) return out;
  // Log-speed at 5 knots spread over the output, linear between them.
  constexpr int kKnots = 5;
  Rng rng(seed);
  float knots[kKnots];
  for (float& k : knots) k = variation > 0 ? rng.Uniform(-variation, variation) : 0.0f;
  std::vector<double> at(target_frames);
  double cumulative = 0;
  for (int j = 0; j < target_frames; ++j) {
    const double x = static_cast<double>(j) / (target_frames - 1) * (kKnots - 1);
    const int k = std::min(static_cast<int>(x), kKnots - 2);
    const double log_speed = knots[k] + (x - k) * (knots[k + 1] - knots[k]);
    // Output frame j sits at the source time reached after j steps.
    at[j] = cumulative;
    cumulative += std::exp(log_speed);
  }
  // The last step is not taken: frame target_frames - 1 lands on the last
  // source frame.
  const double total = at.back();
  for (int j = 0; j < target_frames; ++j) {
    const double position = at[j] / total * (source_frames - 1);
    out[j] = std::clamp(static_cast<int>(std::lround(position)), 0, source_frames - 1);
  }
  return out;
}

int WarpedLength(int source_frames, float speed) {
  return std::max(1, static_cast<int>(std::lround(source_frames / speed)));
}

float DrawTimeWarpSpeed(const AugmentOptions& options, uint64_t seed) {
  if (options.time_warp_max <= 0) return 1.0f;
  Rng rng(seed);
  const float low = std::log(options.time_warp_min), high = std::log(options.time_warp_max);
  return std::exp(rng.Uniform(low, high));
}

}  // namespace pn4d::datasets
