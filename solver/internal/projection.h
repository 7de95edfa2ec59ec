// Internal to the solver (installed only because solver/residuals.h, which is
// header-only, includes it): the projection helpers the residual functors
// share — a depth-clamped projection for double and ceres::Jet, the same
// projection with its analytic derivative for the TinySolver fast path, and
// the scalar part of a Jet.
#pragma once

#include <Eigen/Core>
#include <ceres/jet.h>

namespace keylift::internal {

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

// The fast path calls these per keypoint and per box corner: EIGEN_ALWAYS_INLINE
// keeps them inlined there (measured: 9 % of LiftAndRefine's instructions
// otherwise, callgrind).
template <typename T>
EIGEN_ALWAYS_INLINE Eigen::Matrix<T, 2, 1> ProjectClamped(const Eigen::Matrix<double, 3, 4>& projection,
                                      const Eigen::Matrix<T, 3, 1>& point_in_cam) {
  const Eigen::Matrix<T, 3, 1> h = projection.leftCols<3>() * point_in_cam +
                                   projection.col(3).cast<T>();
  T depth = h(2);
  if (depth < T(kMinProjectiveDepth)) depth = T(kMinProjectiveDepth);
  return Eigen::Matrix<T, 2, 1>(h(0) / depth, h(1) / depth);
}

// R_y(yaw) * point_in_obj + location_in_cam with the yaw's cosine and sine
// given: the double-only fast path's ObjectPointInCamera (4 products instead
// of a 3x3 one).
EIGEN_ALWAYS_INLINE Eigen::Vector3d PlaceInCamera(const Eigen::Vector3d& location_in_cam,
                                                  double cos_yaw,
                                                  double sin_yaw,
                                                  const Eigen::Vector3d& point_in_obj) {
  return Eigen::Vector3d(cos_yaw * point_in_obj.x() + sin_yaw * point_in_obj.z(),
                         point_in_obj.y(),
                         -sin_yaw * point_in_obj.x() + cos_yaw * point_in_obj.z()) +
         location_in_cam;
}

// d(something) / d[x, y, z, yaw]: one row of a residual block's Jacobian with
// respect to the pose block.
using PoseJacobianRow = Eigen::Matrix<double, 1, 4>;

// A point given in metres in the object frame, projected with
// ProjectClamped at the pose (location_in_cam, yaw), with the pixel's
// derivative with respect to [x, y, z, yaw]. A clamped depth has zero
// derivative, as in ProjectClamped's Jet evaluation.
struct ProjectedPoint {
  Eigen::Vector2d uv;
  PoseJacobianRow du;
  PoseJacobianRow dv;
};

EIGEN_ALWAYS_INLINE ProjectedPoint ProjectWithDerivative(const Eigen::Matrix<double, 3, 4>& projection,
                                            const Eigen::Vector3d& location_in_cam,
                                            double cos_yaw,
                                            double sin_yaw,
                                            const Eigen::Vector3d& point_in_obj) {
  const Eigen::Vector3d rotated(cos_yaw * point_in_obj.x() + sin_yaw * point_in_obj.z(),
                                point_in_obj.y(),
                                -sin_yaw * point_in_obj.x() + cos_yaw * point_in_obj.z());
  const Eigen::Vector3d d_rotated_d_yaw(rotated.z(), 0.0, -rotated.x());
  const Eigen::Matrix3d m = projection.leftCols<3>();
  const Eigen::Vector3d h = m * (rotated + location_in_cam) + projection.col(3);
  // dh / d[x, y, z, yaw] = [M | M * d_rotated_d_yaw].
  Eigen::Matrix<double, 3, 4> dh;
  dh.leftCols<3>() = m;
  dh.col(3) = m * d_rotated_d_yaw;
  double depth = h.z();
  PoseJacobianRow d_depth = dh.row(2);
  if (depth < kMinProjectiveDepth) {
    depth = kMinProjectiveDepth;
    d_depth.setZero();
  }
  ProjectedPoint p;
  p.uv = Eigen::Vector2d(h.x() / depth, h.y() / depth);
  p.du = (dh.row(0) - p.uv.x() * d_depth) / depth;
  p.dv = (dh.row(1) - p.uv.y() * d_depth) / depth;
  return p;
}

}  // namespace keylift::internal
