// The official KITTI object evaluation (devkit_object,
// evaluate_object_3d_offline.cpp), re-implemented with the same semantics:
//
// - classes Car, Pedestrian, Cyclist (type names compared case-insensitively);
//   neighbouring classes (Van for Car, Person_sitting for Pedestrian) are
//   ignored ground truth: a detection on them is neither TP nor FP;
// - difficulties easy / moderate / hard: a ground-truth box counts when
//   occlusion <= 0/1/2, truncation <= 0.15/0.3/0.5 and 2D height >= 40/25/25 px
//   (the devkit ignores `height < MIN_HEIGHT`: a 40.0 px box is easy; the
//   Python evaluators' `<=` is not the devkit's rule); otherwise it is ignored. Detections lower than the minimum height (height truncated
//   to an int, then `< MIN_HEIGHT`) are ignored;
// - unassigned detections overlapping a DontCare region by more than the
//   class threshold (intersection over the detection's own area, in the
//   metric's geometry) are not false positives;
// - matching uses `overlap > threshold` (strict); recall thresholds are the
//   devkit's getThresholds over the scores of the first-pass true positives,
//   41 recall points, precision and AOS made monotone by the maximum to the
//   right; AP R11 = mean of points 0, 4, ..., 40; AP R40 = mean of 1..40;
// - a class is evaluated for a metric only when at least one detection of it
//   is usable for that metric, by the devkit's test alone (2D: x1 >= 0;
//   BEV: x != −1000; 3D: y != −1000); AOS only for 2D and only when no detection
//   has alpha == −10.
// Departures (documented in docs/EVALUATION.md): precision of a recall point
// with no TP and no FP is 0 (the devkit divides 0/0); overlap areas use |dims|.
//
// Example:
//   std::vector<keylift::kitti::EvalFrame> frames = ...;  // gt + detections
//   keylift::kitti::EvaluationResult r = keylift::kitti::Evaluate(frames, {});
//   double ap = r.Get(EvalClass::kCar, EvalMetric::k3d).curves[1].ApR40();
#pragma once

#include <array>
#include <string>
#include <vector>

#include "kitti/label.h"

namespace keylift::kitti {

enum class EvalClass { kCar = 0, kPedestrian = 1, kCyclist = 2 };
enum class EvalMetric { kImage = 0, kBev = 1, k3d = 2 };  // 2D box, bird's eye, 3D
enum class Difficulty { kEasy = 0, kModerate = 1, kHard = 2 };

constexpr int kNumEvalClasses = 3;
constexpr int kNumEvalMetrics = 3;
constexpr int kNumDifficulties = 3;
constexpr int kNumRecallPoints = 41;

const char* EvalClassName(EvalClass c);     // "Car", "Pedestrian", "Cyclist"
const char* EvalMetricName(EvalMetric m);   // "2D", "BEV", "3D"
const char* DifficultyName(Difficulty d);   // "easy", "moderate", "hard"

// Devkit difficulty limits.
constexpr double kMinHeight[3] = {40, 25, 25};
constexpr int kMaxOcclusion[3] = {0, 1, 2};
constexpr double kMaxTruncation[3] = {0.15, 0.3, 0.5};

// Minimum overlap per [metric][class].
struct OverlapThresholds {
  std::array<std::array<double, kNumEvalClasses>, kNumEvalMetrics> value{};
  double Get(EvalMetric m, EvalClass c) const {
    return value[static_cast<int>(m)][static_cast<int>(c)];
  }
  // The devkit's MIN_OVERLAP: Car 0.7, Pedestrian 0.5, Cyclist 0.5 (all metrics).
  static OverlapThresholds Strict();
  // The second set papers report: Car 0.5, Pedestrian 0.25, Cyclist 0.25
  // (all metrics).
  static OverlapThresholds Loose();
  // Throws std::invalid_argument unless every value is in [0, 1).
  void Check() const;
};

// One frame: ground truth (label_2 lines) and detections (result lines; a
// detection without a score counts as score 0).
struct EvalFrame {
  std::string id;
  std::vector<Object> ground_truth;
  std::vector<Object> detections;
};

// A precision curve over the 41 recall points (index i is recall i/40).
struct PrCurve {
  std::array<double, kNumRecallPoints> precision{};  // after max-to-the-right
  std::array<double, kNumRecallPoints> aos{};        // only with has_aos
  std::array<double, kNumRecallPoints> recall{};     // recall reached at each threshold
  bool has_aos = false;
  int num_ground_truth = 0;   // valid (non-ignored) ground truth: the recall denominator
  int num_thresholds = 0;     // score thresholds getThresholds produced (<= 41)

  double ApR11() const;   // percent
  double ApR40() const;   // percent
  double AosR11() const;  // percent, 0 without AOS
  double AosR40() const;
};

struct MetricResult {
  bool evaluated = false;                      // see the header comment
  std::array<PrCurve, kNumDifficulties> curves;  // easy, moderate, hard
};

struct EvaluationResult {
  OverlapThresholds thresholds;
  bool aos_computed = false;
  int num_frames = 0;
  std::array<std::array<MetricResult, kNumEvalMetrics>, kNumEvalClasses> results;

  const MetricResult& Get(EvalClass c, EvalMetric m) const {
    return results[static_cast<int>(c)][static_cast<int>(m)];
  }
};

struct EvaluationOptions {
  OverlapThresholds thresholds = OverlapThresholds::Strict();
  int num_threads = 1;  // >= 1; work is split over (class, metric, difficulty)
  void Check() const;   // throws std::invalid_argument
};

// Evaluates all frames. Several threshold sets share one overlap
// computation: EvaluateSets returns one result per set, in order.
EvaluationResult Evaluate(const std::vector<EvalFrame>& frames,
                          const EvaluationOptions& options);
std::vector<EvaluationResult> EvaluateSets(const std::vector<EvalFrame>& frames,
                                           const std::vector<OverlapThresholds>& sets,
                                           int num_threads);

// The devkit's getThresholds: from the scores of true positives (any order)
// and the number of valid ground truth, the score thresholds that sample
// recall at 0, 1/40, ..., 1 (at most 41).
std::vector<double> RecallThresholds(std::vector<double> scores, int num_ground_truth);

// AP from a 41-point precision curve, percent.
double ApR11(const std::array<double, kNumRecallPoints>& precision);
double ApR40(const std::array<double, kNumRecallPoints>& precision);

}  // namespace keylift::kitti
