// OnlineSession: all per-stream state of an online PointNet4D stream — the
// Mamba conv and SSM states of every M layer, the KV ring of every T layer,
// the running clip pools (the sum, and the element-wise max when the clip
// head pools it), the frame count and the action label published for
// the last frame (the label hysteresis's state). Its size follows from the model
// config alone (invariant 5, docs/design/invariants.md). A session is a
// plain value: it is owned by the caller, stepped by one thread at a time,
// and never shared by the engine.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "common/status.h"
#include "common/tensor.h"
#include "engine/model_config.h"

namespace pn4d {

class OnlineSession {
 public:
  struct MambaState {
    Mat conv;  // d_inner x (d_conv - 1): the last inputs of the causal conv, oldest first
    Mat ssm;   // d_inner x d_state
  };
  struct AttentionState {
    Mat keys;    // window x (heads * head_dim), ring indexed by frame % window
    Mat values;  // window x (heads * head_dim)
  };

  OnlineSession() = default;
  explicit OnlineSession(const ModelConfig& config, uint64_t sample_seed = 0);

  // Back to the state of a stream that has seen no frame (the seed is kept).
  void Reset();

  int64_t frames_seen() const { return frames_seen_; }
  uint64_t sample_seed() const { return sample_seed_; }

  // Bytes of recurrent state this session holds; equal to StateBytes(config).
  size_t StateBytes() const;
  static size_t StateBytes(const ModelConfig& config);

  // Snapshots: Serialize then Deserialize into a session of the same model
  // gives a session whose future outputs are bit-identical. Serialize writes
  // a PN4DSES2 snapshot; Deserialize also reads PN4DSES1 (from before the
  // published label and the clip max were kept: the hysteresis then starts
  // afresh; no model of a PN4DSES1 build pooled the max).
  std::string Serialize() const;
  Status Deserialize(const std::string& bytes);

  // Engine internals: layer i of the hybrid stack owns mamba_[slot] or attention_[slot].
  std::vector<MambaState>& mamba() { return mamba_; }
  std::vector<AttentionState>& attention() { return attention_; }
  Vec& clip_sum() { return clip_sum_; }
  // The element-wise max of the temporal features so far (-inf before the
  // first frame); empty unless the clip head pools the max (ClipPoolsMax).
  Vec& clip_max() { return clip_max_; }
  void advance() { ++frames_seen_; }
  // The action label the last step published (-1 before the first, or
  // without an action head): where the label hysteresis starts from.
  int action_label() const { return action_label_; }
  void set_action_label(int label) { action_label_ = label; }

 private:
  uint64_t fingerprint_ = 0;
  uint64_t sample_seed_ = 0;
  int64_t frames_seen_ = 0;
  std::vector<MambaState> mamba_;
  std::vector<AttentionState> attention_;
  Vec clip_sum_;  // sum of temporal features so far (the action_rec pool)
  Vec clip_max_;
  int action_label_ = -1;
};

}  // namespace pn4d
