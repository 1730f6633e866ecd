// CI smoke: a short real training run (config/train/smoke.textproto: the
// tiny preset on a few generated Synth4D episodes) must lower its training
// loss, and the exported model file, run by the engine on the held-out test
// split, must beat chance. Also resumes from the run's checkpoint.
#include <google/protobuf/text_format.h>
#include <gtest/gtest.h>
#include <torch/serialize.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "engine/model.h"
#include "train/dataset.h"
#include "train/evaluate.h"
#include "train/model_io.h"
#include "train/network.h"
#include "train/trainer.h"

namespace pn4d::train {
namespace {

namespace fs = std::filesystem;

std::vector<std::vector<double>> ReadCsv(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);  // header
  std::vector<std::vector<double>> rows;
  while (std::getline(in, line)) {
    std::vector<double> row;
    std::stringstream ss(line);
    std::string cell;
    while (std::getline(ss, cell, ',')) row.push_back(std::stod(cell));
    rows.push_back(row);
  }
  return rows;
}

// An empty folder of this process under the temp directory.
std::string FreshDir(const std::string& prefix) {
  const std::string dir =
      (fs::temp_directory_path() / (prefix + std::to_string(getpid()))).string();
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

TEST(SmokeTest, TrainingLowersTheLossAndTheExportBeatsChance) {
  const std::string out = FreshDir("pn4d_smoke_");
  // Trained in two parts: 2 epochs, then resumed to the config's 4, so the
  // checkpoint carries the run (and its best epoch) across an interruption.
  TrainConfig half;
  ASSERT_TRUE(LoadTrainConfig("config/train/smoke.textproto", &half).ok());
  ASSERT_EQ(half.optim().epochs(), 4);
  half.mutable_optim()->set_epochs(2);
  {
    std::string text;
    ASSERT_TRUE(google::protobuf::TextFormat::PrintToString(half, &text));
    std::ofstream(out + "/first_half.textproto") << text;
  }
  RunRequest req;
  req.config_path = out + "/first_half.textproto";
  req.out_dir = out;
  req.quiet = true;
  req.command = "smoke_test";
  Status s = RunTraining(req);
  ASSERT_TRUE(s.ok()) << s.ToString();
  ASSERT_EQ(ReadCsv(out + "/log.csv").size(), 2u);
  req.config_path = "config/train/smoke.textproto";
  req.resume = true;
  s = RunTraining(req);
  ASSERT_TRUE(s.ok()) << s.ToString();

  const auto rows = ReadCsv(out + "/log.csv");
  ASSERT_EQ(rows.size(), 4u);
  // The exported weights are those of the best validation epoch over both
  // parts (column 5: val_acc; the first of equals wins).
  size_t best = 0;
  for (size_t i = 1; i < rows.size(); ++i) best = rows[i][5] > rows[best][5] ? i : best;
  {
    std::unique_ptr<Model> best_model;
    ASSERT_TRUE(Model::Load(out + "/best.pn4d", &best_model).ok());
    EXPECT_EQ(best_model->metadata().metrics().at("epoch"), static_cast<double>(best + 1));
    EXPECT_NEAR(best_model->metadata().metrics().at("acc"), rows[best][5], 1e-3);
  }
  {
    // And the checkpoint carries that best on (a resumed run compares each
    // new epoch against it).
    torch::serialize::InputArchive archive;
    archive.load_from(out + "/checkpoint.pt");
    at::Tensor best_metric, best_epoch;
    archive.read("best_metric", best_metric, true);
    archive.read("best_epoch", best_epoch, true);
    EXPECT_NEAR(best_metric.item<double>(), rows[best][5], 1e-3);
    EXPECT_EQ(best_epoch.item<int64_t>(), static_cast<int64_t>(best + 1));
  }
  const double first_loss = rows.front()[2], last_loss = rows.back()[2];
  EXPECT_LT(last_loss, 0.9 * first_loss) << "train loss " << first_loss << " -> " << last_loss;

  std::unique_ptr<Model> model;
  s = Model::Load(out + "/model.pn4d", &model);
  ASSERT_TRUE(s.ok()) << s.ToString();
  EXPECT_TRUE(model->metadata().trained());
  EXPECT_EQ(model->metadata().command(), "smoke_test");
  TrainConfig config;
  ASSERT_TRUE(LoadTrainConfig(req.config_path, &config).ok());
  DataSplits data;
  ASSERT_TRUE(LoadSplits(config.data(), model->config().num_points(), 1, {}, &data).ok());
  datasets::MetricsReport report;
  s = EvaluateEngine(*model, data.test, config.task(), 1, &report);
  ASSERT_TRUE(s.ok()) << s.ToString();
  const double chance = 100.0 / model->config().heads().action_seg_classes();
  EXPECT_GT(report.frame_accuracy, 1.5 * chance);
  // The file records what the engine measures on the test split.
  EXPECT_NEAR(model->metadata().metrics().at("acc"), report.frame_accuracy, 1e-9);

  // The last epoch's weights export too, and say so.
  s = ExportRun(out, out + "/last.pn4d", "smoke_test", 1, "", ExportWeights::kLast);
  ASSERT_TRUE(s.ok()) << s.ToString();
  {
    std::unique_ptr<Model> last;
    ASSERT_TRUE(Model::Load(out + "/last.pn4d", &last).ok());
    EXPECT_EQ(last->metadata().metrics().at("epoch"), 4.0);
    EXPECT_NE(last->metadata().notes().find("the last epoch"), std::string::npos);
  }

  // Resuming a finished run does no further epoch and exports the same weights.
  s = RunTraining(req);
  ASSERT_TRUE(s.ok()) << s.ToString();
  EXPECT_EQ(ReadCsv(out + "/log.csv").size(), rows.size());
  fs::remove_all(out);
}

// One short epoch of every other task, then fine-tuning from the 4DMAP
// encoder: each must finish and write its files.
TEST(SmokeTest, EveryTaskTrainsAndFineTuningLoadsThePretrainedEncoder) {
  const std::string root = FreshDir("pn4d_tasks_");
  const std::string common = R"(
    model: "tiny"
    seed: 3
    data { synth4d { seed: 5 frames: 16 points: 256 train_episodes: 4 val_episodes: 2 } }
  )";
  const std::string optim =
      "optim { epochs: 1 batch_size: 2 clip_frames: 12 lr: 1e-3 grad_clip: 1 ";
  // Each supervised task trains with a class-weighted loss (optim_extra).
  struct Case {
    std::string name, extra, product, optim_extra;
  };
  const std::vector<Case> cases = {
      {"semseg", "task: TASK_SEMANTIC_SEGMENTATION", "model.pn4d", "class_weight_power: 0.5"},
      {"recognition", "task: TASK_ACTION_RECOGNITION direction: DIRECTION_BIDIRECTIONAL",
       "model.pn4d", "class_weight_power: 1"},
      {"pretrain",
       "task: TASK_PRETRAIN_4DMAP pretrain { strategy: STRATEGY_TUBE decoder_window: 4 "
       "points_per_frame: 32 loss: LOSS_CHAMFER_L1 }",
       "encoder.pn4d", ""},
      {"finetune",
       "task: TASK_ACTION_SEGMENTATION init_from: \"" + root + "/pretrain/encoder.pn4d\"",
       "model.pn4d", "class_weight_power: 0.5"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    const std::string config = root + "/" + c.name + ".textproto";
    std::ofstream(config) << common << optim << c.optim_extra << " }\n" << c.extra << "\n";
    RunRequest req;
    req.config_path = config;
    req.out_dir = root + "/" + c.name;
    req.quiet = true;
    Status s = RunTraining(req);
    ASSERT_TRUE(s.ok()) << s.ToString();
    EXPECT_TRUE(fs::exists(req.out_dir + "/" + c.product));
    const auto rows = ReadCsv(req.out_dir + "/log.csv");
    ASSERT_EQ(rows.size(), 1u);
    EXPECT_TRUE(std::isfinite(rows[0][2]));
  }

  // Continuing the fine-tuned model, at a learning rate too small to move a
  // weight: with init_heads it keeps the model's head, without it starts a
  // fresh one.
  auto head_after = [&](bool init_heads) {
    const std::string name = init_heads ? "continue_heads" : "continue_fresh";
    const std::string config = root + "/" + name + ".textproto";
    std::ofstream(config) << "model: \"tiny\" task: TASK_ACTION_SEGMENTATION\n"
                          << "data { synth4d { seed: 5 frames: 16 points: 256 "
                             "train_episodes: 4 val_episodes: 2 } }\n"
                          << "optim { epochs: 1 batch_size: 2 clip_frames: 12 lr: 1e-12 "
                             "min_lr: 1e-12 weight_decay: 0 }\n"
                          << "init_heads: " << (init_heads ? "true" : "false") << "\n"
                          << "init_from: \"" << root << "/finetune/model.pn4d\"\n";
    RunRequest req;
    req.config_path = config;
    req.out_dir = root + "/" + name;
    req.quiet = true;
    Status s = RunTraining(req);
    EXPECT_TRUE(s.ok()) << s.ToString();
    std::unique_ptr<Network> net;
    s = LoadNetwork(req.out_dir + "/model.pn4d", &net, nullptr);
    EXPECT_TRUE(s.ok()) << s.ToString();
    return net ? net->params().Get("heads.action_seg.weight").clone() : at::Tensor();
  };
  std::unique_ptr<Network> source;
  ASSERT_TRUE(LoadNetwork(root + "/finetune/model.pn4d", &source, nullptr).ok());
  const at::Tensor head = source->params().Get("heads.action_seg.weight");
  const at::Tensor kept = head_after(true), fresh = head_after(false);
  ASSERT_TRUE(kept.defined() && fresh.defined());
  EXPECT_LT((kept - head).abs().max().item<double>(), 1e-6);
  EXPECT_GT((fresh - head).abs().max().item<double>(), 1e-2);

  // init_heads without a model to take them from names both fields.
  RunRequest req;
  req.config_path = root + "/no_source.textproto";
  req.out_dir = root + "/no_source";
  req.quiet = true;
  std::ofstream(req.config_path) << common << "init_heads: true\n";
  const Status s = RunTraining(req);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("init_heads"), std::string::npos) << s.message();
  EXPECT_NE(s.message().find("init_from"), std::string::npos) << s.message();
  fs::remove_all(root);
}

std::string FileBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// The class weights reach the loss: the same run, weighted and not, logs a
// different training loss (validation loss is unweighted in both).
TEST(SmokeTest, ClassWeightsChangeTheTrainingLoss) {
  const std::string root = FreshDir("pn4d_weights_");
  auto train_loss = [&](double power) {
    const std::string name = "power_" + std::to_string(power);
    std::ofstream(root + "/" + name + ".textproto")
        << "model: \"tiny\" seed: 3\n"
        << "data { synth4d { seed: 5 frames: 16 points: 256 train_episodes: 4 val_episodes: 1 } }\n"
        << "optim { epochs: 1 batch_size: 2 clip_frames: 12 lr: 1e-3 class_weight_power: " << power
        << " }\n";
    RunRequest req;
    req.config_path = root + "/" + name + ".textproto";
    req.out_dir = root + "/" + name;
    req.quiet = true;
    Status s = RunTraining(req);
    EXPECT_TRUE(s.ok()) << s.ToString();
    const auto rows = ReadCsv(req.out_dir + "/log.csv");
    return rows.size() == 1 ? rows[0][2] : std::nan("");
  };
  const double plain = train_loss(0), weighted = train_loss(1);
  ASSERT_TRUE(std::isfinite(plain) && std::isfinite(weighted));
  EXPECT_GT(std::abs(plain - weighted), 1e-3 * plain) << plain << " vs " << weighted;
  fs::remove_all(root);
}

// Every tensor `prefix` + name of a checkpoint, for the names of `like`.
std::map<std::string, at::Tensor> CheckpointTensors(const std::string& path,
                                                    const std::string& prefix,
                                                    const ParamStore& like) {
  torch::serialize::InputArchive archive;
  archive.load_from(path);
  std::map<std::string, at::Tensor> out;
  for (const std::string& n : like.names()) archive.read(prefix + n, out[n], true);
  return out;
}

// The largest elementwise difference between `a`'s tensors and `b`'s of the same names.
double MaxDifference(const std::map<std::string, at::Tensor>& a,
                     const std::map<std::string, at::Tensor>& b) {
  double d = 0;
  for (const auto& [n, t] : a) d = std::max(d, (t - b.at(n)).abs().max().item<double>());
  return d;
}

double MaxDifference(const std::map<std::string, at::Tensor>& a, const ParamStore& b) {
  std::map<std::string, at::Tensor> same_names;
  for (const auto& [n, t] : a) same_names[n] = b.Get(n);
  return MaxDifference(a, same_names);
}

// With optim.ema_decay, the weight average is what validation scores, what
// best.pn4d and a last-epoch export hold, and what a resumed run carries on.
TEST(SmokeTest, TheWeightAverageIsValidatedExportedAndResumed) {
  const std::string root = FreshDir("pn4d_ema_");
  auto write_config = [&](const std::string& name, int epochs) {
    std::ofstream(root + "/" + name + ".textproto")
        << "model: \"tiny\" seed: 3\n"
        << "data { synth4d { seed: 5 frames: 16 points: 256 train_episodes: 4 val_episodes: 2 } }\n"
        << "optim { epochs: " << epochs
        << " batch_size: 2 clip_frames: 12 lr: 3e-3 min_lr: 3e-3 ema_decay: 0.9 }\n";
  };
  // A constant learning rate, so that the one-epoch run's first epoch is the
  // two-epoch run's.
  write_config("one", 1);
  write_config("two", 2);
  auto train = [&](const std::string& config, const std::string& run, bool resume) {
    RunRequest req;
    req.config_path = root + "/" + config + ".textproto";
    req.out_dir = root + "/" + run;
    req.quiet = true;
    req.resume = resume;
    Status s = RunTraining(req);
    EXPECT_TRUE(s.ok()) << s.ToString();
  };
  train("one", "split", false);  // epoch 1: best.pn4d is this epoch's
  std::unique_ptr<Network> best;
  ASSERT_TRUE(LoadNetwork(root + "/split/best.pn4d", &best, nullptr).ok());
  const std::string checkpoint = root + "/split/checkpoint.pt";
  const auto ema = CheckpointTensors(checkpoint, "ema/", best->params());
  const auto raw = CheckpointTensors(checkpoint, "net/", best->params());
  EXPECT_LT(MaxDifference(ema, best->params()), 1e-7);
  EXPECT_GT(MaxDifference(raw, best->params()), 1e-4);  // the average is not the raw weights
  // The logged validation loss is the average's.
  TrainConfig config;
  ASSERT_TRUE(LoadTrainConfig(root + "/one.textproto", &config).ok());
  DataSplits data;
  ASSERT_TRUE(LoadSplits(config.data(), 256, 1, {}, &data).ok());
  EvalResult r;
  ASSERT_TRUE(EvaluateNetwork(*best, data.val, config.task(), &r).ok());
  const auto rows = ReadCsv(root + "/split/log.csv");
  ASSERT_EQ(rows.size(), 1u);
  EXPECT_NEAR(rows[0][4], r.loss, 1e-4 * r.loss);

  // Resumed to two epochs, the average ends where an uninterrupted run's does.
  train("two", "split", true);
  train("two", "whole", false);
  const auto split = CheckpointTensors(checkpoint, "ema/", best->params());
  const auto whole = CheckpointTensors(root + "/whole/checkpoint.pt", "ema/", best->params());
  EXPECT_LT(MaxDifference(split, whole), 1e-5);
  // A last-epoch export holds the average.
  ASSERT_TRUE(
      ExportRun(root + "/whole", root + "/last.pn4d", "smoke_test", 1, "", ExportWeights::kLast)
          .ok());
  std::unique_ptr<Network> last;
  ASSERT_TRUE(LoadNetwork(root + "/last.pn4d", &last, nullptr).ok());
  EXPECT_LT(MaxDifference(whole, last->params()), 1e-7);
  fs::remove_all(root);
}

// A run that diverges stops with a message naming the step and the last good
// checkpoint, and leaves that checkpoint as it was.
TEST(SmokeTest, ADivergingRunStopsAndKeepsTheLastGoodCheckpoint) {
  const std::string root = FreshDir("pn4d_nan_");
  const std::string data = R"(
    model: "tiny"
    data { synth4d { seed: 5 frames: 16 points: 256 train_episodes: 4 val_episodes: 1 } }
  )";
  std::ofstream(root + "/good.textproto") << data << "optim { epochs: 1 batch_size: 2 lr: 1e-3 }\n";
  // Resumed with an absurd learning rate and no clipping: the weights blow up.
  std::ofstream(root + "/bad.textproto") << data << "optim { epochs: 3 batch_size: 2 lr: 1e30 }\n";
  RunRequest req;
  req.config_path = root + "/good.textproto";
  req.out_dir = root + "/run";
  req.quiet = true;
  ASSERT_TRUE(RunTraining(req).ok());
  const std::string checkpoint = req.out_dir + "/checkpoint.pt";
  const std::string before = FileBytes(checkpoint);
  req.config_path = root + "/bad.textproto";
  req.resume = true;
  Status s = RunTraining(req);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("diverged"), std::string::npos) << s.message();
  EXPECT_NE(s.message().find("epoch 2"), std::string::npos) << s.message();
  EXPECT_NE(s.message().find(checkpoint), std::string::npos) << s.message();
  EXPECT_EQ(FileBytes(checkpoint), before);
  fs::remove_all(root);
}

}  // namespace
}  // namespace pn4d::train
