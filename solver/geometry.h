// Header-only geometry helpers shared by the solver, the residuals and the
// training loss. Every function is a template that compiles for double and for
// ceres::Jet (tests/solver/geometry_test.cc instantiates them with Jet).
//
// Frames (KITTI rectified camera 0, see DESIGN.md §2):
//   camera:  x right, y down, z forward, metres.
//   object:  origin at the bottom centre of the 3D box, x forward (length),
//            y down, z to the driver's left (width).
//   point_in_cam = RotationY(yaw) * point_in_obj + location_in_cam.
//
// Example:
//   Eigen::Matrix<T, 3, 1> p_in_cam = RotationY(yaw) * p_in_obj + location;
//   Eigen::Matrix<T, 2, 1> uv_in_image = ProjectPoint(P2, p_in_cam);
#pragma once

#include <cmath>

#include <Eigen/Core>

namespace keylift {

constexpr double kPi = 3.14159265358979323846;

// R_y(theta) = [[cos, 0, sin], [0, 1, 0], [-sin, 0, cos]].
template <typename T>
Eigen::Matrix<T, 3, 3> RotationY(const T& theta) {
  using std::cos;
  using std::sin;
  const T c = cos(theta);
  const T s = sin(theta);
  Eigen::Matrix<T, 3, 3> r;
  r << c, T(0), s, T(0), T(1), T(0), -s, T(0), c;
  return r;
}

// Projects a point in camera 0 with the full 3x4 matrix (translation column
// included). The caller guarantees positive depth; Jets propagate through.
// The double matrix multiplies the Jet vector directly (ceres/jet.h declares
// the mixed scalar products), which is cheaper than casting it to Jets.
template <typename T>
Eigen::Matrix<T, 2, 1> ProjectPoint(const Eigen::Matrix<double, 3, 4>& projection,
                                    const Eigen::Matrix<T, 3, 1>& point_in_cam) {
  const Eigen::Matrix<T, 3, 1> h = projection.leftCols<3>() * point_in_cam +
                                   projection.col(3).cast<T>();
  return Eigen::Matrix<T, 2, 1>(h(0) / h(2), h(1) / h(2));
}

// Depth of a camera-0 point in the frame the projection divides by
// (z + t_z for P = K [I | t]); positive means in front of the camera.
template <typename T>
T ProjectiveDepth(const Eigen::Matrix<double, 3, 4>& projection,
                  const Eigen::Matrix<T, 3, 1>& point_in_cam) {
  return projection.row(2).template leftCols<3>().dot(point_in_cam) +
         T(projection(2, 3));
}

// Wraps an angle to (-pi, pi]. Works for Jets (atan2 of sin/cos keeps the
// derivative equal to one everywhere).
template <typename T>
T WrapAngle(const T& angle) {
  using std::atan2;
  using std::cos;
  using std::sin;
  return atan2(sin(angle), cos(angle));
}

// The ray angle of the paper, atan2(x, z), for a point in camera 0.
template <typename T>
T RayAngle(const T& x, const T& z) {
  using std::atan2;
  return atan2(x, z);
}

// KITTI observation angle (the paper's local orientation):
// alpha = yaw - atan2(x, z), wrapped to (-pi, pi].
template <typename T>
T AlphaFromYaw(const T& yaw, const T& x, const T& z) {
  return WrapAngle(T(yaw - RayAngle(x, z)));
}

// Inverse of AlphaFromYaw: yaw = alpha + atan2(x, z), wrapped to (-pi, pi].
template <typename T>
T YawFromAlpha(const T& alpha, const T& x, const T& z) {
  return WrapAngle(T(alpha + RayAngle(x, z)));
}

// diag(l, h, w) * k_hat: a normalised CAD point k_hat (DESIGN §2, x by length,
// y by height, z by width) in metres in the object frame; dims_hwl = (h, w, l),
// KITTI order. The one place that scaling is written.
template <typename D>
Eigen::Matrix<D, 3, 1> ScaledPointInObject(const Eigen::Matrix<D, 3, 1>& dims_hwl,
                                           const Eigen::Matrix<double, 3, 1>& normalised_point_in_obj) {
  return Eigen::Matrix<D, 3, 1>(dims_hwl(2) * normalised_point_in_obj(0),
                                dims_hwl(0) * normalised_point_in_obj(1),
                                dims_hwl(1) * normalised_point_in_obj(2));
}

// A normalised CAD point k_hat (DESIGN §2) scaled to metres and placed in the
// camera: cam_from_obj_rotation * diag(l, h, w) * k_hat + location. Takes the
// rotation so that callers placing many points compute RotationY(yaw) once.
// dims_hwl = (h, w, l), KITTI order.
// The dimensions may be plain doubles while the pose is a Jet (D = double):
// a pose-only Jacobian then skips the dims' zero derivatives.
template <typename T, typename D>
Eigen::Matrix<T, 3, 1> ObjectPointInCamera(
    const Eigen::Matrix<T, 3, 1>& location_in_cam,
    const Eigen::Matrix<T, 3, 3>& cam_from_obj_rotation,
    const Eigen::Matrix<D, 3, 1>& dims_hwl,
    const Eigen::Matrix<double, 3, 1>& normalised_point_in_obj) {
  return cam_from_obj_rotation * ScaledPointInObject(dims_hwl, normalised_point_in_obj) +
         location_in_cam;
}

template <typename T>
Eigen::Matrix<T, 3, 1> ObjectPointInCamera(
    const Eigen::Matrix<T, 3, 1>& location_in_cam,
    const T& yaw,
    const Eigen::Matrix<T, 3, 1>& dims_hwl,
    const Eigen::Matrix<double, 3, 1>& normalised_point_in_obj) {
  return ObjectPointInCamera(location_in_cam, RotationY(yaw), dims_hwl,
                             normalised_point_in_obj);
}

}  // namespace keylift
