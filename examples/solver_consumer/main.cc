// Someone else's pose pipeline using an installed keylift::solver: it has 2D
// keypoints of a car (here: projected from a known box with 0.3 px noise), a
// CAD template of its own and KITTI's camera, and asks keylift for the 3D box
// through the whole solver — closed-form Lift, then Ceres refinement with a
// covariance. Exits non-zero when the recovered pose is not the true one, so
// CI checks that the installed library links and works end to end.
#include <cmath>
#include <iostream>
#include <random>

#include <keylift/solver/box3d.h>
#include <keylift/solver/cad_template.h>
#include <keylift/solver/camera.h>
#include <keylift/solver/object_observation.h>
#include <keylift/solver/pose_prior.h>
#include <keylift/solver/pose_refiner.h>

namespace {

// A sedan-like template: normalised keypoints (x forward, y down, z left),
// each vertical pair exactly vertical.
keylift::CadTemplate Sedan() {
  keylift::CadTemplate t;
  t.name = "consumer_sedan";
  t.keypoints = {{{0.33, -0.2, 0.45},  {0.33, -0.2, -0.45}, {-0.33, -0.2, 0.45},
                  {-0.33, -0.2, -0.45}, {0.10, -0.95, 0.40}, {0.10, -0.95, -0.40},
                  {0.10, -0.62, 0.40},  {0.10, -0.62, -0.40}, {-0.22, -0.95, 0.40},
                  {-0.22, -0.95, -0.40}, {-0.22, -0.64, 0.40}, {-0.22, -0.64, -0.40},
                  {0.5, -0.45, 0.35},   {0.5, -0.45, -0.35}}};
  t.mean_dims = {1.52, 1.63, 3.88};
  return t;
}

// A prior of the pipeline's own, one templated functor: a range sensor says
// z = 18.3 +- 0.005 m.
struct RangeDepthPrior {
  static constexpr int kNumResiduals = 1;
  template <typename T>
  bool operator()(const T* pose, T* residuals) const {
    residuals[0] = (pose[2] - T(18.3)) / T(0.005);
    return true;
  }
};

}  // namespace

int main() {
  const keylift::Camera camera = keylift::Camera::KittiDefault();
  const keylift::CadTemplate cad = Sedan();
  keylift::Box3d truth;
  truth.location_in_cam = Eigen::Vector3d(2.0, 1.65, 18.0);
  truth.dims = cad.mean_dims;
  truth.yaw = 0.6;

  std::mt19937 rng(1);
  std::normal_distribution<double> noise(0.0, 0.3);
  keylift::ObjectObservation observation;
  for (int k : {keylift::kWheelFl, keylift::kWheelRl, keylift::kWindshieldTopL,
                keylift::kWindshieldBottomL, keylift::kRearwindowTopL,
                keylift::kRearwindowBottomL, keylift::kHeadlightL, keylift::kHeadlightR}) {
    observation.uv_in_image[k] = camera.Project(truth.PointInCamera(cad.keypoints[k])) +
                                 Eigen::Vector2d(noise(rng), noise(rng));
    observation.sigma_px[k] = 0.3;  // px, the noise above
  }
  observation.dims = truth.dims;
  observation.orientation = keylift::OrientationPrior{truth.Alpha() + 0.05, 0.15};

  keylift::RefineOptions options;
  options.covariance.compute = true;
  keylift::RefineResult result;
  if (!keylift::LiftAndRefine(observation, cad, camera, options, &result)) {
    std::cerr << "solver_consumer: " << keylift::RefineStatusName(result.status) << ": "
              << result.summary.message << "\n";
    return 1;
  }
  const double location_error = (result.box.location_in_cam - truth.location_in_cam).norm();
  const double yaw_error = std::abs(keylift::WrapAngle(result.box.yaw - truth.yaw));
  std::cout << result.summary.BriefReport() << "\n"
            << "lifted   " << result.lift.box.location_in_cam.transpose() << "\n"
            << "refined  " << result.box.location_in_cam.transpose() << ", yaw "
            << result.box.yaw << "\n"
            << "truth    " << truth.location_in_cam.transpose() << ", yaw " << truth.yaw
            << "\n"
            << "error    " << location_error << " m, " << yaw_error << " rad; sd(z) "
            << (result.covariance ? std::sqrt((*result.covariance)(2, 2)) : -1.0) << " m, flags "
            << keylift::QualityFlagsToString(result.quality_flags) << "\n";
  // 0.3 px noise on 8 keypoints at 18 m: a few centimetres.
  if (location_error > 0.2 || yaw_error > 0.05 || !result.covariance) {
    std::cerr << "solver_consumer: the refined pose is not the true one\n";
    return 1;
  }

  // A prior of the pipeline's own (RangeDepthPrior above) through the
  // installed pose_prior.h: the refined depth moves to it, for both back ends.
  options.priors.custom.push_back(keylift::MakePosePrior(RangeDepthPrior{}));
  for (auto backend : {keylift::RefineOptions::Backend::kTinySolver,
                       keylift::RefineOptions::Backend::kCeresProblem}) {
    options.solver.backend = backend;
    keylift::RefineResult with_prior;
    if (!keylift::LiftAndRefine(observation, cad, camera, options, &with_prior) ||
        std::abs(with_prior.box.location_in_cam.z() - 18.3) > 0.1) {
      std::cerr << "solver_consumer: the custom depth prior did not pull the depth to 18.3 m\n";
      return 1;
    }
    std::cout << "with a range prior of 18.3 m: z " << with_prior.box.location_in_cam.z() << "\n";
  }
  return 0;
}
