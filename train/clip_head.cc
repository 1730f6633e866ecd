#include "train/clip_head.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <limits>
#include <thread>

#include "engine/model_file.h"
#include "train/dataset.h"
#include "train/train_config.h"

namespace pn4d::train {
namespace {

// Runs `work(i)` for i in [0, n) on `threads` threads.
template <typename Work>
void ParallelFor(int64_t n, int threads, const Work& work) {
  std::atomic<int64_t> next{0};
  auto loop = [&] {
    for (int64_t i = next++; i < n; i = next++) work(i);
  };
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t) pool.emplace_back(loop);
  loop();
  for (auto& th : pool) th.join();
}

Status Sequence(const Model& model, const datasets::Episode& e, SequenceOutput* out) {
  return model.Forward(e.frames, {}, RunOptions{}, out, static_cast<uint64_t>(e.id))
      .WithContext("episode " + std::to_string(e.id));
}

}  // namespace

Status PooledFeatures(const Model& model, const std::vector<datasets::Episode>& episodes,
                      const std::vector<double>& prefixes, int threads, PooledSamples* out) {
  std::vector<const datasets::Episode*> labelled;
  for (const auto& e : episodes) {
    if (e.clip_label >= 0 && e.num_frames() > 0) labelled.push_back(&e);
  }
  const int per = model.causal() ? static_cast<int>(prefixes.size()) : 1;
  const int d = model.config().d_model();
  const bool with_max = ClipPoolsMax(model.config());
  out->features =
      Mat::Zero(static_cast<Eigen::Index>(labelled.size()) * per, ClipPoolDim(model.config()));
  out->labels.assign(labelled.size() * per, -1);
  std::vector<Status> errors(labelled.size());
  ParallelFor(static_cast<int64_t>(labelled.size()), threads, [&](int64_t i) {
    const datasets::Episode& e = *labelled[i];
    SequenceOutput seq;
    errors[i] = Sequence(model, e, &seq);
    if (!errors[i].ok()) return;
    const int T = static_cast<int>(seq.frames.size());
    Vec sum = Vec::Zero(d);
    Vec max = Vec::Constant(d, -std::numeric_limits<float>::infinity());
    std::vector<int> ends;
    for (int k = 0; k < per; ++k) {
      const double f = model.causal() ? prefixes[k] : 1.0;
      ends.push_back(std::clamp(static_cast<int>(std::ceil(f * T)) - 1, 0, T - 1));
    }
    for (int t = 0; t < T; ++t) {
      sum += seq.frames[t].feature;
      if (with_max) {
        const Vec& f = seq.frames[t].feature;
        for (int k = 0; k < d; ++k) max(k) = std::max(max(k), f(k));
      }
      for (int k = 0; k < per; ++k) {
        if (ends[k] != t) continue;
        out->features.row(i * per + k).head(d) = (sum / static_cast<float>(t + 1)).transpose();
        if (with_max) out->features.row(i * per + k).tail(d) = max.transpose();
        out->labels[i * per + k] = e.clip_label;
      }
    }
  });
  for (const Status& s : errors) PN4D_RETURN_IF_ERROR(s);
  return Status::Ok();
}

Status FitClipHead(const PooledSamples& samples, int classes, const ClipHeadFitOptions& options,
                   ClipHead* head) {
  const Eigen::Index n = samples.features.rows(), d = samples.features.cols();
  if (n == 0) return Status::InvalidArgument("clip head: no training episode has a clip label");
  if (classes < 2) {
    return Status::InvalidArgument("clip head: " + std::to_string(classes) +
                                   " classes; expected at least 2");
  }
  Mat onehot = Mat::Zero(n, classes);
  for (Eigen::Index i = 0; i < n; ++i) {
    const int y = samples.labels[i];
    if (y < 0 || y >= classes) {
      return Status::InvalidArgument("clip head: sample " + std::to_string(i) + " has label " +
                                     std::to_string(y) + "; expected 0.." +
                                     std::to_string(classes - 1));
    }
    onehot(i, y) = 1;
  }
  // Full-batch Adam on the mean cross-entropy plus l2 * |W|^2.
  Mat w = Mat::Zero(classes, d), mw = w, vw = w;
  RowVec b = RowVec::Zero(classes), mb = b, vb = b;
  constexpr double kBeta1 = 0.9, kBeta2 = 0.999, kEps = 1e-8;
  Mat probs;
  auto forward = [&] {
    Mat logits = samples.features * w.transpose();
    logits.rowwise() += b;
    for (Eigen::Index i = 0; i < n; ++i) {
      const float top = logits.row(i).maxCoeff();
      logits.row(i) = (logits.row(i).array() - top).exp();
      logits.row(i) /= logits.row(i).sum();
    }
    probs = std::move(logits);
  };
  for (int step = 1; step <= options.iterations; ++step) {
    forward();
    const Mat diff = (probs - onehot) / static_cast<float>(n);
    const Mat gw = diff.transpose() * samples.features + 2 * static_cast<float>(options.l2) * w;
    const RowVec gb = diff.colwise().sum();
    const float c1 = static_cast<float>(1 - std::pow(kBeta1, step));
    const float c2 = static_cast<float>(1 - std::pow(kBeta2, step));
    mw = kBeta1 * mw + (1 - kBeta1) * gw;
    vw = kBeta2 * vw + (1 - kBeta2) * gw.cwiseProduct(gw);
    mb = kBeta1 * mb + (1 - kBeta1) * gb;
    vb = kBeta2 * vb + (1 - kBeta2) * gb.cwiseProduct(gb);
    const float lr = static_cast<float>(options.lr);
    w.array() -= lr * (mw.array() / c1) / ((vw.array() / c2).sqrt() + kEps);
    b.array() -= lr * (mb.array() / c1) / ((vb.array() / c2).sqrt() + kEps);
  }
  forward();
  int64_t correct = 0;
  double loss = 0;
  for (Eigen::Index i = 0; i < n; ++i) {
    Eigen::Index top;
    probs.row(i).maxCoeff(&top);
    correct += top == samples.labels[i];
    loss -= std::log(std::max(1e-12f, probs(i, samples.labels[i])));
  }
  head->weight = w;
  head->bias = b;
  head->train_accuracy = 100.0 * static_cast<double>(correct) / static_cast<double>(n);
  head->train_loss = loss / static_cast<double>(n);
  return Status::Ok();
}

Status SetClipHead(const ClipHead& head, proto::ModelFile* file) {
  int replaced = 0;
  for (proto::Tensor& t : *file->mutable_tensors()) {
    if (t.name() == "heads.action_rec.weight") {
      if (t.shape_size() != 2 || t.shape(0) != head.weight.rows() ||
          t.shape(1) != head.weight.cols()) {
        return Status::InvalidArgument("clip head: the file's heads.action_rec.weight is not " +
                                       std::to_string(head.weight.rows()) + " x " +
                                       std::to_string(head.weight.cols()));
      }
      t.set_data(head.weight.data(), sizeof(float) * head.weight.size());
      ++replaced;
    } else if (t.name() == "heads.action_rec.bias") {
      if (t.shape_size() != 1 || t.shape(0) != head.bias.size()) {
        return Status::InvalidArgument(
            "clip head: the file's heads.action_rec.bias does not hold " +
            std::to_string(head.bias.size()) + " values");
      }
      t.set_data(head.bias.data(), sizeof(float) * head.bias.size());
      ++replaced;
    }
  }
  if (replaced != 2) {
    return Status::InvalidArgument(
        "clip head: the model file has no action_rec head (heads.action_rec.weight and .bias)");
  }
  auto* untrained = file->mutable_metadata()->mutable_untrained_heads();
  untrained->erase(std::remove(untrained->begin(), untrained->end(), "action_rec"),
                   untrained->end());
  return Status::Ok();
}

Status SetClipPool(const std::string& pool, proto::ModelFile* file) {
  if (pool.empty()) return Status::Ok();
  proto::ClipPool p;
  if (pool == "mean") {
    p = proto::CLIP_POOL_MEAN;
  } else if (pool == "mean-max") {
    p = proto::CLIP_POOL_MEAN_MAX;
  } else {
    return Status::InvalidArgument("clip head: pool '" + pool + "'; expected mean or mean-max");
  }
  file->mutable_config()->mutable_heads()->set_action_rec_pool(p);
  for (proto::Tensor& t : *file->mutable_tensors()) {
    if (t.name() != "heads.action_rec.weight" || t.shape_size() != 2) continue;
    // A zero weight of the new width; FitClipHead replaces it.
    t.set_shape(1, ClipPoolDim(file->config()));
    t.mutable_data()->assign(sizeof(float) * t.shape(0) * t.shape(1), '\0');
  }
  return Status::Ok();
}

Status FitClipHeadCommand(const std::string& model_path, const std::string& config_path,
                          const std::string& out_path, int threads, const std::string& pool,
                          const std::string& command) {
  proto::ModelFile file;
  PN4D_RETURN_IF_ERROR(ReadModelFile(model_path, &file));
  PN4D_RETURN_IF_ERROR(SetClipPool(pool, &file).WithContext(model_path));
  std::unique_ptr<Model> model;
  PN4D_RETURN_IF_ERROR(Model::FromModelFile(file, &model).WithContext(model_path));
  TrainConfig config;
  PN4D_RETURN_IF_ERROR(LoadTrainConfig(config_path, &config));
  DataSplits data;
  PN4D_RETURN_IF_ERROR(LoadSplits(config.data(), model->config().num_points(), threads, {}, &data));
  if (data.test.empty()) {
    return Status::InvalidArgument(config_path + ": the data has no test split to score on");
  }
  const int classes = model->config().heads().action_rec_classes();
  std::fprintf(stderr, "clip head: features of %zu training episodes (%s)\n", data.train.size(),
               data.description.c_str());
  const std::vector<double> prefixes = {0.25, 0.5, 0.75, 1.0};
  PooledSamples samples, val;
  PN4D_RETURN_IF_ERROR(PooledFeatures(*model, data.train, prefixes, threads, &samples));
  PN4D_RETURN_IF_ERROR(PooledFeatures(*model, data.val, {1.0}, threads, &val));
  // The L2 weight is chosen by the cross-entropy on the validation episodes
  // (their whole-sequence pooled features): on a few dozen episodes the
  // accuracy ties between weights, the loss does not.
  ClipHead head;
  double best_loss = 1e300, best_val = 0, best_l2 = 0;
  for (double l2 : {1e-1, 1e-2, 1e-3, 1e-4}) {
    ClipHeadFitOptions options;
    options.l2 = l2;
    ClipHead candidate;
    PN4D_RETURN_IF_ERROR(FitClipHead(samples, classes, options, &candidate));
    int64_t correct = 0;
    double loss = 0;
    for (Eigen::Index i = 0; i < val.features.rows(); ++i) {
      Vec logits = candidate.weight * val.features.row(i).transpose() + candidate.bias.transpose();
      Eigen::Index top;
      const float max_logit = logits.maxCoeff(&top);
      correct += top == val.labels[i];
      loss +=
          std::log((logits.array() - max_logit).exp().sum()) - (logits(val.labels[i]) - max_logit);
    }
    const double rows = static_cast<double>(std::max<Eigen::Index>(1, val.features.rows()));
    const double val_acc = 100.0 * static_cast<double>(correct) / rows;
    loss /= rows;
    std::fprintf(stderr,
                 "clip head: l2 %g: training accuracy %.2f%%, validation %.2f%% (loss %.4f)\n", l2,
                 candidate.train_accuracy, val_acc, loss);
    if (loss < best_loss) {
      best_loss = loss;
      best_val = val_acc;
      best_l2 = l2;
      head = candidate;
    }
  }
  std::fprintf(stderr, "clip head: %lld samples, l2 %g (validation %.2f%%)\n",
               static_cast<long long>(samples.features.rows()), best_l2, best_val);
  PN4D_RETURN_IF_ERROR(SetClipHead(head, &file));
  std::unique_ptr<Model> fitted;
  PN4D_RETURN_IF_ERROR(Model::FromModelFile(file, &fitted));
  // Scored as the service reads it: the label at the last frame (a causal
  // model's running label), and a causal model's running label at every frame.
  std::vector<int> last(data.test.size(), -1);
  std::vector<int64_t> frames_correct(data.test.size(), 0), frames(data.test.size(), 0);
  std::vector<Status> errors(data.test.size());
  ParallelFor(static_cast<int64_t>(data.test.size()), threads, [&](int64_t i) {
    SequenceOutput seq;
    errors[i] = Sequence(*fitted, data.test[i], &seq);
    if (!errors[i].ok()) return;
    last[i] = fitted->causal() ? seq.frames.back().clip_label : seq.clip_label;
    for (const auto& f : seq.frames) {
      frames_correct[i] += f.clip_label == data.test[i].clip_label;
      ++frames[i];
    }
  });
  for (const Status& s : errors) PN4D_RETURN_IF_ERROR(s);
  int64_t correct = 0, fc = 0, fn = 0;
  for (size_t i = 0; i < data.test.size(); ++i) {
    correct += last[i] == data.test[i].clip_label;
    fc += frames_correct[i];
    fn += frames[i];
  }
  const double clip_acc = 100.0 * static_cast<double>(correct) / data.test.size();
  auto* meta = file.mutable_metadata();
  (*meta->mutable_metrics())["clip_acc"] = clip_acc;
  std::string figures = "clip acc " + std::to_string(clip_acc);
  if (fitted->causal()) {
    const double running = 100.0 * static_cast<double>(fc) / std::max<int64_t>(1, fn);
    (*meta->mutable_metrics())["clip_acc_running"] = running;
    figures += ", running clip acc over every frame " + std::to_string(running);
  }
  meta->set_notes(meta->notes() + "; clip head: fitted on the frozen network's " +
                  (ClipPoolsMax(fitted->config()) ? "mean and max" : "mean") +
                  " pooled features (" + data.description + "), l2 " + std::to_string(best_l2) +
                  " chosen on validation, " + figures + " on the test split; remake: " + command);
  PN4D_RETURN_IF_ERROR(WriteModelFile(out_path, file));
  std::printf("wrote %s: %s (test split, %zu episodes)\n", out_path.c_str(), figures.c_str(),
              data.test.size());
  return Status::Ok();
}

}  // namespace pn4d::train
