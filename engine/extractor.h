// The PointNet++ per-frame extractor: set-abstraction levels (FPS, ball
// query, grouping, shared MLP, max pool), the last one global, an optional
// projection to d_model, and feature propagation for per-point features.
// Immutable after construction: Forward may run on many threads at once.
#pragma once

#include <vector>

#include "common/tensor.h"
#include "engine/bf16.h"
#include "engine/model_config.h"
#include "engine/nn.h"

namespace pn4d {

class Weights;

class Extractor {
 public:
  // What feature propagation needs from a forward pass: each non-global
  // level's points and features (level 0 = the input points).
  struct Levels {
    std::vector<PointCloud> xyz;  // xyz[0] = input points, xyz[i+1] = centroids of sa[i]
    std::vector<Mat> features;    // features[i+1] = output of sa[i]; features[0] empty
    RowVec global;                // output of the global level (before the projection)
  };

  // kBf16: the set-abstraction MLPs' layers after the first (and every layer
  // of the global level) run as bf16 GEMMs with float32 accumulation
  // (engine/bf16.h). The first layer, split into a per-point and a
  // per-centroid term, the projection and feature propagation stay float32.
  Extractor(const ModelConfig& config, const Weights& weights,
            Precision precision = Precision::kFp32);

  // `points` has exactly num_points rows. Writes the frame feature (d_model);
  // fills `levels` when it is not null.
  void Forward(const PointCloud& points, int threads, Vec* feature, Levels* levels) const;

  // Per-point features (num_points x FpOutDim) from a Forward's levels.
  void PropagateToPoints(const Levels& levels, int threads, Mat* point_features) const;

 private:
  struct SaLevel {
    int npoint = 0, nsample = 0;
    float radius = 0.f;
    bool global = false;
    std::vector<Dense> mlp;             // BN folded
    std::vector<Bf16Weights> mlp_bf16;  // the same layers in bf16; empty in fp32
  };
  std::vector<SaLevel> sa_;
  std::vector<std::vector<Dense>> fp_;
  bool has_proj_ = false;
  Dense proj_;
};

}  // namespace pn4d
