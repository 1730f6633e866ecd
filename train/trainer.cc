#include "train/trainer.h"

#include <ATen/ATen.h>
#include <ATen/Parallel.h>
#include <google/protobuf/text_format.h>
#include <torch/optim/adamw.h>
#include <torch/serialize.h>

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
// `class_weights` (undefined = unweighted) weights the cross-entropy per class.
at::Tensor SupervisedLoss(const Network& net, const Batch& batch, Task task,
                          const at::Tensor& class_weights, double* accuracy) {
  const bool points = task == proto::TrainConfig::TASK_SEMANTIC_SEGMENTATION;
  Network::Frames f = net.Extract(batch.points, true, points);
  at::Tensor h = net.Temporal(f.features);
  at::Tensor logits, labels;
  if (task == proto::TrainConfig::TASK_ACTION_RECOGNITION) {
    logits = net.ActionRecLogits(h, false);
    labels = batch.clip_labels;
  } else if (points) {
    logits = net.SemSegLogits(f, h, true);
    logits = logits.reshape({-1, logits.size(-1)});
    labels = batch.point_labels.reshape({-1});
  } else {
    logits = net.ActionSegLogits(h);
    logits = logits.reshape({-1, logits.size(-1)});
    labels = batch.frame_labels.reshape({-1});
  }
  *accuracy = logits.detach().argmax(1).eq(labels).to(at::kDouble).mean().item<double>();
  return at::cross_entropy_loss(logits, labels, class_weights);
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

}  // namespace

Status RunTraining(const RunRequest& req) {
  TrainConfig config;
  PN4D_RETURN_IF_ERROR(LoadTrainConfig(req.config_path, &config));
  const Task task = config.task();
  const bool pretrain = task == proto::TrainConfig::TASK_PRETRAIN_4DMAP;
  SetComputeThreads(config.threads());
  std::error_code ec;
  fs::create_directories(req.out_dir, ec);
  if (ec)
    return Status::IoError("cannot create output folder '" + req.out_dir + "': " + ec.message());
  {
    std::string text;
    google::protobuf::TextFormat::PrintToString(config, &text);
    std::ofstream(req.out_dir + "/config.textproto") << text;
  }

  ModelConfig preset;
  PN4D_RETURN_IF_ERROR(
      LoadPreset(config.model(), &preset).WithContext("train config field 'model'"));
  DataSplits data;
  {
    std::unique_ptr<ProgressBar> bar;
    PN4D_RETURN_IF_ERROR(LoadSplits(
        config.data(), preset.num_points(), config.threads(),
        [&](int64_t done, int64_t total) {
          if (req.quiet) return;
          if (!bar) bar = std::make_unique<ProgressBar>("data", total);
          bar->Update(done, "episodes");
        },
        &data));
    if (bar) bar->Finish("episodes");
  }
  std::fprintf(stderr, "data: %s\n", data.description.c_str());
  ModelConfig model;
  PN4D_RETURN_IF_ERROR(ResolveModelConfig(config, data.action_classes, data.clip_classes,
                                          data.point_classes, &model));
  Network net(model, config.seed());
  if (!config.init_from().empty()) {
    std::unique_ptr<Network> init;
    PN4D_RETURN_IF_ERROR(LoadNetwork(config.init_from(), &init, nullptr)
                             .WithContext("train config field 'init_from'"));
    const int copied = net.params().CopyFrom(init->params(), "extractor.") +
                       net.params().CopyFrom(init->params(), "temporal.");
    if (copied == 0) {
      return Status::InvalidArgument("train config field 'init_from': '" + config.init_from() +
                                     "' shares no extractor or temporal tensor with this model");
    }
    std::fprintf(stderr, "init: %d encoder tensors from %s\n", copied, config.init_from().c_str());
    if (config.init_heads()) {
      const int heads = net.params().CopyFrom(init->params(), "heads.");
      if (heads == 0) {
        return Status::InvalidArgument(
            "train config field 'init_heads': '" + config.init_from() +
            "' has no head tensor of this model's task and shape; expected a model trained "
            "for the same task and classes");
      }
      std::fprintf(stderr, "init: %d head tensors from %s\n", heads, config.init_from().c_str());
    }
  } else if (config.init_heads()) {
    return Status::InvalidArgument(
        "train config field 'init_heads': set, but 'init_from' is empty; expected a model file");
  }
  std::unique_ptr<MaskedPretraining> mapre;
  if (pretrain) {
    mapre = std::make_unique<MaskedPretraining>(model, config.pretrain(), config.seed() + 1);
  }
  std::fprintf(stderr, "model: %s, layers '%s', %s, %lld parameters\n", model.name().c_str(),
               model.layers().c_str(), net.bidirectional() ? "offline" : "online",
               static_cast<long long>(net.params().ParameterCount()));
  std::fprintf(stderr, "threads: %d, OpenMP wait policy %s\n", std::max(1, config.threads()),
               OpenMpWaitPolicy());

  // Few-label runs: only the first label_fraction of a fixed shuffle keep labels.
  std::vector<int64_t> labelled(data.train.size());
  std::iota(labelled.begin(), labelled.end(), 0);
  std::shuffle(labelled.begin(), labelled.end(), std::mt19937_64(config.seed() ^ 0x5eed));
  if (!pretrain && config.data().label_fraction() > 0) {
    labelled.resize(std::max<size_t>(
        1, static_cast<size_t>(std::llround(config.data().label_fraction() * labelled.size()))));
  }
  std::sort(labelled.begin(), labelled.end());

  std::vector<at::Tensor> parameters = net.params().Parameters();
  if (mapre) {
    for (const at::Tensor& t : mapre->params().Parameters()) parameters.push_back(t);
  }
  const auto& o = config.optim();
  torch::optim::AdamW optimizer(parameters, torch::optim::AdamWOptions(o.lr())
                                                .betas({o.beta1(), o.beta2()})
                                                .weight_decay(o.weight_decay()));

  std::unique_ptr<WeightAverage> average;
  if (o.ema_decay() > 0) {
    average = std::make_unique<WeightAverage>(net.params(), o.ema_decay());
    std::fprintf(stderr, "weight average: decay %g (validated and exported)\n", o.ema_decay());
  }
  const std::string checkpoint = req.out_dir + "/checkpoint.pt";
  CheckpointState state;
  if (req.resume && fs::exists(checkpoint)) {
    PN4D_RETURN_IF_ERROR(
        LoadCheckpoint(checkpoint, &net.params(), mapre ? &mapre->params() : nullptr,
                       average ? &average->mutable_average() : nullptr, optimizer, &state));
    std::fprintf(stderr, "resume: %s at epoch %d\n", checkpoint.c_str(), state.next_epoch + 1);
  }
  const std::string metric_name = SelectionMetricName(task);
  RunLog log;
  PN4D_RETURN_IF_ERROR(
      RunLog::Open(req.out_dir,
                   {"epoch", "lr", "train_loss", "train_acc", "val_loss", "val_acc", "val_edit",
                    "val_f1@50", "val_point_miou", "val_clip_acc", "seconds"},
                   req.resume, state.next_epoch + 1, &log));

  const int64_t batch_size = std::min<int64_t>(o.batch_size(), labelled.size());
  const int64_t steps_per_epoch = std::max<int64_t>(1, labelled.size() / batch_size);
  Schedule schedule{o.lr(), o.min_lr(), std::llround(o.warmup_epochs() * steps_per_epoch),
                    o.epochs() * steps_per_epoch};
  BatchOptions bo;
  bo.num_points = model.num_points();
  bo.clip_frames = o.clip_frames();
  bo.augment = config.data().augment();
  bo.augment_options = AugmentOptionsOf(config.data().augmentation());
  if (bo.augment) {
    const datasets::AugmentOptions& a = bo.augment_options;
    std::fprintf(stderr,
                 "augment: flip %.2f, jitter sigma %.3g m (clip %.3g m), scale %.2f..%.2f\n",
                 a.flip_probability, a.jitter_sigma, a.jitter_clip, a.scale_min, a.scale_max);
  }
  at::Tensor class_weights;
  if (!pretrain && o.class_weight_power() > 0) {
    // The labels the task learns, counted up to the head's width so that
    // the weights always match the logits.
    LabelKind kind = LabelKind::kFrame;
    int classes = model.heads().action_seg_classes();
    if (task == proto::TrainConfig::TASK_SEMANTIC_SEGMENTATION) {
      kind = LabelKind::kPoint;
      classes = model.heads().sem_seg_classes();
    } else if (task == proto::TrainConfig::TASK_ACTION_RECOGNITION) {
      kind = LabelKind::kClip;
      classes = model.heads().action_rec_classes();
    }
    const std::vector<double> w =
        ClassWeights(CountLabels(data.train, labelled, kind, classes), o.class_weight_power());
    if (!w.empty()) class_weights = at::tensor(w, at::kDouble).to(at::kFloat);
    std::string text;
    for (double v : w) text += (text.empty() ? "" : " ") + FormatNumber("%.2f", v);
    std::fprintf(stderr, "class weights (power %g): %s\n", o.class_weight_power(), text.c_str());
  }

  for (int epoch = state.next_epoch; epoch < o.epochs(); ++epoch) {
    const auto start = std::chrono::steady_clock::now();
    std::vector<int64_t> order = labelled;
    std::shuffle(order.begin(), order.end(), std::mt19937_64(config.seed() * 1000003 + epoch));
    ProgressBar bar("epoch " + std::to_string(epoch + 1) + "/" + std::to_string(o.epochs()),
                    steps_per_epoch);
    double loss_sum = 0, acc_sum = 0, lr = 0;
    for (int64_t s = 0; s < steps_per_epoch; ++s) {
      const int64_t global_step = epoch * steps_per_epoch + s;
      lr = LearningRate(schedule, global_step);
      for (auto& group : optimizer.param_groups()) {
        static_cast<torch::optim::AdamWOptions&>(group.options()).lr(lr);
      }
      std::vector<int64_t> idx(order.begin() + s * batch_size,
                               order.begin() + (s + 1) * batch_size);
      const uint64_t step_seed = config.seed() * 0x9e3779b97f4a7c15ull + global_step;
      Batch batch;
      PN4D_RETURN_IF_ERROR(MakeBatch(data.train, idx, bo, step_seed, &batch));
      double acc = 0;
      at::Tensor loss =
          pretrain
              ? mapre->Loss(net, batch.points,
                            mapre->DrawMask(batch.points.size(0), batch.points.size(1), step_seed),
                            true)
              : SupervisedLoss(net, batch, task, class_weights, &acc);
      const double value = loss.item<double>();
      if (!std::isfinite(value)) {
        if (!req.quiet) bar.Finish("loss " + FormatNumber("%.4g", value));
        return Status::InvalidArgument(
            "training diverged: loss is " + FormatNumber("%g", value) + " at epoch " +
            std::to_string(epoch + 1) + " step " + std::to_string(s + 1) + " (lr " +
            FormatNumber("%.3g", lr) + "); stopped without saving. The last good checkpoint is " +
            (fs::exists(checkpoint) ? checkpoint : std::string("none (first epoch)")) +
            "; lower optim.lr or set optim.grad_clip, then --resume");
      }
      optimizer.zero_grad();
      loss.backward();
      if (o.grad_clip() > 0) ClipGradNorm(parameters, o.grad_clip());
      optimizer.step();
      if (average) average->Update(net.params(), global_step);
      loss_sum += value;
      acc_sum += acc;
      if (!req.quiet) {
        std::string figures = "loss " + FormatNumber("%.4f", loss_sum / (s + 1));
        if (!pretrain) figures += " acc " + FormatNumber("%.1f%%", 100 * acc_sum / (s + 1));
        bar.Update(s + 1, figures + " lr " + FormatNumber("%.2e", lr));
      }
    }
    // Validation, of the weight average when there is one: the raw weights
    // step aside until the checkpoint is written.
    ParamStore raw;
    if (average) {
      raw = net.params().Clone();
      net.params().CopyFrom(average->average(), "");
    }
    double val_loss = 0;
    datasets::MetricsReport report;
    if (pretrain) {
      at::NoGradGuard no_grad;
      double sum = 0;
      for (size_t i = 0; i < data.val.size(); ++i) {
        Batch vb;
        BatchOptions vo = bo;
        vo.augment = false;
        PN4D_RETURN_IF_ERROR(MakeBatch(data.val, {static_cast<int64_t>(i)}, vo, i, &vb));
        sum += mapre->Loss(net, vb.points, mapre->DrawMask(1, vb.points.size(1), 77 + i), false)
                   .item<double>();
      }
      val_loss = sum / std::max<size_t>(1, data.val.size());
    } else {
      EvalResult r;
      PN4D_RETURN_IF_ERROR(EvaluateNetwork(net, data.val, task, &r).WithContext("validation"));
      report = r.report;
      val_loss = r.loss;
    }
    const double metric = pretrain ? -val_loss : SelectionMetric(report, task);
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (!req.quiet) {
      bar.Finish(
          "loss " + FormatNumber("%.4f", loss_sum / steps_per_epoch) + " | val loss " +
          FormatNumber("%.4f", val_loss) +
          (pretrain ? std::string() : " " + metric_name + " " + FormatNumber("%.2f", metric)));
    }
    PN4D_RETURN_IF_ERROR(
        log.Append({double(epoch + 1), lr, loss_sum / steps_per_epoch,
                    100 * acc_sum / steps_per_epoch, val_loss, report.frame_accuracy, report.edit,
                    report.f1_50, report.point_miou, report.clip_accuracy, seconds}));
    Status plot = log.Plot(metric_name);
    if (!plot.ok() && epoch == state.next_epoch)
      std::fprintf(stderr, "%s\n", plot.message().c_str());
    ExportInfo info;
    info.action_classes = data.classes.action;
    info.clip_classes = data.classes.clip;
    info.point_classes = data.classes.point;
    info.dataset = data.description;
    info.command = req.command;
    if (metric > state.best_metric) {
      state.best_metric = metric;
      state.best_epoch = epoch + 1;
      info.metrics = MetricsMap(report, task);
      info.metrics["epoch"] = epoch + 1;
      info.notes = "validation metrics at the best epoch";
      PN4D_RETURN_IF_ERROR(ExportModel(net, info, req.out_dir + "/best.pn4d"));
    }
    if (average) net.params().CopyFrom(raw, "");
    state.next_epoch = epoch + 1;
    PN4D_RETURN_IF_ERROR(SaveCheckpoint(checkpoint, net.params(),
                                        mapre ? &mapre->params() : nullptr,
                                        average ? &average->average() : nullptr, optimizer, state));
  }
  std::fprintf(stderr, "best %s %.4g at epoch %d\n", metric_name.c_str(),
               pretrain ? -state.best_metric : state.best_metric, state.best_epoch);
  if (pretrain) {
    // The encoder, for fine-tuning with init_from; its heads are untrained.
    fs::copy_file(req.out_dir + "/best.pn4d", req.out_dir + "/encoder.pn4d",
                  fs::copy_options::overwrite_existing, ec);
    if (ec) return Status::IoError("cannot write encoder.pn4d: " + ec.message());
    std::fprintf(stderr, "wrote %s/encoder.pn4d\n", req.out_dir.c_str());
    return Status::Ok();
  }
  return ExportRun(req.out_dir, req.out_dir + "/model.pn4d", req.command, config.threads());
}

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
