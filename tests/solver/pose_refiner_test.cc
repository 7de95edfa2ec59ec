#include "solver/pose_refiner.h"

#include <cmath>
#include <iostream>
#include <limits>
#include <memory>
#include <numeric>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <gtest/gtest.h>

#include "solver/residuals.h"

#include "solver_test_util.h"

namespace keylift {
namespace {

using testing::MakeBox;
using testing::NearestKeypoints;
using testing::Observe;
using testing::SedanTemplate;
using testing::WithSigma;

double YawError(double a, double b) { return std::abs(WrapAngle(a - b)); }

class PoseRefinerTest : public ::testing::Test {
 protected:
  const Camera camera_ = Camera::KittiDefault();
  const CadTemplate template_ = SedanTemplate(false);  // leaning pillars: Lift is approximate
  std::mt19937 rng_{42};
};

TEST_F(PoseRefinerTest, NoiseFreeRoundTripRecoversThePose) {
  std::uniform_real_distribution<double> x(-10, 10), z(6, 50), yaw(-kPi, kPi);
  int tested = 0;
  double worst_lift = 0.0;
  for (int trial = 0; trial < 100; ++trial) {
    const Box3d truth = MakeBox(x(rng_), z(rng_), yaw(rng_));
    ObjectObservation obs = Observe(truth, template_, camera_, NearestKeypoints(truth, template_, 8));
    obs.orientation = OrientationPrior{truth.Alpha(), 0.2};
    for (auto backend : {RefineOptions::Backend::kTinySolver, RefineOptions::Backend::kCeresProblem}) {
      RefineOptions options;
      options.solver.backend = backend;
      RefineResult result;
      if (!LiftAndRefine(obs, template_, camera_, options, &result)) {
        ASSERT_EQ(result.status, RefineStatus::kLiftFailed) << result.summary.message;
        continue;
      }
      ++tested;
      worst_lift = std::max(worst_lift, (result.lift.box.location_in_cam - truth.location_in_cam).norm());
      EXPECT_LT((result.box.location_in_cam - truth.location_in_cam).norm(), 1e-6)
          << result.summary.BriefReport();
      EXPECT_LT(YawError(result.box.yaw, truth.yaw), 1e-6);
      EXPECT_TRUE(result.summary.converged);
      EXPECT_EQ(result.quality_flags & kQualityHighResidual, 0u);
    }
  }
  EXPECT_GT(tested, 100);
  // The refinement had something to do: leaning pillars bias the closed form.
  EXPECT_GT(worst_lift, 1e-3);
}

TEST_F(PoseRefinerTest, BackendsReachTheSameMinimumUnderNoise) {
  for (int trial = 0; trial < 30; ++trial) {
    const Box3d truth = MakeBox(-3.0 + 0.2 * trial, 10.0 + trial, 0.1 * trial);
    ObjectObservation obs = WithSigma(
        Observe(truth, template_, camera_, NearestKeypoints(truth, template_, 9), 2.0, &rng_), 2.0);
    obs.orientation = OrientationPrior{truth.Alpha() + 0.05, 0.17};
    obs.uv_in_image[obs.IsVisible(0) ? 0 : 13] += Eigen::Vector2d(30, -20);  // an outlier
    RefineOptions tiny, ceres_problem;
    tiny.solver.backend = RefineOptions::Backend::kTinySolver;
    // Tight tolerances: the question is whether both minimise the same cost.
    tiny.solver.function_tolerance = ceres_problem.solver.function_tolerance = 1e-14;
    ceres_problem.solver.backend = RefineOptions::Backend::kCeresProblem;
    RefineResult a, b;
    ASSERT_TRUE(LiftAndRefine(obs, template_, camera_, tiny, &a)) << a.summary.message;
    ASSERT_TRUE(LiftAndRefine(obs, template_, camera_, ceres_problem, &b)) << b.summary.message;
    EXPECT_NEAR(a.summary.final_cost, b.summary.final_cost, 1e-6 * (1 + b.summary.final_cost));
    EXPECT_LT((a.box.location_in_cam - b.box.location_in_cam).norm(), 1e-4);
    EXPECT_LT(YawError(a.box.yaw, b.box.yaw), 1e-5);
  }
}

// The default tolerances stop early on noisy data (that is where the speed
// comes from); the pose must then be within a small fraction of its own
// standard deviation of the tightly converged optimum.
TEST_F(PoseRefinerTest, DefaultTolerancesStopWithinNoiseOfTheOptimum) {
  std::uniform_real_distribution<double> x(-8, 8), z(8, 45), yaw(-kPi, kPi);
  for (int trial = 0; trial < 100; ++trial) {
    const Box3d truth = MakeBox(x(rng_), z(rng_), yaw(rng_));
    ObjectObservation obs = WithSigma(
        Observe(truth, template_, camera_, NearestKeypoints(truth, template_, 9), 0.5, &rng_), 0.5);
    obs.orientation = OrientationPrior{truth.Alpha() + 0.1, 0.17};
    RefineOptions fast, tight;
    fast.covariance.compute = true;
    tight.solver.function_tolerance = 1e-15;
    tight.solver.parameter_tolerance = 1e-14;
    RefineResult a, b;
    ASSERT_TRUE(LiftAndRefine(obs, template_, camera_, fast, &a));
    ASSERT_TRUE(LiftAndRefine(obs, template_, camera_, tight, &b));
    ASSERT_TRUE(a.covariance.has_value());
    for (int i = 0; i < 3; ++i) {
      EXPECT_LT(std::abs(a.box.location_in_cam(i) - b.box.location_in_cam(i)),
                0.02 * std::sqrt((*a.covariance)(i, i)))
          << "trial " << trial << " axis " << i;
    }
    EXPECT_LT(YawError(a.box.yaw, b.box.yaw), 0.02 * std::sqrt((*a.covariance)(3, 3)));
    EXPECT_LE(a.summary.iterations, b.summary.iterations);
  }
}

TEST_F(PoseRefinerTest, PerKeypointHuberResistsTwoOutliers) {
  int flips = 0, refined = 0;
  const int trials = 200;
  std::uniform_real_distribution<double> x(-8, 8), z(8, 40), yaw(-kPi, kPi), mag(20, 60),
      angle(-kPi, kPi);
  for (int trial = 0; trial < trials; ++trial) {
    const Box3d truth = MakeBox(x(rng_), z(rng_), yaw(rng_));
    const std::vector<int> visible = NearestKeypoints(truth, template_, 8);
    ObjectObservation obs = Observe(truth, template_, camera_, visible, 1.0, &rng_);
    obs.orientation = OrientationPrior{truth.Alpha() + 0.1, 0.17};
    for (int k = 0; k < 2; ++k) {
      const double a = angle(rng_);
      obs.uv_in_image[visible[(trial + 3 * k) % 8]] += mag(rng_) * Eigen::Vector2d(std::cos(a), std::sin(a));
    }
    RefineOptions options;
    RefineResult result;
    if (!LiftAndRefine(obs, template_, camera_, options, &result)) continue;
    ++refined;
    if (YawError(result.box.yaw, truth.yaw) > kPi / 6) ++flips;
  }
  // Most cars lift (8 nearest keypoints hold a vertical pair); a run where
  // nothing refines must not pass for "no flips".
  EXPECT_GT(refined, trials * 3 / 4);
  EXPECT_LE(flips, trials / 100);
}

TEST_F(PoseRefinerTest, FourYawStartsRecoverWithoutOrientationPrior) {
  int flips = 0, refined = 0;
  std::uniform_real_distribution<double> x(-8, 8), z(8, 35), yaw(-kPi, kPi);
  for (int trial = 0; trial < 100; ++trial) {
    const Box3d truth = MakeBox(x(rng_), z(rng_), yaw(rng_));
    ObjectObservation obs =
        Observe(truth, template_, camera_, NearestKeypoints(truth, template_, 10), 0.5, &rng_);
    RefineOptions options;  // no orientation prior at all
    RefineResult result;
    if (!LiftAndRefine(obs, template_, camera_, options, &result)) continue;
    ++refined;
    EXPECT_EQ(result.summary.num_starts, 4);
    if (YawError(result.box.yaw, truth.yaw) > kPi / 6) ++flips;
  }
  EXPECT_GT(refined, 50);
  EXPECT_LE(flips, refined / 50);
}

TEST_F(PoseRefinerTest, RefinesDimensionsWithPrior) {
  const Box3d truth = MakeBox(2.0, 14.0, 0.8, {1.45, 1.75, 4.3});
  std::vector<int> all(kNumKeypoints);
  std::iota(all.begin(), all.end(), 0);
  ObjectObservation obs = Observe(truth, template_, camera_, all);
  obs.dims = {1.52, 1.63, 3.88};  // the class mean, not the truth
  obs.orientation = OrientationPrior{truth.Alpha(), 0.1};
  RefineOptions options;
  options.priors.refine_dimensions = true;
  options.priors.dims_sigma_m = 10.0;  // weak prior: the keypoints decide
  RefineResult result;
  ASSERT_TRUE(LiftAndRefine(obs, template_, camera_, options, &result)) << result.summary.message;
  // One image fixes the car's shape, not its scale: (dims, location) and
  // (s dims, s location) project alike (up to P2's 5 mm t_z), so the prior
  // sets the scale. The shape must match the truth, and the fit be exact.
  const Dimensions& d = result.box.dims;
  EXPECT_NEAR(d.l / d.h, 4.3 / 1.45, 1e-3);
  EXPECT_NEAR(d.w / d.h, 1.75 / 1.45, 1e-3);
  const double scale = d.h / 1.45;
  EXPECT_LT((result.box.location_in_cam - scale * truth.location_in_cam).norm(), 0.01);
  for (double r : result.summary.keypoint_residual_px) EXPECT_LT(r, 1e-3);
  // Shape moved away from the class mean (l/h 2.55) towards the truth (2.97).
  EXPECT_GT(d.l / d.h, 2.9);
  options.solver.backend = RefineOptions::Backend::kTinySolver;
  EXPECT_THROW(options.Check(), std::invalid_argument);
}

TEST_F(PoseRefinerTest, DegenerateAndBadInputsGiveStatusNeverNaN) {
  const Box3d truth = MakeBox(1.0, 15.0, 0.3);
  std::vector<int> all(kNumKeypoints);
  std::iota(all.begin(), all.end(), 0);
  const ObjectObservation good = Observe(truth, template_, camera_, all);
  const RefineOptions options;
  RefineResult r;
  auto expect_clean = [&](const RefineResult& result) {
    EXPECT_FALSE(result.summary.message.empty());
    EXPECT_TRUE(result.box.location_in_cam.allFinite());
  };

  ObjectObservation none = good;
  none.sigma_px.fill(0.0);
  EXPECT_FALSE(LiftAndRefine(none, template_, camera_, options, &r));
  EXPECT_EQ(r.status, RefineStatus::kInvalidInput);
  expect_clean(r);

  ObjectObservation one = none;
  one.sigma_px[kWheelFl] = 1.0;
  EXPECT_FALSE(LiftAndRefine(one, template_, camera_, options, &r));
  EXPECT_EQ(r.status, RefineStatus::kLiftFailed);
  EXPECT_EQ(r.lift.status, LiftStatus::kNoVisiblePair);
  expect_clean(r);
  // Refine from a given box with one keypoint: runs, flags few keypoints.
  ASSERT_TRUE(Refine(one, template_, camera_, truth, options, &r));
  EXPECT_TRUE(r.quality_flags & kQualityFewKeypoints);
  EXPECT_TRUE(r.box.location_in_cam.allFinite());

  ObjectObservation row = good;
  for (auto& uv : row.uv_in_image) uv.y() = 180.0;
  EXPECT_FALSE(LiftAndRefine(row, template_, camera_, options, &r));
  EXPECT_EQ(r.lift.status, LiftStatus::kDegeneratePair);

  ObjectObservation nan = good;
  nan.uv_in_image[kHeadlightL].y() = std::nan("");
  EXPECT_FALSE(LiftAndRefine(nan, template_, camera_, options, &r));
  EXPECT_EQ(r.status, RefineStatus::kInvalidInput);
  EXPECT_NE(r.summary.message.find("headlight_l"), std::string::npos);

  Box3d behind = truth;
  behind.location_in_cam.z() = -15.0;
  EXPECT_FALSE(Refine(good, template_, camera_, behind, options, &r));
  EXPECT_EQ(r.status, RefineStatus::kInvalidInput);
  EXPECT_NE(r.summary.message.find("behind"), std::string::npos);

  for (Dimensions dims : {Dimensions{0, 1.6, 3.9}, Dimensions{-1.5, 1.6, 3.9}}) {
    ObjectObservation bad = good;
    bad.dims = dims;
    EXPECT_FALSE(LiftAndRefine(bad, template_, camera_, options, &r));
    EXPECT_EQ(r.status, RefineStatus::kInvalidInput);
  }

  for (double sigma : {-0.5, 1e-7, 2e6, std::nan(""), std::numeric_limits<double>::infinity()}) {
    ObjectObservation bad = good;
    bad.sigma_px[kWheelFr] = sigma;
    EXPECT_FALSE(Refine(bad, template_, camera_, truth, options, &r));
    EXPECT_EQ(r.status, RefineStatus::kInvalidInput);
    EXPECT_NE(r.summary.message.find("wheel_fr"), std::string::npos) << r.summary.message;
  }

  ObjectObservation inverted = good;  // x2 < x1
  *inverted.box2d = Eigen::Vector4d(700, 100, 500, 300);
  EXPECT_FALSE(Refine(inverted, template_, camera_, truth, options, &r));
  EXPECT_EQ(r.status, RefineStatus::kInvalidInput);
  EXPECT_NE(r.summary.message.find("2D box"), std::string::npos) << r.summary.message;

  // A template whose vertical pair indexes past the keypoints: a status, no
  // out-of-bounds read, also on the batch's worker threads.
  CadTemplate bad_template = template_;
  bad_template.vertical_pairs[0].bottom = -7;
  EXPECT_FALSE(LiftAndRefine(good, bad_template, camera_, options, &r));
  EXPECT_EQ(r.status, RefineStatus::kInvalidInput);
  EXPECT_FALSE(Refine(good, bad_template, camera_, truth, options, &r));
  EXPECT_EQ(r.status, RefineStatus::kInvalidInput);
  const std::vector<RefineResult> batch = LiftAndRefineBatch(
      {{good, &template_, &camera_}, {good, &bad_template, &camera_}}, options, 2);
  EXPECT_EQ(batch[0].status, RefineStatus::kOk);
  EXPECT_EQ(batch[1].status, RefineStatus::kInvalidInput);

  // Refine uses the observation's dims; the initial box's dims do not matter
  // (not even NaN ones, which made its centre NaN and read as "behind").
  Box3d no_dims = truth;
  no_dims.dims = Dimensions{std::nan(""), 0.0, 0.0};
  ASSERT_TRUE(Refine(good, template_, camera_, no_dims, options, &r)) << r.summary.message;
  EXPECT_LT((r.box.location_in_cam - truth.location_in_cam).norm(), 1e-6);
  EXPECT_EQ(r.box.dims.h, good.dims.h);

  // Finite but absurd pixels: a status or a finite result, never ok with an
  // infinite cost (the Ceres back end returned that for 1e160).
  for (double big : {1e12, 1e160, 1e300}) {
    for (auto backend : {RefineOptions::Backend::kTinySolver, RefineOptions::Backend::kCeresProblem}) {
      ObjectObservation far = good;
      far.orientation = OrientationPrior{truth.Alpha(), 0.2};
      far.uv_in_image[kWheelFl] = Eigen::Vector2d(big, -big);
      RefineOptions far_options;
      far_options.solver.backend = backend;
      if (LiftAndRefine(far, template_, camera_, far_options, &r)) {
        EXPECT_TRUE(std::isfinite(r.summary.final_cost)) << big << " " << r.summary.BriefReport();
        for (double px : r.summary.keypoint_residual_px) EXPECT_TRUE(std::isfinite(px)) << big;
      } else {
        EXPECT_EQ(r.status, RefineStatus::kSolverFailed) << big;
      }
    }
  }

  RefineOptions bad_options;
  bad_options.noise.keypoint_huber = -1.0;
  EXPECT_THROW(LiftAndRefine(good, template_, camera_, bad_options, &r), std::invalid_argument);
}

// Mean normalised estimation error squared of [x, y, z, yaw] under the
// reported covariance: chi-square with 4 dof when calibrated, mean 4. With
// 400 trials the sampling sd of the mean is sqrt(8 / 400) = 0.14; the
// tolerance [3.4, 4.6] leaves room for the mild non-linearity.
TEST_F(PoseRefinerTest, CovarianceIsCalibrated) {
  for (auto backend : {RefineOptions::Backend::kTinySolver, RefineOptions::Backend::kCeresProblem}) {
    std::mt19937 rng(11);
    std::uniform_real_distribution<double> x(-6, 6), z(8, 25), yaw(-kPi, kPi);
    std::normal_distribution<double> prior_noise(0.0, 0.15);
    double sum = 0.0;
    int n = 0;
    for (int trial = 0; trial < 400; ++trial) {
      const Box3d truth = MakeBox(x(rng), z(rng), yaw(rng));
      ObjectObservation obs =
          Observe(truth, template_, camera_, NearestKeypoints(truth, template_, 10), 1.0, &rng);
      obs.box2d.reset();
      obs.orientation = OrientationPrior{truth.Alpha() + prior_noise(rng), 0.15};
      RefineOptions options;
      options.solver.backend = backend;
      options.noise.keypoint_huber = 1e3;  // pure least squares: Gaussian noise here
      options.covariance.compute = true;
      RefineResult result;
      if (!LiftAndRefine(obs, template_, camera_, options, &result)) continue;
      ASSERT_TRUE(result.covariance.has_value());
      Eigen::Vector4d error;
      error << result.box.location_in_cam - truth.location_in_cam,
          WrapAngle(result.box.yaw - truth.yaw);
      sum += error.dot(result.covariance->ldlt().solve(error));
      ++n;
    }
    ASSERT_GT(n, 300);
    const double mean = sum / n;
    std::cout << "backend " << static_cast<int>(backend) << ": mean NEES " << mean
              << " over " << n << " trials\n";
    EXPECT_GT(mean, 3.4) << "backend " << static_cast<int>(backend);
    EXPECT_LT(mean, 4.6) << "backend " << static_cast<int>(backend);
  }
}

// covariance_box_sigma_px changes the covariance only: the pose is the
// same, the covariance grows with it, and a huge value gives the covariance
// of the same problem without its box term (evaluated at the same pose).
TEST_F(PoseRefinerTest, CovarianceBoxSigmaChangesOnlyTheCovariance) {
  const Box3d truth = MakeBox(2.0, 18.0, 0.7);
  const ObjectObservation obs =
      Observe(truth, template_, camera_, NearestKeypoints(truth, template_, 8), 1.0, &rng_);
  ASSERT_TRUE(obs.box2d.has_value());
  RefineOptions options;
  options.covariance.compute = true;
  options.noise.keypoint_huber = 1e3;
  options.noise.box_huber = 1e3;
  RefineResult plain, loose, huge;
  ASSERT_TRUE(LiftAndRefine(obs, template_, camera_, options, &plain));
  options.covariance.box_sigma_px = 4.0 * options.noise.box_sigma_px;
  ASSERT_TRUE(LiftAndRefine(obs, template_, camera_, options, &loose));
  options.covariance.box_sigma_px = 1e6;
  ASSERT_TRUE(LiftAndRefine(obs, template_, camera_, options, &huge));
  EXPECT_EQ(plain.box.location_in_cam, loose.box.location_in_cam);
  EXPECT_EQ(plain.box.yaw, loose.box.yaw);
  ASSERT_TRUE(plain.covariance && loose.covariance && huge.covariance);
  EXPECT_GT((*loose.covariance)(2, 2), 1.05 * (*plain.covariance)(2, 2));
  EXPECT_GT((*huge.covariance)(2, 2), (*loose.covariance)(2, 2));
  // Without the box term: one iteration from the same pose (it moves by
  // much less than its sigma), so the covariance is evaluated about there.
  ObjectObservation no_box = obs;
  no_box.box2d.reset();
  RefineOptions keypoints_only;
  keypoints_only.covariance.compute = true;
  keypoints_only.noise.keypoint_huber = 1e3;
  keypoints_only.solver.max_iterations = 1;
  RefineResult reference;
  ASSERT_TRUE(Refine(no_box, template_, camera_, plain.box, keypoints_only, &reference));
  ASSERT_TRUE(reference.covariance.has_value());
  EXPECT_TRUE(huge.covariance->isApprox(*reference.covariance, 2e-2))
      << *huge.covariance << "\n vs\n" << *reference.covariance;
  RefineOptions bad;
  bad.covariance.box_sigma_px = 3.0;
  bad.priors.refine_dimensions = true;
  EXPECT_THROW(bad.Check(), std::invalid_argument);
  bad.priors.refine_dimensions = false;
  bad.covariance.box_sigma_px = -1.0;
  EXPECT_THROW(bad.Check(), std::invalid_argument);
}

// The covariance's nuisances against Monte Carlo: refining noise-free
// keypoints with dims held at truth * (1 + s_k n_k), or with every keypoint
// shifted by (s_u n_u, s_v n_v), n ~ N(0, 1), spreads the solutions by what
// the added term says (the sampling error of a variance over 400 trials is
// ~7 %; the tolerances leave room for the non-linearity).
TEST_F(PoseRefinerTest, CovarianceNuisancesMatchMonteCarlo) {
  const Box3d truth = MakeBox(3.0, 16.0, 0.6);
  ObjectObservation clean =
      Observe(truth, template_, camera_, NearestKeypoints(truth, template_, 10));
  clean.box2d.reset();
  clean.orientation = OrientationPrior{truth.Alpha(), 0.15};
  RefineOptions options;
  options.noise.keypoint_huber = 1e3;
  options.covariance.compute = true;
  RefineResult plain;
  ASSERT_TRUE(LiftAndRefine(clean, template_, camera_, options, &plain));
  ASSERT_TRUE(plain.covariance.has_value());

  const Eigen::Vector3d dims_sigma(0.05, 0.04, 0.08);
  const Eigen::Vector2d shift_sigma(2.0, 1.0);
  for (const bool dims : {true, false}) {
    RefineOptions with = options;
    if (dims) {
      with.covariance.dims_sigma_fraction = dims_sigma;
    } else {
      with.covariance.keypoint_shift_sigma_px = shift_sigma;
    }
    RefineResult nuisance;
    ASSERT_TRUE(LiftAndRefine(clean, template_, camera_, with, &nuisance));
    ASSERT_TRUE(nuisance.covariance.has_value());
    EXPECT_EQ(nuisance.box.location_in_cam, plain.box.location_in_cam);  // covariance only
    const Eigen::Matrix4d added = *nuisance.covariance - *plain.covariance;

    std::mt19937 rng(dims ? 5 : 6);
    std::normal_distribution<double> n(0.0, 1.0);
    RefineOptions no_covariance = options;
    no_covariance.covariance.compute = false;
    std::vector<Eigen::Vector4d> poses;
    for (int trial = 0; trial < 400; ++trial) {
      ObjectObservation obs = clean;
      if (dims) {
        obs.dims = Dimensions::FromHwl(truth.dims.AsHwl().cwiseProduct(
            Eigen::Vector3d::Ones() + dims_sigma.cwiseProduct(Eigen::Vector3d(n(rng), n(rng), n(rng)))));
      } else {
        const Eigen::Vector2d shift = shift_sigma.cwiseProduct(Eigen::Vector2d(n(rng), n(rng)));
        for (auto& uv : obs.uv_in_image) uv += shift;
      }
      RefineResult result;
      ASSERT_TRUE(LiftAndRefine(obs, template_, camera_, no_covariance, &result));
      Eigen::Vector4d pose;
      pose << result.box.location_in_cam - plain.box.location_in_cam,
          WrapAngle(result.box.yaw - plain.box.yaw);
      poses.push_back(pose);
    }
    Eigen::Matrix4d empirical = Eigen::Matrix4d::Zero();
    for (const Eigen::Vector4d& p : poses) empirical += p * p.transpose();
    empirical /= static_cast<double>(poses.size());
    for (int i = 0; i < 4; ++i) {
      EXPECT_NEAR(empirical(i, i), added(i, i), 0.2 * added(i, i))
          << (dims ? "dims" : "shift") << " diagonal " << i << "\nadded\n" << added
          << "\nempirical\n" << empirical;
    }
    EXPECT_LT((empirical - added).norm(), 0.2 * added.norm())
        << (dims ? "dims" : "shift") << "\nadded\n" << added << "\nempirical\n" << empirical;
    // Not a rescaled copy of the keypoint covariance: a wrong Jacobian or a
    // missing gain would not give the Monte Carlo spread above.
    EXPECT_GT(added(2, 2), 0.0);
  }

  RefineOptions bad;
  bad.covariance.dims_sigma_fraction(1) = -0.1;
  EXPECT_THROW(bad.Check(), std::invalid_argument);
  bad.covariance.dims_sigma_fraction(1) = std::nan("");
  EXPECT_THROW(bad.Check(), std::invalid_argument);
  bad.covariance.dims_sigma_fraction(1) = 0.1;
  bad.Check();
  bad.priors.refine_dimensions = true;  // its dimension prior is in the covariance already
  try {
    bad.Check();
    ADD_FAILURE() << "refine_dimensions with dims_sigma_fraction passed Check()";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("dims_sigma_fraction"), std::string::npos) << e.what();
  }
  RefineOptions bad_shift;
  bad_shift.covariance.keypoint_shift_sigma_px(0) = std::numeric_limits<double>::infinity();
  EXPECT_THROW(bad_shift.Check(), std::invalid_argument);
}

// RefineOptions::Priors::custom: a depth prior of the caller's (a range
// sensor) written once as a templated functor moves both back ends to the
// same pose near its value, and the covariance sees it.
struct DepthPrior {
  static constexpr int kNumResiduals = 1;
  double z = 0.0, sigma = 0.01;
  template <typename T>
  bool operator()(const T* pose, T* residuals) const {
    residuals[0] = (pose[2] - T(z)) / T(sigma);
    return true;
  }
};

// A custom prior that can never be evaluated.
struct Unavailable {
  static constexpr int kNumResiduals = 1;
  template <typename T>
  bool operator()(const T*, T* residuals) const {
    residuals[0] = T(0.0);
    return false;
  }
};

TEST_F(PoseRefinerTest, CustomPriorReachesBothBackendsAndTheCovariance) {
  const Box3d truth = MakeBox(-2.0, 20.0, 1.1);
  const ObjectObservation obs =
      Observe(truth, template_, camera_, NearestKeypoints(truth, template_, 9), 1.0, &rng_);
  RefineOptions options;
  options.covariance.compute = true;
  RefineResult plain;
  ASSERT_TRUE(LiftAndRefine(obs, template_, camera_, options, &plain));
  const double target = truth.location_in_cam.z() + 1.0;  // 1 m off what the image says
  ASSERT_GT(std::abs(plain.box.location_in_cam.z() - target), 0.5);
  options.priors.custom = {MakePosePrior(DepthPrior{target, 0.01})};
  RefineResult tiny, ceres_result;
  options.solver.backend = RefineOptions::Backend::kTinySolver;
  ASSERT_TRUE(LiftAndRefine(obs, template_, camera_, options, &tiny));
  options.solver.backend = RefineOptions::Backend::kCeresProblem;
  ASSERT_TRUE(LiftAndRefine(obs, template_, camera_, options, &ceres_result));
  EXPECT_NEAR(tiny.box.location_in_cam.z(), target, 0.02);
  EXPECT_LT((tiny.box.location_in_cam - ceres_result.box.location_in_cam).norm(), 1e-4);
  EXPECT_LT(YawError(tiny.box.yaw, ceres_result.box.yaw), 1e-4);
  ASSERT_TRUE(tiny.covariance && ceres_result.covariance && plain.covariance);
  EXPECT_LT((*tiny.covariance)(2, 2), 1.0001 * 0.01 * 0.01);
  EXPECT_LT((*tiny.covariance)(2, 2), 0.1 * (*plain.covariance)(2, 2));
  EXPECT_NEAR((*ceres_result.covariance)(2, 2), (*tiny.covariance)(2, 2), 0.05 * (*tiny.covariance)(2, 2));

  // A prior that cannot be evaluated: no back end returns a pose or a NaN.
  for (auto backend : {RefineOptions::Backend::kTinySolver, RefineOptions::Backend::kCeresProblem}) {
    RefineOptions failing;
    failing.solver.backend = backend;
    failing.covariance.compute = true;
    failing.priors.custom = {MakePosePrior(Unavailable{})};
    RefineResult result;
    EXPECT_FALSE(LiftAndRefine(obs, template_, camera_, failing, &result)) << static_cast<int>(backend);
    EXPECT_EQ(result.status, RefineStatus::kSolverFailed) << static_cast<int>(backend);
  }

  RefineOptions bad;
  bad.priors.custom = {nullptr};
  EXPECT_THROW(bad.Check(), std::invalid_argument);
  bad.priors.custom.clear();
  for (int i = 0; i <= kMaxCustomPriorResiduals; ++i) bad.priors.custom.push_back(MakePosePrior(DepthPrior{}));
  try {
    bad.Check();
    ADD_FAILURE() << kMaxCustomPriorResiduals + 1 << " custom residuals passed Check()";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("priors.custom"), std::string::npos) << e.what();
  }
}

// Items of several frames, each with its own camera (a second camera with a
// different focal length and image size), and uneven work (a third of the
// objects without an orientation prior take 4 yaw starts): every thread count
// gives the serial results, in order.
// RefineSummary::chi2, dof and residual_scale: the whitened squared residuals
// of the keypoints (at their own sigma_px) and the uncut box sides at the
// solution, without Huber weights or priors; both back ends agree, and with
// noise at the stated sigmas the reduced chi-square averages 1.
TEST_F(PoseRefinerTest, SummaryReportsTheChiSquareAtTheSolution) {
  std::uniform_real_distribution<double> sigma(0.5, 3.0);
  const Box3d truth = MakeBox(2.0, 18.0, 0.6);
  ObjectObservation obs = Observe(truth, template_, camera_, NearestKeypoints(truth, template_, 10), 1.0, &rng_);
  for (double& s : obs.sigma_px) {
    if (s > 0.0) s = sigma(rng_);
  }
  obs.orientation = OrientationPrior{truth.Alpha() + 0.05, 0.17};
  *obs.box2d += Eigen::Vector4d(2.0, -1.0, 1.5, 0.5);
  RefineOptions tiny, ceres_problem;
  tiny.solver.backend = RefineOptions::Backend::kTinySolver;
  ceres_problem.solver.backend = RefineOptions::Backend::kCeresProblem;
  tiny.solver.function_tolerance = ceres_problem.solver.function_tolerance = 1e-14;
  tiny.noise.box_sigma_v_px = ceres_problem.noise.box_sigma_v_px = 1.5;
  RefineResult a, b;
  ASSERT_TRUE(LiftAndRefine(obs, template_, camera_, tiny, &a)) << a.summary.message;
  ASSERT_TRUE(LiftAndRefine(obs, template_, camera_, ceres_problem, &b)) << b.summary.message;
  double chi2 = 0.0;
  for (int j = 0; j < kNumKeypoints; ++j) {
    if (!obs.IsVisible(j)) continue;
    chi2 += (camera_.Project(a.box.PointInCamera(template_.keypoints[j])) - obs.uv_in_image[j]).squaredNorm() /
            (obs.sigma_px[j] * obs.sigma_px[j]);
  }
  const Eigen::Vector4d rect = *ProjectedRectangle(a.box, camera_);
  for (int side = 0; side < 4; ++side) chi2 += std::pow((rect(side) - (*obs.box2d)(side)) / (side % 2 ? 1.5 : 3.0), 2);
  EXPECT_NEAR(a.summary.chi2, chi2, 1e-9 * chi2);
  EXPECT_EQ(a.summary.dof, 2 * 10 + 4 - 4);
  EXPECT_EQ(a.summary.residual_scale, ResidualScale(a.summary.chi2, a.summary.dof));
  EXPECT_NEAR(b.summary.chi2, a.summary.chi2, 1e-6 * a.summary.chi2);
  EXPECT_EQ(b.summary.dof, a.summary.dof);
  // Without the box fit: the keypoints alone.
  RefineOptions no_box = tiny;
  no_box.noise.use_box_fit = false;
  RefineResult c;
  ASSERT_TRUE(LiftAndRefine(obs, template_, camera_, no_box, &c));
  EXPECT_EQ(c.summary.dof, 2 * 10 - 4);
  // With refined dims the 3 dimensions are parameters too.
  RefineOptions dims = ceres_problem;
  dims.priors.refine_dimensions = true;
  ASSERT_TRUE(LiftAndRefine(obs, template_, camera_, dims, &c));
  EXPECT_EQ(c.summary.dof, 2 * 10 + 4 - 7);

  // Noise at each keypoint's sigma_px: chi2 / dof averages 1 (12 keypoints,
  // dof 20, no box term; the orientation prior's information biases it by at
  // most 1 / 20).
  double reduced = 0.0;
  const int trials = 200;
  std::normal_distribution<double> noise(0.0, 1.0);
  for (int trial = 0; trial < trials; ++trial) {
    ObjectObservation noisy = Observe(truth, template_, camera_, NearestKeypoints(truth, template_, 12));
    for (int j = 0; j < kNumKeypoints; ++j) {
      if (!noisy.IsVisible(j)) continue;
      noisy.sigma_px[j] = sigma(rng_);
      noisy.uv_in_image[j] += noisy.sigma_px[j] * Eigen::Vector2d(noise(rng_), noise(rng_));
    }
    noisy.orientation = obs.orientation;
    RefineResult r;
    ASSERT_TRUE(LiftAndRefine(noisy, template_, camera_, no_box, &r));
    ASSERT_EQ(r.summary.dof, 20);
    reduced += r.summary.chi2 / r.summary.dof;
  }
  EXPECT_NEAR(reduced / trials, 1.0, 0.1);
}

// A car with no visible vertical pair: LiftAndRefine fails unless
// LiftOptions::box_fallback, which starts from the 2D box and flags it.
TEST_F(PoseRefinerTest, BoxFallbackRefinesACarWithoutAVisiblePair) {
  const Box3d truth = MakeBox(2.0, 14.0, 0.8);
  ObjectObservation obs =
      Observe(truth, template_, camera_, {kWheelFl, kWheelFr, kWheelRl, kHeadlightL, kHeadlightR}, 0.5, &rng_);
  obs.orientation = OrientationPrior{truth.Alpha() + 0.05, 0.17};
  RefineOptions options;
  RefineResult r;
  EXPECT_FALSE(LiftAndRefine(obs, template_, camera_, options, &r));
  EXPECT_EQ(r.status, RefineStatus::kLiftFailed);
  options.lift.box_fallback = true;
  ASSERT_TRUE(LiftAndRefine(obs, template_, camera_, options, &r)) << r.summary.message;
  EXPECT_TRUE(r.lift.from_box2d);
  EXPECT_TRUE(r.quality_flags & kQualityLiftFromBox);
  EXPECT_NE(QualityFlagsToString(r.quality_flags).find("lift_from_box"), std::string::npos);
  EXPECT_LT((r.box.location_in_cam - truth.location_in_cam).norm(), 0.05 * truth.location_in_cam.norm());
  // With a visible pair the fallback changes nothing.
  const ObjectObservation with_pair = Observe(truth, template_, camera_, NearestKeypoints(truth, template_, 9));
  RefineResult a, b;
  RefineOptions plain;
  ASSERT_TRUE(LiftAndRefine(with_pair, template_, camera_, plain, &a));
  ASSERT_TRUE(LiftAndRefine(with_pair, template_, camera_, options, &b));
  EXPECT_EQ(a.box.location_in_cam, b.box.location_in_cam);
  EXPECT_FALSE(b.quality_flags & kQualityLiftFromBox);
}

TEST_F(PoseRefinerTest, BatchEqualsSerialWhateverTheThreadCount) {
  Eigen::Matrix<double, 3, 4> other_p = camera_.projection();
  other_p.topLeftCorner<2, 2>() *= 1.3;
  const Camera other_camera(other_p, 1600, 500);
  std::vector<LiftAndRefineItem> items;
  for (int i = 0; i < 60; ++i) {
    const Camera& camera = i % 2 == 0 ? camera_ : other_camera;
    const Box3d truth = MakeBox(-5 + 0.15 * i, 8 + 0.5 * i, -3 + 0.1 * i);
    ObjectObservation obs =
        Observe(truth, template_, camera, NearestKeypoints(truth, template_, 8), 1.0, &rng_);
    if (i % 3 != 0) obs.orientation = OrientationPrior{truth.Alpha(), 0.2};
    items.push_back({obs, &template_, &camera});
  }
  const RefineOptions options;
  for (int threads : {1, 2, 3, 0}) {
    const std::vector<RefineResult> batch = LiftAndRefineBatch(items, options, threads);
    ASSERT_EQ(batch.size(), items.size());
    for (size_t i = 0; i < items.size(); ++i) {
      RefineResult serial;
      LiftAndRefine(items[i].observation, template_, *items[i].camera, options, &serial);
      EXPECT_EQ(batch[i].status, serial.status) << i;
      EXPECT_EQ(batch[i].box.location_in_cam, serial.box.location_in_cam) << i;
      EXPECT_EQ(batch[i].box.yaw, serial.box.yaw) << i;
      EXPECT_EQ(batch[i].summary.num_starts, i % 3 == 0 ? 4 : 1) << i;
    }
  }
  items[7].camera = nullptr;
  try {
    LiftAndRefineBatch(items, options, 2);
    ADD_FAILURE() << "no error for a null camera";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("item 7 has a null camera"), std::string::npos)
        << e.what();
  }
}

// The image size comes from the camera: without one the box fit is refused
// with a message that says so; with another camera's size the sides its
// border cuts are the ones dropped.
TEST_F(PoseRefinerTest, BoxFitTakesTheImageSizeFromTheCamera) {
  const Box3d truth = MakeBox(1.5, 16.0, 0.4);
  ObjectObservation obs = Observe(truth, template_, camera_, NearestKeypoints(truth, template_, 8));
  obs.orientation = OrientationPrior{truth.Alpha(), 0.2};
  const Camera bare(camera_.projection());
  RefineResult result;
  EXPECT_FALSE(LiftAndRefine(obs, template_, bare, RefineOptions(), &result));
  EXPECT_EQ(result.status, RefineStatus::kInvalidInput);
  EXPECT_NE(result.summary.message.find("image size"), std::string::npos) << result.summary.message;
  RefineOptions no_box;
  no_box.noise.use_box_fit = false;
  EXPECT_TRUE(LiftAndRefine(obs, template_, bare, no_box, &result)) << result.summary.message;
  // The box's right side, 30 px too far right, sits 2.5 px inside an image
  // as wide as it: cut by that border it is dropped (the pose stays exact);
  // inside KITTI's wider image it counts and pulls the pose.
  ObjectObservation wide = obs;
  (*wide.box2d)(2) += 30.0;
  const int width = static_cast<int>(std::ceil((*wide.box2d)(2))) + 1;
  const Camera narrow = camera_.WithImageSize(width, camera_.image_height());
  ASSERT_TRUE(LiftAndRefine(wide, template_, narrow, RefineOptions(), &result));
  EXPECT_LT((result.box.location_in_cam - truth.location_in_cam).norm(), 1e-6);
  ASSERT_GT(camera_.image_width(), width + 10);
  ASSERT_TRUE(LiftAndRefine(wide, template_, camera_, RefineOptions(), &result));
  EXPECT_GT((result.box.location_in_cam - truth.location_in_cam).norm(), 1e-3);
}

// RefineOptions::lift reaches the lifts of LiftAndRefine, and the yaw
// ambiguity thresholds are the options' (a gap of pi can never be exceeded).
TEST_F(PoseRefinerTest, LiftOptionsAndYawThresholdsAreHonoured) {
  const Box3d truth = MakeBox(0.5, 12.0, 1.0);
  ObjectObservation obs = Observe(truth, template_, camera_, NearestKeypoints(truth, template_, 8));
  obs.orientation = OrientationPrior{truth.Alpha(), 0.2};
  RefineOptions options;
  options.lift.min_pair_height_px = 1e4;  // no pair is that tall
  RefineResult result;
  EXPECT_FALSE(LiftAndRefine(obs, template_, camera_, options, &result));
  EXPECT_EQ(result.status, RefineStatus::kLiftFailed);
  EXPECT_EQ(result.lift.status, LiftStatus::kDegeneratePair);
  options.lift.min_depth_m = -1.0;
  EXPECT_THROW(LiftAndRefine(obs, template_, camera_, options, &result), std::invalid_argument);

  ObjectObservation one = Observe(truth, template_, camera_, {kHeadlightL});
  one.box2d.reset();
  RefineOptions strict;
  strict.noise.use_box_fit = false;
  strict.quality.ambiguous_yaw_gap_rad = kPi;
  ASSERT_TRUE(Refine(one, template_, camera_, truth, strict, &result));
  EXPECT_EQ(result.quality_flags & kQualityYawAmbiguous, 0u);
  strict.quality.ambiguous_yaw_gap_rad = 0.1;
  ASSERT_TRUE(Refine(one, template_, camera_, truth, strict, &result));
  EXPECT_NE(result.quality_flags & kQualityYawAmbiguous, 0u);
  strict.quality.ambiguous_cost_ratio = 0.5;
  EXPECT_THROW(Refine(one, template_, camera_, truth, strict, &result), std::invalid_argument);
}

// Each prior and the box fit are wired into both back ends: a ground prior
// far stronger than the keypoints moves the bottom centre onto its plane, and
// a box side at the image border is dropped (it would pull the pose 30 px).
TEST_F(PoseRefinerTest, GroundPriorAndBorderSidesReachBothBackends) {
  const Box3d truth = MakeBox(1.5, 16.0, 0.4);
  ObjectObservation obs = Observe(truth, template_, camera_, NearestKeypoints(truth, template_, 8));
  obs.orientation = OrientationPrior{truth.Alpha(), 0.2};
  for (auto backend : {RefineOptions::Backend::kTinySolver, RefineOptions::Backend::kCeresProblem}) {
    RefineOptions options;
    options.solver.backend = backend;
    options.priors.use_ground_plane = true;
    options.priors.ground_offset_m = 1.80;  // truth: 1.65
    options.priors.ground_sigma_m = 1e-5;
    RefineResult result;
    ASSERT_TRUE(LiftAndRefine(obs, template_, camera_, options, &result));
    EXPECT_NEAR(result.box.location_in_cam.y(), 1.80, 1e-4);

    ObjectObservation cut = obs;
    ASSERT_GT((*cut.box2d)(0), 30.0);
    (*cut.box2d)(0) = 0.0;  // left side on the border: no information
    options.priors.use_ground_plane = false;
    ASSERT_TRUE(LiftAndRefine(cut, template_, camera_, options, &result));
    EXPECT_LT((result.box.location_in_cam - truth.location_in_cam).norm(), 1e-6);
    (*cut.box2d)(0) = 3.0 + options.noise.border_margin_px;  // inside: it counts
    ASSERT_TRUE(LiftAndRefine(cut, template_, camera_, options, &result));
    EXPECT_GT((result.box.location_in_cam - truth.location_in_cam).norm(), 1e-3);
  }
}

TEST_F(PoseRefinerTest, BriefReportAndFlagsAreReadable) {
  const Box3d truth = MakeBox(0.5, 12.0, 1.0);
  ObjectObservation obs = Observe(truth, template_, camera_, NearestKeypoints(truth, template_, 8));
  obs.orientation = OrientationPrior{truth.Alpha(), 0.2};
  RefineResult result;
  ASSERT_TRUE(LiftAndRefine(obs, template_, camera_, RefineOptions(), &result));
  const std::string report = result.summary.BriefReport();
  // The report opens with the back end and its verdict ("not converged" also
  // contains "converged", so the whole prefix is compared).
  EXPECT_EQ(report.rfind("ceres::TinySolver, converged: cost ", 0), 0u) << report;
  EXPECT_NE(report.find(" 8 keypoints"), std::string::npos) << report;
  EXPECT_EQ(QualityFlagsToString(kQualityOk), "ok");
  EXPECT_EQ(QualityFlagsToString(kQualityFewKeypoints | kQualityYawAmbiguous),
            "few_keypoints,yaw_ambiguous");
  RefineOptions one_step;
  one_step.solver.max_iterations = 1;
  Box3d far_start = truth;
  far_start.location_in_cam += Eigen::Vector3d(1.0, 0.0, 3.0);
  far_start.yaw += 0.3;
  ASSERT_TRUE(Refine(obs, template_, camera_, far_start, one_step, &result));
  EXPECT_EQ(result.summary.BriefReport().rfind("ceres::TinySolver, not converged: cost ", 0), 0u)
      << result.summary.BriefReport();
}

// One iteration from a start 3 m and 0.3 rad away cannot converge; the default
// budget does. Both back ends flag the first and not the second.
TEST_F(PoseRefinerTest, NotConvergedFlagFollowsTheSolver) {
  const Box3d truth = MakeBox(0.5, 12.0, 1.0);
  ObjectObservation obs = Observe(truth, template_, camera_, NearestKeypoints(truth, template_, 8));
  obs.orientation = OrientationPrior{truth.Alpha(), 0.2};
  Box3d far_start = truth;
  far_start.location_in_cam += Eigen::Vector3d(1.0, 0.0, 3.0);
  far_start.yaw += 0.3;
  for (auto backend : {RefineOptions::Backend::kTinySolver, RefineOptions::Backend::kCeresProblem}) {
    RefineOptions options;
    options.solver.backend = backend;
    options.solver.max_iterations = 1;
    RefineResult result;
    ASSERT_TRUE(Refine(obs, template_, camera_, far_start, options, &result));
    EXPECT_FALSE(result.summary.converged);
    EXPECT_NE(result.quality_flags & kQualityNotConverged, 0u)
        << QualityFlagsToString(result.quality_flags);
    options.solver.max_iterations = 50;
    ASSERT_TRUE(Refine(obs, template_, camera_, far_start, options, &result));
    EXPECT_TRUE(result.summary.converged) << result.summary.BriefReport();
    EXPECT_EQ(result.quality_flags & kQualityNotConverged, 0u)
        << QualityFlagsToString(result.quality_flags);
    EXPECT_LT((result.box.location_in_cam - truth.location_in_cam).norm(), 1e-3);
  }
}

// One visible keypoint and no orientation prior: every yaw start fits it
// exactly (cost 0), so a start > 30 deg from the winner ties with it.
// Ten keypoints and a good prior leave no such tie.
TEST_F(PoseRefinerTest, YawAmbiguousFlagsTiedStartsOnly) {
  const Box3d truth = MakeBox(0.5, 12.0, 1.0);
  ObjectObservation one = Observe(truth, template_, camera_, {kHeadlightL});
  one.box2d.reset();
  RefineOptions options;
  options.noise.use_box_fit = false;
  RefineResult result;
  ASSERT_TRUE(Refine(one, template_, camera_, truth, options, &result)) << result.summary.message;
  EXPECT_EQ(result.summary.num_starts, 4);
  EXPECT_NE(result.quality_flags & kQualityYawAmbiguous, 0u)
      << QualityFlagsToString(result.quality_flags);

  ObjectObservation many = Observe(truth, template_, camera_, NearestKeypoints(truth, template_, 10));
  RefineOptions no_prior;
  no_prior.priors.use_orientation = false;  // 4 starts, but the keypoints decide
  ASSERT_TRUE(Refine(many, template_, camera_, truth, no_prior, &result));
  EXPECT_EQ(result.summary.num_starts, 4);
  EXPECT_EQ(result.quality_flags & kQualityYawAmbiguous, 0u)
      << QualityFlagsToString(result.quality_flags);
  EXPECT_LT(YawError(result.box.yaw, truth.yaw), 1e-6);
}

// A car straddling the camera plane: its bumper and front wheels are in front,
// its centre 0.6 m behind. Refine starts in front (it must) and ends on the
// true pose, whose centre is behind the camera.
TEST_F(PoseRefinerTest, BehindCameraFlagsACentreBehindTheCamera) {
  Box3d truth = MakeBox(0.3, -0.6, -kPi / 2);  // front (+x in the object) along +z
  std::vector<int> in_front;
  for (int k = 0; k < kNumKeypoints; ++k) {
    if (truth.PointInCamera(template_.keypoints[k]).z() > 0.5) in_front.push_back(k);
  }
  ASSERT_EQ(in_front.size(), 4u);  // headlights and front wheels
  ObjectObservation obs = Observe(truth, template_, camera_, in_front);
  obs.box2d.reset();
  obs.orientation = OrientationPrior{truth.Alpha(), 0.05};
  Box3d start = truth;
  start.location_in_cam.z() = 0.3;
  for (auto backend : {RefineOptions::Backend::kTinySolver, RefineOptions::Backend::kCeresProblem}) {
    RefineOptions options;
    options.solver.backend = backend;
    RefineResult result;
    ASSERT_TRUE(Refine(obs, template_, camera_, start, options, &result)) << result.summary.message;
    EXPECT_LT((result.box.location_in_cam - truth.location_in_cam).norm(), 1e-6)
        << result.summary.BriefReport();
    EXPECT_NE(result.quality_flags & kQualityBehindCamera, 0u)
        << QualityFlagsToString(result.quality_flags);
  }
  // The same car 4 m further away is in front: no flag.
  truth.location_in_cam.z() += 4.0;
  ObjectObservation in_view = Observe(truth, template_, camera_, in_front);
  in_view.box2d.reset();
  in_view.orientation = OrientationPrior{truth.Alpha(), 0.05};
  RefineResult result;
  ASSERT_TRUE(Refine(in_view, template_, camera_, truth, RefineOptions(), &result));
  EXPECT_EQ(result.quality_flags & kQualityBehindCamera, 0u);
}

// Two residuals for four unknowns: J^T J has rank 2 and no covariance exists.
TEST_F(PoseRefinerTest, CovarianceFailedOnARankDeficientProblem) {
  const Box3d truth = MakeBox(0.5, 12.0, 1.0);
  ObjectObservation one = Observe(truth, template_, camera_, {kHeadlightL});
  one.box2d.reset();
  ObjectObservation many = Observe(truth, template_, camera_, NearestKeypoints(truth, template_, 8));
  many.orientation = OrientationPrior{truth.Alpha(), 0.2};
  for (auto backend : {RefineOptions::Backend::kTinySolver, RefineOptions::Backend::kCeresProblem}) {
    RefineOptions options;
    options.solver.backend = backend;
    options.covariance.compute = true;
    options.priors.use_orientation = false;
    options.solver.num_yaw_starts = 1;
    SCOPED_TRACE(static_cast<int>(backend));
    RefineResult result;
    ASSERT_TRUE(Refine(one, template_, camera_, truth, options, &result));
    EXPECT_NE(result.quality_flags & kQualityCovarianceFailed, 0u)
        << (result.covariance ? *result.covariance : Eigen::Matrix4d::Zero());
    EXPECT_FALSE(result.covariance.has_value());
    options.priors.use_orientation = true;
    ASSERT_TRUE(Refine(many, template_, camera_, truth, options, &result));
    EXPECT_EQ(result.quality_flags & kQualityCovarianceFailed, 0u);
    ASSERT_TRUE(result.covariance.has_value());
    EXPECT_TRUE(result.covariance->allFinite());
  }
}

// kAuto: ceres::Problem when dimensions are refined (TinySolver has no
// dimension block), TinySolver otherwise; the summary names the one used.
TEST_F(PoseRefinerTest, AutoBackendPicksCeresOnlyForDimensions) {
  const Box3d truth = MakeBox(0.5, 12.0, 1.0);
  std::vector<int> all(kNumKeypoints);
  std::iota(all.begin(), all.end(), 0);
  ObjectObservation obs = Observe(truth, template_, camera_, all);
  obs.orientation = OrientationPrior{truth.Alpha(), 0.2};
  obs.dims.l *= 1.1;  // a wrong length that only a dimension block can fix
  RefineOptions options;
  ASSERT_EQ(options.solver.backend, RefineOptions::Backend::kAuto);
  RefineResult result;
  ASSERT_TRUE(LiftAndRefine(obs, template_, camera_, options, &result));
  EXPECT_EQ(result.summary.message.rfind("ceres::TinySolver", 0), 0u) << result.summary.message;
  EXPECT_EQ(result.box.dims.l, obs.dims.l);
  options.priors.refine_dimensions = true;
  ASSERT_TRUE(LiftAndRefine(obs, template_, camera_, options, &result));
  EXPECT_EQ(result.summary.message.rfind("ceres::Problem", 0), 0u) << result.summary.message;
  EXPECT_LT(std::abs(result.box.dims.l - truth.dims.l), std::abs(obs.dims.l - truth.dims.l));
}

// With an outlier keypoint whose Huber term is active, the covariance is the
// inverse Gauss-Newton information of the robust cost each back end
// minimises, recomputed here from the public functors alone:
//   ceres::Problem: ceres::Covariance scales a block's Jacobian by
//                   sqrt(rho'(s)) (rho'' < 0 on Huber's linear part, so
//                   Ceres' corrector applies no second-order term);
//   TinySolver:     the Jacobian of the rescaled residual
//                   sqrt(rho(s)) r / |r| (ApplyHuberInPlace).
// Both carry less information from the outlier than a plain least-squares
// term would, so the covariance without Huber is smaller.
TEST_F(PoseRefinerTest, CovarianceWithActiveHuberTerms) {
  const Box3d truth = MakeBox(1.0, 15.0, 0.7);
  const std::vector<int> visible = NearestKeypoints(truth, template_, 9);
  ObjectObservation obs = Observe(truth, template_, camera_, visible);
  obs.box2d.reset();
  obs.orientation = OrientationPrior{truth.Alpha(), 0.1};
  obs.uv_in_image[visible[0]] += Eigen::Vector2d(25.0, -15.0);
  const double huber = 2.0;
  for (auto backend : {RefineOptions::Backend::kTinySolver, RefineOptions::Backend::kCeresProblem}) {
    RefineOptions options;
    options.solver.backend = backend;
    options.covariance.compute = true;
    options.noise.keypoint_huber = huber;
    RefineResult result;
    ASSERT_TRUE(Refine(obs, template_, camera_, truth, options, &result));
    ASSERT_TRUE(result.covariance.has_value());
    const double pose[4] = {result.box.location_in_cam.x(), result.box.location_in_cam.y(),
                            result.box.location_in_cam.z(), result.box.yaw};
    const Eigen::Vector3d dims = obs.dims.AsHwl();
    const double* parameters[2] = {pose, dims.data()};
    Eigen::Matrix4d information = Eigen::Matrix4d::Zero();
    Eigen::Matrix4d plain_information = Eigen::Matrix4d::Zero();
    int active = 0;
    for (int id : visible) {
      std::unique_ptr<ceres::CostFunction> cost(KeypointReprojectionError::Create(
          camera_.projection(), template_.keypoints[id], obs.uv_in_image[id], 1.0));
      Eigen::Vector2d r;
      Eigen::Matrix<double, 2, 4, Eigen::RowMajor> j;
      Eigen::Matrix<double, 2, 3, Eigen::RowMajor> j_dims;
      double* jacobians[2] = {j.data(), j_dims.data()};
      ASSERT_TRUE(cost->Evaluate(parameters, r.data(), jacobians));
      const Eigen::Matrix<double, 2, 4> jacobian = j;
      plain_information += jacobian.transpose() * jacobian;
      const double norm = r.norm();
      if (norm <= huber) {
        information += jacobian.transpose() * jacobian;
        continue;
      }
      ++active;
      Eigen::Matrix<double, 2, 4> robust;
      if (backend == RefineOptions::Backend::kCeresProblem) {
        robust = std::sqrt(huber / norm) * jacobian;  // sqrt(rho'), rho' = delta / |r|
      } else {
        const double g = std::sqrt(2.0 * huber * norm - huber * huber);
        const Eigen::Matrix2d d_rescaled =
            (g / norm) * Eigen::Matrix2d::Identity() +
            (huber * (huber - norm) / (g * norm * norm * norm)) * r * r.transpose();
        robust = d_rescaled * jacobian;
      }
      information += robust.transpose() * robust;
    }
    ASSERT_EQ(active, 1);
    std::unique_ptr<ceres::CostFunction> prior(
        OrientationPriorError::Create(obs.orientation->alpha, obs.orientation->sigma));
    double r_prior;
    Eigen::Matrix<double, 1, 4> j_prior;
    double* prior_jacobians[1] = {j_prior.data()};
    ASSERT_TRUE(prior->Evaluate(parameters, &r_prior, prior_jacobians));
    information += j_prior.transpose() * j_prior;
    plain_information += j_prior.transpose() * j_prior;
    const Eigen::Matrix4d expected = information.inverse();
    EXPECT_LT((*result.covariance - expected).norm(), 1e-6 * expected.norm())
        << "got\n" << *result.covariance << "\nexpected\n" << expected;
    // Huber discounts the outlier: the pose is less certain than a plain
    // least-squares covariance at the same point says.
    const Eigen::Matrix4d plain = plain_information.inverse();
    EXPECT_GT((*result.covariance)(2, 2), plain(2, 2));
  }
}

}  // namespace
}  // namespace keylift
