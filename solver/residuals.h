// The reprojection-consistency residuals (DESIGN §4): header-only functors in
// the style of Ceres' SnavelyReprojectionError. The same functors build the
// Ceres refinement (solver/pose_refiner.cc) and are meant to be evaluated with
// ceres::Jet for the training loss, so nothing here is Ceres-solver specific
// except the Create() factories.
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

#include "solver/box3d.h"
#include "solver/geometry.h"

namespace keylift {

// The value of a double or of a ceres::Jet (its scalar part).
inline double ScalarPart(double x) { return x; }
template <typename T, int N>
T ScalarPart(const ceres::Jet<T, N>& x) {
  return x.a;
}
template <typename T, int R, int C>
Eigen::Matrix<double, R, C> ScalarPart(const Eigen::Matrix<T, R, C>& m) {
  return m.unaryExpr([](const T& x) { return ScalarPart(x); }).template cast<double>();
}

// Projective depth below which a point counts as behind the camera; the
// residuals clamp to it so that a step through the camera gives a large, finite
// cost instead of a sign flip (TinySolver ignores evaluation failures).
constexpr double kMinProjectiveDepth = 1e-3;

template <typename T>
Eigen::Matrix<T, 2, 1> ProjectClamped(const Eigen::Matrix<double, 3, 4>& projection,
                                      const Eigen::Matrix<T, 3, 1>& point_in_cam) {
  const Eigen::Matrix<T, 3, 1> h = projection.leftCols<3>() * point_in_cam +
                                   projection.col(3).cast<T>();
  T depth = h(2);
  if (depth < T(kMinProjectiveDepth)) depth = T(kMinProjectiveDepth);
  return Eigen::Matrix<T, 2, 1>(h(0) / depth, h(1) / depth);
}

// (pi(P2, location + R_y(yaw) diag(l, h, w) k_hat) - uv) / sigma. 2 residuals.
struct KeypointReprojectionError {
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
  // that place many keypoints of one pose (solver/pose_refiner.cc).
  template <typename T, typename D>
  bool Evaluate(const Eigen::Matrix<T, 3, 1>& location_in_cam,
                const Eigen::Matrix<T, 3, 3>& cam_from_obj_rotation,
                const Eigen::Matrix<D, 3, 1>& dims_hwl,
                T* residuals) const {
    const Eigen::Matrix<T, 3, 1> keypoint_in_cam =
        ObjectPointInCamera(location_in_cam, cam_from_obj_rotation, dims_hwl,
                            normalised_keypoint_in_obj);
    const Eigen::Matrix<T, 2, 1> uv = ProjectClamped(projection, keypoint_in_cam);
    residuals[0] = (uv(0) - uv_in_image(0)) * inverse_sigma;
    residuals[1] = (uv(1) - uv_in_image(1)) * inverse_sigma;
    return true;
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
// (x1, y1, x2, y2). 4 residuals in that order; a side whose use_side entry is
// false (cut by the image border) gives 0. The rectangle is a min/max over
// corners: piecewise smooth, differentiable almost everywhere.
struct BoxFitError {
  BoxFitError(const Eigen::Matrix<double, 3, 4>& projection,
              const Eigen::Vector4d& box2d,
              const std::array<bool, 4>& use_side,
              double sigma_px)
      : projection(projection),
        box2d(box2d),
        use_side(use_side),
        inverse_sigma(1.0 / sigma_px) {}

  // Which sides of a 2D box carry information: those farther than margin_px
  // from the image border.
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
    const Eigen::Matrix3d rotation_value = ScalarPart(cam_from_obj_rotation);
    const Eigen::Vector3d location_value = ScalarPart(location_in_cam);
    const Eigen::Vector3d dims_value = ScalarPart(dims_hwl);
    int extreme[4] = {0, 0, 0, 0};
    for (int i = 0; i < 8; ++i) {
      uv_values[i] = ProjectClamped(
          projection, ObjectPointInCamera(location_value, rotation_value, dims_value,
                                          kNormalisedBoxCorners[i]));
      for (int axis = 0; axis < 2; ++axis) {
        if (uv_values[i](axis) < uv_values[extreme[axis]](axis)) extreme[axis] = i;
        if (uv_values[i](axis) > uv_values[extreme[axis + 2]](axis)) extreme[axis + 2] = i;
      }
    }
    T rect[4];
    for (int side = 0; side < 4; ++side) {
      if (!use_side[side]) continue;
      if constexpr (std::is_same_v<T, double>) {
        rect[side] = uv_values[extreme[side]](side % 2);
        continue;
      }
      const Eigen::Matrix<T, 2, 1> uv = ProjectClamped(
          projection, ObjectPointInCamera(location_in_cam, cam_from_obj_rotation, dims_hwl,
                                          kNormalisedBoxCorners[extreme[side]]));
      rect[side] = uv(side % 2);
    }
    for (int s = 0; s < 4; ++s) {
      residuals[s] = use_side[s] ? T((rect[s] - box2d(s)) * inverse_sigma) : T(0.0);
    }
    return true;
  }

  static ceres::CostFunction* Create(const Eigen::Matrix<double, 3, 4>& projection,
                                     const Eigen::Vector4d& box2d,
                                     const std::array<bool, 4>& use_side,
                                     double sigma_px) {
    return new ceres::AutoDiffCostFunction<BoxFitError, 4, 4, 3>(
        new BoxFitError(projection, box2d, use_side, sigma_px));
  }

  const Eigen::Matrix<double, 3, 4> projection;
  const Eigen::Vector4d box2d;
  const std::array<bool, 4> use_side;
  const double inverse_sigma;
};

// wrap(alpha(pose) - alpha_prior) / sigma, alpha(pose) = yaw - atan2(x, z).
// 1 residual.
struct OrientationPriorError {
  OrientationPriorError(double alpha, double sigma)
      : alpha(alpha), inverse_sigma(1.0 / sigma) {}

  template <typename T>
  bool operator()(const T* const pose, T* residuals) const {
    // alpha(pose) - alpha_prior brought into [-pi, pi] by a whole number of
    // turns chosen on the value: derivative 1, no sin/cos/atan2 of a Jet.
    const T difference = pose[3] - RayAngle(pose[0], pose[2]) - alpha;
    const double turns = std::round(ScalarPart(difference) / (2.0 * kPi));
    residuals[0] = (difference - 2.0 * kPi * turns) * inverse_sigma;
    return true;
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
  DimensionPriorError(const Eigen::Vector3d& dims_hwl, double sigma_m)
      : dims_hwl(dims_hwl), inverse_sigma(1.0 / sigma_m) {}

  template <typename T>
  bool operator()(const T* const dims, T* residuals) const {
    for (int i = 0; i < 3; ++i) {
      residuals[i] = (dims[i] - T(dims_hwl(i))) * T(inverse_sigma);
    }
    return true;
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
  GroundPlaneError(const Eigen::Vector3d& normal, double offset_m, double sigma_m)
      : normal(normal.normalized()), offset_m(offset_m), inverse_sigma(1.0 / sigma_m) {}

  template <typename T>
  bool operator()(const T* const pose, T* residuals) const {
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> location_in_cam(pose);
    residuals[0] =
        (normal.cast<T>().dot(location_in_cam) - T(offset_m)) * T(inverse_sigma);
    return true;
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

// Scales a whitened residual block r (n entries) so that its squared norm
// becomes Ceres' HuberLoss(delta) rho(|r|^2): rho(s) = s for s <= delta^2,
// 2 delta sqrt(s) - delta^2 otherwise. Gauss-Newton on the rescaled residual
// minimises the same robust cost; used where no ceres::LossFunction exists
// (TinySolver, the training loss).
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

}  // namespace keylift
