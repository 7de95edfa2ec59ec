// Internal to the solver (not public API): the per-object cost that
// Refine()'s TinySolver fast path minimises, built from the residual functors
// of solver/residuals.h.
//
//   PoseCost          the functors evaluated as templates (autodiff with Jets);
//                     the reference.
//   AnalyticPoseCost  the same residuals with a hand-derived Jacobian, the
//                     fast path; tests/solver/pose_cost_test.cc checks value
//                     and Jacobian against PoseCost.
//
// Robust losses are folded into the residuals (ApplyHuberInPlace), so
// 1/2 |f|^2 equals the ceres::Problem cost 1/2 sum rho(|r_i|^2).
// pose = [x, y, z, yaw], location_in_cam is the box's bottom centre in camera 0.
#pragma once

#include <optional>
#include <vector>

#include <Eigen/Core>

#include "solver/cad_template.h"
#include "solver/camera.h"
#include "solver/object_observation.h"
#include "solver/residuals.h"

namespace keylift {

struct RefineOptions;

namespace internal {

// 14 keypoints x 2 + box 4 + orientation 1 + ground 1.
constexpr int kMaxResiduals = 2 * kNumKeypoints + 4 + 1 + 1;

// Everything one object contributes to the cost, built once and shared by
// both back ends so that they minimise the same function.
struct Terms {
  struct Keypoint {
    int id;
    KeypointReprojectionError error;
  };
  std::vector<Keypoint> keypoints;
  std::optional<BoxFitError> box;
  std::optional<OrientationPriorError> orientation;
  std::optional<GroundPlaneError> ground;
  double keypoint_huber = 0.0;
  double box_huber = 0.0;

  int NumResiduals() const {
    return 2 * static_cast<int>(keypoints.size()) + (box ? 4 : 0) + (orientation ? 1 : 0) +
           (ground ? 1 : 0);
  }
};

Terms BuildTerms(const ObjectObservation& observation,
                 const CadTemplate& cad_template,
                 const Camera& camera,
                 const RefineOptions& options);

struct PoseCost {
  const Terms* terms;
  Eigen::Vector3d dims_hwl;

  template <typename T>
  bool operator()(const T* const pose, T* residuals) const {
    const Eigen::Matrix<T, 3, 1> location_in_cam(pose[0], pose[1], pose[2]);
    const Eigen::Matrix<T, 3, 3> cam_from_obj_rotation = RotationY(pose[3]);
    int k = 0;
    for (const Terms::Keypoint& keypoint : terms->keypoints) {
      keypoint.error.Evaluate(location_in_cam, cam_from_obj_rotation, dims_hwl,
                              residuals + k);
      ApplyHuberInPlace(terms->keypoint_huber, 2, residuals + k);
      k += 2;
    }
    if (terms->box) {
      terms->box->Evaluate(location_in_cam, cam_from_obj_rotation, dims_hwl, residuals + k);
      ApplyHuberInPlace(terms->box_huber, 4, residuals + k);
      k += 4;
    }
    if (terms->orientation) (*terms->orientation)(pose, residuals + k++);
    if (terms->ground) (*terms->ground)(pose, residuals + k++);
    for (; k < kMaxResiduals; ++k) residuals[k] = T(0);
    return true;
  }
};

// The ceres::TinySolver Function interface: residuals and, when jacobian is
// not null, the column-major kMaxResiduals x 4 Jacobian.
struct AnalyticPoseCost {
  using Scalar = double;
  enum { NUM_RESIDUALS = kMaxResiduals, NUM_PARAMETERS = 4 };

  const Terms* terms;
  Eigen::Vector3d dims_hwl;

  bool operator()(const double* pose, double* residuals, double* jacobian) const;
};

}  // namespace internal
}  // namespace keylift
