#include "engine/model.h"

#include <algorithm>
#include <chrono>
#include <limits>

#include "engine/extractor.h"
#include "engine/frame_sampler.h"
#include "engine/model_file.h"
#include "engine/parallel_for.h"
#include "engine/temporal.h"
#include "engine/weights.h"

namespace pn4d {

Model::~Model() = default;

uint64_t Model::fingerprint() const {
  constexpr uint64_t kBf16Salt = 0xbf16bf16bf16bf16ull;
  return ConfigFingerprint(config_) ^ (precision_ == Precision::kBf16 ? kBf16Salt : 0);
}

Status Model::Load(const std::string& path, std::unique_ptr<Model>* model,
                   const LoadOptions& options) {
  proto::ModelFile file;
  PN4D_RETURN_IF_ERROR(ReadModelFile(path, &file));
  return FromModelFile(file, model, options).WithContext("model file '" + path + "'");
}

Status Model::FromModelFile(const proto::ModelFile& file, std::unique_ptr<Model>* model,
                            const LoadOptions& options) {
  if (options.precision == Precision::kBf16 && !CpuSupportsBf16()) {
    return Status::Unsupported(
        "precision bf16 needs a CPU with AVX-512 F, BW, VL and BF16 (flags avx512f, avx512bw, "
        "avx512vl and avx512_bf16 in /proc/cpuinfo), which this one lacks: use precision fp32");
  }
  auto weights = std::make_unique<Weights>();
  PN4D_RETURN_IF_ERROR(ValidateModelFile(file, weights.get()));
  std::unique_ptr<Model> m(new Model());
  m->config_ = file.config();
  m->weights_ = std::move(weights);
  m->precision_ = options.precision;
  m->extractor_ = std::make_unique<Extractor>(m->config_, *m->weights_, options.precision);
  m->temporal_ = std::make_unique<TemporalStack>(m->config_, *m->weights_, options.precision);
  auto names = [](const auto& field, int count, const char* stem) {
    std::vector<std::string> out(field.begin(), field.end());
    if (out.empty()) {
      for (int i = 0; i < count; ++i) out.push_back(stem + std::to_string(i));
    }
    return out;
  };
  const auto& h = m->config_.heads();
  m->action_classes_ = names(file.action_seg_classes(), h.action_seg_classes(), "class_");
  m->clip_classes_ = names(file.action_rec_classes(), h.action_rec_classes(), "clip_");
  m->point_classes_ = names(file.sem_seg_classes(), h.sem_seg_classes(), "part_");
  m->metadata_ = file.metadata();
  const auto& untrained = m->metadata_.untrained_heads();
  auto trained = [&](const char* head) {
    return std::find(untrained.begin(), untrained.end(), head) == untrained.end();
  };
  m->action_head_runs_ = h.action_seg_classes() > 0 && trained("action_seg");
  m->clip_head_runs_ = h.action_rec_classes() > 0 && trained("action_rec");
  m->point_head_runs_ = h.sem_seg_classes() > 0 && trained("sem_seg");
  const bool from_file = options.label_margin < 0;
  const double margin = from_file ? m->metadata_.label_margin() : options.label_margin;
  const std::string margin_source = from_file ? "metadata.label_margin" : "the label margin";
  if (!(margin >= 0 && margin < 1)) {
    return Status::InvalidArgument(margin_source + " is " + std::to_string(margin) +
                                   "; expected a probability margin in [0, 1)");
  }
  if (margin > 0 && m->config_.direction() != proto::DIRECTION_CAUSAL) {
    return Status::InvalidArgument(
        margin_source + " is " + std::to_string(margin) +
        "; the label hysteresis is for causal (online) models, and this one is bidirectional "
        "(expected 0)");
  }
  m->label_margin_ = margin;
  if (h.action_seg_classes() > 0) {
    m->action_w_ = m->weights_->Matrix("heads.action_seg.weight");
    m->action_b_ = m->weights_->Row("heads.action_seg.bias").transpose();
  }
  if (h.action_rec_classes() > 0) {
    m->clip_w_ = m->weights_->Matrix("heads.action_rec.weight");
    m->clip_b_ = m->weights_->Row("heads.action_rec.bias").transpose();
  }
  *model = std::move(m);
  return Status::Ok();
}

OnlineSession Model::NewSession(uint64_t sample_seed) const {
  return OnlineSession(config_, sample_seed);
}

namespace {
// Softmax of `logits` into `probs` (resized only when its size differs), with
// Softmax's arithmetic.
void SoftmaxInto(const Vec& logits, Vec* probs) {
  if (logits.size() == 0) {
    probs->resize(0);
    return;
  }
  *probs = (logits.array() - logits.maxCoeff()).exp();
  *probs /= probs->sum();
}
}  // namespace

void Model::RunHeads(const Vec& feature, int previous, FrameOutput* out) const {
  if (action_head_runs_) {
    thread_local Vec logits;
    logits.noalias() = action_w_ * feature;
    logits += action_b_;
    SoftmaxInto(logits, &out->action_probs);
    const Vec& p = out->action_probs;
    p.maxCoeff(&out->action_label);
    // The hysteresis: stay on the label published before unless the arg max
    // beats it by the margin.
    if (label_margin_ > 0 && previous >= 0 && previous < p.size() &&
        p(out->action_label) - p(previous) < label_margin_) {
      out->action_label = previous;
    }
  }
}

void Model::RunClipHead(const Vec& pooled, Vec* logits, Vec* probs, int* label) const {
  logits->noalias() = clip_w_ * pooled;
  *logits += clip_b_;
  SoftmaxInto(*logits, probs);
  probs->maxCoeff(label);
}

namespace {
// Per-point labels for one frame: FP features joined with the temporal feature.
std::vector<int> PointLabels(const Weights& w, const Mat& fp, const Vec& temporal) {
  const Mat& w1 = w.Matrix("heads.sem_seg.fc1.weight");
  const RowVec b1 = w.Row("heads.sem_seg.fc1.bias");
  const Mat& w2 = w.Matrix("heads.sem_seg.fc2.weight");
  const RowVec b2 = w.Row("heads.sem_seg.fc2.bias");
  const int fp_dim = static_cast<int>(fp.cols());
  // [fp, h] W1^T = fp W1[:, :fp]^T + h W1[:, fp:]^T; the second term is shared by every point.
  RowVec shared = temporal.transpose() * w1.rightCols(w1.cols() - fp_dim).transpose();
  shared += b1;
  Mat hidden = fp * w1.leftCols(fp_dim).transpose();
  hidden.rowwise() += shared;
  hidden = hidden.cwiseMax(0.f);
  Mat logits = hidden * w2.transpose();
  logits.rowwise() += b2;
  std::vector<int> labels(logits.rows());
  for (int r = 0; r < logits.rows(); ++r) logits.row(r).maxCoeff(&labels[r]);
  return labels;
}

// Model::StepBatch's buffers, one set per thread (each worker steps on its
// own thread): reused, so that a steady-state step allocates only what the
// extractor does (tests/engine/step_alloc_test.cc).
struct StepScratch {
  std::vector<OnlineSession*> distinct, sessions;
  std::vector<PointCloud> sampled;
  std::vector<ResampleInfo> info;
  std::vector<Extractor::Levels> levels;
  std::vector<int64_t> extract_ns;
  std::vector<int> rows;
  RowBuffer x, valid, h;  // keep their memory when the batch size changes
  Vec feature, pooled, clip_logits;
};
thread_local StepScratch t_step;

void ClipHead(const Weights& w, const Vec& pooled, Vec* probs, int* label) {
  Vec logits =
      w.Matrix("heads.action_rec.weight") * pooled + w.Row("heads.action_rec.bias").transpose();
  *probs = Softmax(logits);
  probs->maxCoeff(label);
}
}  // namespace

Status Model::Step(OnlineSession* session, const float* xyz, int num_points, const StepRequest& req,
                   const RunOptions& opt, FrameOutput* out) const {
  BatchedFrame frame{session, xyz, num_points, req, out, Status::Ok()};
  PN4D_RETURN_IF_ERROR(StepBatch(std::span<BatchedFrame>(&frame, 1), opt));
  return frame.status;
}

Status Model::StepBatch(std::span<BatchedFrame> frames, const RunOptions& opt) const {
  if (!causal()) {
    return Status::InvalidArgument(
        "Step needs a causal (online) model; this model is bidirectional (use Forward)");
  }
  StepScratch& sc = t_step;
  const int B = static_cast<int>(frames.size());
  std::vector<OnlineSession*>& distinct = sc.distinct;
  distinct.clear();
  for (const BatchedFrame& f : frames) distinct.push_back(f.session);
  std::sort(distinct.begin(), distinct.end());
  if (std::adjacent_find(distinct.begin(), distinct.end()) != distinct.end()) {
    return Status::InvalidArgument("StepBatch: a session appears twice in one batch");
  }
  using Clock = std::chrono::steady_clock;
  auto ns = [](Clock::duration d) {
    return std::chrono::duration_cast<std::chrono::nanoseconds>(d).count();
  };
  const int d = config_.d_model();
  MatMap x = sc.x.Rows(B, d);
  // Grown, never shrunk, so that their buffers survive a smaller batch.
  if (static_cast<int>(sc.sampled.size()) < B) {
    sc.sampled.resize(B);
    sc.info.resize(B);
    sc.levels.resize(B);
  }
  sc.extract_ns.assign(B, 0);
  // A lone frame gets the threads inside its extractor; a batch runs its
  // frames in parallel, each single-threaded (the result is the same).
  const int inner_threads = B == 1 ? opt.threads : 1;
  ParallelFor(B, opt.threads, [&](int b) {
    BatchedFrame& f = frames[b];
    const auto t0 = Clock::now();
    f.status = ResampleFrame(f.xyz, f.num_points, config_.num_points(),
                             FrameSeed(f.session->sample_seed(), f.session->frames_seen()),
                             &sc.sampled[b], &sc.info[b]);
    if (!f.status.ok()) return;
    const bool want_points = f.request.point_labels && point_head_runs_;
    // The calling thread's buffer at B = 1; other threads keep their own.
    thread_local Vec feature;
    extractor_->Forward(sc.sampled[b], inner_threads, &feature,
                        want_points ? &sc.levels[b] : nullptr);
    x.row(b) = feature.transpose();
    sc.extract_ns[b] = ns(Clock::now() - t0);
  });
  // The temporal stack over the frames that extracted, as one batch.
  std::vector<int>& rows = sc.rows;
  std::vector<OnlineSession*>& sessions = sc.sessions;
  rows.clear();
  sessions.clear();
  for (int b = 0; b < B; ++b) {
    if (!frames[b].status.ok()) continue;
    rows.push_back(b);
    sessions.push_back(frames[b].session);
  }
  if (rows.empty()) return Status::Ok();
  const auto t_stack = Clock::now();
  const int valid_rows = static_cast<int>(rows.size());
  MatMap h = sc.h.Rows(valid_rows, d);
  if (valid_rows == B) {
    temporal_->StepBatch(x, sessions.data(), h);
  } else {
    MatMap valid = sc.valid.Rows(valid_rows, d);
    for (int i = 0; i < valid_rows; ++i) valid.row(i) = x.row(rows[i]);
    temporal_->StepBatch(valid, sessions.data(), h);
  }
  const int64_t stack_ns = ns(Clock::now() - t_stack);
  for (size_t i = 0; i < rows.size(); ++i) {
    BatchedFrame& f = frames[rows[i]];
    OnlineSession* session = f.session;
    FrameOutput* out = f.out;
    const auto t_heads = Clock::now();
    const int64_t t = session->frames_seen();
    session->clip_sum() += h.row(i).transpose();
    Vec& clip_max = session->clip_max();
    for (Eigen::Index k = 0; k < clip_max.size(); ++k) clip_max(k) = std::max(clip_max(k), h(i, k));
    session->advance();
    // Every field as a fresh FrameOutput would have it, keeping the
    // buffers of the ones this step fills again.
    out->frame_index = t;
    out->feature = h.row(i).transpose();
    out->points_in = sc.info[rows[i]].points_in;
    out->points_invalid = sc.info[rows[i]].points_invalid;
    out->action_label = -1;
    out->clip_label = -1;
    if (!action_head_runs_) out->action_probs.resize(0);
    if (!clip_head_runs_) out->clip_probs.resize(0);
    RunHeads(out->feature, session->action_label(), out);
    session->set_action_label(out->action_label);
    if (clip_head_runs_) {
      const Vec& max = session->clip_max();
      const Eigen::Index d = session->clip_sum().size();
      sc.pooled.resize(d + max.size());
      sc.pooled.head(d) = session->clip_sum() / static_cast<float>(session->frames_seen());
      sc.pooled.tail(max.size()) = max;
      RunClipHead(sc.pooled, &sc.clip_logits, &out->clip_probs, &out->clip_label);
    }
    const auto t_points = Clock::now();
    if (f.request.point_labels && point_head_runs_) {
      Mat fp;
      extractor_->PropagateToPoints(sc.levels[rows[i]], opt.threads, &fp);
      out->point_labels = PointLabels(*weights_, fp, out->feature);
      out->sampled_points = sc.sampled[rows[i]];
    } else {
      out->point_labels.clear();
      out->sampled_points.resize(0, 3);
    }
    out->temporal_ns = stack_ns + ns(t_points - t_heads);
    out->extract_ns = sc.extract_ns[rows[i]] + ns(Clock::now() - t_points);
  }
  return Status::Ok();
}

Status Model::Forward(const std::vector<PointCloud>& frames, const StepRequest& req,
                      const RunOptions& opt, SequenceOutput* out, uint64_t sample_seed) const {
  if (frames.empty()) return Status::InvalidArgument("Forward: the sequence has no frame");
  const int T = static_cast<int>(frames.size());
  const bool want_points = req.point_labels && point_head_runs_;
  Mat x(T, config_.d_model());
  std::vector<PointCloud> sampled(T);
  std::vector<ResampleInfo> info(T);
  std::vector<Extractor::Levels> levels(want_points ? T : 0);
  std::vector<Status> errors(T);
  // Frames are independent: parallel over frames, each frame single-threaded.
#pragma omp parallel for num_threads(opt.threads) if (opt.threads > 1) schedule(dynamic)
  for (int t = 0; t < T; ++t) {
    errors[t] =
        ResampleFrame(frames[t].data(), static_cast<int>(frames[t].rows()), config_.num_points(),
                      FrameSeed(sample_seed, t), &sampled[t], &info[t]);
    if (!errors[t].ok()) continue;
    Vec f;
    extractor_->Forward(sampled[t], 1, &f, want_points ? &levels[t] : nullptr);
    x.row(t) = f.transpose();
  }
  for (int t = 0; t < T; ++t) {
    if (!errors[t].ok()) return errors[t].WithContext("frame " + std::to_string(t));
  }
  Mat h;
  temporal_->Forward(x, /*bidirectional=*/!causal(), opt.threads, &h);
  *out = SequenceOutput();
  out->frames.resize(T);
  for (int t = 0; t < T; ++t) {
    FrameOutput& f = out->frames[t];
    f.frame_index = t;
    f.feature = h.row(t).transpose();
    f.points_in = info[t].points_in;
    f.points_invalid = info[t].points_invalid;
    // A causal model's labels through the hysteresis, as Step gives them.
    RunHeads(f.feature, t > 0 ? out->frames[t - 1].action_label : -1, &f);
  }
  if (clip_head_runs_) {
    // Causal models report the running clip label per frame, as Step does.
    const int d = config_.d_model();
    const bool with_max = ClipPoolsMax(config_);
    Vec sum = Vec::Zero(d);
    Vec max = Vec::Constant(d, -std::numeric_limits<float>::infinity());
    Vec pooled(with_max ? 2 * d : d);
    auto pool = [&](int frames) -> const Vec& {
      pooled.head(d) = sum / static_cast<float>(frames);
      if (with_max) pooled.tail(d) = max;
      return pooled;
    };
    for (int t = 0; t < T; ++t) {
      sum += h.row(t).transpose();
      if (with_max) {
        for (int k = 0; k < d; ++k) max(k) = std::max(max(k), h(t, k));
      }
      if (causal()) {
        ClipHead(*weights_, pool(t + 1), &out->frames[t].clip_probs, &out->frames[t].clip_label);
      }
    }
    ClipHead(*weights_, pool(T), &out->clip_probs, &out->clip_label);
  }
  if (want_points) {
#pragma omp parallel for num_threads(opt.threads) if (opt.threads > 1) schedule(dynamic)
    for (int t = 0; t < T; ++t) {
      Mat fp;
      extractor_->PropagateToPoints(levels[t], 1, &fp);
      out->frames[t].point_labels = PointLabels(*weights_, fp, out->frames[t].feature);
      out->frames[t].sampled_points = sampled[t];
    }
  }
  return Status::Ok();
}

}  // namespace pn4d
