#include "solver/pose_cost.h"

#include <random>

#include <ceres/tiny_solver_autodiff_function.h>
#include <gtest/gtest.h>

#include "solver/pose_refiner.h"
#include "solver_test_util.h"

namespace keylift::internal {
namespace {

using AutoDiffPoseCost = ceres::TinySolverAutoDiffFunction<PoseCost, kMaxResiduals, 4>;

// The hand-derived Jacobian of the fast path against autodiff of the residual
// functors, with every term on: keypoints (some beyond the Huber threshold),
// the box fit with a side dropped, the orientation prior near the +-pi seam
// and the ground plane.
TEST(AnalyticPoseCost, MatchesAutodiffOfTheResidualFunctors) {
  const Camera camera = Camera::KittiDefault();
  const CadTemplate cad = testing::SedanTemplate(false);
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> x(-10, 10), z(5, 50), yaw(-kPi, kPi), jitter(-0.3, 0.3);
  RefineOptions options;
  options.use_ground_prior = true;
  options.ground_normal = Eigen::Vector3d(0.02, 1.0, -0.01);
  int huber_active = 0;
  for (int trial = 0; trial < 200; ++trial) {
    const Box3d truth = testing::MakeBox(x(rng), z(rng), yaw(rng));
    ObjectObservation obs = testing::Observe(truth, cad, camera,
                                             testing::NearestKeypoints(truth, cad, 10), 3.0, &rng);
    obs.orientation = OrientationPrior{WrapAngle(truth.Alpha() + kPi - 0.01), 0.2};
    (*obs.box2d)(trial % 4) = trial % 4 < 2 ? 0.5 : 2000.0;  // one side at the border
    const Terms terms = BuildTerms(obs, cad, camera, options);
    const Eigen::Vector3d dims = obs.dims.AsHwl();
    const PoseCost reference{&terms, dims};
    const AutoDiffPoseCost autodiff(reference);
    const AnalyticPoseCost analytic{&terms, dims};
    const Eigen::Vector4d pose(truth.location_in_cam.x() + jitter(rng), 1.65 + jitter(rng),
                               truth.location_in_cam.z() + 3 * jitter(rng), truth.yaw + jitter(rng));
    Eigen::Matrix<double, kMaxResiduals, 1> r_auto, r_analytic, r_values;
    Eigen::Matrix<double, kMaxResiduals, 4> j_auto, j_analytic;
    ASSERT_TRUE(autodiff(pose.data(), r_auto.data(), j_auto.data()));
    ASSERT_TRUE(analytic(pose.data(), r_analytic.data(), j_analytic.data()));
    ASSERT_TRUE(analytic(pose.data(), r_values.data(), nullptr));
    EXPECT_LT((r_auto - r_analytic).lpNorm<Eigen::Infinity>(), 1e-9 * (1 + r_auto.norm()));
    EXPECT_EQ(r_values, r_analytic);
    EXPECT_LT((j_auto - j_analytic).lpNorm<Eigen::Infinity>(),
              1e-9 * (1 + j_auto.lpNorm<Eigen::Infinity>()))
        << "trial " << trial << "\nautodiff\n" << j_auto.topRows(terms.NumResiduals())
        << "\nanalytic\n" << j_analytic.topRows(terms.NumResiduals());
    for (int i = 0; i < 2 * static_cast<int>(terms.keypoints.size()); i += 2) {
      if (std::hypot(r_auto(i), r_auto(i + 1)) > 0.99 * options.keypoint_huber) ++huber_active;
    }
  }
  EXPECT_GT(huber_active, 100);  // the robust branch was exercised
}

}  // namespace
}  // namespace keylift::internal
