// CalibrationAccumulator on detections made from ground truth with errors of
// known size: it must recover the dims spread, the shared keypoint shift
// (without the independent errors' share) and the sigma ratio, match as
// documented, and refuse too little data. No torch (network/calibration.h).
#include "network/calibration.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "network/detector.h"
#include "solver/geometry.h"

namespace keylift::network {
namespace {

struct Scene {
  std::vector<Detection> detections;
  std::vector<kitti::Object> truth;
  std::vector<kitti::KeypointLabel> keypoints;
};

kitti::Object TruthCar(double x) {
  kitti::Object o;
  o.type = "Car";
  o.box2d = Eigen::Vector4d(x, 150, x + 120, 230);
  o.box.dims = Dimensions{1.5, 1.6, 3.9};
  return o;
}

kitti::KeypointLabel AllVisible(double x) {
  kitti::KeypointLabel label;
  label.type = "Car";
  label.template_id = 0;
  for (int j = 0; j < kNumKeypoints; ++j) {
    label.uv_in_image[j] = Eigen::Vector2d(x + 8.0 * j, 160.0 + 4.0 * j);
    label.visible[j] = true;
  }
  return label;
}

double KeypointSigma(int j) { return 0.5 + 0.7 * j; }  // 0.5 ... 9.6 px
constexpr double kMedianSigma = 0.5 * (4.7 + 5.4);    // of the 14 above

// One car per frame: dims = truth * exp(dims_sigma * n); keypoints = truth +
// one pixel shift for all of them, shared * kMedianSigma * n_car (what the
// detector's nuisance adds), + sigma_scale * sigma_j * n_j; alpha = truth +
// orientation_scale * spread * n, the truth's alpha across the pi seam.
Scene ErroneousFrame(std::mt19937* rng, const Eigen::Vector3d& dims_sigma, const Eigen::Vector2d& shared,
                     double sigma_scale = 1.0, double orientation_scale = 1.0) {
  std::normal_distribution<double> n(0.0, 1.0);
  Scene s;
  s.truth.push_back(TruthCar(100));
  s.keypoints.push_back(AllVisible(100));
  Detection d;
  d.box2d = s.truth[0].box2d + Eigen::Vector4d(2, -1, 3, 1);
  d.score = 0.9;
  const Dimensions& t = s.truth[0].box.dims;
  d.dims = Dimensions{t.h * std::exp(dims_sigma(0) * n(*rng)), t.w * std::exp(dims_sigma(1) * n(*rng)),
                      t.l * std::exp(dims_sigma(2) * n(*rng))};
  const Eigen::Vector2d car_shift(shared(0) * kMedianSigma * n(*rng), shared(1) * kMedianSigma * n(*rng));
  for (int j = 0; j < kNumKeypoints; ++j) {
    const double sigma = KeypointSigma(j);
    d.keypoint_sigma_px[j] = sigma;
    d.visibility[j] = 0.9;
    d.keypoint_used[j] = true;
    d.keypoints[j] =
        s.keypoints[0].uv_in_image[j] + car_shift + sigma_scale * sigma * Eigen::Vector2d(n(*rng), n(*rng));
  }
  s.truth[0].alpha = 3.1;
  d.orientation.sigma = 0.05 + 0.1 * std::uniform_real_distribution<double>(0.0, 1.0)(*rng);
  d.orientation.alpha = WrapAngle(s.truth[0].alpha + orientation_scale * d.orientation.sigma * n(*rng));
  s.detections.push_back(d);
  return s;
}

TEST(CalibrationAccumulator, RecoversDimsSpreadSharedShiftAndSigmaRatio) {
  const Eigen::Vector3d dims_sigma(0.05, 0.08, 0.12);
  const Eigen::Vector2d shared(0.5, 0.2);
  const double sigma_scale = 1.2;  // the predicted sigmas are 1.2 times too narrow
  const double orientation_scale = 0.4;  // the orientation spreads 2.5 times too wide
  std::mt19937 rng(7);
  CalibrationAccumulator acc;
  for (int f = 0; f < 20000; ++f) {
    const Scene s = ErroneousFrame(&rng, dims_sigma, shared, sigma_scale, orientation_scale);
    acc.Add(s.detections, s.truth, s.keypoints);
  }
  const CovarianceCalibration c = acc.Finish("test frames");
  EXPECT_EQ(c.source, "test frames");
  EXPECT_EQ(c.frames, 20000);
  EXPECT_EQ(c.matched_cars, 20000);
  EXPECT_EQ(c.shift_cars, 20000);
  for (int k = 0; k < 3; ++k) {
    EXPECT_NEAR(c.dims_sigmas(k), dims_sigma(k), 0.03 * dims_sigma(k)) << k;
    EXPECT_NEAR(c.dims_log_bias(k), 0.0, 0.01) << k;
  }
  // The weighted mean of the independent errors, over the median sigma:
  // std sigma_scale / (kMedianSigma sqrt(sum 1/sigma_j^2)).
  double information = 0.0;
  for (int j = 0; j < kNumKeypoints; ++j) information += 1.0 / (KeypointSigma(j) * KeypointSigma(j));
  const double independent = sigma_scale / (kMedianSigma * std::sqrt(information));
  for (int k = 0; k < 2; ++k) {
    EXPECT_NEAR(c.independent_shift(k), independent, 0.03 * independent) << k;
    EXPECT_NEAR(c.measured_shift(k), std::hypot(shared(k), independent), 0.03 * std::hypot(shared(k), independent))
        << k;
    EXPECT_NEAR(c.shift_sigmas(k), shared(k), 0.05 * shared(k)) << k;
  }
  // The sigmas' scale, without the shared shift in it.
  EXPECT_NEAR(c.keypoint_sigma_ratio, sigma_scale * sigma_scale, 0.02);
  // The orientation spreads' scale, the wrap across pi included.
  EXPECT_NEAR(c.orientation_sigma_scale, orientation_scale, 0.03 * orientation_scale);
  // Front/back flips (10 % of the cars off by pi, some 20 spreads) are left
  // out: the same scale (with them, the root mean square would be some 6
  // times it).
  CalibrationAccumulator flipped;
  for (int f = 0; f < 5000; ++f) {
    Scene s = ErroneousFrame(&rng, dims_sigma, shared, sigma_scale, orientation_scale);
    if (f % 10 == 0) s.detections[0].orientation.alpha = WrapAngle(s.detections[0].orientation.alpha + kPi);
    flipped.Add(s.detections, s.truth, s.keypoints);
  }
  EXPECT_NEAR(flipped.Finish("flips").orientation_sigma_scale, orientation_scale, 0.05 * orientation_scale);
}

TEST(CalibrationAccumulator, MatchesByScoreToCarsAndSkipsTheRest) {
  std::mt19937 rng(3);
  CalibrationAccumulator acc;
  for (int f = 0; f < 40; ++f) {
    Scene s = ErroneousFrame(&rng, Eigen::Vector3d(0.05, 0.05, 0.05), Eigen::Vector2d(0.3, 0.3));
    // A lower-scored duplicate of the car and a detection of nothing, both
    // with absurd dims: neither may be matched.
    Detection duplicate = s.detections[0];
    duplicate.score = 0.5;
    duplicate.dims = Dimensions{10, 10, 10};
    Detection stray = duplicate;
    stray.box2d = Eigen::Vector4d(600, 150, 700, 230);
    s.detections.push_back(duplicate);
    s.detections.push_back(stray);
    // A Pedestrian under a detection: not a candidate.
    kitti::Object person = TruthCar(600);
    person.type = "Pedestrian";
    s.truth.push_back(person);
    s.keypoints.push_back(kitti::KeypointLabel());
    // A car whose keypoints are unlabelled: dims count, no shift.
    s.truth.push_back(TruthCar(900));
    s.keypoints.push_back(kitti::KeypointLabel());
    Detection unlabelled = s.detections[0];
    unlabelled.box2d = s.truth.back().box2d;
    s.detections.push_back(unlabelled);
    acc.Add(s.detections, s.truth, s.keypoints);
  }
  const CovarianceCalibration c = acc.Finish("x");
  EXPECT_EQ(c.matched_cars, 80);
  EXPECT_EQ(c.shift_cars, 40);
  EXPECT_LT(c.dims_sigmas.maxCoeff(), 0.1);
  EXPECT_LT(std::abs(c.dims_log_bias.maxCoeff()), 0.05);
}

TEST(CalibrationAccumulator, RefusesTooLittleDataAndMismatchedLabels) {
  std::mt19937 rng(5);
  CalibrationAccumulator acc;
  for (int f = 0; f < CalibrationAccumulator::kMinCars - 1; ++f) {
    const Scene s = ErroneousFrame(&rng, Eigen::Vector3d::Constant(0.05), Eigen::Vector2d::Constant(0.3));
    acc.Add(s.detections, s.truth, s.keypoints);
  }
  try {
    acc.Finish("x");
    ADD_FAILURE() << "no error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("9 matched"), std::string::npos) << e.what();
  }
  const Scene s = ErroneousFrame(&rng, Eigen::Vector3d::Constant(0.05), Eigen::Vector2d::Constant(0.3));
  EXPECT_THROW(acc.Add(s.detections, s.truth, {}), std::invalid_argument);
  // Non-finite dims (a broken detection) are skipped, not poison the medians.
  CalibrationAccumulator broken;
  Scene zero = s;
  zero.detections[0].dims = Dimensions{0.0, 1.6, 3.9};
  for (int f = 0; f < 20; ++f) broken.Add(zero.detections, zero.truth, zero.keypoints);
  EXPECT_EQ(broken.matched_cars(), 0);
  try {
    broken.Finish("x");
    ADD_FAILURE() << "no error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("20 skipped"), std::string::npos) << e.what();
  }
  // Fewer than 4 keypoints that the geometry used (Detection::keypoint_used;
  // the others stay predicted visible, as next to a cut side): dims only.
  Scene few = s;
  for (int j = 3; j < kNumKeypoints; ++j) few.detections[0].keypoint_used[j] = false;
  CalibrationAccumulator dims_only;
  for (int f = 0; f < 20; ++f) dims_only.Add(few.detections, few.truth, few.keypoints);
  EXPECT_EQ(dims_only.matched_cars(), 20);
  EXPECT_THROW(dims_only.Finish("x"), std::runtime_error);
}

TEST(CovarianceCalibration, JsonRoundTripAndErrorsNameTheSource) {
  CovarianceCalibration c;
  c.dims_sigmas = Eigen::Vector3d(0.06, 0.065, 0.099);
  c.shift_sigmas = Eigen::Vector2d(0.45, 0.21);
  c.source = "data/val (200 frames)";
  c.frames = 200;
  c.matched_cars = 600;
  c.shift_cars = 550;
  c.dims_log_bias = Eigen::Vector3d(0.01, -0.02, 0.03);
  c.measured_shift = Eigen::Vector2d(0.54, 0.24);
  c.independent_shift = Eigen::Vector2d(0.3, 0.12);
  c.keypoint_sigma_ratio = 0.94;
  c.orientation_sigma_scale = 0.42;
  const CovarianceCalibration back = CalibrationFromJson(CalibrationToJson(c), "m.pt");
  EXPECT_EQ(back.orientation_sigma_scale, 0.42);
  // A calibration written before the orientation was measured reads as 1.
  nlohmann::json old = nlohmann::json::parse(CalibrationToJson(c));
  old.erase("orientation_sigma_scale");
  EXPECT_EQ(CalibrationFromJson(old.dump(), "old.pt").orientation_sigma_scale, 1.0);
  EXPECT_EQ(back.dims_sigmas, c.dims_sigmas);
  EXPECT_EQ(back.shift_sigmas, c.shift_sigmas);
  EXPECT_EQ(back.source, c.source);
  EXPECT_EQ(back.shift_cars, 550);
  EXPECT_EQ(back.measured_shift, c.measured_shift);
  EXPECT_EQ(back.keypoint_sigma_ratio, 0.94);
  nlohmann::json negative = nlohmann::json::parse(CalibrationToJson(c));
  negative["dims_sigmas"][0] = -0.5;
  nlohmann::json zero_scale = nlohmann::json::parse(CalibrationToJson(c));
  zero_scale["orientation_sigma_scale"] = 0.0;
  for (const std::string& bad :
       {std::string("[]"), std::string("{\"dims_sigmas\": [1, 2]}"), negative.dump(), zero_scale.dump()}) {
    try {
      CalibrationFromJson(bad, "m.pt");
      ADD_FAILURE() << "accepted " << bad;
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find("m.pt: bad covariance calibration"), std::string::npos) << e.what();
    }
  }
}

}  // namespace
}  // namespace keylift::network
