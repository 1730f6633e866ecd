// The evaluation metrics of action segmentation, action recognition and
// semantic segmentation, with the definitions of the standard evaluation of
// MS-TCN (Farha & Gall, CVPR 2019):
//   - frame accuracy: correct frames / frames, over all sequences (x100);
//   - segments are maximal runs of one label, [start, end) in frames;
//   - edit score of a sequence: (1 - Levenshtein(pred segment labels, true
//     segment labels) / max(#pred, #true)) x 100, averaged over sequences;
//   - F1@tau: each predicted segment, in order, takes the true segment of the
//     same label with the largest IoU; it is a true positive when that IoU is
//     >= tau and that true segment is not yet matched, else a false positive;
//     unmatched true segments are false negatives. tp/fp/fn are summed over
//     all sequences before F1 = 2PR/(P+R) x 100 (0 when P+R = 0);
//   - mIoU: per class |pred=c and true=c| / |pred=c or true=c|, averaged over
//     the classes that occur in either (x100);
//   - clip accuracy: correct clip labels / clips (x100).
// Conventions for degenerate input: two empty sequences have edit 100 (no
// edit needed), one empty against a non-empty one has edit 0; a metric with
// nothing counted (no frames, no clips, no classes) is 0 and its count is 0.
//
// The free functions are pure. An Evaluator is a plain accumulator: not
// synchronised, use one per thread and Merge.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "common/status.h"

namespace pn4d::datasets {

struct Segment {
  int label = 0;
  int64_t start = 0;  // first frame
  int64_t end = 0;    // one past the last frame
};

// Maximal runs of one label, in order.
std::vector<Segment> Segments(std::span<const int> labels);

// Levenshtein distance between two label sequences (unit costs).
int64_t Levenshtein(std::span<const int> a, std::span<const int> b);

// Edit score of one sequence pair, in [0, 100].
double EditScore(std::span<const int> predicted, std::span<const int> truth);

struct F1Counts {
  int64_t tp = 0;
  int64_t fp = 0;
  int64_t fn = 0;
  F1Counts& operator+=(const F1Counts& o) {
    tp += o.tp;
    fp += o.fp;
    fn += o.fn;
    return *this;
  }
};

// Segment matching of one sequence pair at IoU threshold tau in (0, 1].
F1Counts CountF1(std::span<const int> predicted, std::span<const int> truth, double tau);
// F1 in [0, 100] from summed counts.
double F1Score(const F1Counts& counts);

// Per-class intersection and union counts, for mIoU over frames or points.
class IoUAccumulator {
 public:
  void Add(std::span<const int> predicted, std::span<const int> truth);
  void Merge(const IoUAccumulator& other);
  // Mean over classes with a non-empty union, in [0, 100]; 0 if none.
  double MeanIoU() const;
  // IoU of one class in [0, 100], or -1 when the class never occurred.
  double ClassIoU(int label) const;
  int num_classes_seen() const;

 private:
  std::vector<int64_t> intersection_;
  std::vector<int64_t> union_;
};

struct MetricsReport {
  int64_t sequences = 0;
  int64_t frames = 0;
  double frame_accuracy = 0;
  double edit = 0;
  double f1_10 = 0;
  double f1_25 = 0;
  double f1_50 = 0;
  double frame_miou = 0;  // mIoU over frame labels
  int64_t points = 0;
  double point_accuracy = 0;
  double point_miou = 0;  // mIoU over per-point labels (semantic segmentation)
  int64_t clips = 0;
  double clip_accuracy = 0;

  // One markdown table: metric | value.
  std::string ToMarkdown() const;
};

class Evaluator {
 public:
  // One sequence's per-frame labels. Lengths must match (InvalidArgument
  // naming both lengths otherwise); labels must be >= 0.
  Status AddSequence(std::span<const int> predicted, std::span<const int> truth);
  // One frame's per-point labels (semantic segmentation).
  Status AddPoints(std::span<const int> predicted, std::span<const int> truth);
  // One clip label (action recognition).
  void AddClip(int predicted, int truth);
  void Merge(const Evaluator& other);
  MetricsReport Report() const;

 private:
  int64_t sequences_ = 0;
  int64_t frames_ = 0;
  int64_t frames_correct_ = 0;
  double edit_sum_ = 0;
  F1Counts f1_[3];
  IoUAccumulator frame_iou_;
  int64_t points_ = 0;
  int64_t points_correct_ = 0;
  IoUAccumulator point_iou_;
  int64_t clips_ = 0;
  int64_t clips_correct_ = 0;
};

}  // namespace pn4d::datasets
