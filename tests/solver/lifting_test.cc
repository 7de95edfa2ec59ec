#include "solver/lifting.h"

#include <cmath>
#include <iostream>
#include <limits>
#include <numeric>
#include <random>

#include <gtest/gtest.h>

#include "solver_test_util.h"

namespace keylift {
namespace {

using testing::MakeBox;
using testing::NearestKeypoints;
using testing::Observe;
using testing::SedanTemplate;

TEST(OrientationPrior, CircularMeanAcrossThePiSeam) {
  // Mass on the bins either side of 180 deg: the circular mean is pi, a
  // linear mean of the wrapped centres would be ~0 (the car facing away).
  std::vector<double> bins(kNumOrientationBins, 0.0);
  bins[35] = 0.5;  // centre 177.5 deg
  bins[36] = 0.5;  // centre 182.5 deg = -177.5 deg
  const OrientationPrior prior = OrientationPrior::FromBins(bins);
  EXPECT_NEAR(std::abs(prior.alpha), kPi, 1e-9);
  EXPECT_LT(prior.sigma, 0.1);
  // One-hot at bin 9 (centre 47.5 deg): sigma floored at half a bin.
  std::vector<double> one_hot(kNumOrientationBins, 0.0);
  one_hot[9] = 3.0;  // unnormalised weights are fine
  const OrientationPrior sharp = OrientationPrior::FromBins(one_hot);
  EXPECT_NEAR(sharp.alpha, 47.5 * kPi / 180, 1e-12);
  EXPECT_NEAR(sharp.sigma, kPi / kNumOrientationBins, 1e-12);
  // Uniform: no direction.
  EXPECT_NEAR(OrientationPrior::FromBins(std::vector<double>(72, 1.0)).sigma, kPi, 1e-12);
  EXPECT_THROW(OrientationPrior::FromBins({}), std::invalid_argument);
  EXPECT_THROW(OrientationPrior::FromBins({1.0, std::nan("")}), std::invalid_argument);
  EXPECT_THROW(OrientationPrior::FromBins({0.0, 0.0}), std::invalid_argument);
  EXPECT_THROW(OrientationPrior::FromBins({1.0, -0.5}), std::invalid_argument);
}

TEST(OrientationPrior, SigmaIsTheCircularStdAndHugeWeightsDoNotOverflow) {
  // Two bins 10 deg apart (centres 22.5 and 32.5 deg), weights 1:1: mean
  // 27.5 deg, resultant length R = cos(5 deg), sigma = sqrt(-2 ln R), above
  // the half-bin floor (2.5 deg).
  std::vector<double> bins(kNumOrientationBins, 0.0);
  bins[4] = 1.0;
  bins[6] = 1.0;
  const OrientationPrior prior = OrientationPrior::FromBins(bins);
  const double five_deg = 5.0 * kPi / 180.0;
  EXPECT_NEAR(prior.alpha, 27.5 * kPi / 180.0, 1e-12);
  EXPECT_NEAR(prior.sigma, std::sqrt(-2.0 * std::log(std::cos(five_deg))), 1e-12);
  // The same shape with weights near DBL_MAX: the sums must not overflow.
  std::vector<double> huge = bins;
  for (double& p : huge) p *= 1.5e308;
  const OrientationPrior same = OrientationPrior::FromBins(huge);
  EXPECT_NEAR(same.alpha, prior.alpha, 1e-12);
  EXPECT_NEAR(same.sigma, prior.sigma, 1e-12);
  huge.assign(kNumOrientationBins, 0.0);
  for (int i = 3; i < 6; ++i) huge[i] = 1e308;  // centres 17.5, 22.5, 27.5 deg
  EXPECT_NEAR(OrientationPrior::FromBins(huge).alpha, 22.5 * kPi / 180.0, 1e-12);
}

TEST(Lift, NoiseFreeIsExactWithVerticalPairs) {
  const Camera camera = Camera::KittiDefault();
  const CadTemplate t = SedanTemplate(true);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> x(-12, 12), z(6, 60), yaw(-kPi, kPi);
  int tested = 0;
  int without_pair = 0;
  for (int trial = 0; trial < 200; ++trial) {
    const Box3d truth = MakeBox(x(rng), z(rng), yaw(rng));
    ObjectObservation obs = Observe(truth, t, camera, NearestKeypoints(truth, t, 8));
    obs.orientation = OrientationPrior{truth.Alpha(), 0.1};
    LiftResult lifted;
    if (!Lift(obs, t, camera, LiftOptions(), &lifted) &&
        lifted.status == LiftStatus::kNoVisiblePair) {
      ++without_pair;
      continue;
    }
    ++tested;
    ASSERT_EQ(lifted.status, LiftStatus::kOk) << lifted.message;
    EXPECT_LT((lifted.box.location_in_cam - truth.location_in_cam).norm(), 1e-9);
    EXPECT_LT(std::abs(WrapAngle(lifted.box.yaw - truth.yaw)), 1e-9);
  }
  // The 8 nearest keypoints hold a vertical pair for most poses; a skip count
  // near 200 would make this test vacuous.
  std::cout << tested << " of 200 poses had a visible vertical pair\n";
  EXPECT_GE(tested, 150);
  EXPECT_EQ(tested + without_pair, 200);
}

// A sedan seen from the front left (the windshield's left side is the
// closest pair), every keypoint observed exactly, with its true alpha.
struct FrontLeftCar {
  FrontLeftCar() {
    std::vector<int> all(kNumKeypoints);
    std::iota(all.begin(), all.end(), 0);
    obs = Observe(truth, t, camera, all);
    obs.orientation = OrientationPrior{truth.Alpha(), 0.1};
  }
  const Camera camera = Camera::KittiDefault();
  const CadTemplate t = SedanTemplate(true);
  const Box3d truth = MakeBox(-4.0, 12.0, kPi / 2 + 0.5);
  ObjectObservation obs;
};

TEST(Lift, PicksTheTallestVisiblePair) {
  const FrontLeftCar car;
  const auto& [camera, t, truth, obs] = car;
  LiftResult lifted;
  ASSERT_TRUE(Lift(obs, t, camera, LiftOptions(), &lifted));
  double best = 0;
  int best_pair = -1;
  for (int p = 0; p < kNumVerticalPairs; ++p) {
    const Eigen::Vector3d top = truth.PointInCamera(t.keypoints[kVerticalPairs[p].top]);
    const double height = std::abs(camera.Project(top).y() -
                                   camera.Project(truth.PointInCamera(
                                       t.keypoints[kVerticalPairs[p].bottom])).y());
    if (height > best) best = height, best_pair = p;
  }
  EXPECT_EQ(lifted.vertical_pair, best_pair);
  EXPECT_NEAR(lifted.pair_height_px, best, 1e-9);
}

TEST(Lift, CombinedPairsAreTheInverseVarianceMeanOfTheirLines) {
  const FrontLeftCar car;
  const auto& [camera, t, truth, obs] = car;
  LiftOptions combined;
  combined.combine_pairs = true;
  LiftResult tallest, mean;
  // Noise-free: every line is exact, so is their mean, and the four pairs
  // together are surer than the tallest alone.
  ASSERT_TRUE(Lift(obs, t, camera, LiftOptions(), &tallest));
  ASSERT_TRUE(Lift(obs, t, camera, combined, &mean)) << mean.message;
  EXPECT_EQ(tallest.pairs_combined, 1);
  EXPECT_EQ(mean.pairs_combined, kNumVerticalPairs);
  EXPECT_LT((mean.box.location_in_cam - truth.location_in_cam).norm(), 1e-9);
  EXPECT_LT(std::abs(WrapAngle(mean.box.yaw - truth.yaw)), 1e-9);
  EXPECT_LT(mean.relative_depth_sigma, tallest.relative_depth_sigma);
  const VerticalPair& top_pair = kVerticalPairs[tallest.vertical_pair];
  // Observe() gives every keypoint sigma_px 1.
  EXPECT_NEAR(tallest.relative_depth_sigma, std::sqrt(2.0) / tallest.pair_height_px, 1e-12);

  // Two pairs, each stretched by a different amount, one with less sure
  // points. Each line alone, and the combination: the depth and the location
  // are the means of the lines' weighted by (|K11| dY_p / K22)^2 /
  // (sigma_top^2 + sigma_bottom^2) = (D_p h_p)^2 / (...), D_p the projective
  // depth, and yaw is the fixed point at the mean location.
  ObjectObservation two = obs;
  two.sigma_px.fill(0.0);
  const int other = (tallest.vertical_pair + 1) % kNumVerticalPairs;
  const VerticalPair& other_pair = kVerticalPairs[other];
  for (int j : {top_pair.top, top_pair.bottom, other_pair.top, other_pair.bottom}) two.sigma_px[j] = 1.0;
  two.sigma_px[other_pair.bottom] = 2.0;
  two.uv_in_image[top_pair.top].y() -= 1.5;
  two.uv_in_image[other_pair.top].y() -= 4.0;
  const double t_z = camera.translation().z();
  double weight_sum = 0.0, depth_sum = 0.0, plain_sum = 0.0;
  std::vector<std::pair<double, int>> lines;  // (weight, pair)
  for (int p : {tallest.vertical_pair, other}) {
    ObjectObservation alone = two;
    for (int q = 0; q < kNumVerticalPairs; ++q) {
      if (q == p) continue;
      alone.sigma_px[kVerticalPairs[q].top] = alone.sigma_px[kVerticalPairs[q].bottom] = 0.0;
    }
    LiftResult one, one_combined;
    ASSERT_TRUE(Lift(alone, t, camera, LiftOptions(), &one));
    ASSERT_EQ(one.vertical_pair, p);
    // One line: combine_pairs changes nothing, bit for bit.
    ASSERT_TRUE(Lift(alone, t, camera, combined, &one_combined));
    EXPECT_EQ(one_combined.pairs_combined, 1);
    EXPECT_EQ(one_combined.box.location_in_cam, one.box.location_in_cam);
    EXPECT_EQ(one_combined.box.yaw, one.box.yaw);
    const VerticalPair& pair = kVerticalPairs[p];
    const double variance = std::pow(alone.sigma_px[pair.top], 2) + std::pow(alone.sigma_px[pair.bottom], 2);
    EXPECT_NEAR(one.relative_depth_sigma, std::sqrt(variance) / one.pair_height_px, 1e-12);
    const double w = std::pow((one.depth_m + t_z) * one.pair_height_px, 2) / variance;
    weight_sum += w;
    depth_sum += w * one.depth_m;
    plain_sum += one.depth_m;
    lines.emplace_back(w, p);
  }
  LiftResult both;
  ASSERT_TRUE(Lift(two, t, camera, combined, &both));
  EXPECT_EQ(both.pairs_combined, 2);
  EXPECT_NEAR(both.depth_m, depth_sum / weight_sum, 1e-9);
  EXPECT_NEAR(both.relative_depth_sigma, (both.depth_m + t_z) / std::sqrt(weight_sum), 1e-12);
  Eigen::Vector3d location = Eigen::Vector3d::Zero();
  for (const auto& [w, p] : lines) {
    const VerticalPair& pair = kVerticalPairs[p];
    const double h_p = std::abs(two.uv_in_image[pair.top].y() - two.uv_in_image[pair.bottom].y());
    const double depth = std::abs(camera.fy()) * (t.keypoints[pair.bottom].y() - t.keypoints[pair.top].y()) *
                             truth.dims.h / (camera.intrinsics()(2, 2) * h_p) - t_z;
    const Eigen::Vector3d mid = camera.BackProject(0.5 * (two.uv_in_image[pair.top] + two.uv_in_image[pair.bottom]), depth);
    const Eigen::Vector3d k_mid = 0.5 * (t.keypoints[pair.top] + t.keypoints[pair.bottom]);
    location += w * (mid - RotationY(both.box.yaw) * ScaledPointInObject<double>(truth.dims.AsHwl(), k_mid));
  }
  location /= weight_sum;
  EXPECT_LT((both.box.location_in_cam - location).norm(), 1e-9);
  EXPECT_LT(std::abs(WrapAngle(YawFromAlpha(truth.Alpha(), location.x(), location.z()) - both.box.yaw)), 1e-9);
  // The two lines disagree enough for the weights to matter: their plain
  // mean is elsewhere.
  EXPECT_GT(std::abs(both.depth_m - 0.5 * plain_sum), 1e-3);

  // A second pair too short (or behind the camera) is left out: the lift is
  // the first line's alone.
  ObjectObservation flat = two;
  flat.uv_in_image[other_pair.top].y() = flat.uv_in_image[other_pair.bottom].y() + 0.5;
  LiftResult flat_tallest, flat_combined;
  ASSERT_TRUE(Lift(flat, t, camera, LiftOptions(), &flat_tallest));
  ASSERT_TRUE(Lift(flat, t, camera, combined, &flat_combined));
  EXPECT_EQ(flat_combined.pairs_combined, 1);
  EXPECT_EQ(flat_combined.box.location_in_cam, flat_tallest.box.location_in_cam);
}

// The lift with its location fitted to every visible keypoint.
LiftOptions KeypointFit() {
  LiftOptions options;
  options.fit_keypoints = true;
  return options;
}

// The whitened reprojection error of the visible keypoints at a box.
double KeypointResidual(const ObjectObservation& obs, const CadTemplate& t, const Camera& camera, const Box3d& box) {
  double sum = 0.0;
  for (int j = 0; j < kNumKeypoints; ++j) {
    if (!obs.IsVisible(j)) continue;
    sum += (camera.Project(box.PointInCamera(t.keypoints[j])) - obs.uv_in_image[j]).squaredNorm() /
           (obs.sigma_px[j] * obs.sigma_px[j]);
  }
  return sum;
}

TEST(Lift, KeypointFitIsExactNoiseFreeAndBeatsThePairWithNoise) {
  const FrontLeftCar car;
  const auto& [camera, t, truth, obs] = car;
  const LiftOptions fit = KeypointFit();
  LiftOptions fit_box = fit;
  fit_box.fit_box_sigma = 2.0;
  fit_box.fit_box_sigma_v = 0.7;
  LiftResult pair, fitted, boxed;
  ASSERT_TRUE(Lift(obs, t, camera, LiftOptions(), &pair));
  ASSERT_TRUE(Lift(obs, t, camera, fit, &fitted)) << fitted.message;
  ASSERT_TRUE(Lift(obs, t, camera, fit_box, &boxed)) << boxed.message;
  EXPECT_EQ(pair.keypoints_fitted, 0);
  EXPECT_EQ(fitted.keypoints_fitted, kNumKeypoints);
  EXPECT_EQ(boxed.keypoints_fitted, kNumKeypoints);
  EXPECT_EQ(fitted.fit_box_sides, 0);
  EXPECT_EQ(boxed.fit_box_sides, 4);  // the box lies inside the image
  for (const LiftResult* r : {&fitted, &boxed}) {
    EXPECT_LT(r->chi2, 1e-12);
    EXPECT_EQ(r->dof, 2 * kNumKeypoints + r->fit_box_sides - 3);
    EXPECT_EQ(r->residual_scale, 1.0);
    EXPECT_LT((r->box.location_in_cam - truth.location_in_cam).norm(), 1e-8);
    EXPECT_LT(std::abs(WrapAngle(r->box.yaw - truth.yaw)), 1e-9);
    EXPECT_NEAR(r->depth_m, truth.location_in_cam.z(), 1e-8);
  }
  // The depth sigma is the keypoints' alone, with or without the box
  // sides, and 14 keypoints are surer than one pair.
  EXPECT_NEAR(boxed.relative_depth_sigma, fitted.relative_depth_sigma, 1e-12);
  EXPECT_LT(fitted.relative_depth_sigma, 0.5 * pair.relative_depth_sigma);

  // 1 px noise on every keypoint, 400 seeded draws at the same pose: the fit
  // has a lower reprojection error than the pair lift in every draw, a
  // smaller depth error on average, and its depth spread is its predicted
  // sigma (at the keypoints' sigma_px of 1 px, times the depth).
  std::mt19937 rng(11);
  std::vector<int> all(kNumKeypoints);
  std::iota(all.begin(), all.end(), 0);
  double pair_error = 0.0, fit_error = 0.0, fit_z2 = 0.0, predicted = 0.0, reduced_chi2 = 0.0;
  const int draws = 400;
  for (int i = 0; i < draws; ++i) {
    ObjectObservation noisy = Observe(truth, t, camera, all, 1.0, &rng);
    noisy.orientation = obs.orientation;
    ASSERT_TRUE(Lift(noisy, t, camera, LiftOptions(), &pair));
    ASSERT_TRUE(Lift(noisy, t, camera, fit, &fitted));
    EXPECT_LT(KeypointResidual(noisy, t, camera, fitted.box), KeypointResidual(noisy, t, camera, pair.box));
    // The reported chi-square is the whitened residual at the fitted box.
    const double chi2 = KeypointResidual(noisy, t, camera, fitted.box);
    EXPECT_NEAR(fitted.chi2, chi2, 1e-9 * chi2);
    EXPECT_EQ(fitted.dof, 2 * kNumKeypoints - 3);
    EXPECT_EQ(fitted.residual_scale, ResidualScale(fitted.chi2, fitted.dof));
    reduced_chi2 += chi2 / (2 * kNumKeypoints - 3);
    const double dz = fitted.box.location_in_cam.z() - truth.location_in_cam.z();
    pair_error += std::abs(pair.box.location_in_cam.z() - truth.location_in_cam.z());
    fit_error += std::abs(dz);
    fit_z2 += dz * dz;
    predicted += fitted.relative_depth_sigma * fitted.depth_m;
  }
  EXPECT_LT(fit_error, 0.5 * pair_error);
  // 1 px noise at sigma_px 1: the reduced chi-square (3 of the 28
  // coordinates fit the location) averages 1.
  EXPECT_NEAR(reduced_chi2 / draws, 1.0, 0.05);
  const double spread = std::sqrt(fit_z2 / draws);
  EXPECT_NEAR(spread / (predicted / draws), 1.0, 0.15) << spread << " m against " << predicted / draws;
}

// LiftResult::chi2, dof and residual_scale: the whitened squared residuals at
// the fitted box, each keypoint at its own sigma_px and each box side at its
// axis's sigma, without the Huber weights the fit used.
TEST(Lift, KeypointFitChiSquareIsTheWhitenedResidualAtTheFit) {
  const FrontLeftCar car;
  const auto& [camera, t, truth, obs] = car;
  std::mt19937 rng(23);
  std::uniform_real_distribution<double> sigma(1.0, 2.2);
  std::normal_distribution<double> noise(0.0, 1.0);
  ObjectObservation noisy = obs;
  for (int j = 0; j < kNumKeypoints; ++j) {
    noisy.sigma_px[j] = sigma(rng);
    noisy.uv_in_image[j] += Eigen::Vector2d(noise(rng), noise(rng)) * noisy.sigma_px[j];
  }
  *noisy.box2d += Eigen::Vector4d(1.5, -0.4, -2.0, 0.6);
  LiftOptions o = KeypointFit();
  o.fit_box_sigma = 2.0;
  o.fit_box_sigma_v = 0.7;
  o.fit_huber = 1.0;  // some residuals beyond it: the chi-square has no Huber weights
  LiftResult r;
  ASSERT_TRUE(Lift(noisy, t, camera, o, &r)) << r.message;
  ASSERT_EQ(r.fit_box_sides, 4);
  const double keypoints = KeypointResidual(noisy, t, camera, r.box);
  const Eigen::Vector4d rect = *ProjectedRectangle(r.box, camera);
  double box = 0.0;
  for (int side = 0; side < 4; ++side) {
    box += std::pow((rect(side) - (*noisy.box2d)(side)) / (side % 2 == 0 ? 2.0 : 0.7), 2);
  }
  EXPECT_NEAR(r.chi2, keypoints + box, 1e-9 * (keypoints + box));
  EXPECT_GT(box, 0.1);
  EXPECT_EQ(r.dof, 2 * kNumKeypoints + 4 - 3);
  EXPECT_EQ(r.residual_scale, std::max(1.0, r.chi2 / r.dof));
}

TEST(Lift, KeypointFitLeansOnTheBoxSidesAtTheirSigma) {
  // Every keypoint 3 px too low (a shared shift the keypoints cannot see):
  // the surer the exact 2D box's sides, the closer the fitted box's
  // projected rectangle is to the 2D box, and the nearer the truth.
  const FrontLeftCar car;
  const auto& [camera, t, truth, obs] = car;
  ObjectObservation shifted = obs;
  for (Eigen::Vector2d& uv : shifted.uv_in_image) uv.y() += 3.0;
  const LiftOptions fit = KeypointFit();
  double previous_gap = std::numeric_limits<double>::infinity(), first_error = 0.0, last_error = 0.0;
  for (double sigma : {0.0, 1.0, 0.25, 0.05}) {
    LiftOptions o = fit;
    o.fit_box_sigma = o.fit_box_sigma_v = sigma;
    LiftResult r;
    ASSERT_TRUE(Lift(shifted, t, camera, o, &r)) << r.message;
    const double gap = (*ProjectedRectangle(r.box, camera) - *obs.box2d).cwiseAbs().maxCoeff();
    EXPECT_LT(gap, previous_gap) << "box sigma " << sigma;
    previous_gap = gap;
    last_error = (r.box.location_in_cam - truth.location_in_cam).norm();
    if (sigma == 0.0) first_error = last_error;
  }
  EXPECT_LT(previous_gap, 0.1);
  EXPECT_LT(last_error, 0.5 * first_error);
  // Without an image size the border cannot be checked: no box sides.
  const Camera no_size(camera.projection());
  LiftOptions o = fit;
  o.fit_box_sigma = o.fit_box_sigma_v = 0.25;
  LiftResult with_box, without_size, keypoints_only;
  ASSERT_TRUE(Lift(shifted, t, no_size, o, &without_size));
  ASSERT_TRUE(Lift(shifted, t, no_size, fit, &keypoints_only));
  EXPECT_EQ(without_size.box.location_in_cam, keypoints_only.box.location_in_cam);
  o.fit_box_sigma = -1.0;
  EXPECT_THROW(Lift(shifted, t, camera, o, &with_box), std::invalid_argument);
  o.fit_box_sigma = std::nan("");
  EXPECT_THROW(Lift(shifted, t, camera, o, &with_box), std::invalid_argument);
}

TEST(Lift, KeypointFitWithHuberResistsAnOutlier) {
  // One keypoint 40 px off: plain least squares follows it, Huber's loss at
  // 2 sigmas (2 px: these keypoints' sigma_px is 1) much less; noise-free,
  // both are exact.
  const FrontLeftCar car;
  const auto& [camera, t, truth, obs] = car;
  const LiftOptions plain = KeypointFit();
  LiftOptions robust = plain;
  robust.fit_huber = 2.0;
  LiftResult exact;
  ASSERT_TRUE(Lift(obs, t, camera, robust, &exact));
  EXPECT_LT((exact.box.location_in_cam - truth.location_in_cam).norm(), 1e-8);
  LiftResult pair;
  ASSERT_TRUE(Lift(obs, t, camera, LiftOptions(), &pair));
  ObjectObservation outlier = obs;
  int far_off = 0;  // a keypoint outside the tallest pair
  while (far_off == kVerticalPairs[pair.vertical_pair].top || far_off == kVerticalPairs[pair.vertical_pair].bottom) {
    ++far_off;
  }
  outlier.uv_in_image[far_off] += Eigen::Vector2d(40.0, 0.0);
  LiftResult followed, resisted;
  ASSERT_TRUE(Lift(outlier, t, camera, plain, &followed));
  ASSERT_TRUE(Lift(outlier, t, camera, robust, &resisted));
  const double plain_error = (followed.box.location_in_cam - truth.location_in_cam).norm();
  const double robust_error = (resisted.box.location_in_cam - truth.location_in_cam).norm();
  EXPECT_GT(plain_error, 0.05);
  EXPECT_LT(robust_error, 0.4 * plain_error) << plain_error;
  robust.fit_huber = -1.0;
  EXPECT_THROW(Lift(obs, t, camera, robust, &resisted), std::invalid_argument);
}

TEST(Lift, KeypointFitKeepsThePairLiftWhenItCannotFit) {
  // Only the tallest pair visible: two keypoints, four equations, exact.
  const FrontLeftCar car;
  const auto& [camera, t, truth, obs] = car;
  LiftResult pair;
  ASSERT_TRUE(Lift(obs, t, camera, LiftOptions(), &pair));
  const VerticalPair& tallest = kVerticalPairs[pair.vertical_pair];
  ObjectObservation two = obs;
  two.sigma_px.fill(0.0);
  two.sigma_px[tallest.top] = two.sigma_px[tallest.bottom] = 1.0;
  const LiftOptions fit = KeypointFit();
  LiftResult fitted;
  ASSERT_TRUE(Lift(two, t, camera, fit, &fitted));
  EXPECT_EQ(fitted.keypoints_fitted, 2);
  EXPECT_LT((fitted.box.location_in_cam - truth.location_in_cam).norm(), 1e-8);
  // Every vertical pair 40 % too short: the tallest one's line is 67 % too
  // far (beyond the box centre's true depth), the fit to every keypoint
  // nearer (the wheels and headlights are exact). With
  // min_depth_m between the fitted centre's depth and the pair lift's line
  // and centre the fit leaves the allowed depths, and the pair lift is kept
  // as it is.
  ObjectObservation short_pair = obs;
  for (const VerticalPair& p : kVerticalPairs) {
    const Eigen::Vector2d mid = 0.5 * (obs.uv_in_image[p.top] + obs.uv_in_image[p.bottom]);
    for (int j : {p.top, p.bottom}) short_pair.uv_in_image[j] = mid + 0.6 * (obs.uv_in_image[j] - mid);
  }
  LiftResult far, near;
  ASSERT_TRUE(Lift(short_pair, t, camera, LiftOptions(), &far));
  ASSERT_TRUE(Lift(short_pair, t, camera, fit, &near));
  ASSERT_GT(near.keypoints_fitted, 0);
  const double far_z = std::min(far.pair_depth_m, far.box.location_in_cam.z());
  ASSERT_LT(near.box.location_in_cam.z() + 0.5, far_z);
  LiftOptions deep = fit;
  deep.min_depth_m = far_z - 0.25;
  LiftResult kept, kept_pair;
  deep.fit_keypoints = false;
  ASSERT_TRUE(Lift(short_pair, t, camera, deep, &kept_pair));
  deep.fit_keypoints = true;
  ASSERT_TRUE(Lift(short_pair, t, camera, deep, &kept)) << kept.message;
  EXPECT_EQ(kept.keypoints_fitted, 0);
  EXPECT_EQ(kept.box.location_in_cam, kept_pair.box.location_in_cam);
  EXPECT_EQ(kept.depth_m, kept_pair.depth_m);
  EXPECT_EQ(kept.relative_depth_sigma, kept_pair.relative_depth_sigma);
  EXPECT_EQ(kept.chi2, 0.0);
  EXPECT_EQ(kept.dof, 0);
  EXPECT_EQ(kept.residual_scale, 1.0);
}

// LiftOptions::box_fallback: no visible vertical pair, but a 2D box and
// some keypoints: the box of the given dims at alpha whose projected
// rectangle is the 2D box, flagged; off (the default) it stays kNoVisiblePair.
TEST(Lift, BoxFallbackLiftsACarWithNoVisiblePairFromItsBox) {
  const Camera camera = Camera::KittiDefault();
  const CadTemplate t = SedanTemplate(true);
  for (const Box3d& truth : {MakeBox(1.0, 15.0, 0.3), MakeBox(-7.0, 30.0, -2.0), MakeBox(4.0, 8.0, 1.6)}) {
    ObjectObservation obs = Observe(truth, t, camera, {kWheelFl, kWheelRl, kHeadlightL});
    obs.orientation = OrientationPrior{truth.Alpha(), 0.1};
    LiftResult r;
    EXPECT_FALSE(Lift(obs, t, camera, LiftOptions(), &r));
    EXPECT_EQ(r.status, LiftStatus::kNoVisiblePair);
    LiftOptions fallback;
    fallback.box_fallback = true;
    ASSERT_TRUE(Lift(obs, t, camera, fallback, &r)) << r.message;
    EXPECT_TRUE(r.from_box2d);
    EXPECT_EQ(r.vertical_pair, -1);
    EXPECT_LT((r.box.location_in_cam - truth.location_in_cam).norm(), 1e-6 * truth.location_in_cam.norm())
        << truth.location_in_cam.transpose() << " box " << obs.box2d->transpose() << " got "
        << r.box.location_in_cam.transpose() << " rect " << ProjectedRectangle(r.box, camera)->transpose();
    EXPECT_LT(std::abs(WrapAngle(r.box.yaw - truth.yaw)), 1e-6);
    EXPECT_LT((*ProjectedRectangle(r.box, camera) - *obs.box2d).cwiseAbs().maxCoeff(), 1e-6);
    // Without a box, or without a visible keypoint, there is nothing to lift.
    ObjectObservation no_box = obs;
    no_box.box2d.reset();
    EXPECT_FALSE(Lift(no_box, t, camera, fallback, &r));
    EXPECT_EQ(r.status, LiftStatus::kNoVisiblePair);
    ObjectObservation nothing = obs;
    nothing.sigma_px.fill(0.0);
    EXPECT_FALSE(Lift(nothing, t, camera, fallback, &r));
    EXPECT_EQ(r.status, LiftStatus::kNoVisiblePair);
  }
  // A box cut by the border at the top and the bottom lifts from its width;
  // cut on both axes, not at all.
  const Box3d truth = MakeBox(1.0, 15.0, 0.3);
  ObjectObservation obs = Observe(truth, t, camera, {kWheelFl, kWheelRl});
  obs.orientation = OrientationPrior{truth.Alpha(), 0.1};
  const Camera short_image = camera.WithImageSize(1242, static_cast<int>((*obs.box2d)(3)));
  LiftOptions fallback;
  fallback.box_fallback = true;
  LiftResult r;
  ASSERT_TRUE(Lift(obs, t, short_image, fallback, &r)) << r.message;
  EXPECT_LT((r.box.location_in_cam - truth.location_in_cam).norm(), 1e-6 * truth.location_in_cam.norm());
  const Camera tiny = camera.WithImageSize(static_cast<int>((*obs.box2d)(2)), static_cast<int>((*obs.box2d)(3)));
  EXPECT_FALSE(Lift(obs, t, tiny, fallback, &r));
}

TEST(Lift, DegenerateInputsGiveAStatusNeverNaN) {
  const Camera camera = Camera::KittiDefault();
  const CadTemplate t = SedanTemplate(true);
  const Box3d truth = MakeBox(1.0, 15.0, 0.3);
  std::vector<int> all(kNumKeypoints);
  std::iota(all.begin(), all.end(), 0);
  const ObjectObservation good = Observe(truth, t, camera, all);
  LiftResult r;

  ObjectObservation none = good;
  none.sigma_px.fill(0.0);
  EXPECT_FALSE(Lift(none, t, camera, LiftOptions(), &r));
  EXPECT_EQ(r.status, LiftStatus::kNoVisiblePair);
  EXPECT_FALSE(r.message.empty());

  ObjectObservation one = none;
  one.sigma_px[kWindshieldTopL] = 1.0;
  EXPECT_FALSE(Lift(one, t, camera, LiftOptions(), &r));
  EXPECT_EQ(r.status, LiftStatus::kNoVisiblePair);

  ObjectObservation row = good;  // every keypoint on one image row
  for (auto& uv : row.uv_in_image) uv.y() = 180.0;
  EXPECT_FALSE(Lift(row, t, camera, LiftOptions(), &r));
  EXPECT_EQ(r.status, LiftStatus::kDegeneratePair);

  ObjectObservation nan = good;
  nan.uv_in_image[kWindshieldBottomL].x() = std::nan("");
  EXPECT_FALSE(Lift(nan, t, camera, LiftOptions(), &r));
  EXPECT_EQ(r.status, LiftStatus::kInvalidInput);

  for (Dimensions dims : {Dimensions{0, 1.6, 3.9}, Dimensions{1.5, -1.6, 3.9},
                          Dimensions{1.5, 1.6, std::nan("")}}) {
    ObjectObservation bad_dims = good;
    bad_dims.dims = dims;
    EXPECT_FALSE(Lift(bad_dims, t, camera, LiftOptions(), &r));
    EXPECT_EQ(r.status, LiftStatus::kInvalidInput);
  }

  // A sigma_px that is negative, not finite or outside [kMinKeypointSigmaPx,
  // kMaxKeypointSigmaPx] is a caller error, not "not visible".
  for (double sigma : {-0.5, 1e-9, 1e7, std::nan(""), std::numeric_limits<double>::infinity()}) {
    ObjectObservation bad = good;
    bad.sigma_px[kWheelRr] = sigma;
    EXPECT_FALSE(Lift(bad, t, camera, LiftOptions(), &r));
    EXPECT_EQ(r.status, LiftStatus::kInvalidInput);
    EXPECT_NE(r.message.find("wheel_rr"), std::string::npos) << r.message;
  }

  // A template is plain data: a vertical pair indexing past the 14 keypoints
  // or a keypoint outside the normalised box is refused (no out-of-bounds read).
  CadTemplate bad_pair = t;
  bad_pair.vertical_pairs[2].top = 1000000;
  EXPECT_FALSE(Lift(good, bad_pair, camera, LiftOptions(), &r));
  EXPECT_EQ(r.status, LiftStatus::kInvalidInput);
  EXPECT_NE(r.message.find("vertical pair"), std::string::npos) << r.message;
  CadTemplate outside = t;
  outside.keypoints[kHeadlightL].x() = 0.9;
  EXPECT_FALSE(Lift(good, outside, camera, LiftOptions(), &r));
  EXPECT_EQ(r.status, LiftStatus::kInvalidInput);
  EXPECT_NE(r.message.find("headlight_l"), std::string::npos) << r.message;

  // A metric pair height so small that the lifted depth lands behind the
  // camera's minimum depth is refused, with a finite depth reported.
  ObjectObservation behind = good;
  behind.dims.h = 1e-4;  // tiny metric height -> depth below min_depth_m
  EXPECT_FALSE(Lift(behind, t, camera, LiftOptions(), &r));
  EXPECT_EQ(r.status, LiftStatus::kBehindCamera);
  EXPECT_TRUE(std::isfinite(r.pair_depth_m));

  // The one ValidateObservation rule of Lift and Refine: an orientation prior
  // with sigma <= 0 and a 2D box with x2 <= x1 are refused by both, with the
  // same message.
  ObjectObservation zero_sigma = good;
  zero_sigma.orientation = OrientationPrior{0.3, 0.0};
  ObjectObservation flat_box = good;
  flat_box.box2d = Eigen::Vector4d(500, 150, 400, 200);
  for (const ObjectObservation& bad : {zero_sigma, flat_box}) {
    EXPECT_FALSE(Lift(bad, t, camera, LiftOptions(), &r));
    EXPECT_EQ(r.status, LiftStatus::kInvalidInput);
    EXPECT_EQ(r.message, ValidateObservation(bad, t));
    EXPECT_FALSE(r.message.empty());
  }
  EXPECT_NE(ValidateObservation(zero_sigma, t).find("sigma 0"), std::string::npos)
      << ValidateObservation(zero_sigma, t);
  EXPECT_EQ(ValidateObservation(good, t), "");
}

}  // namespace
}  // namespace keylift

namespace keylift {
namespace {

// A camera whose image v axis points up (K11 < 0) is a valid projection; the
// depth from the pair height must use |f_y|.
TEST(Lift, ExactWithAnUpwardImageAxis) {
  Eigen::Matrix<double, 3, 4> p2 = Camera::KittiDefault().projection();
  p2.row(1) *= -1.0;
  const Camera camera(p2);
  const CadTemplate t = SedanTemplate(true);
  const Box3d truth = MakeBox(-2.0, 18.0, 0.7);
  ObjectObservation obs = Observe(truth, t, camera, NearestKeypoints(truth, t, 8));
  obs.orientation = OrientationPrior{truth.Alpha(), 0.1};
  LiftResult lifted;
  ASSERT_TRUE(Lift(obs, t, camera, LiftOptions(), &lifted)) << lifted.message;
  EXPECT_LT((lifted.box.location_in_cam - truth.location_in_cam).norm(), 1e-9);
}

}  // namespace
}  // namespace keylift
