#include "solver/residuals.h"

#include <memory>

#include <ceres/gradient_checker.h>
#include <ceres/loss_function.h>
#include <gtest/gtest.h>

#include "solver/camera.h"
#include "solver_test_util.h"

namespace keylift {
namespace {

constexpr double kMaxRelativeError = 1e-6;

double MaxRelativeError(const ceres::CostFunction* cost,
                        const std::vector<const double*>& parameters) {
  ceres::NumericDiffOptions numeric;
  // GradientChecker differentiates with Ridders' method, whose default first
  // step (1% of the parameter) would straddle the box fit's min/max kinks.
  numeric.ridders_relative_initial_step_size = 1e-4;
  ceres::GradientChecker checker(cost, static_cast<const std::vector<const ceres::Manifold*>*>(nullptr),
                                 numeric);
  ceres::GradientChecker::ProbeResults results;
  if (!checker.Probe(parameters.data(), kMaxRelativeError, &results)) {
    ADD_FAILURE() << results.error_log;
  }
  return results.maximum_relative_error;
}

class ResidualsTest : public ::testing::Test {
 protected:
  const Camera camera_ = Camera::KittiDefault();
  const CadTemplate template_ = testing::SedanTemplate(false);
  double pose_[4] = {2.5, 1.65, 14.0, 0.6};
  double dims_[3] = {1.52, 1.63, 3.88};
};

TEST_F(ResidualsTest, KeypointResidualHandComputed) {
  // Keypoint at the object origin (k_hat = 0): it projects the location itself.
  const Eigen::Vector3d location(pose_[0], pose_[1], pose_[2]);
  const Eigen::Vector3d h = camera_.projection().leftCols<3>() * location +
                            camera_.projection().col(3);
  const Eigen::Vector2d uv(h(0) / h(2), h(1) / h(2));
  const KeypointReprojectionError error(camera_.projection(), Eigen::Vector3d::Zero(),
                                        uv + Eigen::Vector2d(3.0, -4.0), 2.0);
  double r[2];
  ASSERT_TRUE(error(pose_, dims_, r));
  EXPECT_NEAR(r[0], -1.5, 1e-9);
  EXPECT_NEAR(r[1], 2.0, 1e-9);
}

TEST_F(ResidualsTest, KeypointGradientMatchesFiniteDifferences) {
  for (int k = 0; k < kNumKeypoints; ++k) {
    std::unique_ptr<ceres::CostFunction> cost(KeypointReprojectionError::Create(
        camera_.projection(), template_.keypoints[k], Eigen::Vector2d(600, 180), 1.5));
    EXPECT_LT(MaxRelativeError(cost.get(), {pose_, dims_}), kMaxRelativeError) << k;
  }
}

TEST_F(ResidualsTest, BoxFitHandComputedAndBorderSidesDropped) {
  Box3d box = testing::MakeBox(pose_[0], pose_[2], pose_[3]);
  const ObjectObservation obs = testing::Observe(box, template_, camera_, {});
  const Eigen::Vector4d rect = *obs.box2d;
  const BoxFitError exact(camera_.projection(), rect, {true, true, true, true}, 2.0);
  double r[4];
  ASSERT_TRUE(exact(pose_, dims_, r));
  for (double v : r) EXPECT_NEAR(v, 0.0, 1e-9);
  const Eigen::Vector4d shifted = rect + Eigen::Vector4d(2.0, 4.0, -6.0, 8.0);
  const BoxFitError partial(camera_.projection(), shifted, {true, false, true, true}, 2.0);
  ASSERT_TRUE(partial(pose_, dims_, r));
  EXPECT_NEAR(r[0], -1.0, 1e-9);
  EXPECT_EQ(r[1], 0.0);
  EXPECT_NEAR(r[2], 3.0, 1e-9);
  EXPECT_NEAR(r[3], -4.0, 1e-9);
  const auto sides =
      BoxFitError::SidesInsideImage(Eigen::Vector4d(0.0, 150.0, 1241.0, 374.0), 1242, 375, 2.0);
  EXPECT_FALSE(sides[0]);
  EXPECT_TRUE(sides[1]);
  EXPECT_FALSE(sides[2]);
  EXPECT_FALSE(sides[3]);
}

TEST_F(ResidualsTest, BoxFitGradientMatchesFiniteDifferences) {
  // Roof well below the camera's height, so no two corners tie for v_min.
  pose_[1] = 2.4;
  std::unique_ptr<ceres::CostFunction> cost(BoxFitError::Create(
      camera_.projection(), Eigen::Vector4d(500, 150, 700, 260), {true, true, true, true}, 3.0));
  EXPECT_LT(MaxRelativeError(cost.get(), {pose_, dims_}), kMaxRelativeError);
}

TEST_F(ResidualsTest, PriorsHandComputedAndGradients) {
  const double alpha = AlphaFromYaw(pose_[3], pose_[0], pose_[2]);
  const OrientationPriorError orientation(WrapAngle(alpha - 0.1), 0.05);
  double r[3];
  ASSERT_TRUE(orientation(pose_, r));
  EXPECT_NEAR(r[0], 2.0, 1e-9);
  // Across the +-pi seam the residual is the short way round.
  const double seam_pose[4] = {0.0, 1.65, 10.0, kPi - 0.01};
  const OrientationPriorError seam(-kPi + 0.01, 0.01);
  ASSERT_TRUE(seam(seam_pose, r));
  EXPECT_NEAR(r[0], -2.0, 1e-9);

  const DimensionPriorError dims_prior(Eigen::Vector3d(1.5, 1.6, 4.0), 0.1);
  ASSERT_TRUE(dims_prior(dims_, r));
  EXPECT_NEAR(r[0], 0.2, 1e-9);
  EXPECT_NEAR(r[1], 0.3, 1e-9);
  EXPECT_NEAR(r[2], -1.2, 1e-9);

  const GroundPlaneError ground(Eigen::Vector3d(0, 2, 0), 1.55, 0.05);
  ASSERT_TRUE(ground(pose_, r));
  EXPECT_NEAR(r[0], 2.0, 1e-9);

  std::unique_ptr<ceres::CostFunction> c1(OrientationPriorError::Create(0.3, 0.2));
  std::unique_ptr<ceres::CostFunction> c2(
      DimensionPriorError::Create(Eigen::Vector3d(1.5, 1.6, 4.0), 0.1));
  std::unique_ptr<ceres::CostFunction> c3(
      GroundPlaneError::Create(Eigen::Vector3d(0.05, 1, 0.02), 1.65, 0.1));
  EXPECT_LT(MaxRelativeError(c1.get(), {pose_}), kMaxRelativeError);
  EXPECT_LT(MaxRelativeError(c2.get(), {dims_}), kMaxRelativeError);
  EXPECT_LT(MaxRelativeError(c3.get(), {pose_}), kMaxRelativeError);
}

TEST(ApplyHuber, SquaredNormEqualsCeresHuberRho) {
  const ceres::HuberLoss huber(2.0);
  for (double scale : {0.1, 1.0, 1.9, 2.5, 10.0, 100.0}) {
    double r[2] = {0.6 * scale, -0.8 * scale};
    const double s = r[0] * r[0] + r[1] * r[1];
    double rho[3];
    huber.Evaluate(s, rho);
    ApplyHuberInPlace(2.0, 2, r);
    EXPECT_NEAR(r[0] * r[0] + r[1] * r[1], rho[0], 1e-12 * std::max(1.0, rho[0]));
    EXPECT_GT(r[0], 0.0);  // direction kept
  }
}

TEST(ApplyHuber, JetDerivativeMatchesFiniteDifferences) {
  using Jet = ceres::Jet<double, 1>;
  for (double x0 : {0.5, 3.0, 20.0}) {
    Jet r[2] = {Jet(x0, 0), Jet(1.0)};
    ApplyHuberInPlace(2.0, 2, r);
    const double h = 1e-6;
    double rp[2] = {x0 + h, 1.0}, rm[2] = {x0 - h, 1.0};
    ApplyHuberInPlace(2.0, 2, rp);
    ApplyHuberInPlace(2.0, 2, rm);
    EXPECT_NEAR(r[0].v[0], (rp[0] - rm[0]) / (2 * h), 1e-6);
    EXPECT_NEAR(r[1].v[0], (rp[1] - rm[1]) / (2 * h), 1e-6);
  }
}

}  // namespace
}  // namespace keylift
