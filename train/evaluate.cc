#include "train/evaluate.h"

#include <ATen/ATen.h>

#include "train/torch_extractor.h"

namespace pn4d::train {
namespace {

using Task = proto::TrainConfig::Task;

std::vector<int> ToLabels(const at::Tensor& t) {
  at::Tensor c = t.to(at::kInt).contiguous();
  return std::vector<int>(c.data_ptr<int>(), c.data_ptr<int>() + c.numel());
}

Status CheckPointLabels(const datasets::Episode& e, int n) {
  if (!e.has_point_labels()) {
    return Status::InvalidArgument("episode " + std::to_string(e.id) +
                                   " has no per-point labels (semantic segmentation needs them)");
  }
  for (int t = 0; t < e.num_frames(); ++t) {
    if (e.frames[t].rows() != n || !e.frames[t].allFinite()) {
      return Status::InvalidArgument(
          "episode " + std::to_string(e.id) + " frame " + std::to_string(t) + " has " +
          std::to_string(e.frames[t].rows()) +
          " points; semantic segmentation is scored on frames of exactly num_points = " +
          std::to_string(n) + " finite points");
    }
  }
  return Status::Ok();
}

}  // namespace

Status EvaluateNetwork(const Network& net, const std::vector<datasets::Episode>& episodes,
                       Task task, EvalResult* result) {
  at::NoGradGuard no_grad;
  datasets::Evaluator eval;
  double loss_sum = 0;
  int64_t loss_count = 0;
  const int n = net.config().num_points();
  for (const datasets::Episode& e : episodes) {
    at::Tensor points;
    PN4D_RETURN_IF_ERROR(
        ResampleFrames(e.frames, n, 0, &points).WithContext("episode " + std::to_string(e.id)));
    const bool points_task = task == proto::TrainConfig::TASK_SEMANTIC_SEGMENTATION;
    if (points_task) PN4D_RETURN_IF_ERROR(CheckPointLabels(e, n));
    Network::Frames f = net.Extract(points.unsqueeze(0), false, points_task);
    at::Tensor h = net.Temporal(f.features);
    const at::Tensor truth =
        at::tensor(std::vector<int64_t>(e.action_labels.begin(), e.action_labels.end()));
    if (net.config().heads().action_seg_classes() > 0) {
      at::Tensor logits = net.ActionSegLogits(h)[0];
      PN4D_RETURN_IF_ERROR(eval.AddSequence(ToLabels(logits.argmax(1)), e.action_labels));
      if (task == proto::TrainConfig::TASK_ACTION_SEGMENTATION) {
        loss_sum += at::cross_entropy_loss(logits, truth).item<double>() * e.num_frames();
        loss_count += e.num_frames();
      }
    }
    if (net.config().heads().action_rec_classes() > 0 && e.clip_label >= 0) {
      at::Tensor logits = net.ActionRecLogits(h, false);
      eval.AddClip(static_cast<int>(logits.argmax(1).item<int64_t>()), e.clip_label);
      if (task == proto::TrainConfig::TASK_ACTION_RECOGNITION) {
        loss_sum +=
            at::cross_entropy_loss(logits, at::tensor({int64_t{e.clip_label}})).item<double>();
        ++loss_count;
      }
    }
    if (points_task) {
      at::Tensor logits = net.SemSegLogits(f, h, false)[0];  // [T, N, C]
      for (int t = 0; t < e.num_frames(); ++t) {
        PN4D_RETURN_IF_ERROR(eval.AddPoints(ToLabels(logits[t].argmax(1)), e.point_labels[t]));
        at::Tensor pt =
            at::tensor(std::vector<int64_t>(e.point_labels[t].begin(), e.point_labels[t].end()));
        loss_sum += at::cross_entropy_loss(logits[t], pt).item<double>();
        ++loss_count;
      }
    }
  }
  result->report = eval.Report();
  result->loss = loss_count ? loss_sum / loss_count : 0.0;
  return Status::Ok();
}

Status EvaluateEngine(const Model& model, const std::vector<datasets::Episode>& episodes, Task task,
                      int threads, datasets::MetricsReport* report) {
  datasets::Evaluator eval;
  const bool points_task = task == proto::TrainConfig::TASK_SEMANTIC_SEGMENTATION;
  StepRequest req;
  req.point_labels = points_task;
  RunOptions opt;
  opt.threads = threads;
  for (const datasets::Episode& e : episodes) {
    if (points_task) PN4D_RETURN_IF_ERROR(CheckPointLabels(e, model.config().num_points()));
    SequenceOutput out;
    PN4D_RETURN_IF_ERROR(
        model.Forward(e.frames, req, opt, &out, 0).WithContext("episode " + std::to_string(e.id)));
    if (model.action_head_runs()) {
      std::vector<int> pred;
      for (const FrameOutput& f : out.frames) pred.push_back(f.action_label);
      PN4D_RETURN_IF_ERROR(eval.AddSequence(pred, e.action_labels));
    }
    if (model.clip_head_runs() && e.clip_label >= 0) {
      eval.AddClip(out.clip_label, e.clip_label);
    }
    if (points_task) {
      for (int t = 0; t < e.num_frames(); ++t) {
        PN4D_RETURN_IF_ERROR(eval.AddPoints(out.frames[t].point_labels, e.point_labels[t]));
      }
    }
  }
  *report = eval.Report();
  return Status::Ok();
}

double SelectionMetric(const datasets::MetricsReport& r, Task task) {
  switch (task) {
    case proto::TrainConfig::TASK_SEMANTIC_SEGMENTATION:
      return r.point_miou;
    case proto::TrainConfig::TASK_ACTION_RECOGNITION:
      return r.clip_accuracy;
    default:
      return r.frame_accuracy;
  }
}

const char* SelectionMetricName(Task task) {
  switch (task) {
    case proto::TrainConfig::TASK_SEMANTIC_SEGMENTATION:
      return "val_point_miou";
    case proto::TrainConfig::TASK_ACTION_RECOGNITION:
      return "val_clip_acc";
    case proto::TrainConfig::TASK_PRETRAIN_4DMAP:
      return "val_loss";
    default:
      return "val_acc";
  }
}

}  // namespace pn4d::train
