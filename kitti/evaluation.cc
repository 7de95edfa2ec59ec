#include "kitti/evaluation.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <functional>
#include <stdexcept>
#include <strings.h>

#include "kitti/box_overlap.h"
#include "util/parallel.h"

namespace keylift::kitti {

namespace {

using keylift::util::ParallelFor;

// Ground-truth kinds beyond the three evaluated classes.
constexpr int kKindOther = -1;
constexpr int kKindVan = 3;
constexpr int kKindPersonSitting = 4;
constexpr int kKindDontCare = 5;

bool SameName(const std::string& a, const char* b) { return ::strcasecmp(a.c_str(), b) == 0; }

int EvalClassOf(const std::string& type) {
  if (SameName(type, "Car")) return 0;
  if (SameName(type, "Pedestrian")) return 1;
  if (SameName(type, "Cyclist")) return 2;
  return kKindOther;
}

int GroundTruthKind(const std::string& type) {
  const int c = EvalClassOf(type);
  if (c >= 0) return c;
  if (SameName(type, "Van")) return kKindVan;
  if (SameName(type, "Person_sitting")) return kKindPersonSitting;
  if (SameName(type, "DontCare")) return kKindDontCare;
  return kKindOther;
}

// A frame with everything the matching loops need, overlaps precomputed once
// for all classes, difficulties and threshold sets.
struct PreparedFrame {
  int num_gt = 0;
  int num_det = 0;
  std::vector<int> gt_kind;
  std::vector<double> gt_height;
  std::vector<int> gt_occlusion;
  std::vector<double> gt_truncation;
  std::vector<double> gt_alpha;
  std::vector<int> det_class;
  std::vector<int> det_height;  // truncated to int, as the devkit does
  std::vector<double> det_score;
  std::vector<double> det_alpha;
  std::vector<double> scores_descending;  // det_score sorted, for threshold reuse
  int num_dc = 0;
  // [metric][det * num_gt + gt]: IoU; [metric][det * num_dc + k]: overlap of
  // the detection with DontCare region k over the detection's own area.
  std::array<std::vector<double>, kNumEvalMetrics> iou;
  std::array<std::vector<double>, kNumEvalMetrics> dc_overlap;
};

PreparedFrame Prepare(const EvalFrame& frame) {
  PreparedFrame p;
  p.num_gt = static_cast<int>(frame.ground_truth.size());
  p.num_det = static_cast<int>(frame.detections.size());
  std::vector<int> dc;
  for (int i = 0; i < p.num_gt; ++i) {
    const Object& g = frame.ground_truth[i];
    p.gt_kind.push_back(GroundTruthKind(g.type));
    p.gt_height.push_back(g.box2d(3) - g.box2d(1));
    p.gt_occlusion.push_back(g.occlusion);
    p.gt_truncation.push_back(g.truncation);
    p.gt_alpha.push_back(g.alpha);
    if (p.gt_kind.back() == kKindDontCare) dc.push_back(i);
  }
  p.num_dc = static_cast<int>(dc.size());
  for (const Object& d : frame.detections) {
    p.det_class.push_back(EvalClassOf(d.type));
    p.det_height.push_back(static_cast<int>(std::fabs(d.box2d(1) - d.box2d(3))));
    p.det_score.push_back(d.score.value_or(0.0));
    p.det_alpha.push_back(d.alpha);
  }
  p.scores_descending = p.det_score;
  std::sort(p.scores_descending.begin(), p.scores_descending.end(), std::greater<double>());
  for (int m = 0; m < kNumEvalMetrics; ++m) {
    p.iou[m].assign(static_cast<size_t>(p.num_det) * p.num_gt, 0.0);
    p.dc_overlap[m].assign(static_cast<size_t>(p.num_det) * p.num_dc, 0.0);
  }
  for (int j = 0; j < p.num_det; ++j) {
    const Object& d = frame.detections[j];
    for (int i = 0; i < p.num_gt; ++i) {
      // Only evaluated classes and their neighbours are ever matched.
      const int kind = p.gt_kind[i];
      if (kind == kKindOther || kind == kKindDontCare) continue;
      const Object& g = frame.ground_truth[i];
      const size_t k = static_cast<size_t>(j) * p.num_gt + i;
      p.iou[0][k] = ImageBoxOverlap(d.box2d, g.box2d);
      p.iou[1][k] = BevOverlap(d.box, g.box);
      p.iou[2][k] = Box3dOverlap(d.box, g.box);
    }
    for (int k = 0; k < p.num_dc; ++k) {
      const Object& g = frame.ground_truth[dc[k]];
      const size_t idx = static_cast<size_t>(j) * p.num_dc + k;
      p.dc_overlap[0][idx] = ImageBoxOverlap(d.box2d, g.box2d, OverlapCriterion::kFirst);
      p.dc_overlap[1][idx] = BevOverlap(d.box, g.box, OverlapCriterion::kFirst);
      p.dc_overlap[2][idx] = Box3dOverlap(d.box, g.box, OverlapCriterion::kFirst);
    }
  }
  return p;
}

// cleanData: -1 not considered, 0 valid, 1 ignored (matched but not counted).
int CleanFrame(const PreparedFrame& f,
               int cls,
               int difficulty,
               std::vector<int8_t>* ignored_gt,
               std::vector<int8_t>* ignored_det) {
  int num_valid = 0;
  ignored_gt->resize(f.num_gt);
  for (int i = 0; i < f.num_gt; ++i) {
    const int kind = f.gt_kind[i];
    int valid_class = -1;
    if (kind == cls) {
      valid_class = 1;
    } else if ((cls == 1 && kind == kKindPersonSitting) || (cls == 0 && kind == kKindVan)) {
      valid_class = 0;
    }
    const bool ignore = f.gt_occlusion[i] > kMaxOcclusion[difficulty] ||
                        f.gt_truncation[i] > kMaxTruncation[difficulty] ||
                        f.gt_height[i] < kMinHeight[difficulty];
    if (valid_class == 1 && !ignore) {
      (*ignored_gt)[i] = 0;
      ++num_valid;
    } else if (valid_class == 0 || valid_class == 1) {
      (*ignored_gt)[i] = 1;
    } else {
      (*ignored_gt)[i] = -1;
    }
  }
  ignored_det->resize(f.num_det);
  for (int j = 0; j < f.num_det; ++j) {
    if (f.det_height[j] < kMinHeight[difficulty]) {
      (*ignored_det)[j] = 1;
    } else if (f.det_class[j] == cls) {
      (*ignored_det)[j] = 0;
    } else {
      (*ignored_det)[j] = -1;
    }
  }
  return num_valid;
}

struct FrameStats {
  int tp = 0;
  int fp = 0;
  int fn = 0;
  double similarity = 0.0;
  bool has_similarity = false;
};

// computeStatistics of the devkit. With compute_fp false it only collects the
// scores of true positives (highest-score candidate per ground truth); with
// compute_fp true it counts TP/FP/FN at `score_threshold` (largest-overlap
// candidate), handling DontCare regions and AOS.
void MatchFrame(const PreparedFrame& f,
                int metric,
                const std::vector<int8_t>& ignored_gt,
                const std::vector<int8_t>& ignored_det,
                double min_overlap,
                bool compute_fp,
                double score_threshold,
                bool compute_aos,
                std::vector<char>* assigned,
                std::vector<double>* tp_scores,
                FrameStats* stats) {
  constexpr double kNoDetection = -10000000.0;
  assigned->assign(f.num_det, 0);
  const std::vector<double>& iou = f.iou[metric];
  double similarity = 0.0;
  for (int i = 0; i < f.num_gt; ++i) {
    if (ignored_gt[i] == -1) continue;
    int det_idx = -1;
    double valid_detection = kNoDetection;
    double max_overlap = 0.0;
    bool assigned_ignored_det = false;
    for (int j = 0; j < f.num_det; ++j) {
      if (ignored_det[j] == -1 || (*assigned)[j]) continue;
      if (compute_fp && f.det_score[j] < score_threshold) continue;
      const double overlap = iou[static_cast<size_t>(j) * f.num_gt + i];
      if (!(overlap > min_overlap)) continue;
      if (!compute_fp) {
        if (f.det_score[j] > valid_detection) {
          det_idx = j;
          valid_detection = f.det_score[j];
        }
      } else if ((overlap > max_overlap || assigned_ignored_det) && ignored_det[j] == 0) {
        max_overlap = overlap;
        det_idx = j;
        valid_detection = 1;
        assigned_ignored_det = false;
      } else if (valid_detection == kNoDetection && ignored_det[j] == 1) {
        det_idx = j;
        valid_detection = 1;
        assigned_ignored_det = true;
      }
    }
    if (valid_detection == kNoDetection) {
      if (ignored_gt[i] == 0) ++stats->fn;
    } else if (ignored_gt[i] == 1 || ignored_det[det_idx] == 1) {
      (*assigned)[det_idx] = 1;
    } else {
      ++stats->tp;
      if (tp_scores) tp_scores->push_back(f.det_score[det_idx]);
      if (compute_aos) similarity += (1.0 + std::cos(f.gt_alpha[i] - f.det_alpha[det_idx])) / 2.0;
      (*assigned)[det_idx] = 1;
    }
  }
  if (!compute_fp) return;
  // A detection that is unassigned, of the class, tall enough and above the
  // threshold is a false positive unless it lies in a DontCare region.
  const std::vector<double>& dc = f.dc_overlap[metric];
  for (int j = 0; j < f.num_det; ++j) {
    if ((*assigned)[j] || ignored_det[j] != 0 || f.det_score[j] < score_threshold) continue;
    bool in_dont_care = false;
    for (int k = 0; k < f.num_dc && !in_dont_care; ++k) {
      in_dont_care = dc[static_cast<size_t>(j) * f.num_dc + k] > min_overlap;
    }
    if (!in_dont_care) ++stats->fp;
  }
  if (compute_aos) {
    // FPs add similarity 0; a frame with neither TP nor FP adds nothing.
    stats->has_similarity = stats->tp > 0 || stats->fp > 0;
    stats->similarity = stats->has_similarity ? similarity : 0.0;
  }
}

PrCurve EvaluateCurve(const std::vector<PreparedFrame>& frames,
                      int cls,
                      int metric,
                      int difficulty,
                      double min_overlap,
                      bool compute_aos) {
  std::vector<int8_t> ignored_gt, ignored_det;
  std::vector<char> assigned;
  std::vector<double> scores;
  int num_valid = 0;
  for (const PreparedFrame& f : frames) {
    num_valid += CleanFrame(f, cls, difficulty, &ignored_gt, &ignored_det);
    FrameStats unused;
    MatchFrame(f, metric, ignored_gt, ignored_det, min_overlap, false, 0.0, false, &assigned,
               &scores, &unused);
  }
  const std::vector<double> thresholds = RecallThresholds(std::move(scores), num_valid);
  const int n = std::min<int>(static_cast<int>(thresholds.size()), kNumRecallPoints);
  std::vector<FrameStats> totals(n);
  for (const PreparedFrame& f : frames) {
    CleanFrame(f, cls, difficulty, &ignored_gt, &ignored_det);
    // A frame's statistics depend on the threshold only through the set of
    // detections scoring >= it; thresholds descend, so that set only grows and
    // a frame needs at most num_det + 1 evaluations instead of 41.
    int active = 0;
    int evaluated_active = -1;
    FrameStats s;
    for (int t = 0; t < n; ++t) {
      while (active < f.num_det && f.scores_descending[active] >= thresholds[t]) ++active;
      if (active != evaluated_active) {
        s = FrameStats();
        MatchFrame(f, metric, ignored_gt, ignored_det, min_overlap, true, thresholds[t],
                   compute_aos, &assigned, nullptr, &s);
        evaluated_active = active;
      }
      totals[t].tp += s.tp;
      totals[t].fp += s.fp;
      totals[t].fn += s.fn;
      if (s.has_similarity) totals[t].similarity += s.similarity;
    }
  }
  PrCurve curve;
  curve.has_aos = compute_aos;
  curve.num_ground_truth = num_valid;
  curve.num_thresholds = n;
  for (int t = 0; t < n; ++t) {
    const FrameStats& s = totals[t];
    const int detections = s.tp + s.fp;
    curve.recall[t] = s.tp + s.fn > 0 ? s.tp / static_cast<double>(s.tp + s.fn) : 0.0;
    curve.precision[t] = detections > 0 ? s.tp / static_cast<double>(detections) : 0.0;
    if (compute_aos) curve.aos[t] = detections > 0 ? s.similarity / detections : 0.0;
  }
  for (int t = 0; t < n; ++t) {
    curve.precision[t] = *std::max_element(curve.precision.begin() + t, curve.precision.end());
    if (compute_aos) curve.aos[t] = *std::max_element(curve.aos.begin() + t, curve.aos.end());
  }
  return curve;
}

}  // namespace

const char* EvalClassName(EvalClass c) {
  switch (c) {
    case EvalClass::kCar: return "Car";
    case EvalClass::kPedestrian: return "Pedestrian";
    case EvalClass::kCyclist: return "Cyclist";
  }
  return "?";
}

const char* EvalMetricName(EvalMetric m) {
  switch (m) {
    case EvalMetric::kImage: return "2D";
    case EvalMetric::kBev: return "BEV";
    case EvalMetric::k3d: return "3D";
  }
  return "?";
}

const char* DifficultyName(Difficulty d) {
  switch (d) {
    case Difficulty::kEasy: return "easy";
    case Difficulty::kModerate: return "moderate";
    case Difficulty::kHard: return "hard";
  }
  return "?";
}

OverlapThresholds OverlapThresholds::Strict() {
  OverlapThresholds t;
  for (auto& row : t.value) row = {0.7, 0.5, 0.5};
  return t;
}

OverlapThresholds OverlapThresholds::Loose() {
  OverlapThresholds t;
  for (auto& row : t.value) row = {0.5, 0.25, 0.25};
  return t;
}

void OverlapThresholds::Check() const {
  for (const auto& row : value) {
    for (double v : row) {
      if (!(v >= 0.0 && v < 1.0)) {
        throw std::invalid_argument("overlap threshold " + std::to_string(v) +
                                    " is not in [0, 1)");
      }
    }
  }
}

void EvaluationOptions::Check() const {
  thresholds.Check();
  if (num_threads < 1) {
    throw std::invalid_argument("num_threads must be >= 1, got " + std::to_string(num_threads));
  }
}

double ApR11(const std::array<double, kNumRecallPoints>& precision) {
  double sum = 0.0;
  for (int i = 0; i < kNumRecallPoints; i += 4) sum += precision[i];
  return sum / 11.0 * 100.0;
}

double ApR40(const std::array<double, kNumRecallPoints>& precision) {
  double sum = 0.0;
  for (int i = 1; i < kNumRecallPoints; ++i) sum += precision[i];
  return sum / 40.0 * 100.0;
}

double PrCurve::ApR11() const { return kitti::ApR11(precision); }
double PrCurve::ApR40() const { return kitti::ApR40(precision); }
double PrCurve::AosR11() const { return has_aos ? kitti::ApR11(aos) : 0.0; }
double PrCurve::AosR40() const { return has_aos ? kitti::ApR40(aos) : 0.0; }

std::vector<double> RecallThresholds(std::vector<double> scores, int num_ground_truth) {
  std::sort(scores.begin(), scores.end(), std::greater<double>());
  std::vector<double> thresholds;
  const double n = num_ground_truth;
  const int count = static_cast<int>(scores.size());
  double current_recall = 0.0;
  for (int i = 0; i < count; ++i) {
    const double left_recall = (i + 1) / n;
    const bool last = i == count - 1;
    const double right_recall = last ? left_recall : (i + 2) / n;
    // Skip a score when the next one lands closer to the current recall step.
    if (!last && (right_recall - current_recall) < (current_recall - left_recall)) continue;
    thresholds.push_back(scores[i]);
    current_recall += 1.0 / (kNumRecallPoints - 1.0);
  }
  return thresholds;
}

std::vector<EvaluationResult> EvaluateSets(const std::vector<EvalFrame>& frames,
                                           const std::vector<OverlapThresholds>& sets,
                                           int num_threads) {
  for (const OverlapThresholds& s : sets) s.Check();
  if (num_threads < 1) {
    throw std::invalid_argument("num_threads must be >= 1, got " + std::to_string(num_threads));
  }
  std::vector<PreparedFrame> prepared(frames.size());
  ParallelFor(static_cast<int>(frames.size()), num_threads,
              [&](int i) { prepared[i] = Prepare(frames[i]); });

  // What the detections allow the devkit to evaluate.
  bool compute_aos = true;
  bool evaluated[kNumEvalClasses][kNumEvalMetrics] = {};
  for (const EvalFrame& frame : frames) {
    for (const Object& d : frame.detections) {
      if (d.alpha == -10) compute_aos = false;
      const int c = EvalClassOf(d.type);
      if (c < 0) continue;
      // The devkit's loadDetections: BEV needs only x != -1000, 3D only y.
      const Eigen::Vector3d& t = d.box.location_in_cam;
      if (d.box2d(0) >= 0) evaluated[c][0] = true;
      if (t.x() != -1000) evaluated[c][1] = true;
      if (t.y() != -1000) evaluated[c][2] = true;
    }
  }

  std::vector<EvaluationResult> results(sets.size());
  struct Job {
    int set, cls, metric, difficulty;
  };
  std::vector<Job> jobs;
  for (int s = 0; s < static_cast<int>(sets.size()); ++s) {
    results[s].thresholds = sets[s];
    results[s].aos_computed = compute_aos;
    results[s].num_frames = static_cast<int>(frames.size());
    for (int c = 0; c < kNumEvalClasses; ++c) {
      for (int m = 0; m < kNumEvalMetrics; ++m) {
        results[s].results[c][m].evaluated = evaluated[c][m];
        if (!evaluated[c][m]) continue;
        for (int d = 0; d < kNumDifficulties; ++d) jobs.push_back({s, c, m, d});
      }
    }
  }
  ParallelFor(static_cast<int>(jobs.size()), num_threads, [&](int k) {
    const Job& job = jobs[k];
    const double min_overlap = sets[job.set].value[job.metric][job.cls];
    results[job.set].results[job.cls][job.metric].curves[job.difficulty] =
        EvaluateCurve(prepared, job.cls, job.metric, job.difficulty, min_overlap,
                      compute_aos && job.metric == 0);
  });
  return results;
}

EvaluationResult Evaluate(const std::vector<EvalFrame>& frames,
                          const EvaluationOptions& options) {
  options.Check();
  return EvaluateSets(frames, {options.thresholds}, options.num_threads).front();
}

}  // namespace keylift::kitti
