#include "solver/camera.h"

#include <cmath>
#include <sstream>
#include <stdexcept>

#include <Eigen/LU>

#include "solver/plausibility.h"

namespace keylift {

Camera::Camera(const Eigen::Matrix<double, 3, 4>& projection)
    : projection_(projection) {
  // Flipped image axes are fine for the maths (Lift is exact with them);
  // file readers that know their convention refuse them (kitti/calib).
  const std::string problem = limits::ProjectionProblem(projection, /*allow_flipped_axes=*/true);
  if (!problem.empty()) throw std::invalid_argument("Camera: projection matrix " + problem);
  intrinsics_ = projection.leftCols<3>();
  intrinsics_inverse_ = intrinsics_.inverse();
  translation_ = intrinsics_inverse_ * projection.col(3);
}

Camera::Camera(const Eigen::Matrix<double, 3, 4>& projection, int image_width, int image_height)
    : Camera(projection) {
  const std::string problem = limits::ImageSizeProblem(image_width, image_height);
  if (!problem.empty()) throw std::invalid_argument("Camera: " + problem);
  image_width_ = image_width;
  image_height_ = image_height;
}

Camera Camera::WithImageSize(int image_width, int image_height) const {
  return Camera(projection_, image_width, image_height);
}

Camera Camera::KittiDefault() {
  Eigen::Matrix<double, 3, 4> p2;
  p2 << 7.070493e+02, 0.0, 6.040814e+02, 4.575831e+01,  //
      0.0, 7.070493e+02, 1.805066e+02, -3.454157e-01,   //
      0.0, 0.0, 1.0, 4.981016e-03;
  return Camera(p2, 1242, 375);
}

Eigen::Vector2d Camera::Project(const Eigen::Vector3d& point_in_cam) const {
  const Eigen::Vector3d h =
      intrinsics_ * point_in_cam + projection_.col(3);
  return h.head<2>() / h(2);
}

double Camera::ProjectiveDepth(const Eigen::Vector3d& point_in_cam) const {
  return projection_.row(2).head<3>().dot(point_in_cam) + projection_(2, 3);
}

Eigen::Vector3d Camera::BackProject(const Eigen::Vector2d& uv_in_image,
                                    double depth_in_cam) const {
  // point + t = s * K^-1 [u v 1]^T; choose s so that point.z == depth.
  const Eigen::Vector3d d =
      intrinsics_inverse_ * Eigen::Vector3d(uv_in_image(0), uv_in_image(1), 1.0);
  const double s = (depth_in_cam + translation_(2)) / d(2);
  return s * d - translation_;
}

Eigen::Vector3d Camera::RayDirection(const Eigen::Vector2d& uv_in_image) const {
  return (intrinsics_inverse_ *
          Eigen::Vector3d(uv_in_image(0), uv_in_image(1), 1.0))
      .normalized();
}

}  // namespace keylift
