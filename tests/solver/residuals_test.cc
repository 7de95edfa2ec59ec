#include "solver/residuals.h"

#include <array>
#include <cmath>
#include <memory>
#include <vector>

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
  // Per-axis sigmas: left/right by the first, top/bottom by the second.
  const BoxFitError per_axis(camera_.projection(), shifted, {true, true, true, true}, 2.0, 0.5);
  ASSERT_TRUE(per_axis(pose_, dims_, r));
  EXPECT_NEAR(r[0], -1.0, 1e-9);
  EXPECT_NEAR(r[1], -8.0, 1e-9);
  EXPECT_NEAR(r[2], 3.0, 1e-9);
  EXPECT_NEAR(r[3], -16.0, 1e-9);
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

// Each functor's analytic EvaluateWithJacobian (the TinySolver fast path)
// against autodiff of its own templated operator(), through its Create()
// factory: the value exactly, the pose Jacobian to 1e-9.
template <typename Functor>
void ExpectAnalyticMatchesAutodiff(const Functor& functor,
                                   ceres::CostFunction* cost,
                                   const double* pose,
                                   const double* dims) {
  std::unique_ptr<ceres::CostFunction> owned(cost);
  constexpr int kN = Functor::kNumResiduals;
  const bool uses_pose = Functor::kParameters != ResidualParameters::kDims;
  const bool uses_dims = Functor::kParameters != ResidualParameters::kPose;
  std::vector<const double*> parameters;
  if (uses_pose) parameters.push_back(pose);
  if (uses_dims) parameters.push_back(dims);
  double r_auto[kN];
  Eigen::Matrix<double, kN, 4, Eigen::RowMajor> j_auto = decltype(j_auto)::Zero();
  Eigen::Matrix<double, kN, 3, Eigen::RowMajor> j_dims;
  std::vector<double*> jacobians;
  if (uses_pose) jacobians.push_back(j_auto.data());
  if (uses_dims) jacobians.push_back(j_dims.data());
  ASSERT_TRUE(owned->Evaluate(parameters.data(), r_auto, jacobians.data()));
  const PoseValue at(pose, Eigen::Vector3d(dims[0], dims[1], dims[2]));
  double r_value[kN], r_analytic[kN];
  PoseJacobianRow j_analytic[kN];
  functor.EvaluateWithJacobian(at, r_value, nullptr);
  functor.EvaluateWithJacobian(at, r_analytic, j_analytic);
  for (int i = 0; i < kN; ++i) {
    EXPECT_NEAR(r_value[i], r_auto[i], 1e-12 * (1.0 + std::abs(r_auto[i]))) << i;
    EXPECT_NEAR(r_analytic[i], r_auto[i], 1e-9 * (1.0 + std::abs(r_auto[i]))) << i;
    EXPECT_LT((j_analytic[i] - j_auto.row(i)).template lpNorm<Eigen::Infinity>(),
              1e-9 * (1.0 + j_auto.row(i).template lpNorm<Eigen::Infinity>()))
        << "row " << i << ": analytic " << j_analytic[i] << ", autodiff " << j_auto.row(i);
  }
}

TEST_F(ResidualsTest, AnalyticJacobiansMatchAutodiffOfEachFunctor) {
  const Eigen::Matrix<double, 3, 4>& P = camera_.projection();
  const Eigen::Vector2d uv(700.0, 190.0);
  for (int k = 0; k < kNumKeypoints; ++k) {
    const KeypointReprojectionError keypoint(P, template_.keypoints[k], uv, 1.5);
    ExpectAnalyticMatchesAutodiff(keypoint, KeypointReprojectionError::Create(
                                                P, template_.keypoints[k], uv, 1.5),
                                  pose_, dims_);
  }
  const Eigen::Vector4d box(600.0, 150.0, 760.0, 230.0);
  for (const std::array<bool, 4>& sides : {std::array<bool, 4>{true, true, true, true},
                                           std::array<bool, 4>{false, true, true, false}}) {
    const BoxFitError fit(P, box, sides, 3.0);
    ExpectAnalyticMatchesAutodiff(fit, BoxFitError::Create(P, box, sides, 3.0), pose_, dims_);
    const BoxFitError per_axis(P, box, sides, 3.0, 1.2);
    ExpectAnalyticMatchesAutodiff(per_axis, BoxFitError::Create(P, box, sides, 3.0, 1.2), pose_, dims_);
  }
  const OrientationPriorError orientation(WrapAngle(0.6 + kPi - 0.01), 0.2);
  ExpectAnalyticMatchesAutodiff(orientation, OrientationPriorError::Create(orientation.alpha, 0.2),
                                pose_, dims_);
  const Eigen::Vector3d normal(0.02, 1.0, -0.01);
  const GroundPlaneError ground(normal, 1.65, 0.1);
  ExpectAnalyticMatchesAutodiff(ground, GroundPlaneError::Create(normal, 1.65, 0.1), pose_, dims_);
  const Eigen::Vector3d prior(1.4, 1.7, 4.1);
  const DimensionPriorError dimension(prior, 0.15);
  ExpectAnalyticMatchesAutodiff(dimension, DimensionPriorError::Create(prior, 0.15), pose_, dims_);
}

// The Jacobian form of ApplyHuberInPlace carries d r / d pose through the
// rescaling: against finite differences of the value form.
TEST(ApplyHuber, JacobianRowsFollowTheChainRule) {
  const auto block = [](const Eigen::Vector4d& p, double* r) {
    r[0] = 3.0 * p(0) - p(3) * p(1);
    r[1] = p(2) * p(2) + 0.5 * p(3);
  };
  const auto rows = [](const Eigen::Vector4d& p, PoseJacobianRow* j) {
    j[0] = PoseJacobianRow(3.0, -p(3), 0.0, -p(1));
    j[1] = PoseJacobianRow(0.0, 0.0, 2.0 * p(2), 0.5);
  };
  for (const Eigen::Vector4d& p : {Eigen::Vector4d(0.1, 0.2, 0.3, 0.4),
                                   Eigen::Vector4d(2.0, -1.0, 3.0, 0.5)}) {
    double r[2];
    PoseJacobianRow j[2];
    block(p, r);
    rows(p, j);
    ApplyHuberInPlace(2.0, 2, r, j);
    for (int c = 0; c < 4; ++c) {
      const double h = 1e-6;
      Eigen::Vector4d pp = p, pm = p;
      pp(c) += h;
      pm(c) -= h;
      double rp[2], rm[2];
      block(pp, rp);
      block(pm, rm);
      ApplyHuberInPlace(2.0, 2, rp);
      ApplyHuberInPlace(2.0, 2, rm);
      for (int i = 0; i < 2; ++i) EXPECT_NEAR(j[i](c), (rp[i] - rm[i]) / (2 * h), 1e-6);
    }
  }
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
