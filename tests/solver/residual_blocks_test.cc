#include "solver/internal/residual_blocks.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <random>

#include <ceres/tiny_solver_autodiff_function.h>
#include <gtest/gtest.h>

#include "solver/pose_prior.h"
#include "solver/pose_refiner.h"
#include "solver_test_util.h"

namespace keylift::internal {
namespace {

// The blocks evaluated through each functor's templated operator(), padded to
// TinySolver's fixed size: the autodiff reference.
struct TemplatedCost {
  const ResidualBlocks* blocks;
  Eigen::Vector3d dims_hwl;
  template <typename T>
  bool operator()(const T* const pose, T* residuals) const {
    EvaluateBlocks(*blocks, pose, dims_hwl, residuals);
    for (int k = blocks->num_residuals(); k < kMaxResiduals; ++k) residuals[k] = T(0);
    return true;
  }
};
using AutoDiffCost = ceres::TinySolverAutoDiffFunction<TemplatedCost, kMaxResiduals, 4>;

// A custom prior with two non-linear residuals (solver/pose_prior.h): the
// ground range sqrt(x^2 + z^2) and sin(yaw), each against a value.
struct RangeAndHeadingPrior {
  static constexpr int kNumResiduals = 2;
  double range = 20.0, sin_yaw = 0.5;
  template <typename T>
  bool operator()(const T* pose, T* residuals) const {
    residuals[0] = (sqrt(pose[0] * pose[0] + pose[2] * pose[2]) - T(range)) / T(0.5);
    residuals[1] = (sin(pose[3]) - T(sin_yaw)) / T(0.1);
    return true;
  }
};

// AutoDiffPosePrior's Jacobian against central differences of its values.
TEST(PosePrior, JacobianMatchesCentralDifferences) {
  const auto prior = MakePosePrior(RangeAndHeadingPrior{});
  ASSERT_EQ(prior->num_residuals(), 2);
  const double pose[4] = {3.0, 1.6, 17.0, 0.7};
  double r[2], j[8];
  ASSERT_TRUE(prior->Evaluate(pose, r, j));
  EXPECT_NEAR(r[0], (std::hypot(3.0, 17.0) - 20.0) / 0.5, 1e-12);
  EXPECT_NEAR(r[1], (std::sin(0.7) - 0.5) / 0.1, 1e-12);
  for (int k = 0; k < 4; ++k) {
    double plus[4], minus[4], rp[2], rm[2];
    std::copy(pose, pose + 4, plus);
    std::copy(pose, pose + 4, minus);
    plus[k] += 1e-6;
    minus[k] -= 1e-6;
    ASSERT_TRUE(prior->Evaluate(plus, rp, nullptr));
    ASSERT_TRUE(prior->Evaluate(minus, rm, nullptr));
    for (int i = 0; i < 2; ++i) EXPECT_NEAR(j[4 * i + k], (rp[i] - rm[i]) / 2e-6, 1e-6) << i << ", " << k;
  }
  EXPECT_EQ(j[4 * 0 + 1], 0.0);  // the range does not read y
  std::unique_ptr<ceres::CostFunction> cost(prior->NewCostFunction());
  EXPECT_EQ(cost->num_residuals(), 2);
  ASSERT_EQ(cost->parameter_block_sizes().size(), 1u);
  EXPECT_EQ(cost->parameter_block_sizes()[0], 4);
}

// The fast path (each functor's analytic EvaluateWithJacobian, Huber with its
// chain rule) against autodiff of the same list of blocks, with every term
// on: keypoints (some beyond the Huber threshold), the box fit with a side
// dropped, the orientation prior near the +-pi seam and the ground plane.
TEST(TinyCost, MatchesAutodiffOfTheResidualFunctors) {
  const Camera camera = Camera::KittiDefault();
  const CadTemplate cad = testing::SedanTemplate(false);
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> x(-10, 10), z(5, 50), yaw(-kPi, kPi), jitter(-0.3, 0.3);
  RefineOptions options;
  options.priors.use_ground_plane = true;
  options.priors.ground_normal = Eigen::Vector3d(0.02, 1.0, -0.01);
  options.priors.custom = {MakePosePrior(RangeAndHeadingPrior{})};
  int huber_active = 0;
  for (int trial = 0; trial < 200; ++trial) {
    const Box3d truth = testing::MakeBox(x(rng), z(rng), yaw(rng));
    ObjectObservation obs = testing::Observe(truth, cad, camera,
                                             testing::NearestKeypoints(truth, cad, 10), 3.0, &rng);
    obs.orientation = OrientationPrior{WrapAngle(truth.Alpha() + kPi - 0.01), 0.2};
    (*obs.box2d)(trial % 4) = trial % 4 < 2 ? 0.5 : 2000.0;  // one side at the border
    const ResidualBlocks blocks = BuildResidualBlocks(obs, cad, camera, options);
    ASSERT_EQ(blocks.blocks<BoxFitError>().size(), 1u);
    ASSERT_EQ(blocks.blocks<OrientationPriorError>().size(), 1u);
    ASSERT_EQ(blocks.blocks<GroundPlaneError>().size(), 1u);
    ASSERT_EQ(blocks.custom().size(), 1u);
    const Eigen::Vector3d dims = obs.dims.AsHwl();
    const TemplatedCost reference{&blocks, dims};
    const AutoDiffCost autodiff(reference);
    const TinyCost analytic(&blocks, dims);
    const Eigen::Vector4d pose(truth.location_in_cam.x() + jitter(rng), 1.65 + jitter(rng),
                               truth.location_in_cam.z() + 3 * jitter(rng), truth.yaw + jitter(rng));
    Eigen::Matrix<double, kMaxResiduals, 1> r_auto, r_analytic, r_values;
    Eigen::Matrix<double, kMaxResiduals, 4> j_auto, j_analytic;
    ASSERT_TRUE(autodiff(pose.data(), r_auto.data(), j_auto.data()));
    ASSERT_TRUE(analytic(pose.data(), r_analytic.data(), j_analytic.data()));
    ASSERT_TRUE(analytic(pose.data(), r_values.data(), nullptr));
    EXPECT_LT((r_auto - r_analytic).lpNorm<Eigen::Infinity>(), 1e-9 * (1 + r_auto.norm()));
    // Values alone come from the templated functors, with the Jacobian from
    // the analytic projection: the same numbers to rounding.
    EXPECT_LT((r_values - r_analytic).lpNorm<Eigen::Infinity>(), 1e-9 * (1 + r_auto.norm()));
    EXPECT_LT((j_auto - j_analytic).lpNorm<Eigen::Infinity>(),
              1e-9 * (1 + j_auto.lpNorm<Eigen::Infinity>()))
        << "trial " << trial << "\nautodiff\n" << j_auto.topRows(blocks.num_residuals())
        << "\nanalytic\n" << j_analytic.topRows(blocks.num_residuals());
    for (int i = 0; i < 2 * static_cast<int>(blocks.blocks<KeypointReprojectionError>().size());
         i += 2) {
      if (std::hypot(r_auto(i), r_auto(i + 1)) > 0.99 * options.noise.keypoint_huber) ++huber_active;
    }
  }
  EXPECT_GT(huber_active, 100);  // the robust branch was exercised
}

// Both back ends see the same blocks: the cost of a ceres::Problem built by
// AddToProblem equals 1/2 |TinyCost|^2 at any pose (HuberLoss vs the rescaled
// residuals), with a dimension prior in the Problem too.
TEST(ResidualBlocks, CeresProblemAndTinyCostAgreeOnTheCost) {
  const Camera camera = Camera::KittiDefault();
  const CadTemplate cad = testing::SedanTemplate(false);
  std::mt19937 rng(9);
  std::uniform_real_distribution<double> jitter(-0.5, 0.5);
  RefineOptions options;
  options.priors.use_ground_plane = true;
  options.priors.custom = {MakePosePrior(RangeAndHeadingPrior{})};
  for (int trial = 0; trial < 20; ++trial) {
    const Box3d truth = testing::MakeBox(1.0 + trial * 0.3, 10.0 + trial, 0.2 * trial);
    ObjectObservation obs = testing::Observe(truth, cad, camera,
                                             testing::NearestKeypoints(truth, cad, 9), 4.0, &rng);
    obs.orientation = OrientationPrior{truth.Alpha(), 0.2};
    const ResidualBlocks blocks = BuildResidualBlocks(obs, cad, camera, options);
    Eigen::Vector4d pose(truth.location_in_cam.x() + jitter(rng), 1.65, truth.location_in_cam.z(),
                         truth.yaw + jitter(rng));
    Eigen::Vector3d dims = obs.dims.AsHwl();
    ceres::Problem problem;
    AddToProblem(blocks, pose.data(), dims.data(), &problem);
    EXPECT_EQ(problem.NumResidualBlocks(),
              static_cast<int>(blocks.blocks<KeypointReprojectionError>().size()) + 4);
    double ceres_cost = 0.0;
    ASSERT_TRUE(problem.Evaluate(ceres::Problem::EvaluateOptions(), &ceres_cost, nullptr, nullptr,
                                 nullptr));
    Eigen::Matrix<double, kMaxResiduals, 1> r;
    ASSERT_TRUE(TinyCost(&blocks, dims)(pose.data(), r.data(), nullptr));
    EXPECT_NEAR(ceres_cost, 0.5 * r.squaredNorm(), 1e-9 * (1.0 + ceres_cost));
  }
  RefineOptions with_dims;
  with_dims.priors.refine_dimensions = true;
  const Box3d truth = testing::MakeBox(1.0, 12.0, 0.3);
  const ObjectObservation obs =
      testing::Observe(truth, cad, camera, testing::NearestKeypoints(truth, cad, 9));
  const ResidualBlocks blocks = BuildResidualBlocks(obs, cad, camera, with_dims);
  ASSERT_EQ(blocks.blocks<DimensionPriorError>().size(), 1u);
  Eigen::Vector4d pose(1.0, 1.65, 12.0, 0.3);
  Eigen::Vector3d dims = obs.dims.AsHwl() + Eigen::Vector3d(0.15, 0.0, 0.0);  // one sigma off
  ceres::Problem problem;
  AddToProblem(blocks, pose.data(), dims.data(), &problem);
  double cost = 0.0;
  ASSERT_TRUE(problem.Evaluate(ceres::Problem::EvaluateOptions(), &cost, nullptr, nullptr, nullptr));
  // Only the dimension prior's h residual (1 sigma) and the height's effect
  // on the reprojections contribute; the prior alone is 1/2.
  EXPECT_GT(cost, 0.5 - 1e-12);
}

}  // namespace
}  // namespace keylift::internal
