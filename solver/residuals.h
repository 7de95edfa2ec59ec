// The reprojection-consistency residuals (DESIGN §4): header-only functors in
// the style of Ceres' SnavelyReprojectionError, each the one definition of its
// residual. Every functor carries
//   - its templated maths (operator() for ceres::AutoDiffCostFunction and the
//     training loss's ceres::Jet evaluation),
//   - kNumResiduals and kParameters (which of the pose / dims blocks it reads),
//   - EvaluateWithJacobian(): the value and the analytic Jacobian with respect
//     to the pose, for the TinySolver fast path, next to the maths it
//     differentiates (tests/solver/residuals_test.cc checks each against
//     autodiff of operator()),
//   - a Create() factory for ceres::Problem.
// The refinement builds one list of blocks from these (solver/internal/
// residual_blocks.h) that both back ends loop over; what a new prior touches
// besides its functor here is listed there.
//
// Parameter blocks:
//   pose = [x, y, z, yaw]: location_in_cam (the box's bottom centre in camera
//          0, metres) and yaw (KITTI rotation_y, rad).
//   dims = [h, w, l], metres (KITTI order).
// All residuals are whitened (divided by their sigma).
//
// Example (Ceres):
//   problem.AddResidualBlock(
//       KeypointReprojectionError::Create(P2, k_hat, uv_in_image, sigma_px),
//       new ceres::HuberLoss(2.0), pose, dims);
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <type_traits>

#include <ceres/autodiff_cost_function.h>
#include <ceres/jet.h>
#include <Eigen/Core>
#include <glog/logging.h>

#include "solver/box3d.h"
#include "solver/geometry.h"
#include "solver/internal/projection.h"

namespace keylift {

using internal::PoseJacobianRow;

// Which parameter blocks a residual reads (see the header comment).
enum class ResidualParameters { kPose, kDims, kPoseAndDims };

// The point where the fast path evaluates every block: pose [x, y, z, yaw]
// and dims [h, w, l] as doubles, with the yaw's cosine and sine computed once
// (R_y(yaw) = [[c, 0, s], [0, 1, 0], [-s, 0, c]]).
struct PoseValue {
  PoseValue(const double* pose, const Eigen::Vector3d& dims_hwl)
      : pose(pose),
        location_in_cam(pose[0], pose[1], pose[2]),
        cos_yaw(std::cos(pose[3])),
        sin_yaw(std::sin(pose[3])),
        dims_hwl(dims_hwl) {}

  const double* pose;
  Eigen::Vector3d location_in_cam;
  double cos_yaw;
  double sin_yaw;
  Eigen::Vector3d dims_hwl;
};

// (pi(P2, location + R_y(yaw) diag(l, h, w) k_hat) - uv) / sigma. 2 residuals.
struct KeypointReprojectionError {
  static constexpr int kNumResiduals = 2;
  static constexpr ResidualParameters kParameters = ResidualParameters::kPoseAndDims;

  KeypointReprojectionError(const Eigen::Matrix<double, 3, 4>& projection,
                            const Eigen::Vector3d& normalised_keypoint_in_obj,
                            const Eigen::Vector2d& uv_in_image,
                            double sigma_px)
      : projection(projection),
        normalised_keypoint_in_obj(normalised_keypoint_in_obj),
        uv_in_image(uv_in_image),
        inverse_sigma(1.0 / sigma_px) {}

  template <typename T>
  bool operator()(const T* const pose, const T* const dims, T* residuals) const {
    const Eigen::Matrix<T, 3, 1> location_in_cam(pose[0], pose[1], pose[2]);
    const Eigen::Matrix<T, 3, 1> dims_hwl(dims[0], dims[1], dims[2]);
    return Evaluate(location_in_cam, RotationY(pose[3]), dims_hwl, residuals);
  }

  // The same residual with the rotation computed by the caller, for costs
  // that place many keypoints of one pose.
  template <typename T, typename D>
  bool Evaluate(const Eigen::Matrix<T, 3, 1>& location_in_cam,
                const Eigen::Matrix<T, 3, 3>& cam_from_obj_rotation,
                const Eigen::Matrix<D, 3, 1>& dims_hwl,
                T* residuals) const {
    const Eigen::Matrix<T, 3, 1> keypoint_in_cam =
        ObjectPointInCamera(location_in_cam, cam_from_obj_rotation, dims_hwl,
                            normalised_keypoint_in_obj);
    const Eigen::Matrix<T, 2, 1> uv = internal::ProjectClamped(projection, keypoint_in_cam);
    residuals[0] = (uv(0) - uv_in_image(0)) * inverse_sigma;
    residuals[1] = (uv(1) - uv_in_image(1)) * inverse_sigma;
    return true;
  }

  // Value, and d/d[x, y, z, yaw] (dims held) when jacobian is not null.
  void EvaluateWithJacobian(const PoseValue& at,
                            double* residuals,
                            PoseJacobianRow* jacobian) const {
    if (jacobian == nullptr) {
      // Evaluate() with the rotation's sine and cosine (tested equal).
      const Eigen::Vector2d uv = internal::ProjectClamped(
          projection, internal::PlaceInCamera(at.location_in_cam, at.cos_yaw, at.sin_yaw,
                                              ScaledPointInObject(at.dims_hwl,
                                                                  normalised_keypoint_in_obj)));
      residuals[0] = (uv.x() - uv_in_image.x()) * inverse_sigma;
      residuals[1] = (uv.y() - uv_in_image.y()) * inverse_sigma;
      return;
    }
    const internal::ProjectedPoint p = internal::ProjectWithDerivative(
        projection, at.location_in_cam, at.cos_yaw, at.sin_yaw,
        ScaledPointInObject(at.dims_hwl, normalised_keypoint_in_obj));
    residuals[0] = (p.uv.x() - uv_in_image.x()) * inverse_sigma;
    residuals[1] = (p.uv.y() - uv_in_image.y()) * inverse_sigma;
    jacobian[0] = p.du * inverse_sigma;
    jacobian[1] = p.dv * inverse_sigma;
  }

  static ceres::CostFunction* Create(const Eigen::Matrix<double, 3, 4>& projection,
                                     const Eigen::Vector3d& normalised_keypoint_in_obj,
                                     const Eigen::Vector2d& uv_in_image,
                                     double sigma_px) {
    return new ceres::AutoDiffCostFunction<KeypointReprojectionError, 2, 4, 3>(
        new KeypointReprojectionError(projection, normalised_keypoint_in_obj,
                                      uv_in_image, sigma_px));
  }

  const Eigen::Matrix<double, 3, 4> projection;
  const Eigen::Vector3d normalised_keypoint_in_obj;
  const Eigen::Vector2d uv_in_image;
  const double inverse_sigma;
};

// The bounding rectangle of the 8 projected box corners against a 2D box
// (x1, y1, x2, y2). 4 residuals in that order, the left and right sides
// whitened by sigma_u_px, the top and bottom by sigma_v_px (<= 0: sigma_u_px; a detector's
// vertical edges may be noisier than its horizontal ones); a side whose
// use_side entry is false (cut by the image border) gives 0. The rectangle is
// a min/max over corners: piecewise smooth, differentiable almost everywhere.
struct BoxFitError {
  static constexpr int kNumResiduals = 4;
  static constexpr ResidualParameters kParameters = ResidualParameters::kPoseAndDims;

  BoxFitError(const Eigen::Matrix<double, 3, 4>& projection,
              const Eigen::Vector4d& box2d,
              const std::array<bool, 4>& use_side,
              double sigma_px)
      : BoxFitError(projection, box2d, use_side, sigma_px, sigma_px) {}
  BoxFitError(const Eigen::Matrix<double, 3, 4>& projection,
              const Eigen::Vector4d& box2d,
              const std::array<bool, 4>& use_side,
              double sigma_u_px,
              double sigma_v_px)
      : projection(projection),
        box2d(box2d),
        use_side(use_side),
        inverse_sigma{1.0 / sigma_u_px, 1.0 / (sigma_v_px > 0.0 ? sigma_v_px : sigma_u_px)} {}

  // Which sides of a 2D box carry information: those farther than margin_px
  // from the border of an image_width x image_height image.
  static std::array<bool, 4> SidesInsideImage(const Eigen::Vector4d& box2d,
                                              int image_width,
                                              int image_height,
                                              double margin_px) {
    return {box2d(0) > margin_px, box2d(1) > margin_px,
            box2d(2) < image_width - 1 - margin_px,
            box2d(3) < image_height - 1 - margin_px};
  }

  template <typename T>
  bool operator()(const T* const pose, const T* const dims, T* residuals) const {
    const Eigen::Matrix<T, 3, 1> location_in_cam(pose[0], pose[1], pose[2]);
    const Eigen::Matrix<T, 3, 1> dims_hwl(dims[0], dims[1], dims[2]);
    return Evaluate(location_in_cam, RotationY(pose[3]), dims_hwl, residuals);
  }

  template <typename T, typename D>
  bool Evaluate(const Eigen::Matrix<T, 3, 1>& location_in_cam,
                const Eigen::Matrix<T, 3, 3>& cam_from_obj_rotation,
                const Eigen::Matrix<D, 3, 1>& dims_hwl,
                T* residuals) const {
    // rect = (u_min, v_min, u_max, v_max) over the 8 corners. The extreme
    // corners are found on the values first and only they are evaluated as T:
    // the same value and (almost everywhere) derivative as a min/max over all
    // 8, at half the cost for Jets.
    std::array<Eigen::Vector2d, 8> uv_values;
    // R_y(yaw) = [[c, 0, s], [0, 1, 0], [-s, 0, c]].
    const std::array<int, 4> extreme =
        ExtremeCorners(internal::ScalarPart(location_in_cam),
                       internal::ScalarPart(cam_from_obj_rotation(0, 0)),
                       internal::ScalarPart(cam_from_obj_rotation(0, 2)),
                       internal::ScalarPart(dims_hwl), &uv_values);
    T rect[4];
    for (int side = 0; side < 4; ++side) {
      if (!use_side[side]) continue;
      if constexpr (std::is_same_v<T, double>) {
        rect[side] = uv_values[extreme[side]](side % 2);
        continue;
      }
      const Eigen::Matrix<T, 2, 1> uv = internal::ProjectClamped(
          projection, ObjectPointInCamera(location_in_cam, cam_from_obj_rotation, dims_hwl,
                                          kNormalisedBoxCorners[extreme[side]]));
      rect[side] = uv(side % 2);
    }
    for (int s = 0; s < 4; ++s) {
      residuals[s] = use_side[s] ? T((rect[s] - box2d(s)) * inverse_sigma[s % 2]) : T(0.0);
    }
    return true;
  }

  void EvaluateWithJacobian(const PoseValue& at,
                            double* residuals,
                            PoseJacobianRow* jacobian) const {
    std::array<Eigen::Vector2d, 8> uv_values;
    const std::array<int, 4> extreme =
        ExtremeCorners(at.location_in_cam, at.cos_yaw, at.sin_yaw, at.dims_hwl, &uv_values);
    for (int side = 0; side < 4; ++side) {
      const int axis = side % 2;
      if (jacobian == nullptr || !use_side[side]) {
        residuals[side] =
            use_side[side] ? (uv_values[extreme[side]](axis) - box2d(side)) * inverse_sigma[axis] : 0.0;
        if (jacobian != nullptr) jacobian[side].setZero();
        continue;
      }
      const internal::ProjectedPoint corner = internal::ProjectWithDerivative(
          projection, at.location_in_cam, at.cos_yaw, at.sin_yaw,
          ScaledPointInObject(at.dims_hwl, kNormalisedBoxCorners[extreme[side]]));
      residuals[side] = (uv_values[extreme[side]](axis) - box2d(side)) * inverse_sigma[axis];
      jacobian[side] = (axis == 0 ? corner.du : corner.dv) * inverse_sigma[axis];
    }
  }

  static ceres::CostFunction* Create(const Eigen::Matrix<double, 3, 4>& projection,
                                     const Eigen::Vector4d& box2d,
                                     const std::array<bool, 4>& use_side,
                                     double sigma_u_px,
                                     double sigma_v_px = 0.0) {  // 0: sigma_u_px
    return new ceres::AutoDiffCostFunction<BoxFitError, 4, 4, 3>(
        new BoxFitError(projection, box2d, use_side, sigma_u_px, sigma_v_px));
  }

  const Eigen::Matrix<double, 3, 4> projection;
  const Eigen::Vector4d box2d;
  const std::array<bool, 4> use_side;
  const std::array<double, 2> inverse_sigma;  // left/right, top/bottom

 private:
  // Indices of the corners with the smallest u, smallest v, largest u,
  // largest v (the order of box2d), and every corner's pixel.
  std::array<int, 4> ExtremeCorners(const Eigen::Vector3d& location_in_cam,
                                    double cos_yaw,
                                    double sin_yaw,
                                    const Eigen::Vector3d& dims_hwl,
                                    std::array<Eigen::Vector2d, 8>* uv) const {
    std::array<int, 4> extreme = {0, 0, 0, 0};
    for (int i = 0; i < 8; ++i) {
      (*uv)[i] = internal::ProjectClamped(
          projection, internal::PlaceInCamera(location_in_cam, cos_yaw, sin_yaw,
                                              ScaledPointInObject(dims_hwl,
                                                                  kNormalisedBoxCorners[i])));
      for (int axis = 0; axis < 2; ++axis) {
        if ((*uv)[i](axis) < (*uv)[extreme[axis]](axis)) extreme[axis] = i;
        if ((*uv)[i](axis) > (*uv)[extreme[axis + 2]](axis)) extreme[axis + 2] = i;
      }
    }
    return extreme;
  }
};

// wrap(alpha(pose) - alpha_prior) / sigma, alpha(pose) = yaw - atan2(x, z).
// 1 residual.
struct OrientationPriorError {
  static constexpr int kNumResiduals = 1;
  static constexpr ResidualParameters kParameters = ResidualParameters::kPose;

  OrientationPriorError(double alpha, double sigma)
      : alpha(alpha), inverse_sigma(1.0 / sigma) {}

  template <typename T>
  bool operator()(const T* const pose, T* residuals) const {
    // alpha(pose) - alpha_prior brought into [-pi, pi] by a whole number of
    // turns chosen on the value: derivative 1, no sin/cos/atan2 of a Jet.
    const T difference = pose[3] - RayAngle(pose[0], pose[2]) - alpha;
    const double turns = std::round(internal::ScalarPart(difference) / (2.0 * kPi));
    residuals[0] = (difference - 2.0 * kPi * turns) * inverse_sigma;
    return true;
  }

  void EvaluateWithJacobian(const PoseValue& at,
                            double* residuals,
                            PoseJacobianRow* jacobian) const {
    (*this)(at.pose, residuals);
    if (jacobian == nullptr) return;
    // d atan2(x, z) = (z dx - x dz) / (x^2 + z^2).
    const double x = at.pose[0], z = at.pose[2];
    const double rho2 = x * x + z * z;
    jacobian[0] = PoseJacobianRow(-z / rho2, 0.0, x / rho2, 1.0) * inverse_sigma;
  }

  static ceres::CostFunction* Create(double alpha, double sigma) {
    return new ceres::AutoDiffCostFunction<OrientationPriorError, 1, 4>(
        new OrientationPriorError(alpha, sigma));
  }

  const double alpha;
  const double inverse_sigma;
};

// (dims - dims_prior) / sigma, dims = [h, w, l]. 3 residuals.
struct DimensionPriorError {
  static constexpr int kNumResiduals = 3;
  static constexpr ResidualParameters kParameters = ResidualParameters::kDims;

  DimensionPriorError(const Eigen::Vector3d& dims_hwl, double sigma_m)
      : dims_hwl(dims_hwl), inverse_sigma(1.0 / sigma_m) {}

  template <typename T>
  bool operator()(const T* const dims, T* residuals) const {
    for (int i = 0; i < 3; ++i) {
      residuals[i] = (dims[i] - T(dims_hwl(i))) * T(inverse_sigma);
    }
    return true;
  }

  // The pose block does not enter: zero rows.
  void EvaluateWithJacobian(const PoseValue& at,
                            double* residuals,
                            PoseJacobianRow* jacobian) const {
    (*this)(at.dims_hwl.data(), residuals);
    if (jacobian == nullptr) return;
    for (int i = 0; i < 3; ++i) jacobian[i].setZero();
  }

  static ceres::CostFunction* Create(const Eigen::Vector3d& dims_hwl,
                                     double sigma_m) {
    return new ceres::AutoDiffCostFunction<DimensionPriorError, 3, 3>(
        new DimensionPriorError(dims_hwl, sigma_m));
  }

  const Eigen::Vector3d dims_hwl;
  const double inverse_sigma;
};

// (normal . location - offset) / sigma: the box's bottom centre on the ground
// plane (KITTI: normal (0, 1, 0), offset = camera height 1.65 m). 1 residual.
struct GroundPlaneError {
  static constexpr int kNumResiduals = 1;
  static constexpr ResidualParameters kParameters = ResidualParameters::kPose;

  GroundPlaneError(const Eigen::Vector3d& normal, double offset_m, double sigma_m)
      : normal(normal.normalized()), offset_m(offset_m), inverse_sigma(1.0 / sigma_m) {}

  template <typename T>
  bool operator()(const T* const pose, T* residuals) const {
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> location_in_cam(pose);
    residuals[0] =
        (normal.cast<T>().dot(location_in_cam) - T(offset_m)) * T(inverse_sigma);
    return true;
  }

  void EvaluateWithJacobian(const PoseValue& at,
                            double* residuals,
                            PoseJacobianRow* jacobian) const {
    (*this)(at.pose, residuals);
    if (jacobian == nullptr) return;
    jacobian[0] = PoseJacobianRow(normal.x(), normal.y(), normal.z(), 0.0) * inverse_sigma;
  }

  static ceres::CostFunction* Create(const Eigen::Vector3d& normal,
                                     double offset_m,
                                     double sigma_m) {
    return new ceres::AutoDiffCostFunction<GroundPlaneError, 1, 4>(
        new GroundPlaneError(normal, offset_m, sigma_m));
  }

  const Eigen::Vector3d normal;
  const double offset_m;
  const double inverse_sigma;
};

// The Huber scaling, written once. A whitened residual block r (n entries)
// rescaled by sqrt(rho(|r|^2)) / |r| has squared norm Ceres'
// HuberLoss(delta) rho(s): rho(s) = s for s <= delta^2, 2 delta sqrt(s) -
// delta^2 otherwise. Gauss-Newton on the rescaled residual minimises the same
// robust cost; used where no ceres::LossFunction exists (TinySolver, the
// training loss). T is double or a ceres::Jet.
template <typename T>
void ApplyHuberInPlace(double delta, int n, T* residuals) {
  using std::sqrt;
  T s = T(0);
  for (int i = 0; i < n; ++i) s += residuals[i] * residuals[i];
  if (s <= T(delta * delta)) return;
  const T norm = sqrt(s);
  const T scale = sqrt(T(2.0 * delta) * norm - T(delta * delta)) / norm;
  for (int i = 0; i < n; ++i) residuals[i] *= scale;
}

// The same rescaling with the Jacobian rows of the block (d r_i / d pose)
// carried through: the template above evaluated on ceres::Jet<double, 4>, so
// the formula exists once. n <= 4.
EIGEN_ALWAYS_INLINE void ApplyHuberInPlace(double delta,
                                           int n,
                                           double* residuals,
                                           PoseJacobianRow* jacobian) {
  if (jacobian == nullptr) {
    ApplyHuberInPlace(delta, n, residuals);
    return;
  }
  CHECK_LE(n, 4) << "ApplyHuberInPlace: a Jacobian block of " << n << " rows";
  double s = 0.0;
  for (int i = 0; i < n; ++i) s += residuals[i] * residuals[i];
  if (s <= delta * delta) return;  // the quadratic part: nothing to rescale
  using Jet4 = ceres::Jet<double, 4>;
  std::array<Jet4, 4> r;
  for (int i = 0; i < n; ++i) r[i] = Jet4(residuals[i], jacobian[i].transpose());
  ApplyHuberInPlace(delta, n, r.data());
  for (int i = 0; i < n; ++i) {
    residuals[i] = r[i].a;
    jacobian[i] = r[i].v.transpose();
  }
}

}  // namespace keylift
