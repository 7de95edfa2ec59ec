#include "kitti/evaluation.h"

#include <gtest/gtest.h>

#include "tests/kitti/eval_test_util.h"

namespace keylift::kitti {
namespace {

using testing::MakeDontCare;
using testing::MakeObject;

constexpr EvalClass kCar = EvalClass::kCar;

// 41 frames, each with one easy Car and a perfect detection; scores 0.50 ..
// 0.90 so that every TP is its own recall threshold: AP 100.
std::vector<EvalFrame> PerfectCars() {
  std::vector<EvalFrame> frames;
  for (int i = 0; i < 41; ++i) {
    EvalFrame f;
    f.id = std::to_string(i);
    f.ground_truth.push_back(MakeObject("Car", 100, 100, 50, 0, 20));
    Object d = f.ground_truth.back();
    d.score = 0.5 + 0.01 * i;
    f.detections.push_back(d);
    frames.push_back(f);
  }
  return frames;
}

double Ap(const EvaluationResult& r, EvalMetric m, Difficulty d, bool r40) {
  const PrCurve& c = r.Get(kCar, m).curves[static_cast<int>(d)];
  return r40 ? c.ApR40() : c.ApR11();
}

TEST(EvaluationTest, SummariesOnAHandBuiltCurve) {
  // Precision 1 up to recall 0.5 (index 20), 0.5 after.
  std::array<double, kNumRecallPoints> p{};
  for (int i = 0; i < kNumRecallPoints; ++i) p[i] = i <= 20 ? 1.0 : 0.5;
  // R11: indices 0,4,..,20 (6 ones) + 24,..,40 (5 halves) = 8.5 / 11.
  EXPECT_NEAR(ApR11(p), 8.5 / 11.0 * 100.0, 1e-12);
  // R40: indices 1..20 (20 ones) + 21..40 (20 halves) = 30 / 40.
  EXPECT_NEAR(ApR40(p), 75.0, 1e-12);
  // R40 never looks at recall 0; R11 does.
  std::array<double, kNumRecallPoints> only_first{};
  only_first[0] = 1.0;
  EXPECT_NEAR(ApR11(only_first), 100.0 / 11.0, 1e-12);
  EXPECT_EQ(ApR40(only_first), 0.0);
}

TEST(EvaluationTest, RecallThresholdsSampleRecallAsTheDevkit) {
  // Few ground truth: every true positive is a threshold.
  EXPECT_EQ(RecallThresholds({0.6, 0.9, 0.7, 0.8}, 4), (std::vector<double>{0.9, 0.8, 0.7, 0.6}));
  // 80 TPs of 80 gt: recall moves 1/80 per score and 1/40 per threshold, so
  // after the first two every second score is skipped: 0, 1, 3, 5, ..., 79.
  std::vector<double> scores;
  for (int i = 0; i < 80; ++i) scores.push_back(1.0 - i / 100.0);
  const std::vector<double> t = RecallThresholds(scores, 80);
  ASSERT_EQ(t.size(), 41u);
  EXPECT_DOUBLE_EQ(t[0], scores[0]);
  EXPECT_DOUBLE_EQ(t[1], scores[1]);
  for (int k = 2; k < 41; ++k) EXPECT_DOUBLE_EQ(t[k], scores[2 * k - 1]) << k;
  // No true positive, no threshold.
  EXPECT_TRUE(RecallThresholds({}, 10).empty());
}

TEST(EvaluationTest, SingleBoxApIsTheDevkitsNineNine) {
  // One gt, one perfect detection: one threshold, precision 1 at index 0
  // only (the devkit maps the i-th threshold to recall i/40). R11 = 100/11,
  // R40 = 0 — the known small-sample behaviour of the devkit.
  EvalFrame f;
  f.ground_truth.push_back(MakeObject("Car", 100, 100, 50, 0, 20));
  f.detections.push_back(f.ground_truth.back());
  f.detections.back().score = 0.9;
  const EvaluationResult r = Evaluate({f}, {});
  for (int m = 0; m < kNumEvalMetrics; ++m) {
    const MetricResult& mr = r.Get(kCar, static_cast<EvalMetric>(m));
    ASSERT_TRUE(mr.evaluated);
    for (const PrCurve& c : mr.curves) {
      EXPECT_EQ(c.num_ground_truth, 1);
      EXPECT_EQ(c.num_thresholds, 1);
      EXPECT_NEAR(c.ApR11(), 100.0 / 11.0, 1e-9);
      EXPECT_EQ(c.ApR40(), 0.0);
    }
  }
  EXPECT_FALSE(r.Get(EvalClass::kPedestrian, EvalMetric::kImage).evaluated);
  EXPECT_TRUE(r.aos_computed);
  EXPECT_NEAR(r.Get(kCar, EvalMetric::kImage).curves[0].AosR11(), 100.0 / 11.0, 1e-9);
}

TEST(EvaluationTest, PerfectDetectionsGiveHundred) {
  const EvaluationResult r = Evaluate(PerfectCars(), {});
  for (int m = 0; m < kNumEvalMetrics; ++m) {
    for (int d = 0; d < kNumDifficulties; ++d) {
      EXPECT_NEAR(Ap(r, static_cast<EvalMetric>(m), static_cast<Difficulty>(d), false), 100, 1e-9);
      EXPECT_NEAR(Ap(r, static_cast<EvalMetric>(m), static_cast<Difficulty>(d), true), 100, 1e-9);
    }
  }
  EXPECT_NEAR(r.Get(kCar, EvalMetric::kImage).curves[1].AosR40(), 100.0, 1e-9);
}

TEST(EvaluationTest, OneFalsePositiveAboveAllTruePositives) {
  // A score-0.95 detection on nothing: at every threshold TP = k, FP = 1,
  // precision k / (k + 1), monotone max = 41 / 42 everywhere.
  std::vector<EvalFrame> frames = PerfectCars();
  EvalFrame extra;
  extra.ground_truth.push_back(MakeObject("Misc", 300, 100, 60, 8, 30));
  extra.detections.push_back(MakeObject("Car", 300, 100, 60, 8, 30, 0.95));
  frames.push_back(extra);
  const EvaluationResult r = Evaluate(frames, {});
  for (int m = 0; m < kNumEvalMetrics; ++m) {
    EXPECT_NEAR(Ap(r, static_cast<EvalMetric>(m), Difficulty::kModerate, false), 4100.0 / 42, 1e-9);
    EXPECT_NEAR(Ap(r, static_cast<EvalMetric>(m), Difficulty::kModerate, true), 4100.0 / 42, 1e-9);
  }
  // AOS: the FP adds similarity 0 but counts in the denominator.
  EXPECT_NEAR(r.Get(kCar, EvalMetric::kImage).curves[0].AosR40(), 4100.0 / 42, 1e-9);
}

TEST(EvaluationTest, ManyDetectionsInOneFrame) {
  // The same numbers as above with all 41 cars and the FP in one frame, so
  // that one frame sees the set of detections above the threshold grow.
  EvalFrame f;
  for (int i = 0; i < 41; ++i) {
    f.ground_truth.push_back(MakeObject("Car", 50.0 * i, 100, 50, 5.0 * i, 20));
    Object d = f.ground_truth.back();
    d.score = 0.5 + 0.01 * i;
    f.detections.push_back(d);
  }
  f.detections.push_back(MakeObject("Car", 100, 300, 60, -30, 50, 0.95));
  const EvaluationResult r = Evaluate({f}, {});
  for (int m = 0; m < kNumEvalMetrics; ++m) {
    EXPECT_NEAR(Ap(r, static_cast<EvalMetric>(m), Difficulty::kEasy, false), 4100.0 / 42, 1e-9);
    EXPECT_NEAR(Ap(r, static_cast<EvalMetric>(m), Difficulty::kEasy, true), 4100.0 / 42, 1e-9);
  }
  // Without the FP: 100.
  f.detections.pop_back();
  EXPECT_NEAR(Ap(Evaluate({f}, {}), EvalMetric::k3d, Difficulty::kHard, true), 100.0, 1e-9);
}

TEST(EvaluationTest, DontCareRegionsSuppressFalsePositivesIn2dOnly) {
  // The same FP inside a DontCare region (detection area fully inside): not a
  // FP in 2D. DontCare rows carry location -1000, so in BEV and 3D they cover
  // nothing and the detection stays a FP — exactly as in the devkit.
  std::vector<EvalFrame> frames = PerfectCars();
  EvalFrame extra;
  extra.ground_truth.push_back(MakeDontCare(290, 90, 350, 170));
  extra.detections.push_back(MakeObject("Car", 300, 100, 60, 8, 30, 0.95));
  frames.push_back(extra);
  const EvaluationResult r = Evaluate(frames, {});
  EXPECT_NEAR(Ap(r, EvalMetric::kImage, Difficulty::kEasy, false), 100.0, 1e-9);
  EXPECT_NEAR(Ap(r, EvalMetric::kBev, Difficulty::kEasy, false), 4100.0 / 42, 1e-9);
  EXPECT_NEAR(Ap(r, EvalMetric::k3d, Difficulty::kEasy, false), 4100.0 / 42, 1e-9);
  // Partly inside (intersection over the detection's area 0.5 < 0.7): a FP.
  frames.back().ground_truth[0] = MakeDontCare(320, 90, 400, 170);
  const EvaluationResult partial = Evaluate(frames, {});
  EXPECT_NEAR(Ap(partial, EvalMetric::kImage, Difficulty::kEasy, false), 4100.0 / 42, 1e-9);
}

TEST(EvaluationTest, NeighbourClassesAreIgnoredNotFalsePositives) {
  for (const char* neighbour : {"Van", "van"}) {
    std::vector<EvalFrame> frames = PerfectCars();
    EvalFrame extra;
    extra.ground_truth.push_back(MakeObject(neighbour, 300, 100, 60, 8, 30));
    extra.detections.push_back(MakeObject("Car", 300, 100, 60, 8, 30, 0.95));
    frames.push_back(extra);
    const EvaluationResult r = Evaluate(frames, {});
    for (int m = 0; m < kNumEvalMetrics; ++m) {
      EXPECT_NEAR(Ap(r, static_cast<EvalMetric>(m), Difficulty::kHard, true), 100.0, 1e-9)
          << neighbour;
    }
    // Not a Car ground truth either: the recall denominator stays 41.
    EXPECT_EQ(r.Get(kCar, EvalMetric::kImage).curves[2].num_ground_truth, 41);
  }
  // A Truck is not a neighbour of Car: the detection on it is a FP.
  std::vector<EvalFrame> frames = PerfectCars();
  EvalFrame extra;
  extra.ground_truth.push_back(MakeObject("Truck", 300, 100, 60, 8, 30));
  extra.detections.push_back(MakeObject("Car", 300, 100, 60, 8, 30, 0.95));
  frames.push_back(extra);
  EXPECT_NEAR(Ap(Evaluate(frames, {}), EvalMetric::k3d, Difficulty::kHard, true), 4100.0 / 42,
              1e-9);
}

TEST(EvaluationTest, PersonSittingIsIgnoredForPedestrians) {
  std::vector<EvalFrame> frames = PerfectCars();
  for (EvalFrame& f : frames) {
    f.ground_truth[0].type = "Pedestrian";
    f.detections[0].type = "Pedestrian";
  }
  EvalFrame extra;
  extra.ground_truth.push_back(MakeObject("Person_sitting", 300, 100, 60, 8, 30));
  extra.detections.push_back(MakeObject("Pedestrian", 300, 100, 60, 8, 30, 0.95));
  frames.push_back(extra);
  const EvaluationResult r = Evaluate(frames, {});
  const PrCurve& c = r.Get(EvalClass::kPedestrian, EvalMetric::kImage).curves[0];
  EXPECT_NEAR(c.ApR40(), 100.0, 1e-9);
  EXPECT_FALSE(r.Get(kCar, EvalMetric::kImage).evaluated);
}

TEST(EvaluationTest, DifficultyFiltersAtTheirBoundaries) {
  EvalFrame f;
  // Heights: 40 exactly IS easy (evaluate_object_3d_offline.cpp ignores
  // `height < MIN_HEIGHT`; `<=` is the Python evaluators' rule); 39.5 is not.
  // 25 exactly is moderate/hard, 24.5 is not.
  f.ground_truth.push_back(MakeObject("Car", 0, 100, 40.0, 0, 10));
  f.ground_truth.push_back(MakeObject("Car", 100, 100, 40.5, 3, 10));
  f.ground_truth.push_back(MakeObject("Car", 200, 100, 25.0, 6, 10));
  f.ground_truth.push_back(MakeObject("Car", 300, 100, 25.5, 9, 10));
  f.ground_truth.push_back(MakeObject("Car", 800, 100, 39.5, 24, 10));
  f.ground_truth.push_back(MakeObject("Car", 900, 100, 24.5, 27, 10));
  // Occlusion: <= 0 / 1 / 2 per level. Truncation: <= 0.15 / 0.3 / 0.5.
  Object occluded1 = MakeObject("Car", 400, 100, 60, 12, 10);
  occluded1.occlusion = 1;
  Object occluded3 = MakeObject("Car", 500, 100, 60, 15, 10);
  occluded3.occlusion = 3;
  Object truncated15 = MakeObject("Car", 600, 100, 60, 18, 10);
  truncated15.truncation = 0.15;
  Object truncated31 = MakeObject("Car", 700, 100, 60, 21, 10);
  truncated31.truncation = 0.31;
  f.ground_truth.insert(f.ground_truth.end(), {occluded1, occluded3, truncated15, truncated31});
  f.detections.push_back(MakeObject("Car", 0, 100, 40, 0, 10, 0.5));  // keeps Car evaluated
  const EvaluationResult r = Evaluate({f}, {});
  const auto& curves = r.Get(kCar, EvalMetric::kImage).curves;
  // easy: 40, 40.5, truncated15 -> 3 (39.5 too low)
  // moderate: + 39.5, 25, 25.5, occluded1 -> 7 (24.5 too low; truncated31:
  //   0.31 > 0.3)
  // hard: + truncated31 (<= 0.5) -> 8; occluded3 never.
  EXPECT_EQ(curves[0].num_ground_truth, 3);
  EXPECT_EQ(curves[1].num_ground_truth, 7);
  EXPECT_EQ(curves[2].num_ground_truth, 8);
}

TEST(EvaluationTest, MetricEligibilityIsTheDevkitsTest) {
  // loadDetections: BEV is evaluated when some detection of the class has
  // x != -1000, 3D when some has y != -1000; z and the dimensions play no
  // part (a detection with z = -1000 and dims -1 still switches BEV/3D on).
  auto run = [](double x, double y) {
    EvalFrame f;
    f.ground_truth.push_back(MakeObject("Car", 100, 100, 45, 0, 20));
    Object d = MakeObject("Car", 100, 100, 45, x, -1000, 0.9);
    d.box.location_in_cam.y() = y;
    d.box.dims = Dimensions{-1, -1, -1};
    f.detections.push_back(d);
    return Evaluate({f}, {});
  };
  const EvaluationResult both = run(1.0, 1.6);
  EXPECT_TRUE(both.Get(kCar, EvalMetric::kImage).evaluated);
  EXPECT_TRUE(both.Get(kCar, EvalMetric::kBev).evaluated);
  EXPECT_TRUE(both.Get(kCar, EvalMetric::k3d).evaluated);
  const EvaluationResult bev_only = run(1.0, -1000);
  EXPECT_TRUE(bev_only.Get(kCar, EvalMetric::kBev).evaluated);
  EXPECT_FALSE(bev_only.Get(kCar, EvalMetric::k3d).evaluated);
  const EvaluationResult only_3d = run(-1000, 1.6);
  EXPECT_FALSE(only_3d.Get(kCar, EvalMetric::kBev).evaluated);
  EXPECT_TRUE(only_3d.Get(kCar, EvalMetric::k3d).evaluated);
  const EvaluationResult image_only = run(-1000, -1000);
  EXPECT_TRUE(image_only.Get(kCar, EvalMetric::kImage).evaluated);
  EXPECT_FALSE(image_only.Get(kCar, EvalMetric::kBev).evaluated);
  EXPECT_FALSE(image_only.Get(kCar, EvalMetric::k3d).evaluated);
}

TEST(EvaluationTest, DetectionHeightFilterTruncatesToPixels) {
  // A detection 39.9 px high counts as 39 < 40: ignored at easy, so the gt it
  // matches is neither TP nor FN there; at moderate (25 px) it is a TP.
  auto run = [](double det_height) {
    EvalFrame f;
    f.ground_truth.push_back(MakeObject("Car", 100, 100, 45, 0, 20));
    f.detections.push_back(MakeObject("Car", 100, 102, det_height, 0, 20, 0.9));
    return Evaluate({f}, {});
  };
  const EvaluationResult low = run(39.9);
  EXPECT_EQ(low.Get(kCar, EvalMetric::kImage).curves[0].num_thresholds, 0);
  EXPECT_EQ(low.Get(kCar, EvalMetric::kImage).curves[0].ApR11(), 0.0);
  EXPECT_NEAR(low.Get(kCar, EvalMetric::kImage).curves[1].ApR11(), 100.0 / 11, 1e-9);
  const EvaluationResult exact = run(40.0);
  EXPECT_NEAR(exact.Get(kCar, EvalMetric::kImage).curves[0].ApR11(), 100.0 / 11, 1e-9);
}

TEST(EvaluationTest, OverlapMustExceedTheThreshold) {
  // 2D IoU exactly 0.5 (half-shifted box of the same size gives 1/3; use a
  // box covering half the gt: IoU = 0.5) passes the loose Car threshold only
  // if > 0.5: it does not.
  EvalFrame f;
  f.ground_truth.push_back(MakeObject("Car", 100, 100, 50, 0, 20));
  Object d = f.ground_truth.back();
  d.box2d(2) = 120;  // x2: width 20 of 40
  d.score = 0.9;
  f.detections.push_back(d);
  EvaluationOptions loose;
  loose.thresholds = OverlapThresholds::Loose();
  const EvaluationResult r = Evaluate({f}, loose);
  EXPECT_EQ(r.Get(kCar, EvalMetric::kImage).curves[0].ApR11(), 0.0);
  // In BEV/3D the box is identical: a TP at both thresholds.
  EXPECT_NEAR(r.Get(kCar, EvalMetric::kBev).curves[0].ApR11(), 100.0 / 11, 1e-9);
}

TEST(EvaluationTest, AosIsOffWhenAnAlphaIsMinusTen) {
  std::vector<EvalFrame> frames = PerfectCars();
  frames[3].detections[0].alpha = -10;
  const EvaluationResult r = Evaluate(frames, {});
  EXPECT_FALSE(r.aos_computed);
  EXPECT_FALSE(r.Get(kCar, EvalMetric::kImage).curves[0].has_aos);
}

TEST(EvaluationTest, AosWeighsTheAlphaError) {
  // Every detection's alpha off by pi/2: similarity (1 + cos)/2 = 0.5.
  std::vector<EvalFrame> frames = PerfectCars();
  for (EvalFrame& f : frames) f.detections[0].alpha = kPi / 2;
  const EvaluationResult r = Evaluate(frames, {});
  EXPECT_NEAR(r.Get(kCar, EvalMetric::kImage).curves[0].AosR40(), 50.0, 1e-9);
  EXPECT_NEAR(r.Get(kCar, EvalMetric::kImage).curves[0].ApR40(), 100.0, 1e-9);
}

TEST(EvaluationTest, ThreadsDoNotChangeTheResult) {
  std::vector<EvalFrame> frames = PerfectCars();
  frames[5].detections[0].box.location_in_cam.z() += 0.7;  // a worse 3D box
  frames[9].detections.push_back(MakeObject("Car", 500, 100, 30, 9, 40, 0.77));
  EvaluationOptions one, four;
  four.num_threads = 4;
  const EvaluationResult a = Evaluate(frames, one);
  const EvaluationResult b = Evaluate(frames, four);
  for (int m = 0; m < kNumEvalMetrics; ++m) {
    for (int d = 0; d < kNumDifficulties; ++d) {
      EXPECT_EQ(a.results[0][m].curves[d].precision, b.results[0][m].curves[d].precision);
    }
  }
  EXPECT_THROW(Evaluate(frames, EvaluationOptions{OverlapThresholds::Strict(), 0}),
               std::invalid_argument);
}

}  // namespace
}  // namespace keylift::kitti
