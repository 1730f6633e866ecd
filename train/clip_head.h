// Clip recognition (the action_rec head) fitted on a trained network's own
// features: the network is frozen and the head, a linear softmax over the
// temporal features pooled over time (their mean, or their mean and max:
// heads.action_rec_pool), is fitted by multinomial logistic
// regression on the training episodes' task labels. The head sees exactly
// what the engine gives it: a causal model's running mean over frames 0..t
// (fitted at several t, as an online label is read at every frame), a
// bidirectional model's mean over the whole sequence.
// Pure functions of their inputs; FitClipHead and PooledFeatures are
// thread-safe (PooledFeatures uses `threads` threads of its own).
#pragma once

#include <string>
#include <vector>

#include "common/status.h"
#include "common/tensor.h"
#include "datasets/episode.h"
#include "engine/model.h"

namespace pn4d::train {

struct PooledSamples {
  Mat features;             // one row per sample (ClipPoolDim: d_model, or 2 d_model with the max)
  std::vector<int> labels;  // the episode's clip label
};

// The pooled features of every episode with a clip label. A causal model
// gives one sample per fraction f of `prefixes` (the running mean at frame
// ceil(f * T) - 1); a bidirectional model one per episode (the whole mean).
Status PooledFeatures(const Model& model, const std::vector<datasets::Episode>& episodes,
                      const std::vector<double>& prefixes, int threads, PooledSamples* out);

struct ClipHeadFitOptions {
  int iterations = 3000;  // full-batch Adam steps
  double lr = 0.02;
  double l2 = 1e-4;  // on the weight, not the bias
};

struct ClipHead {
  Mat weight;  // classes x d_model
  RowVec bias;
  double train_accuracy = 0;  // on the samples fitted (percent)
  double train_loss = 0;
};

Status FitClipHead(const PooledSamples& samples, int classes, const ClipHeadFitOptions& options,
                   ClipHead* head);

// `file` with its action_rec tensors replaced by `head` and "action_rec"
// taken off metadata.untrained_heads.
Status SetClipHead(const ClipHead& head, proto::ModelFile* file);

// `file` with its clip head pooling `pool` ("mean" or "mean-max"; "": as it
// is), heads.action_rec.weight resized (and zeroed) to the pool's width.
Status SetClipPool(const std::string& pool, proto::ModelFile* file);

// pn4d-train fit-clip-head: the model file at `model_path` with a clip head
// fitted on the training split of the config at `config_path` (its L2
// weight chosen by the cross-entropy on the validation split), scored on the
// test split, written to `out_path`; `pool` as SetClipPool.
Status FitClipHeadCommand(const std::string& model_path, const std::string& config_path,
                          const std::string& out_path, int threads, const std::string& pool,
                          const std::string& command);

}  // namespace pn4d::train
