#include "train/trainer.h"

#include <ATen/ATen.h>
#include <ATen/Parallel.h>
#include <google/protobuf/text_format.h>
#include <torch/optim/adamw.h>
#include <torch/serialize.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <numeric>
#include <random>
#include <sstream>

#include "common/format.h"
#include "engine/model.h"
#include "engine/model_file.h"
#include "train/batch.h"
#include "train/class_weights.h"
#include "train/dataset.h"
#include "train/evaluate.h"
#include "train/model_io.h"
#include "train/network.h"
#include "train/pretrain.h"
#include "train/progress.h"
#include "train/run_log.h"
#include "train/runtime.h"
#include "train/schedule.h"
#include "train/smoothing.h"
#include "train/weight_average.h"

namespace pn4d::train {
namespace {

namespace fs = std::filesystem;
using Task = proto::TrainConfig::Task;

// Whether a checkpoint holds a weight average (`ema/` tensors beside `net/`);
// `first` is the name of the network's first tensor.
bool HoldsAverage(torch::serialize::InputArchive& archive, const std::string& first) {
  at::Tensor probe;
  return archive.try_read("ema/" + first, probe, true);
}

// Everything a resumed run needs: weights, decoder, weight average,
// optimiser state and where the run was.
struct CheckpointState {
  int next_epoch = 0;
  double best_metric = -1e300;
  int best_epoch = -1;
};

Status SaveCheckpoint(const std::string& path, const ParamStore& net, const ParamStore* aux,
                      const ParamStore* average, torch::optim::Optimizer& optimizer,
                      const CheckpointState& state) {
  try {
    torch::serialize::OutputArchive archive;
    for (const std::string& n : net.names()) archive.write("net/" + n, net.Get(n).detach(), true);
    if (aux) {
      for (const std::string& n : aux->names())
        archive.write("aux/" + n, aux->Get(n).detach(), true);
    }
    if (average) {
      for (const std::string& n : average->names())
        archive.write("ema/" + n, average->Get(n).detach(), true);
    }
    torch::serialize::OutputArchive opt_archive;
    optimizer.save(opt_archive);
    archive.write("optimizer", opt_archive);
    archive.write("next_epoch", at::tensor(int64_t{state.next_epoch}), true);
    archive.write("best_metric", at::tensor(state.best_metric, at::kDouble), true);
    archive.write("best_epoch", at::tensor(int64_t{state.best_epoch}), true);
    const std::string tmp = path + ".tmp";
    archive.save_to(tmp);
    fs::rename(tmp, path);
  } catch (const std::exception& e) {
    return Status::IoError("cannot write checkpoint '" + path + "': " + e.what());
  }
  return Status::Ok();
}

// `average`: the weight average, read from the checkpoint's or, for a
// checkpoint of a run without one, started at its weights.
Status LoadCheckpoint(const std::string& path, ParamStore* net, ParamStore* aux,
                      ParamStore* average, torch::optim::Optimizer& optimizer,
                      CheckpointState* state) {
  try {
    torch::serialize::InputArchive archive;
    archive.load_from(path);
    at::NoGradGuard no_grad;
    auto read_into = [&](ParamStore* store, const std::string& prefix) {
      for (const std::string& n : store->names()) {
        at::Tensor t;
        archive.read(prefix + n, t, true);
        if (t.sizes() != store->Get(n).sizes()) {
          throw std::runtime_error("tensor '" + n + "' has shape " + ShapeString(t.sizes().vec()) +
                                   ", this run expects " +
                                   ShapeString(store->Get(n).sizes().vec()));
        }
        store->Mutable(n).copy_(t);
      }
    };
    read_into(net, "net/");
    if (aux) read_into(aux, "aux/");
    if (average) {
      if (HoldsAverage(archive, average->names().front())) {
        read_into(average, "ema/");
      } else {
        average->CopyFrom(*net, "");
      }
    }
    torch::serialize::InputArchive opt_archive;
    archive.read("optimizer", opt_archive);
    optimizer.load(opt_archive);
    // A fresh tensor per value: reading into a defined tensor keeps its
    // dtype and reinterprets the stored bytes (a double read into the int64
    // of next_epoch came back as 4.6e18, and no later epoch beat it).
    at::Tensor next_epoch, best_metric, best_epoch;
    archive.read("next_epoch", next_epoch, true);
    archive.read("best_metric", best_metric, true);
    archive.read("best_epoch", best_epoch, true);
    state->next_epoch = static_cast<int>(next_epoch.item<int64_t>());
    state->best_metric = best_metric.item<double>();
    state->best_epoch = static_cast<int>(best_epoch.item<int64_t>());
  } catch (const std::exception& e) {
    return Status::Corrupt("checkpoint '" + path + "' does not fit this run: " + e.what());
  }
  return Status::Ok();
}

// Scales the gradients so that their global L2 norm is at most `max_norm`;
// returns the norm before clipping.
double ClipGradNorm(const std::vector<at::Tensor>& params, double max_norm) {
  at::NoGradGuard no_grad;
  double sq = 0;
  for (const at::Tensor& p : params) {
    if (p.grad().defined()) sq += p.grad().pow(2).sum().item<double>();
  }
  const double norm = std::sqrt(sq);
  if (norm > max_norm) {
    const double scale = max_norm / (norm + 1e-6);
    for (const at::Tensor& p : params) {
      if (p.grad().defined()) p.grad().mul_(scale);
    }
  }
  return norm;
}

// The supervised loss of a batch and the fraction of correct predictions.
// `class_weights` (undefined = unweighted) weights the cross-entropy per class;
// action segmentation adds optim.smoothing_weight times the smoothing loss.
at::Tensor SupervisedLoss(const Network& net, const Batch& batch, Task task,
                          const at::Tensor& class_weights, const proto::OptimConfig& optim,
                          double* accuracy) {
  const bool points = task == proto::TrainConfig::TASK_SEMANTIC_SEGMENTATION;
  Network::Frames f = net.Extract(batch.points, true, points);
  at::Tensor h = net.Temporal(f.features);
  at::Tensor logits, labels, smoothing;
  if (task == proto::TrainConfig::TASK_ACTION_RECOGNITION) {
    logits = net.ActionRecLogits(h, false);
    labels = batch.clip_labels;
  } else if (points) {
    logits = net.SemSegLogits(f, h, true);
    logits = logits.reshape({-1, logits.size(-1)});
    labels = batch.point_labels.reshape({-1});
  } else {
    logits = net.ActionSegLogits(h);
    if (optim.smoothing_weight() > 0) {
      smoothing = SmoothingWeight(optim.smoothing_weight(), optim.smoothing_reference_frames(),
                                  logits.size(1)) *
                  SmoothingLoss(logits, optim.smoothing_tau());
    }
    logits = logits.reshape({-1, logits.size(-1)});
    labels = batch.frame_labels.reshape({-1});
  }
  *accuracy = logits.detach().argmax(1).eq(labels).to(at::kDouble).mean().item<double>();
  at::Tensor loss = at::cross_entropy_loss(logits, labels, class_weights);
  return smoothing.defined() ? loss + smoothing : loss;
}

std::string ReadFile(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::map<std::string, double> MetricsMap(const datasets::MetricsReport& r, Task task) {
  std::map<std::string, double> m;
  if (task == proto::TrainConfig::TASK_SEMANTIC_SEGMENTATION) {
    m["point_acc"] = r.point_accuracy;
    m["point_miou"] = r.point_miou;
  }
  if (r.frames > 0) {
    m["acc"] = r.frame_accuracy;
    m["edit"] = r.edit;
    m["f1@10"] = r.f1_10;
    m["f1@25"] = r.f1_25;
    m["f1@50"] = r.f1_50;
  }
  if (r.clips > 0) m["clip_acc"] = r.clip_accuracy;
  m["sequences"] = static_cast<double>(r.sequences);
  return m;
}

// The state of one run: built by SetUpRun, carried through its epochs.
struct TrainingRun {
  bool plot_failure_reported = false;
  TrainConfig config;
  Task task = proto::TrainConfig::TASK_ACTION_SEGMENTATION;
  bool pretrain = false;  // 4DMAP: no labels, the decoder trains beside the network
  DataSplits data;
  ModelConfig model;
  std::unique_ptr<Network> net;
  std::unique_ptr<MaskedPretraining> pretraining;  // 4DMAP's decoder and mask token
  std::vector<int64_t> labelled;                   // the training episodes whose labels count
  std::vector<at::Tensor> parameters;              // what the optimiser steps and clips
  std::unique_ptr<torch::optim::AdamW> optimizer;
  std::unique_ptr<WeightAverage> average;  // null without optim.ema_decay
  std::string checkpoint_path;
  CheckpointState progress;  // the next epoch and the best so far, as checkpointed
  std::string metric_name;   // the validation metric that picks the best epoch
  RunLog log;
  int64_t batch_size = 0;
  int64_t steps_per_epoch = 0;
  Schedule schedule;
  BatchOptions batch_options;
  at::Tensor class_weights;  // undefined = unweighted
  // The heads no step of this run or of the runs it starts from trains
  // (metadata.untrained_heads of its files).
  std::vector<std::string> untrained_heads;
};

// ExportRun (pn4d-train export) reads the run's recipe from its folder.
Status WriteRunFolder(const std::string& out_dir, const TrainConfig& config) {
  std::error_code ec;
  fs::create_directories(out_dir, ec);
  if (ec) return Status::IoError("cannot create output folder '" + out_dir + "': " + ec.message());
  std::string text;
  google::protobuf::TextFormat::PrintToString(config, &text);
  std::ofstream(out_dir + "/config.textproto") << text;
  return Status::Ok();
}

Status LoadData(const TrainConfig& config, int num_points, bool quiet, DataSplits* data) {
  // The bar waits for the first report: only then is the total known.
  std::unique_ptr<ProgressBar> bar;
  PN4D_RETURN_IF_ERROR(LoadSplits(
      config.data(), num_points, config.threads(),
      [&](int64_t done, int64_t total) {
        if (quiet) return;
        if (!bar) bar = std::make_unique<ProgressBar>("data", total);
        bar->Update(done, "episodes");
      },
      data));
  if (bar) bar->Finish("episodes");
  std::fprintf(stderr, "data: %s\n", data->description.c_str());
  return Status::Ok();
}

// Starts `net` from the encoder of the model file `init_from` and, with
// init_heads, from its heads too.
Status InitFromModelFile(const TrainConfig& config, Network* net,
                         std::vector<std::string>* trained_heads) {
  if (config.init_from().empty()) {
    if (!config.init_heads()) return Status::Ok();
    return Status::InvalidArgument(
        "train config field 'init_heads': set, but 'init_from' is empty; expected a model file");
  }
  std::unique_ptr<Network> source;
  proto::ModelFile source_file;
  PN4D_RETURN_IF_ERROR(LoadNetwork(config.init_from(), &source, &source_file)
                           .WithContext("train config field 'init_from'"));
  const int encoder_tensors = net->params().CopyFrom(source->params(), "extractor.") +
                              net->params().CopyFrom(source->params(), "temporal.");
  if (encoder_tensors == 0) {
    return Status::InvalidArgument("train config field 'init_from': '" + config.init_from() +
                                   "' shares no extractor or temporal tensor with this model");
  }
  std::fprintf(stderr, "init: %d encoder tensors from %s\n", encoder_tensors,
               config.init_from().c_str());
  if (!config.init_heads()) return Status::Ok();
  const int head_tensors = net->params().CopyFrom(source->params(), "heads.");
  if (head_tensors == 0) {
    return Status::InvalidArgument(
        "train config field 'init_heads': '" + config.init_from() +
        "' has no head tensor of this model's task and shape; expected a model trained "
        "for the same task and classes");
  }
  std::fprintf(stderr, "init: %d head tensors from %s\n", head_tensors, config.init_from().c_str());
  if (source_file.metadata().trained()) {
    const auto& untrained = source_file.metadata().untrained_heads();
    for (const std::string& head : HeadNames(source_file.config())) {
      if (std::find(untrained.begin(), untrained.end(), head) == untrained.end()) {
        trained_heads->push_back(head);
      }
    }
  }
  return Status::Ok();
}

// The heads of `model` that neither this run's task nor the heads it
// starts from (`init_trained`) trained.
std::vector<std::string> UntrainedHeads(const ModelConfig& model, Task task, bool pretrain,
                                        const std::vector<std::string>& init_trained) {
  std::string task_head;
  if (!pretrain) {
    task_head = task == proto::TrainConfig::TASK_SEMANTIC_SEGMENTATION ? "sem_seg"
                : task == proto::TrainConfig::TASK_ACTION_RECOGNITION  ? "action_rec"
                                                                       : "action_seg";
  }
  std::vector<std::string> out;
  for (const std::string& head : HeadNames(model)) {
    if (head == task_head) continue;
    if (std::find(init_trained.begin(), init_trained.end(), head) != init_trained.end()) continue;
    out.push_back(head);
  }
  return out;
}

// The network (and 4DMAP's decoder), seeded by the config, and where it
// starts from.
Status BuildNetwork(TrainingRun* run) {
  const TrainConfig& config = run->config;
  run->net = std::make_unique<Network>(run->model, config.seed());
  std::vector<std::string> init_trained;
  PN4D_RETURN_IF_ERROR(InitFromModelFile(config, run->net.get(), &init_trained));
  run->untrained_heads = UntrainedHeads(run->model, run->task, run->pretrain, init_trained);
  if (run->pretrain) {
    run->pretraining =
        std::make_unique<MaskedPretraining>(run->model, config.pretrain(), config.seed() + 1);
  }
  std::fprintf(stderr, "model: %s, layers '%s', %s, %lld parameters\n", run->model.name().c_str(),
               run->model.layers().c_str(), run->net->bidirectional() ? "offline" : "online",
               static_cast<long long>(run->net->params().ParameterCount()));
  return Status::Ok();
}

// Indices into the training split, sorted.
std::vector<int64_t> LabelledEpisodes(const TrainConfig& config, size_t train_episodes,
                                      bool pretrain) {
  // Few-label runs: only the first label_fraction of a fixed shuffle keep labels.
  std::vector<int64_t> labelled(train_episodes);
  std::iota(labelled.begin(), labelled.end(), 0);
  std::shuffle(labelled.begin(), labelled.end(), std::mt19937_64(config.seed() ^ 0x5eed));
  if (!pretrain && config.data().label_fraction() > 0) {
    labelled.resize(std::max<size_t>(
        1, static_cast<size_t>(std::llround(config.data().label_fraction() * labelled.size()))));
  }
  std::sort(labelled.begin(), labelled.end());
  return labelled;
}

// AdamW over the network's and the decoder's parameters, and the weight
// average beside it.
void BuildOptimizer(TrainingRun* run) {
  const proto::OptimConfig& optim = run->config.optim();
  run->parameters = run->net->params().Parameters();
  if (run->pretraining) {
    for (const at::Tensor& t : run->pretraining->params().Parameters()) {
      run->parameters.push_back(t);
    }
  }
  run->optimizer = std::make_unique<torch::optim::AdamW>(run->parameters,
                                                         torch::optim::AdamWOptions(optim.lr())
                                                             .betas({optim.beta1(), optim.beta2()})
                                                             .weight_decay(optim.weight_decay()));
  if (optim.ema_decay() > 0) {
    run->average = std::make_unique<WeightAverage>(run->net->params(), optim.ema_decay());
    std::fprintf(stderr, "weight average: decay %g (validated and exported)\n", optim.ema_decay());
  }
}

Status ResumeIfAsked(const RunRequest& request, TrainingRun* run) {
  if (!request.resume || !fs::exists(run->checkpoint_path)) return Status::Ok();
  PN4D_RETURN_IF_ERROR(LoadCheckpoint(run->checkpoint_path, &run->net->params(),
                                      run->pretraining ? &run->pretraining->params() : nullptr,
                                      run->average ? &run->average->mutable_average() : nullptr,
                                      *run->optimizer, &run->progress));
  std::fprintf(stderr, "resume: %s at epoch %d\n", run->checkpoint_path.c_str(),
               run->progress.next_epoch + 1);
  return Status::Ok();
}

// Validation batches take these too, without augmentation.
BatchOptions TrainingBatchOptions(const TrainConfig& config, const ModelConfig& model) {
  BatchOptions options;
  options.num_points = model.num_points();
  options.clip_frames = config.optim().clip_frames();
  options.augment = config.data().augment();
  options.augment_options = AugmentOptionsOf(config.data().augmentation());
  if (options.augment) {
    const datasets::AugmentOptions& augment = options.augment_options;
    std::fprintf(stderr,
                 "augment: flip %.2f, jitter sigma %.3g m (clip %.3g m), scale %.2f..%.2f\n",
                 augment.flip_probability, augment.jitter_sigma, augment.jitter_clip,
                 augment.scale_min, augment.scale_max);
    if (augment.time_warp_max > 0) {
      std::fprintf(stderr, "time warp: speed %.2f..%.2f, local variation exp(+-%.2f)\n",
                   augment.time_warp_min, augment.time_warp_max, augment.time_warp_variation);
    }
  }
  return options;
}

// The cross-entropy's per-class weights from the labelled episodes' label
// counts; undefined (unweighted) without optim.class_weight_power.
at::Tensor TaskClassWeights(const TrainingRun& run) {
  const double power = run.config.optim().class_weight_power();
  if (run.pretrain || power <= 0) return at::Tensor();
  // The labels the task learns, counted up to the head's width so that
  // the weights always match the logits.
  LabelKind kind = LabelKind::kFrame;
  int classes = run.model.heads().action_seg_classes();
  if (run.task == proto::TrainConfig::TASK_SEMANTIC_SEGMENTATION) {
    kind = LabelKind::kPoint;
    classes = run.model.heads().sem_seg_classes();
  } else if (run.task == proto::TrainConfig::TASK_ACTION_RECOGNITION) {
    kind = LabelKind::kClip;
    classes = run.model.heads().action_rec_classes();
  }
  const std::vector<double> weights =
      ClassWeights(CountLabels(run.data.train, run.labelled, kind, classes), power);
  at::Tensor class_weights;
  if (!weights.empty()) class_weights = at::tensor(weights, at::kDouble).to(at::kFloat);
  std::string text;
  for (double w : weights) text += (text.empty() ? "" : " ") + FormatNumber("%.2f", w);
  std::fprintf(stderr, "class weights (power %g): %s\n", power, text.c_str());
  return class_weights;
}

// Config, data, network, optimiser, the resumed checkpoint, the log, the
// schedule and what every batch needs.
Status SetUpRun(const RunRequest& request, TrainingRun* run) {
  TrainConfig& config = run->config;
  PN4D_RETURN_IF_ERROR(LoadTrainConfig(request.config_path, &config));
  run->task = config.task();
  run->pretrain = run->task == proto::TrainConfig::TASK_PRETRAIN_4DMAP;
  SetComputeThreads(config.threads());
  PN4D_RETURN_IF_ERROR(WriteRunFolder(request.out_dir, config));

  ModelConfig preset;
  PN4D_RETURN_IF_ERROR(
      LoadPreset(config.model(), &preset).WithContext("train config field 'model'"));
  PN4D_RETURN_IF_ERROR(LoadData(config, preset.num_points(), request.quiet, &run->data));
  PN4D_RETURN_IF_ERROR(ResolveModelConfig(config, run->data.action_classes, run->data.clip_classes,
                                          run->data.point_classes, &run->model));
  PN4D_RETURN_IF_ERROR(BuildNetwork(run));
  std::fprintf(stderr, "threads: %d, OpenMP wait policy %s\n", std::max(1, config.threads()),
               OpenMpWaitPolicy());
  run->labelled = LabelledEpisodes(config, run->data.train.size(), run->pretrain);

  BuildOptimizer(run);
  run->checkpoint_path = request.out_dir + "/checkpoint.pt";
  PN4D_RETURN_IF_ERROR(ResumeIfAsked(request, run));
  run->metric_name = SelectionMetricName(run->task);
  PN4D_RETURN_IF_ERROR(
      RunLog::Open(request.out_dir,
                   {"epoch", "lr", "train_loss", "train_acc", "val_loss", "val_acc", "val_edit",
                    "val_f1@50", "val_point_miou", "val_clip_acc", "seconds"},
                   request.resume, run->progress.next_epoch + 1, &run->log));

  const proto::OptimConfig& optim = config.optim();
  run->batch_size = std::min<int64_t>(optim.batch_size(), run->labelled.size());
  run->steps_per_epoch =
      EpochBatchCount(run->data.train, run->labelled, run->batch_size, optim.clip_frames());
  if (run->steps_per_epoch == 0) {
    return Status::InvalidArgument(
        "optim.batch_size: " + std::to_string(run->batch_size) +
        " episodes of one length are needed for a batch (a batch never mixes lengths), and no "
        "training length has that many; lower batch_size or add training episodes");
  }
  run->schedule = {optim.lr(), optim.min_lr(),
                   std::llround(optim.warmup_epochs() * run->steps_per_epoch),
                   optim.epochs() * run->steps_per_epoch};
  run->batch_options = TrainingBatchOptions(config, run->model);
  run->class_weights = TaskClassWeights(*run);
  return Status::Ok();
}

// What an epoch's training steps add up to, for its progress bar and log row.
struct EpochTotals {
  double loss_sum = 0;
  double accuracy_sum = 0;
  double lr = 0;  // the last step's
};

void SetLearningRate(double lr, torch::optim::Optimizer* optimizer) {
  for (auto& group : optimizer->param_groups()) {
    static_cast<torch::optim::AdamWOptions&>(group.options()).lr(lr);
  }
}

// 4DMAP's loss under a mask drawn from `step_seed`, or the supervised loss
// (which sets `*accuracy`).
at::Tensor TrainingLoss(const TrainingRun& run, const Batch& batch, uint64_t step_seed,
                        double* accuracy) {
  if (!run.pretrain) {
    return SupervisedLoss(*run.net, batch, run.task, run.class_weights, run.config.optim(),
                          accuracy);
  }
  const MaskedPretraining& pretraining = *run.pretraining;
  return pretraining.Loss(
      *run.net, batch.points,
      pretraining.DrawMask(batch.points.size(0), batch.points.size(1), step_seed), true);
}

Status DivergedError(double loss, int epoch, int64_t step, double lr,
                     const std::string& checkpoint_path) {
  return Status::InvalidArgument(
      "training diverged: loss is " + FormatNumber("%g", loss) + " at epoch " +
      std::to_string(epoch + 1) + " step " + std::to_string(step + 1) + " (lr " +
      FormatNumber("%.3g", lr) + "); stopped without saving. The last good checkpoint is " +
      (fs::exists(checkpoint_path) ? checkpoint_path : std::string("none (first epoch)")) +
      "; lower optim.lr or set optim.grad_clip, then --resume");
}

// The optimiser steps of 0-based `epoch`, over the labelled episodes in an
// order drawn from the seed and the epoch.
Status TrainEpoch(const RunRequest& request, int epoch, TrainingRun* run, ProgressBar* bar,
                  EpochTotals* totals) {
  const TrainConfig& config = run->config;
  std::vector<int64_t> order = run->labelled;
  std::shuffle(order.begin(), order.end(), std::mt19937_64(config.seed() * 1000003 + epoch));
  const std::vector<std::vector<int64_t>> batches =
      EpochBatches(run->data.train, order, run->batch_size, config.optim().clip_frames());
  for (int64_t step = 0; step < run->steps_per_epoch; ++step) {
    const int64_t global_step = epoch * run->steps_per_epoch + step;
    totals->lr = LearningRate(run->schedule, global_step);
    SetLearningRate(totals->lr, run->optimizer.get());
    const std::vector<int64_t>& batch_episodes = batches[step];
    const uint64_t step_seed = config.seed() * 0x9e3779b97f4a7c15ull + global_step;
    Batch batch;
    PN4D_RETURN_IF_ERROR(
        MakeBatch(run->data.train, batch_episodes, run->batch_options, step_seed, &batch));
    double accuracy = 0;
    at::Tensor loss = TrainingLoss(*run, batch, step_seed, &accuracy);
    const double loss_value = loss.item<double>();
    if (!std::isfinite(loss_value)) {
      if (!request.quiet) bar->Finish("loss " + FormatNumber("%.4g", loss_value));
      return DivergedError(loss_value, epoch, step, totals->lr, run->checkpoint_path);
    }
    run->optimizer->zero_grad();
    loss.backward();
    if (config.optim().grad_clip() > 0) ClipGradNorm(run->parameters, config.optim().grad_clip());
    run->optimizer->step();
    if (run->average) run->average->Update(run->net->params(), global_step);
    totals->loss_sum += loss_value;
    totals->accuracy_sum += accuracy;
    if (!request.quiet) {
      const int64_t steps_done = step + 1;
      std::string figures = "loss " + FormatNumber("%.4f", totals->loss_sum / steps_done);
      if (!run->pretrain) {
        figures += " acc " + FormatNumber("%.1f%%", 100 * totals->accuracy_sum / steps_done);
      }
      bar->Update(steps_done, figures + " lr " + FormatNumber("%.2e", totals->lr));
    }
  }
  return Status::Ok();
}

// A validation pass of the network's current weights.
struct Validation {
  double loss = 0;
  datasets::MetricsReport report;  // empty for 4DMAP
  double metric = 0;               // higher is better; 4DMAP's is -loss
};

// 4DMAP's validation loss: one unaugmented episode per batch, its crop,
// subsampling and mask drawn from seeds that do not change with the epoch, so
// that the epochs' losses compare.
Status MaskedValidationLoss(const TrainingRun& run, double* loss) {
  at::NoGradGuard no_grad;
  BatchOptions options = run.batch_options;
  options.augment = false;
  double sum = 0;
  for (size_t i = 0; i < run.data.val.size(); ++i) {
    Batch batch;
    PN4D_RETURN_IF_ERROR(MakeBatch(run.data.val, {static_cast<int64_t>(i)}, options, i, &batch));
    sum += run.pretraining
               ->Loss(*run.net, batch.points,
                      run.pretraining->DrawMask(1, batch.points.size(1), 77 + i), false)
               .item<double>();
  }
  *loss = sum / std::max<size_t>(1, run.data.val.size());
  return Status::Ok();
}

Status Validate(const TrainingRun& run, Validation* validation) {
  if (run.pretrain) {
    PN4D_RETURN_IF_ERROR(MaskedValidationLoss(run, &validation->loss));
    validation->metric = -validation->loss;
    return Status::Ok();
  }
  EvalResult result;
  PN4D_RETURN_IF_ERROR(
      EvaluateNetwork(*run.net, run.data.val, run.task, &result).WithContext("validation"));
  validation->report = result.report;
  validation->loss = result.loss;
  validation->metric = SelectionMetric(validation->report, run.task);
  return Status::Ok();
}

// best.pn4d: the weights just validated, with their validation metrics.
Status ExportBestEpoch(const RunRequest& request, const TrainingRun& run, int epoch,
                       const datasets::MetricsReport& report) {
  ExportInfo info;
  info.action_classes = run.data.classes.action;
  info.clip_classes = run.data.classes.clip;
  info.point_classes = run.data.classes.point;
  info.dataset = run.data.description;
  info.command = request.command;
  info.metrics = MetricsMap(report, run.task);
  info.metrics["epoch"] = epoch + 1;
  info.notes = "validation metrics at the best epoch";
  info.untrained_heads = run.untrained_heads;
  info.frame_rate_hz = run.data.frame_rate_hz;
  return ExportModel(*run.net, info, request.out_dir + "/best.pn4d");
}

// Validates 0-based `epoch`, logs its row, exports it when it is the best
// so far, and checkpoints the run. `start`: when the epoch began.
Status ValidateAndSave(const RunRequest& request, int epoch,
                       std::chrono::steady_clock::time_point start, const EpochTotals& totals,
                       ProgressBar* bar, TrainingRun* run) {
  // Validation, of the weight average when there is one: the raw weights
  // step aside until the checkpoint is written.
  ParamStore raw;
  if (run->average) {
    raw = run->net->params().Clone();
    run->net->params().CopyFrom(run->average->average(), "");
  }
  Validation validation;
  PN4D_RETURN_IF_ERROR(Validate(*run, &validation));
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const double train_loss = totals.loss_sum / run->steps_per_epoch;
  if (!request.quiet) {
    bar->Finish("loss " + FormatNumber("%.4f", train_loss) + " | val loss " +
                FormatNumber("%.4f", validation.loss) +
                (run->pretrain
                     ? std::string()
                     : " " + run->metric_name + " " + FormatNumber("%.2f", validation.metric)));
  }
  const datasets::MetricsReport& report = validation.report;
  PN4D_RETURN_IF_ERROR(run->log.Append(
      {double(epoch + 1), totals.lr, train_loss, 100 * totals.accuracy_sum / run->steps_per_epoch,
       validation.loss, report.frame_accuracy, report.edit, report.f1_50, report.point_miou,
       report.clip_accuracy, seconds}));
  // A plot that fails (no gnuplot) says so once per run, not every epoch.
  Status plot = run->log.Plot(run->metric_name);
  if (!plot.ok() && !run->plot_failure_reported) {
    std::fprintf(stderr, "%s\n", plot.message().c_str());
    run->plot_failure_reported = true;
  }
  if (validation.metric > run->progress.best_metric) {
    run->progress.best_metric = validation.metric;
    run->progress.best_epoch = epoch + 1;
    PN4D_RETURN_IF_ERROR(ExportBestEpoch(request, *run, epoch, report));
  }
  if (run->average) run->net->params().CopyFrom(raw, "");
  run->progress.next_epoch = epoch + 1;
  return SaveCheckpoint(run->checkpoint_path, run->net->params(),
                        run->pretraining ? &run->pretraining->params() : nullptr,
                        run->average ? &run->average->average() : nullptr, *run->optimizer,
                        run->progress);
}

Status RunEpoch(const RunRequest& request, int epoch, TrainingRun* run) {
  const auto start = std::chrono::steady_clock::now();
  ProgressBar bar(
      "epoch " + std::to_string(epoch + 1) + "/" + std::to_string(run->config.optim().epochs()),
      run->steps_per_epoch);
  EpochTotals totals;
  PN4D_RETURN_IF_ERROR(TrainEpoch(request, epoch, run, &bar, &totals));
  return ValidateAndSave(request, epoch, start, totals, &bar, run);
}

// After the last epoch: encoder.pn4d for 4DMAP, otherwise model.pn4d with
// the engine's metrics on the test split.
Status FinishRun(const RunRequest& request, const TrainingRun& run) {
  std::fprintf(stderr, "best %s %.4g at epoch %d\n", run.metric_name.c_str(),
               run.pretrain ? -run.progress.best_metric : run.progress.best_metric,
               run.progress.best_epoch);
  if (!run.pretrain) {
    return ExportRun(request.out_dir, request.out_dir + "/model.pn4d", request.command,
                     run.config.threads());
  }
  // The encoder, for fine-tuning with init_from; its heads are untrained.
  std::error_code ec;
  fs::copy_file(request.out_dir + "/best.pn4d", request.out_dir + "/encoder.pn4d",
                fs::copy_options::overwrite_existing, ec);
  if (ec) return Status::IoError("cannot write encoder.pn4d: " + ec.message());
  std::fprintf(stderr, "wrote %s/encoder.pn4d\n", request.out_dir.c_str());
  return Status::Ok();
}

}  // namespace

Status RunTraining(const RunRequest& request) {
  TrainingRun run;
  PN4D_RETURN_IF_ERROR(SetUpRun(request, &run));
  for (int epoch = run.progress.next_epoch; epoch < run.config.optim().epochs(); ++epoch) {
    PN4D_RETURN_IF_ERROR(RunEpoch(request, epoch, &run));
  }
  return FinishRun(request, run);
}

namespace {

// Replaces the weights of `file` (best.pn4d: same config, names, classes)
// with the checkpoint's (its weight average's when it has one: the weights
// that validation scored), and its epoch with the checkpoint's.
Status TakeCheckpointWeights(const std::string& path, proto::ModelFile* file) {
  try {
    torch::serialize::InputArchive archive;
    archive.load_from(path);
    const std::string prefix =
        file->tensors_size() > 0 && HoldsAverage(archive, file->tensors(0).name()) ? "ema/"
                                                                                   : "net/";
    for (proto::Tensor& t : *file->mutable_tensors()) {
      at::Tensor value;
      archive.read(prefix + t.name(), value, true);
      value = value.to(at::kFloat).contiguous();
      if (value.sizes().vec() != std::vector<int64_t>(t.shape().begin(), t.shape().end())) {
        return Status::Corrupt("checkpoint '" + path + "': tensor '" + t.name() + "' has shape " +
                               ShapeString(value.sizes().vec()) + ", the model file expects " +
                               ShapeString({t.shape().begin(), t.shape().end()}));
      }
      t.set_data(value.data_ptr<float>(), sizeof(float) * value.numel());
    }
    at::Tensor next_epoch;
    archive.read("next_epoch", next_epoch, true);
    (*file->mutable_metadata()->mutable_metrics())["epoch"] =
        static_cast<double>(next_epoch.item<int64_t>());
  } catch (const std::exception& e) {
    return Status::Corrupt("checkpoint '" + path + "' cannot be exported: " + e.what());
  }
  return Status::Ok();
}

}  // namespace

Status ExportRun(const std::string& run_dir, const std::string& out_path,
                 const std::string& command, int threads, const std::string& notes,
                 ExportWeights weights) {
  TrainConfig config;
  PN4D_RETURN_IF_ERROR(ParseTrainConfig(ReadFile(run_dir + "/config.textproto"),
                                        run_dir + "/config.textproto", &config));
  proto::ModelFile file;
  PN4D_RETURN_IF_ERROR(ReadModelFile(run_dir + "/best.pn4d", &file));
  const bool last = weights == ExportWeights::kLast;
  if (last) PN4D_RETURN_IF_ERROR(TakeCheckpointWeights(run_dir + "/checkpoint.pt", &file));
  std::unique_ptr<Model> engine;
  PN4D_RETURN_IF_ERROR(Model::FromModelFile(file, &engine).WithContext(run_dir + "/best.pn4d"));
  DataSplits data;
  PN4D_RETURN_IF_ERROR(LoadSplits(config.data(), file.config().num_points(), threads, {}, &data));
  const bool has_test = !data.test.empty();
  datasets::MetricsReport report;
  PN4D_RETURN_IF_ERROR(
      EvaluateEngine(*engine, has_test ? data.test : data.val, config.task(), threads, &report));
  auto* meta = file.mutable_metadata();
  const double epoch = meta->metrics().count("epoch") ? meta->metrics().at("epoch") : 0;
  meta->clear_metrics();
  for (const auto& [k, v] : MetricsMap(report, config.task())) (*meta->mutable_metrics())[k] = v;
  (*meta->mutable_metrics())["epoch"] = epoch;
  meta->set_notes(std::string("metrics: the engine on the ") + (has_test ? "test" : "validation") +
                  " split (" + data.description + "); weights: " +
                  (last ? "the last epoch (checkpoint.pt)" : "the best validation epoch") +
                  "; remake: " + meta->command() + (notes.empty() ? std::string() : "; " + notes));
  if (!command.empty()) meta->set_command(command);
  PN4D_RETURN_IF_ERROR(WriteModelFile(out_path, file));
  std::fprintf(stderr, "wrote %s (%s split):\n%s", out_path.c_str(),
               has_test ? "test" : "validation", report.ToMarkdown().c_str());
  return Status::Ok();
}

}  // namespace pn4d::train
