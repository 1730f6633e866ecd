#include "datasets/augment.h"

#include <algorithm>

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

}  // namespace pn4d::datasets
