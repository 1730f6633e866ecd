#include "datasets/metrics.h"

#include <algorithm>
#include <cstdio>
#include <string>

namespace pn4d::datasets {
namespace {

constexpr double kF1Thresholds[3] = {0.10, 0.25, 0.50};

std::vector<int> SegmentLabels(std::span<const int> labels) {
  std::vector<int> out;
  for (const Segment& s : Segments(labels)) out.push_back(s.label);
  return out;
}

Status CheckLabels(std::span<const int> predicted, std::span<const int> truth, const char* what) {
  if (predicted.size() != truth.size()) {
    return Status::InvalidArgument(std::string(what) + ": " + std::to_string(predicted.size()) +
                                   " predicted labels against " + std::to_string(truth.size()) +
                                   " true labels, expected equal lengths");
  }
  for (size_t i = 0; i < truth.size(); ++i) {
    if (predicted[i] < 0 || truth[i] < 0) {
      return Status::InvalidArgument(std::string(what) + ": negative label at index " +
                                     std::to_string(i) + ", expected labels >= 0");
    }
  }
  return Status::Ok();
}

double Percent(int64_t part, int64_t whole) {
  return whole == 0 ? 0.0 : 100.0 * static_cast<double>(part) / static_cast<double>(whole);
}

}  // namespace

std::vector<Segment> Segments(std::span<const int> labels) {
  std::vector<Segment> out;
  for (size_t i = 0; i < labels.size(); ++i) {
    if (out.empty() || out.back().label != labels[i]) {
      out.push_back({labels[i], static_cast<int64_t>(i), static_cast<int64_t>(i) + 1});
    } else {
      out.back().end = static_cast<int64_t>(i) + 1;
    }
  }
  return out;
}

int64_t Levenshtein(std::span<const int> a, std::span<const int> b) {
  // One rolling row of the dynamic programme: memory O(|b|).
  std::vector<int64_t> row(b.size() + 1);
  for (size_t j = 0; j <= b.size(); ++j) row[j] = static_cast<int64_t>(j);
  for (size_t i = 1; i <= a.size(); ++i) {
    int64_t diagonal = row[0];
    row[0] = static_cast<int64_t>(i);
    for (size_t j = 1; j <= b.size(); ++j) {
      const int64_t above = row[j];
      const int64_t substitute = diagonal + (a[i - 1] == b[j - 1] ? 0 : 1);
      row[j] = std::min({above + 1, row[j - 1] + 1, substitute});
      diagonal = above;
    }
  }
  return row[b.size()];
}

double EditScore(std::span<const int> predicted, std::span<const int> truth) {
  const std::vector<int> p = SegmentLabels(predicted);
  const std::vector<int> y = SegmentLabels(truth);
  const size_t longest = std::max(p.size(), y.size());
  if (longest == 0) return 100.0;
  const double distance = static_cast<double>(Levenshtein(p, y));
  return (1.0 - distance / static_cast<double>(longest)) * 100.0;
}

F1Counts CountF1(std::span<const int> predicted, std::span<const int> truth, double tau) {
  const std::vector<Segment> p = Segments(predicted);
  const std::vector<Segment> y = Segments(truth);
  F1Counts counts;
  std::vector<bool> matched(y.size(), false);
  for (const Segment& ps : p) {
    // MS-TCN takes the best-overlapping true segment of the same label, even
    // when that one is already matched (then this prediction is a false
    // positive); the union is the span of the two segments.
    double best_iou = -1.0;
    size_t best = 0;
    for (size_t k = 0; k < y.size(); ++k) {
      if (y[k].label != ps.label) continue;
      const double inter =
          static_cast<double>(std::min(ps.end, y[k].end) - std::max(ps.start, y[k].start));
      const double uni =
          static_cast<double>(std::max(ps.end, y[k].end) - std::min(ps.start, y[k].start));
      const double iou = inter / uni;
      if (iou > best_iou) {
        best_iou = iou;
        best = k;
      }
    }
    if (best_iou >= tau && !matched[best]) {
      ++counts.tp;
      matched[best] = true;
    } else {
      ++counts.fp;
    }
  }
  counts.fn = static_cast<int64_t>(std::count(matched.begin(), matched.end(), false));
  return counts;
}

double F1Score(const F1Counts& c) {
  const double precision =
      c.tp + c.fp == 0 ? 0.0 : static_cast<double>(c.tp) / static_cast<double>(c.tp + c.fp);
  const double recall =
      c.tp + c.fn == 0 ? 0.0 : static_cast<double>(c.tp) / static_cast<double>(c.tp + c.fn);
  if (precision + recall == 0.0) return 0.0;
  return 2.0 * precision * recall / (precision + recall) * 100.0;
}

void IoUAccumulator::Add(std::span<const int> predicted, std::span<const int> truth) {
  const size_t n = std::min(predicted.size(), truth.size());
  for (size_t i = 0; i < n; ++i) {
    const size_t grow = static_cast<size_t>(std::max(predicted[i], truth[i])) + 1;
    if (grow > union_.size()) {
      union_.resize(grow, 0);
      intersection_.resize(grow, 0);
    }
    if (predicted[i] == truth[i]) {
      ++intersection_[static_cast<size_t>(truth[i])];
      ++union_[static_cast<size_t>(truth[i])];
    } else {
      ++union_[static_cast<size_t>(truth[i])];
      ++union_[static_cast<size_t>(predicted[i])];
    }
  }
}

void IoUAccumulator::Merge(const IoUAccumulator& other) {
  if (other.union_.size() > union_.size()) {
    union_.resize(other.union_.size(), 0);
    intersection_.resize(other.union_.size(), 0);
  }
  for (size_t c = 0; c < other.union_.size(); ++c) {
    union_[c] += other.union_[c];
    intersection_[c] += other.intersection_[c];
  }
}

double IoUAccumulator::ClassIoU(int label) const {
  if (label < 0 || static_cast<size_t>(label) >= union_.size() || union_[label] == 0) return -1;
  return Percent(intersection_[label], union_[label]);
}

int IoUAccumulator::num_classes_seen() const {
  return static_cast<int>(
      std::count_if(union_.begin(), union_.end(), [](int64_t u) { return u > 0; }));
}

double IoUAccumulator::MeanIoU() const {
  double sum = 0;
  int seen = 0;
  for (size_t c = 0; c < union_.size(); ++c) {
    if (union_[c] == 0) continue;
    sum += Percent(intersection_[c], union_[c]);
    ++seen;
  }
  return seen == 0 ? 0.0 : sum / seen;
}

Status Evaluator::AddSequence(std::span<const int> predicted, std::span<const int> truth) {
  PN4D_RETURN_IF_ERROR(CheckLabels(predicted, truth, "frame labels"));
  ++sequences_;
  frames_ += static_cast<int64_t>(truth.size());
  for (size_t i = 0; i < truth.size(); ++i) frames_correct_ += predicted[i] == truth[i] ? 1 : 0;
  edit_sum_ += EditScore(predicted, truth);
  for (int k = 0; k < 3; ++k) f1_[k] += CountF1(predicted, truth, kF1Thresholds[k]);
  frame_iou_.Add(predicted, truth);
  return Status::Ok();
}

Status Evaluator::AddPoints(std::span<const int> predicted, std::span<const int> truth) {
  PN4D_RETURN_IF_ERROR(CheckLabels(predicted, truth, "point labels"));
  points_ += static_cast<int64_t>(truth.size());
  for (size_t i = 0; i < truth.size(); ++i) points_correct_ += predicted[i] == truth[i] ? 1 : 0;
  point_iou_.Add(predicted, truth);
  return Status::Ok();
}

void Evaluator::AddClip(int predicted, int truth) {
  ++clips_;
  clips_correct_ += predicted == truth ? 1 : 0;
}

void Evaluator::Merge(const Evaluator& o) {
  sequences_ += o.sequences_;
  frames_ += o.frames_;
  frames_correct_ += o.frames_correct_;
  edit_sum_ += o.edit_sum_;
  for (int k = 0; k < 3; ++k) f1_[k] += o.f1_[k];
  frame_iou_.Merge(o.frame_iou_);
  points_ += o.points_;
  points_correct_ += o.points_correct_;
  point_iou_.Merge(o.point_iou_);
  clips_ += o.clips_;
  clips_correct_ += o.clips_correct_;
}

MetricsReport Evaluator::Report() const {
  MetricsReport r;
  r.sequences = sequences_;
  r.frames = frames_;
  r.frame_accuracy = Percent(frames_correct_, frames_);
  r.edit = sequences_ == 0 ? 0.0 : edit_sum_ / static_cast<double>(sequences_);
  r.f1_10 = F1Score(f1_[0]);
  r.f1_25 = F1Score(f1_[1]);
  r.f1_50 = F1Score(f1_[2]);
  r.frame_miou = frame_iou_.MeanIoU();
  r.points = points_;
  r.point_accuracy = Percent(points_correct_, points_);
  r.point_miou = point_iou_.MeanIoU();
  r.clips = clips_;
  r.clip_accuracy = Percent(clips_correct_, clips_);
  return r;
}

std::string MetricsReport::ToMarkdown() const {
  std::string out = "| metric | value |\n|---|---|\n";
  auto row = [&out](const char* name, double value) {
    char buf[96];
    std::snprintf(buf, sizeof(buf), "| %s | %.2f |\n", name, value);
    out += buf;
  };
  auto count = [&out](const char* name, int64_t value) {
    out += "| " + std::string(name) + " | " + std::to_string(value) + " |\n";
  };
  count("sequences", sequences);
  count("frames", frames);
  if (frames > 0) {
    row("frame accuracy", frame_accuracy);
    row("edit", edit);
    row("F1@10", f1_10);
    row("F1@25", f1_25);
    row("F1@50", f1_50);
    row("frame mIoU", frame_miou);
  }
  if (points > 0) {
    count("points", points);
    row("point accuracy", point_accuracy);
    row("point mIoU", point_miou);
  }
  if (clips > 0) {
    count("clips", clips);
    row("clip accuracy", clip_accuracy);
  }
  return out;
}

}  // namespace pn4d::datasets
