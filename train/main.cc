// pn4d-train: trains PointNet4D with libtorch and exports the engine's model
// file. `train` runs a configuration (config/train/*.textproto), `export`
// writes a run's best weights with the engine's test-split metrics, `eval`
// scores any model file with the engine on a configuration's split.
#include <ATen/Parallel.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <memory>
#include <vector>

#include "common/data_path.h"
#include "common/process_memory.h"
#include "engine/model.h"
#include "engine/model_file.h"
#include "train/clip_head.h"
#include "train/dataset.h"
#include "train/evaluate.h"
#include "train/model_soup.h"
#include "train/runtime.h"
#include "train/trainer.h"

namespace {

std::string CommandLine(int argc, char** argv) {
  std::string s;
  for (int i = 0; i < argc; ++i) s += (i ? " " : "") + std::string(argv[i]);
  return s;
}

struct LatencyFigures {
  int64_t frames = 0;
  double median_ms = 0, p90_ms = 0;
};

// Per-frame engine time over up to 8 episodes: each online Step, or each
// offline Forward divided by its frames.
LatencyFigures MeasureLatency(const pn4d::Model& model,
                              const std::vector<pn4d::datasets::Episode>& episodes, int threads) {
  using Clock = std::chrono::steady_clock;
  std::vector<double> ms;
  pn4d::RunOptions opt;
  opt.threads = threads;
  for (size_t e = 0; e < std::min<size_t>(8, episodes.size()); ++e) {
    const auto& frames = episodes[e].frames;
    if (model.causal()) {
      pn4d::OnlineSession session = model.NewSession(0);
      for (const auto& f : frames) {
        pn4d::FrameOutput out;
        const auto t0 = Clock::now();
        if (!model.Step(&session, f.data(), static_cast<int>(f.rows()), {}, opt, &out).ok()) break;
        ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
      }
    } else {
      pn4d::SequenceOutput out;
      const auto t0 = Clock::now();
      if (!model.Forward(frames, {}, opt, &out, 0).ok()) continue;
      const double per = std::chrono::duration<double, std::milli>(Clock::now() - t0).count() /
                         static_cast<double>(frames.size());
      ms.insert(ms.end(), frames.size(), per);
    }
  }
  LatencyFigures f;
  f.frames = static_cast<int64_t>(ms.size());
  if (ms.empty()) return f;
  std::sort(ms.begin(), ms.end());
  f.median_ms = ms[ms.size() / 2];
  f.p90_ms = ms[std::min(ms.size() - 1, ms.size() * 9 / 10)];
  return f;
}

int Fail(const pn4d::Status& s) {
  std::fprintf(stderr, "pn4d-train: %s\n", s.ToString().c_str());
  return 1;
}

}  // namespace

int main(int argc, char** argv) {
  pn4d::train::RerunWithPassiveOpenMpWait(argv);
  pn4d::KeepFreedMemory();
  pn4d::train::UseCachingAllocator();
  CLI::App app{"pn4d-train: train PointNet4D (libtorch) and export the engine's model file"};
  app.require_subcommand(1);
  app.add_option_function<std::vector<std::string>>(
      "--data-dir", [](const std::vector<std::string>& dirs) { pn4d::SetDataDirs(dirs); },
      "Folder holding config/models/ (model presets), searched before $PN4D_DATA_PATH, the "
      "install prefix and the source tree (repeatable; before the subcommand)");

  pn4d::train::RunRequest run;
  auto* train = app.add_subcommand("train", "Run a training configuration (supervised or 4DMAP)");
  train->add_option("--config", run.config_path, "Training config (protobuf text format)")
      ->required()
      ->check(CLI::ExistingFile);
  train->add_option("--out", run.out_dir, "Run folder: checkpoints, log, curves, model files")
      ->required();
  train->add_flag("--resume", run.resume, "Continue from the run folder's checkpoint.pt");
  train->add_flag("--quiet", run.quiet, "No progress bar");

  std::string run_dir, out_path;
  int threads = 1;
  auto* exp = app.add_subcommand("export",
                                 "Write a run's best weights as an engine model file, "
                                 "with the engine's metrics on the test split");
  exp->add_option("--run", run_dir, "Run folder written by `pn4d-train train`")
      ->required()
      ->check(CLI::ExistingDirectory);
  exp->add_option("--out", out_path, "Model file to write")->required();
  std::string notes;
  exp->add_option("--notes", notes, "Text appended to the model file's notes");
  exp->add_option("--threads", threads, "Threads for data generation and the engine")
      ->check(CLI::PositiveNumber);
  std::string weights = "best";
  exp->add_option("--weights", weights,
                  "best: the best validation epoch (best.pn4d); last: the last finished epoch "
                  "(checkpoint.pt)")
      ->check(CLI::IsMember({"best", "last"}))
      ->capture_default_str();

  std::string model_path, config_path, split = "test";
  auto* eval = app.add_subcommand("eval", "Score a model file with the engine on a config's split");
  eval->add_option("--model", model_path, "Model file")->required()->check(CLI::ExistingFile);
  eval->add_option("--config", config_path, "Training config naming the data")
      ->required()
      ->check(CLI::ExistingFile);
  eval->add_option("--split", split, "Split to score")->check(CLI::IsMember({"val", "test"}));
  eval->add_option("--threads", threads, "Threads")->check(CLI::PositiveNumber);
  bool latency = false;
  eval->add_flag("--latency", latency,
                 "Also time the engine per frame (Step for online models, Forward / T offline)");

  std::string fit_model, fit_config, fit_out, fit_pool;
  auto* fit = app.add_subcommand(
      "fit-clip-head",
      "Fit a model file's clip (action recognition) head on its frozen network's pooled "
      "features over a config's training split, and score it on the test split");
  fit->add_option("--model", fit_model, "Model file with an action_rec head")
      ->required()
      ->check(CLI::ExistingFile);
  fit->add_option("--config", fit_config, "Training config naming the data")
      ->required()
      ->check(CLI::ExistingFile);
  fit->add_option("--out", fit_out, "Model file to write")->required();
  fit->add_option("--threads", threads, "Threads")->check(CLI::PositiveNumber);
  fit->add_option("--pool", fit_pool,
                  "How the head pools the features over time: mean, or mean-max (the mean and "
                  "the element-wise max); default: as the file has it");

  std::string meta_model, meta_out;
  std::vector<std::string> untrained_heads;
  double frame_rate_hz = -1;
  double label_margin = -1;
  auto* meta = app.add_subcommand("set-metadata",
                                  "Write a model file with its untrained heads, its frame rate or "
                                  "its label margin replaced");
  meta->add_option("--model", meta_model, "Model file")->required()->check(CLI::ExistingFile);
  meta->add_option("--out", meta_out, "Model file to write")->required();
  auto* untrained_option =
      meta->add_option("--untrained-heads", untrained_heads,
                       "Heads whose weights no training fitted (action_seg, action_rec, sem_seg; "
                       "'none' for none): the engine does not run them")
          ->delimiter(',');
  meta->add_option("--frame-rate-hz", frame_rate_hz,
                   "The frame rate of the training sequences (0 = unknown)")
      ->check(CLI::Range(0.0, 1000.0));
  meta->add_option("--label-margin", label_margin,
                   "A causal model's label hysteresis: a stream's label changes only to a class "
                   "this much more probable than the label it replaces (0 = every frame's arg "
                   "max; docs/design/engine.md)");

  std::vector<std::string> soup_models, soup_take;
  std::vector<double> soup_weights;
  std::string soup_out;
  auto* soup = app.add_subcommand(
      "average",
      "Write a model soup: the weighted average of the tensors of model files of one network "
      "fine-tuned from a common start (config, classes and metadata of the last)");
  soup->add_option("--model", soup_models, "Model files (at least 2)")
      ->required()
      ->check(CLI::ExistingFile);
  soup->add_option("--weights", soup_weights,
                   "One weight per model file, each > 0, summing to 1 (default: equal)")
      ->delimiter(',');
  soup->add_option("--take-from-last", soup_take,
                   "Tensor name prefixes the last file gives unaveraged (e.g. "
                   "heads.action_rec. for a clip head to refit)")
      ->delimiter(',');
  soup->add_option("--out", soup_out, "Model file to write")->required();

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  const std::string command = CommandLine(argc, argv);
  if (*train) {
    run.command = command;
    pn4d::Status s = pn4d::train::RunTraining(run);
    return s.ok() ? 0 : Fail(s);
  }
  if (*exp) {
    pn4d::train::SetComputeThreads(threads);
    pn4d::Status s = pn4d::train::ExportRun(
        run_dir, out_path, command, threads, notes,
        weights == "last" ? pn4d::train::ExportWeights::kLast : pn4d::train::ExportWeights::kBest);
    return s.ok() ? 0 : Fail(s);
  }
  if (*fit) {
    pn4d::Status s =
        pn4d::train::FitClipHeadCommand(fit_model, fit_config, fit_out, threads, fit_pool, command);
    return s.ok() ? 0 : Fail(s);
  }
  if (*soup) {
    std::vector<pn4d::proto::ModelFile> files(soup_models.size());
    for (size_t i = 0; i < files.size(); ++i) {
      pn4d::Status s = pn4d::ReadModelFile(soup_models[i], &files[i]);
      if (!s.ok()) return Fail(s);
    }
    if (soup_weights.empty()) soup_weights.assign(files.size(), 1.0 / files.size());
    pn4d::proto::ModelFile out;
    pn4d::Status s = pn4d::train::AverageModelFiles(files, soup_weights, soup_take, &out);
    if (s.ok()) {
      auto* m = out.mutable_metadata();
      m->clear_metrics();  // the last file's figures are not the soup's
      m->set_command(command);
      m->set_notes(m->notes() + "; model soup (metrics cleared): " + command);
      std::unique_ptr<pn4d::Model> check;
      s = pn4d::Model::FromModelFile(out, &check);
    }
    if (s.ok()) s = pn4d::WriteModelFile(soup_out, out);
    if (!s.ok()) return Fail(s);
    std::printf("wrote %s\n", soup_out.c_str());
    return 0;
  }
  if (*meta) {
    pn4d::proto::ModelFile file;
    pn4d::Status s = pn4d::ReadModelFile(meta_model, &file);
    if (!s.ok()) return Fail(s);
    if (untrained_option->count() > 0) {
      file.mutable_metadata()->clear_untrained_heads();
      for (const auto& head : untrained_heads) {
        if (head != "none") file.mutable_metadata()->add_untrained_heads(head);
      }
    }
    if (frame_rate_hz >= 0) file.mutable_metadata()->set_frame_rate_hz(frame_rate_hz);
    if (label_margin != -1) {
      // metadata.metrics stay the arg max's: the note says what changed.
      auto* m = file.mutable_metadata();
      m->set_label_margin(label_margin);
      m->set_notes(m->notes() + "; label margin " + std::to_string(label_margin) +
                   " (metrics above are the arg max's): " + command);
    }
    // The engine's checks, so that a wrong head name fails here, not at load.
    std::unique_ptr<pn4d::Model> check;
    s = pn4d::Model::FromModelFile(file, &check).WithContext(meta_model);
    if (s.ok()) s = pn4d::WriteModelFile(meta_out, file);
    if (!s.ok()) return Fail(s);
    std::printf("wrote %s\n", meta_out.c_str());
    return 0;
  }
  pn4d::train::TrainConfig config;
  pn4d::Status s = pn4d::train::LoadTrainConfig(config_path, &config);
  if (!s.ok()) return Fail(s);
  std::unique_ptr<pn4d::Model> model;
  s = pn4d::Model::Load(model_path, &model);
  if (!s.ok()) return Fail(s);
  pn4d::train::DataSplits data;
  s = pn4d::train::LoadSplits(config.data(), model->config().num_points(), threads, {}, &data);
  if (!s.ok()) return Fail(s);
  const auto& episodes = split == "val" ? data.val : data.test;
  if (episodes.empty())
    return Fail(pn4d::Status::InvalidArgument("split '" + split + "' is empty"));
  pn4d::datasets::MetricsReport report;
  s = pn4d::train::EvaluateEngine(*model, episodes, config.task(), threads, &report);
  if (!s.ok()) return Fail(s);
  std::printf("%s (%s split, %s)\n\n%s", model_path.c_str(), split.c_str(),
              data.description.c_str(), report.ToMarkdown().c_str());
  if (latency) {
    const LatencyFigures lat = MeasureLatency(*model, episodes, threads);
    std::printf(
        "\nengine latency per frame (%s, %d thread(s), %lld frames): median %.3f ms, p90 "
        "%.3f ms\n",
        model->causal() ? "Step" : "Forward / T", threads, static_cast<long long>(lat.frames),
        lat.median_ms, lat.p90_ms);
  }
  return 0;
}
