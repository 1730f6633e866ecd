// The temporal smoothing loss of MS-TCN (Farha & Gall, CVPR 2019): a
// truncated mean squared error between the log-probabilities of adjacent
// frames,
//   L = mean over b, t >= 1, c of min((log p[b,t,c] - log p[b,t-1,c])^2, tau^2),
// with the earlier frame detached, so the loss pulls each frame towards its
// predecessor and not the other way round (a causal model's frame t cannot
// move frame t-1's prediction anyway; the bidirectional one should not be
// pulled back either). It penalises label flicker inside a segment; the clamp
// at tau keeps the real boundaries, where the change is large, from being
// smoothed away. Pure function: thread-safe.
#pragma once

#include <ATen/core/Tensor.h>

#include <cstdint>

namespace pn4d::train {

// `logits` [B, T, C] (a batch's episodes have one length: no padding).
// Returns a scalar; 0 when T < 2.
at::Tensor SmoothingLoss(const at::Tensor& logits, double tau);

// The smoothing loss's weight for a batch of `frames` frames: `weight`, scaled
// by frames / reference_frames when reference_frames > 0.
double SmoothingWeight(double weight, int reference_frames, int64_t frames);

}  // namespace pn4d::train
