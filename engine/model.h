// PointNet4D inference: a loaded, immutable network and its entry points.
//
// A Model is created once (from a model file) and never changes afterwards:
// every method is const and safe to call from any number of threads at once.
// All per-stream mutable state lives in an OnlineSession, which the caller
// owns; one session must be stepped by one thread at a time, different
// sessions may step concurrently. Intra-op parallelism (OpenMP) is per call,
// from RunOptions::threads; a service stepping many sessions uses 1.
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "common/status.h"
#include "common/tensor.h"
#include "engine/bf16.h"
#include "engine/model_config.h"
#include "engine/session_state.h"
#include "pn4d/proto/model_file.pb.h"

namespace pn4d {

class Weights;
class Extractor;
class TemporalStack;

// How a model file becomes a Model.
struct LoadOptions {
  // kBf16 (docs/design/precision.md): bf16 weights in the temporal stack
  // and bf16 GEMMs in the extractor's MLPs. Needs CpuSupportsBf16().
  Precision precision = Precision::kFp32;
  // The label hysteresis of a causal model (Model::label_margin); < 0: the
  // file's metadata.label_margin.
  double label_margin = -1;
};

struct RunOptions {
  int threads = 1;  // OpenMP threads inside this call
};

// What the model produced for one frame.
struct FrameOutput {
  int64_t frame_index = 0;  // position of the frame in its stream (0-based)
  // False for a frame labelled between two steps at the model's rate
  // (engine/stamped_forward.h); the model itself always steps.
  bool stepped = true;
  Vec feature;            // temporal feature after the final norm (d_model)
  Vec action_probs;       // softmax over action_seg classes (empty if no head)
  int action_label = -1;  // argmax of action_probs
  Vec clip_probs;         // action_rec over frames 0..t (empty if no head)
  int clip_label = -1;
  std::vector<int> point_labels;  // per sampled point (empty unless requested and present)
  PointCloud sampled_points;      // the N points the labels refer to (only with point_labels)
  int points_in = 0;              // points received
  int points_invalid = 0;         // NaN/Inf points dropped before the model saw them
  int64_t extract_ns = 0;         // Step only: resample + PointNet++ (+ FP when asked)
  // Step only: the hybrid stack and the heads. In a batch, the stack's time
  // is the whole batch's (every frame of it waited for all of it).
  int64_t temporal_ns = 0;
};

// What an offline (or causal) sequence forward produced.
struct SequenceOutput {
  std::vector<FrameOutput> frames;
  Vec clip_probs;  // action_rec pooled over the whole sequence
  int clip_label = -1;
};

struct StepRequest {
  bool point_labels = false;  // run feature propagation + the sem_seg head
};

// One stream's frame in a batched step (Model::StepBatch).
struct BatchedFrame {
  OnlineSession* session = nullptr;  // distinct within a batch
  const float* xyz = nullptr;        // num_points rows of x, y, z
  int num_points = 0;
  StepRequest request;
  FrameOutput* out = nullptr;
  Status status;  // written by StepBatch: this frame's outcome
};

class Model {
 public:
  // Loads and validates a model file (see engine/model_file.h for the checks).
  static Status Load(const std::string& path, std::unique_ptr<Model>* model,
                     const LoadOptions& options = {});
  // Builds a model from an in-memory model file (tests, the trainer), with
  // the same checks as Load.
  static Status FromModelFile(const proto::ModelFile& file, std::unique_ptr<Model>* model,
                              const LoadOptions& options = {});
  ~Model();

  const ModelConfig& config() const { return config_; }
  const std::vector<std::string>& action_classes() const { return action_classes_; }
  const std::vector<std::string>& clip_classes() const { return clip_classes_; }
  const std::vector<std::string>& point_classes() const { return point_classes_; }
  const proto::Metadata& metadata() const { return metadata_; }
  Precision precision() const { return precision_; }
  // What a fleet replica announces (docs/design/fleet.md): the config's
  // fingerprint, with the precision folded in, since an fp32 and a bf16
  // model compute different bits and must not exchange session state.
  uint64_t fingerprint() const;
  bool causal() const { return config_.direction() == proto::DIRECTION_CAUSAL; }
  // Whether the file holds a trained head of each kind. An untrained one
  // (metadata.untrained_heads) is not run: its outputs stay empty
  // (action_label / clip_label -1, no point labels).
  bool action_head_runs() const { return action_head_runs_; }
  bool clip_head_runs() const { return clip_head_runs_; }
  bool point_head_runs() const { return point_head_runs_; }
  // The frame rate the model was trained at (Hz), 0 when the file does not say.
  double frame_rate_hz() const { return metadata_.frame_rate_hz(); }
  // The label hysteresis (docs/design/engine.md, "The published label"): a
  // causal model's action_label for a stream's frame is the label published
  // for its frame before, unless this frame's arg max is more probable than
  // that label by at least this margin. action_probs are the head's own.
  // 0 (bidirectional models: always) = the arg max of every frame.
  double label_margin() const { return label_margin_; }

  // A fresh session for one stream, sized from the config. `sample_seed`
  // makes frame resampling deterministic per stream.
  OnlineSession NewSession(uint64_t sample_seed = 0) const;

  // One online step: resample the frame, extract its feature, advance the
  // session's recurrent state and KV ring, run the heads. Requires a causal
  // model. A frame with no finite point returns InvalidArgument and leaves
  // the session untouched.
  Status Step(OnlineSession* session, const float* xyz, int num_points, const StepRequest& req,
              const RunOptions& opt, FrameOutput* out) const;

  // One online step of several streams at once, each frame of `frames` the
  // next one of its own session, the sessions at any positions in their
  // streams. The extractor runs frame by frame (in parallel over frames when
  // opt.threads > 1); the temporal stack runs once for the batch, so every
  // weight is read once per batch rather than once per stream. Each frame's
  // output and its session's new state are bit-identical to what Step gives
  // (tests/engine/step_batch_test.cc). A frame with no finite point gets
  // InvalidArgument in its `status` and leaves its session untouched; the
  // others step. Returns InvalidArgument, stepping nothing, for a
  // bidirectional model or a session that appears twice.
  // Safe from many threads at once (on distinct sessions): the step's
  // buffers are per thread, kept between calls and resized only when the
  // batch size or the model changes, so that a steady-state step at a
  // fixed batch size allocates nothing, at one thread
  // (tests/engine/step_alloc_test.cc).
  Status StepBatch(std::span<BatchedFrame> frames, const RunOptions& opt) const;

  // The whole sequence at once. A causal model runs causal Mamba and windowed
  // causal attention (equal to stepping: invariant 1 of docs/design/invariants.md); a bidirectional
  // model runs both scans and full attention.
  Status Forward(const std::vector<PointCloud>& frames, const StepRequest& req,
                 const RunOptions& opt, SequenceOutput* out, uint64_t sample_seed = 0) const;

  // Building blocks, exposed for benchmarks and tests.
  const TemporalStack& temporal() const { return *temporal_; }
  const Extractor& extractor() const { return *extractor_; }

 private:
  Model() = default;
  // The action head on `feature` into `out`; its label through the
  // hysteresis from `previous`, the label published for the frame before
  // (-1: none).
  void RunHeads(const Vec& feature, int previous, FrameOutput* out) const;
  // The clip head on `pooled` into `probs`, `label`, through `logits`.
  void RunClipHead(const Vec& pooled, Vec* logits, Vec* probs, int* label) const;

  ModelConfig config_;
  std::unique_ptr<Weights> weights_;
  // The heads' weights, looked up once at load (empty when the head is absent).
  Mat action_w_, clip_w_;
  Vec action_b_, clip_b_;
  std::unique_ptr<Extractor> extractor_;
  std::unique_ptr<TemporalStack> temporal_;
  std::vector<std::string> action_classes_, clip_classes_, point_classes_;
  proto::Metadata metadata_;
  bool action_head_runs_ = false, clip_head_runs_ = false, point_head_runs_ = false;
  Precision precision_ = Precision::kFp32;
  double label_margin_ = 0;
};

}  // namespace pn4d
