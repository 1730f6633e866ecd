// Metrics against examples worked by hand from the MS-TCN definitions.
#include "datasets/metrics.h"

#include <gtest/gtest.h>

#include <vector>

namespace pn4d::datasets {
namespace {

using V = std::vector<int>;

TEST(Segments, MaximalRuns) {
  const V labels = {0, 0, 1, 1, 1, 0, 2};
  const std::vector<Segment> s = Segments(labels);
  ASSERT_EQ(s.size(), 4u);
  EXPECT_EQ(s[0].label, 0);
  EXPECT_EQ(s[0].start, 0);
  EXPECT_EQ(s[0].end, 2);
  EXPECT_EQ(s[1].label, 1);
  EXPECT_EQ(s[1].start, 2);
  EXPECT_EQ(s[1].end, 5);
  EXPECT_EQ(s[2].label, 0);
  EXPECT_EQ(s[3].label, 2);
  EXPECT_EQ(s[3].end, 7);
  EXPECT_TRUE(Segments(V{}).empty());
}

TEST(Levenshtein, TextbookCases) {
  EXPECT_EQ(Levenshtein(V{}, V{}), 0);
  EXPECT_EQ(Levenshtein(V{1, 2, 3}, V{}), 3);
  EXPECT_EQ(Levenshtein(V{}, V{4, 5}), 2);
  // kitten -> sitting: 3 (k->s, e->i, +g)
  const V kitten = {'k', 'i', 't', 't', 'e', 'n'};
  const V sitting = {'s', 'i', 't', 't', 'i', 'n', 'g'};
  EXPECT_EQ(Levenshtein(kitten, sitting), 3);
  EXPECT_EQ(Levenshtein(V{1, 2, 3}, V{1, 3}), 1);
}

TEST(EditScore, HandWorked) {
  // Truth segments A B C; prediction A C: one deletion, max length 3.
  const V truth = {0, 0, 1, 1, 2, 2};
  const V pred = {0, 0, 0, 2, 2, 2};
  EXPECT_NEAR(EditScore(pred, truth), (1.0 - 1.0 / 3.0) * 100.0, 1e-9);
  // Over-segmentation: A B A B A against A: 4 insertions over 5 segments.
  EXPECT_NEAR(EditScore(V{0, 1, 0, 1, 0}, V{0, 0, 0, 0, 0}), (1.0 - 4.0 / 5.0) * 100.0, 1e-9);
  // Frame-level shifts do not change the segment order.
  EXPECT_DOUBLE_EQ(EditScore(V{0, 1, 1, 1}, V{0, 0, 0, 1}), 100.0);
}

TEST(EditScore, EmptyAndSingleSegment) {
  EXPECT_DOUBLE_EQ(EditScore(V{}, V{}), 100.0);
  EXPECT_DOUBLE_EQ(EditScore(V{}, V{1, 1}), 0.0);
  EXPECT_DOUBLE_EQ(EditScore(V{3, 3, 3}, V{3, 3, 3}), 100.0);
  EXPECT_DOUBLE_EQ(EditScore(V{2, 2, 2}, V{3, 3, 3}), 0.0);
}

TEST(F1, HandWorkedOverlaps) {
  // Truth: A[0,4) B[4,10). Prediction: A[0,6) B[6,10).
  // IoU(A) = 4/6 = 0.667, IoU(B) = 4/6 = 0.667.
  const V truth = {0, 0, 0, 0, 1, 1, 1, 1, 1, 1};
  const V pred = {0, 0, 0, 0, 0, 0, 1, 1, 1, 1};
  F1Counts c = CountF1(pred, truth, 0.5);
  EXPECT_EQ(c.tp, 2);
  EXPECT_EQ(c.fp, 0);
  EXPECT_EQ(c.fn, 0);
  c = CountF1(pred, truth, 0.7);  // both below 0.7
  EXPECT_EQ(c.tp, 0);
  EXPECT_EQ(c.fp, 2);
  EXPECT_EQ(c.fn, 2);
  EXPECT_DOUBLE_EQ(F1Score(c), 0.0);
}

TEST(F1, BestMatchAlreadyTakenIsAFalsePositive) {
  // Truth: one A segment [0,10). Prediction: A[0,4) C[4,5) A[5,10): both A
  // pieces pick the one true A; the second finds it matched: fp. The C is fp.
  const V truth(10, 0);
  const V pred = {0, 0, 0, 0, 2, 0, 0, 0, 0, 0};
  const F1Counts c = CountF1(pred, truth, 0.1);
  EXPECT_EQ(c.tp, 1);
  EXPECT_EQ(c.fp, 2);
  EXPECT_EQ(c.fn, 0);
  // P = 1/3, R = 1: F1 = 2 * (1/3) / (4/3) = 0.5.
  EXPECT_NEAR(F1Score(c), 50.0, 1e-9);
}

TEST(F1, PicksTheBestOverlappingSegmentOfTheSameLabel) {
  // Truth: A[0,2) B[2,4) A[4,10). Prediction A[0,10) overlaps A[4,10) best
  // (IoU 0.6) and A[0,2) less (0.2): one tp at 0.5, the small A is a fn.
  const V truth = {0, 0, 1, 1, 0, 0, 0, 0, 0, 0};
  const V pred(10, 0);
  const F1Counts c = CountF1(pred, truth, 0.5);
  EXPECT_EQ(c.tp, 1);
  EXPECT_EQ(c.fp, 0);
  EXPECT_EQ(c.fn, 2);
}

TEST(F1, EmptyAndSingleSegment) {
  F1Counts c = CountF1(V{}, V{}, 0.5);
  EXPECT_EQ(c.tp + c.fp + c.fn, 0);
  EXPECT_DOUBLE_EQ(F1Score(c), 0.0);
  c = CountF1(V{4, 4, 4}, V{4, 4, 4}, 0.5);
  EXPECT_EQ(c.tp, 1);
  EXPECT_DOUBLE_EQ(F1Score(c), 100.0);
  c = CountF1(V{}, V{4, 4}, 0.5);
  EXPECT_EQ(c.fn, 1);
}

TEST(IoU, HandWorked) {
  // Class 0: pred {0,1}, truth {0,2}: I=1, U=3. Class 1: pred {2,3}, truth
  // {1,3}: I=1, U=3. mIoU = (33.3 + 33.3) / 2.
  IoUAccumulator acc;
  acc.Add(V{0, 0, 1, 1}, V{0, 1, 0, 1});
  EXPECT_NEAR(acc.ClassIoU(0), 100.0 / 3, 1e-9);
  EXPECT_NEAR(acc.ClassIoU(1), 100.0 / 3, 1e-9);
  EXPECT_NEAR(acc.MeanIoU(), 100.0 / 3, 1e-9);
  // A class that never occurs is not averaged in.
  EXPECT_DOUBLE_EQ(acc.ClassIoU(5), -1);
  EXPECT_EQ(acc.num_classes_seen(), 2);
  IoUAccumulator empty;
  EXPECT_DOUBLE_EQ(empty.MeanIoU(), 0.0);
}

TEST(Evaluator, AccumulatesOverSequences) {
  Evaluator ev;
  // Sequence 1: 4 of 4 correct, one segment. Sequence 2: 2 of 4, segments
  // A B vs A A: pred A[0,2) B[2,4) truth A[0,4).
  ASSERT_TRUE(ev.AddSequence(V{1, 1, 1, 1}, V{1, 1, 1, 1}).ok());
  ASSERT_TRUE(ev.AddSequence(V{0, 0, 1, 1}, V{0, 0, 0, 0}).ok());
  ev.AddClip(2, 2);
  ev.AddClip(1, 0);
  const MetricsReport r = ev.Report();
  EXPECT_EQ(r.sequences, 2);
  EXPECT_EQ(r.frames, 8);
  EXPECT_DOUBLE_EQ(r.frame_accuracy, 75.0);
  // Edit: 100 and (1 - 1/2) * 100 -> mean 75.
  EXPECT_DOUBLE_EQ(r.edit, 75.0);
  // F1@50: seq 1 tp 1; seq 2: A[0,2) vs A[0,4) IoU 0.5 -> tp, B fp. tp 2 fp 1 fn 0.
  EXPECT_NEAR(r.f1_50, 2 * (2.0 / 3) * 1.0 / (2.0 / 3 + 1.0) * 100, 1e-9);
  EXPECT_DOUBLE_EQ(r.clip_accuracy, 50.0);
  EXPECT_EQ(r.clips, 2);
  EXPECT_NE(r.ToMarkdown().find("| F1@50 |"), std::string::npos);
}

TEST(Evaluator, RejectsMismatchedOrNegativeLabels) {
  Evaluator ev;
  const Status s = ev.AddSequence(V{1, 2}, V{1});
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("2 predicted labels against 1 true"), std::string::npos);
  EXPECT_FALSE(ev.AddPoints(V{-1}, V{0}).ok());
  EXPECT_EQ(ev.Report().frames, 0);
  EXPECT_DOUBLE_EQ(ev.Report().frame_accuracy, 0.0);
}

TEST(Evaluator, MergeEqualsOneAccumulator) {
  Evaluator a, b, all;
  const V p1 = {0, 1, 1, 2}, t1 = {0, 0, 1, 2}, p2 = {3, 3, 0}, t2 = {3, 0, 0};
  ASSERT_TRUE(a.AddSequence(p1, t1).ok());
  ASSERT_TRUE(b.AddSequence(p2, t2).ok());
  ASSERT_TRUE(all.AddSequence(p1, t1).ok());
  ASSERT_TRUE(all.AddSequence(p2, t2).ok());
  a.Merge(b);
  EXPECT_EQ(a.Report().ToMarkdown(), all.Report().ToMarkdown());
}

}  // namespace
}  // namespace pn4d::datasets
