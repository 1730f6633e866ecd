// pn4d infer: runs a model over recorded sequences (HOI4D-layout HDF5) and
// prints the labels, per-frame timing and, where the file has ground truth,
// the action-segmentation metrics.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <sstream>

#include "cli/commands.h"
#include "common/data_path.h"
#include "common/format.h"
#include "datasets/hoi4d_h5.h"
#include "datasets/metrics.h"
#include "engine/model.h"
#include "engine/stamped_forward.h"
#include "engine/step_rate.h"

namespace pn4d::cli {
namespace {

struct InferArgs {
  std::string model;
  std::vector<std::string> data;
  std::string mode = "online";
  int64_t episodes = 0;  // 0 = all
  int threads = 1;
  bool json = false;
  bool quiet = false;
  double source_rate_hz = 0;  // frames stamped at this rate (0 = unstamped)
  bool every_frame = false;   // --step-rate every-frame
  bool json_probs = false;    // --json-probs: every frame's action probabilities
  double label_margin = -1;   // --label-margin; < 0: the model file's
  Precision precision = Precision::kFp32;
};

std::string DefaultModel(const std::string& mode) {
  return FindDataFile(mode == "online" ? "models/synth4d_small_online.pn4d"
                                       : "models/synth4d_small_offline.pn4d");
}

// Run-length form of a label sequence: "reach x12, grasp x5, ...".
std::string Runs(const std::vector<int>& labels, const std::vector<std::string>& names) {
  std::ostringstream os;
  for (size_t i = 0; i < labels.size();) {
    size_t j = i;
    while (j < labels.size() && labels[j] == labels[i]) ++j;
    if (i) os << ", ";
    const int l = labels[i];
    os << (l >= 0 && l < static_cast<int>(names.size()) ? names[l] : std::to_string(l)) << " x"
       << (j - i);
    i = j;
  }
  return os.str();
}

int Run(const InferArgs& a) {
  if (a.json_probs && !a.json) {
    std::cerr << "pn4d infer: --json-probs adds the probabilities to the JSON output; "
                 "it needs --json\n";
    return 2;
  }
  std::string model_path = a.model.empty() ? DefaultModel(a.mode) : a.model;
  if (model_path.empty()) {
    std::cerr << "pn4d infer: no --model given and no shipped model models/synth4d_small_" << a.mode
              << ".pn4d under " << DescribeDataSearchPath() << "\n";
    return 2;
  }
  std::unique_ptr<Model> model;
  Status s = Model::Load(model_path, &model, LoadOptions{a.precision, a.label_margin});
  if (!s.ok()) {
    std::cerr << "pn4d infer: " << s.ToString() << "\n";
    return 1;
  }
  const bool online = a.mode == "online";
  if (online != model->causal()) {
    std::cerr << "pn4d infer: --mode " << a.mode << " needs a "
              << (online ? "causal (online)" : "bidirectional (offline)") << " model; '"
              << model_path << "' is " << (model->causal() ? "causal" : "bidirectional") << "\n";
    return 2;
  }
  if (!model->metadata().trained() && !a.json) {
    std::cerr << "pn4d infer: warning: '" << model_path
              << "' is an untrained (random) model; its labels are meaningless\n";
  }
  std::unique_ptr<datasets::Hoi4dReader> reader;
  s = datasets::Hoi4dReader::Open(a.data, &reader);
  if (!s.ok()) {
    std::cerr << "pn4d infer: " << s.ToString() << "\n";
    return 1;
  }
  const int64_t n =
      a.episodes > 0 ? std::min(a.episodes, reader->num_episodes()) : reader->num_episodes();
  datasets::Evaluator eval;
  bool have_truth = true;
  std::vector<double> frame_ms;
  std::vector<double> clip_ms;
  RunOptions opt;
  opt.threads = a.threads;
  if (a.json) {
    std::cout << "{\"model\": " << JsonString(model_path) << ", \"mode\": \"" << a.mode
              << "\", \"precision\": \"" << PrecisionName(model->precision())
              << "\", \"classes\": [";
    for (size_t c = 0; c < model->action_classes().size(); ++c)
      std::cout << (c ? ", " : "") << JsonString(model->action_classes()[c]);
    std::cout << "], \"episodes\": [";
  }
  for (int64_t e = 0; e < n; ++e) {
    datasets::Episode ep;
    s = reader->Read(e, &ep);
    if (!s.ok()) {
      std::cerr << "pn4d infer: " << s.ToString() << "\n";
      return 1;
    }
    std::vector<int> labels;
    std::vector<Vec> probs;  // with --json-probs: each frame's action_probs
    std::vector<double> ep_ms;
    int clip_label = -1;  // at the last frame (online: the running label)
    if (online) {
      OnlineSession session = model->NewSession(static_cast<uint64_t>(ep.id));
      // As a rate-aware service session would step frames stamped at
      // --source-rate-hz: the frames between steps keep the last labels.
      StepRateGate gate;
      const int64_t step_period =
          a.every_frame ? 0 : StepRateGate::PeriodNs(model->frame_rate_hz());
      FrameOutput out;
      for (const PointCloud& f : ep.frames) {
        const int64_t stamp =
            a.source_rate_hz > 0
                ? std::llround(1e9 + static_cast<double>(labels.size()) * 1e9 / a.source_rate_hz)
                : 0;
        if (!gate.Admit(stamp, step_period)) {  // never the first frame
          labels.push_back(out.action_label);
          if (a.json_probs) probs.push_back(out.action_probs);
          clip_label = out.clip_label;
          continue;
        }
        auto t0 = std::chrono::steady_clock::now();
        s = model->Step(&session, f.data(), static_cast<int>(f.rows()), StepRequest{}, opt, &out);
        auto t1 = std::chrono::steady_clock::now();
        if (!s.ok()) {
          std::cerr << "pn4d infer: episode " << e << " frame " << labels.size() << ": "
                    << s.ToString() << "\n";
          return 1;
        }
        labels.push_back(out.action_label);
        if (a.json_probs) probs.push_back(out.action_probs);
        clip_label = out.clip_label;
        ep_ms.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
      }
    } else {
      // The whole episode in one pass; stamped at --source-rate-hz, at the
      // model's rate, as pn4d-serve's batch endpoint runs a stamped range
      // (engine/stamped_forward.h).
      WindowOptions wo;
      wo.window = static_cast<int>(std::max<size_t>(1, ep.frames.size()));
      wo.overlap = 0;
      wo.sample_seed = static_cast<uint64_t>(ep.id);
      wo.run = opt;
      std::unique_ptr<StampedForward> seq;
      const int64_t step_period =
          a.every_frame ? 0 : StepRateGate::PeriodNs(model->frame_rate_hz());
      s = StampedForward::Create(model.get(), wo, step_period, &seq);
      auto t0 = std::chrono::steady_clock::now();
      for (size_t t = 0; s.ok() && t < ep.frames.size(); ++t) {
        const int64_t stamp =
            a.source_rate_hz > 0
                ? std::llround(1e9 + static_cast<double>(t) * 1e9 / a.source_rate_hz)
                : 0;
        s = seq->Push(ep.frames[t].data(), static_cast<int>(ep.frames[t].rows()), stamp);
      }
      if (s.ok()) s = seq->Finish();
      auto t1 = std::chrono::steady_clock::now();
      if (!s.ok()) {
        std::cerr << "pn4d infer: episode " << e << ": " << s.ToString() << "\n";
        return 1;
      }
      std::vector<FrameOutput> frames;
      seq->TakeReady(&frames);
      for (const auto& f : frames) {
        labels.push_back(f.action_label);
        if (a.json_probs) probs.push_back(f.action_probs);
      }
      clip_label = seq->clip_label();
      const double ms = std::chrono::duration<double, std::milli>(t1 - t0).count();
      clip_ms.push_back(ms);
      ep_ms.assign(labels.size(), ms / std::max<size_t>(1, labels.size()));
    }
    frame_ms.insert(frame_ms.end(), ep_ms.begin(), ep_ms.end());
    const bool truth =
        ep.action_labels.size() == labels.size() &&
        std::all_of(ep.action_labels.begin(), ep.action_labels.end(), [](int l) { return l >= 0; });
    const bool clip_truth = model->clip_head_runs() && ep.clip_label >= 0;
    if (clip_truth) eval.AddClip(clip_label, ep.clip_label);
    double acc = -1;
    if (truth) {
      (void)eval.AddSequence(labels, ep.action_labels);
      int64_t correct = 0;
      for (size_t i = 0; i < labels.size(); ++i) correct += labels[i] == ep.action_labels[i];
      acc = 100.0 * correct / std::max<size_t>(1, labels.size());
    } else {
      have_truth = false;
    }
    if (a.json) {
      std::cout << (e ? ", " : "") << "{\"episode\": " << ep.id << ", \"labels\": [";
      for (size_t i = 0; i < labels.size(); ++i) std::cout << (i ? ", " : "") << labels[i];
      std::cout << "], \"frame_ms\": [";
      for (size_t i = 0; i < ep_ms.size(); ++i) {
        char buf[32];
        std::snprintf(buf, sizeof(buf), "%.3f", ep_ms[i]);
        std::cout << (i ? ", " : "") << buf;
      }
      std::cout << "]";
      if (a.json_probs) {
        std::cout << ", \"probs\": [";
        for (size_t i = 0; i < probs.size(); ++i) {
          std::cout << (i ? ", [" : "[");
          for (Eigen::Index c = 0; c < probs[i].size(); ++c) {
            char buf[32];
            std::snprintf(buf, sizeof(buf), "%.6g", probs[i](c));
            std::cout << (c ? ", " : "") << buf;
          }
          std::cout << "]";
        }
        std::cout << "]";
      }
      if (truth) {
        std::cout << ", \"truth\": [";
        for (size_t i = 0; i < labels.size(); ++i)
          std::cout << (i ? ", " : "") << ep.action_labels[i];
        std::cout << "], \"accuracy\": " << acc;
      }
      if (model->clip_head_runs()) std::cout << ", \"clip_label\": " << clip_label;
      if (clip_truth) std::cout << ", \"clip_truth\": " << ep.clip_label;
      std::cout << "}";
    } else if (!a.quiet) {
      std::printf("episode %lld (%zu frames): %s\n", static_cast<long long>(ep.id), labels.size(),
                  Runs(labels, model->action_classes()).c_str());
      if (truth) {
        std::printf("  truth: %s\n", Runs(ep.action_labels, model->action_classes()).c_str());
        std::printf("  frame accuracy %.1f%%, median %.2f ms/frame\n", acc,
                    NearestRankPercentile(ep_ms, 0.5));
      }
    }
  }
  datasets::MetricsReport report = eval.Report();
  if (a.json) {
    std::cout << "], \"timing_ms\": {\"p50\": " << NearestRankPercentile(frame_ms, 0.5)
              << ", \"p90\": " << NearestRankPercentile(frame_ms, 0.9)
              << ", \"max\": " << NearestRankPercentile(frame_ms, 1.0) << "}";
    if (have_truth && n > 0) {
      std::cout << ", \"metrics\": {\"acc\": " << report.frame_accuracy
                << ", \"edit\": " << report.edit << ", \"f1@10\": " << report.f1_10
                << ", \"f1@25\": " << report.f1_25 << ", \"f1@50\": " << report.f1_50;
      if (report.clips > 0) std::cout << ", \"clip_acc\": " << report.clip_accuracy;
      std::cout << "}";
    }
    std::cout << "}\n";
    return 0;
  }
  std::printf("\n%lld episodes, %zu frames, mode %s, %d thread(s)\n", static_cast<long long>(n),
              frame_ms.size(), a.mode.c_str(), a.threads);
  if (online) {
    std::printf("per-frame step: p50 %.2f ms, p90 %.2f ms, max %.2f ms\n",
                NearestRankPercentile(frame_ms, 0.5), NearestRankPercentile(frame_ms, 0.9),
                NearestRankPercentile(frame_ms, 1.0));
  } else {
    std::printf("per-clip forward: p50 %.1f ms (%.2f ms/frame)\n",
                NearestRankPercentile(clip_ms, 0.5), NearestRankPercentile(frame_ms, 0.5));
  }
  if (have_truth && n > 0) std::printf("\n%s", report.ToMarkdown().c_str());
  return 0;
}

Registration reg([](CLI::App& app) {
  auto args = std::make_shared<InferArgs>();
  CLI::App* cmd = app.add_subcommand("infer", "Run a model over recorded sequences");
  cmd->add_option("--model", args->model,
                  "Model file (default: the shipped model for --mode in models/)");
  cmd->add_option("--data", args->data, "HOI4D-layout HDF5 file(s), read as one split")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--mode", args->mode, "online (frame by frame) or offline (whole sequence)")
      ->check(CLI::IsMember({"online", "offline"}))
      ->capture_default_str();
  cmd->add_option("--episodes", args->episodes, "Episodes to run (0 = all)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--threads", args->threads, "Intra-op threads")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  cmd->add_flag("--json", args->json, "Machine-readable output");
  cmd->add_option("--label-margin", args->label_margin,
                  "Online label hysteresis: a label changes only to a class this much more "
                  "probable (0 = every frame's arg max; default: the model file's "
                  "metadata.label_margin)");
  cmd->add_flag("--json-probs", args->json_probs,
                "With --json: every frame's action probabilities (\"probs\")");
  cmd->add_flag("--quiet", args->quiet, "Only the summary");
  cmd->add_option("--source-rate-hz", args->source_rate_hz,
                  "The frames come from a sensor at this rate (their stamps); a model that "
                  "records its training rate steps at that rate, as pn4d-serve does. Online, "
                  "the frames between keep the last labels; offline, they are interpolated "
                  "between the steps around them (0: unstamped, every frame steps)")
      ->check(CLI::Range(0.0, 1000.0));
  cmd->add_option_function<std::string>(
         "--step-rate", [args](const std::string& v) { args->every_frame = v == "every-frame"; },
         "model: step at the model's training rate (default); every-frame: step every frame")
      ->check(CLI::IsMember({"model", "every-frame"}));
  cmd->add_option_function<std::string>(
         "--precision", [args](const std::string& v) { ParsePrecision(v, &args->precision); },
         "fp32 (default, the reference) or bf16 (needs AVX-512 BF16; docs/design/precision.md)")
      ->check(CLI::IsMember({"fp32", "bf16"}));
  cmd->callback([args]() { SetExitCode(Run(*args)); });
});

}  // namespace
}  // namespace pn4d::cli
