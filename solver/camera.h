// Camera: a KITTI rectified projection matrix P2 (3x4) with exact projection
// and back-projection, and the size of the images it takes (as COLMAP's
// Camera carries width and height). P2 = K [I | t] carries a translation
// column (camera 2 sits ~6 cm left of camera 0); it is never dropped: every
// point here is in camera-0 coordinates.
//
// The image size decides which sides of a 2D box are cut by the image border
// (Refine's box fit drops them). A camera built without one (a calib file
// alone does not say it) projects as well, but Refine refuses a box fit with
// it (kInvalidInput naming the missing size) instead of guessing KITTI's.
//
// Example:
//   keylift::Camera camera(P2, 1242, 375);
//   Eigen::Vector2d uv_in_image = camera.Project(point_in_cam);
//   Eigen::Vector3d back = camera.BackProject(uv_in_image, point_in_cam.z());
#pragma once

#include <string>

#include <Eigen/Core>

namespace keylift {

class Camera {
 public:
  // Throws std::invalid_argument (one line) when the matrix is not a
  // plausible P = K [I | t]: a non-finite entry, a last row other than
  // [0 0 k>0 .], or focal lengths (by magnitude: a negative one flips that
  // image axis), principal point or t beyond the limits of
  // solver/plausibility.h (limits::ProjectionProblem).
  explicit Camera(const Eigen::Matrix<double, 3, 4>& projection);
  // The same with the image size in pixels; throws std::invalid_argument
  // naming the size unless it passes limits::ImageSizeProblem.
  Camera(const Eigen::Matrix<double, 3, 4>& projection, int image_width, int image_height);

  // KITTI's P2 of drive 0000 (training frame 000000) and its 1242 x 375
  // images, a sensible default.
  static Camera KittiDefault();

  // This camera with another image size (the projection unchanged).
  Camera WithImageSize(int image_width, int image_height) const;
  bool has_image_size() const { return image_width_ > 0; }
  int image_width() const { return image_width_; }    // px, 0 when unknown
  int image_height() const { return image_height_; }  // px, 0 when unknown

  const Eigen::Matrix<double, 3, 4>& projection() const { return projection_; }
  const Eigen::Matrix3d& intrinsics() const { return intrinsics_; }
  // t in P = K [I | t]: camera 0 to the projecting camera, metres.
  const Eigen::Vector3d& translation() const { return translation_; }
  double fx() const { return intrinsics_(0, 0); }
  double fy() const { return intrinsics_(1, 1); }
  double cx() const { return intrinsics_(0, 2); }
  double cy() const { return intrinsics_(1, 2); }

  // Pixel of a camera-0 point; precondition: ProjectiveDepth > 0.
  Eigen::Vector2d Project(const Eigen::Vector3d& point_in_cam) const;

  // Depth the projection divides by: point.z + t.z (for K's last row [0 0 1]).
  double ProjectiveDepth(const Eigen::Vector3d& point_in_cam) const;

  // The camera-0 point with z == depth_in_cam that projects to uv_in_image.
  // Exact with the translation column. Precondition: the ray through the pixel
  // reaches that depth in front of the camera (depth + t.z > 0).
  Eigen::Vector3d BackProject(const Eigen::Vector2d& uv_in_image,
                              double depth_in_cam) const;

  // Unit direction (camera 0 axes) of the ray through a pixel.
  Eigen::Vector3d RayDirection(const Eigen::Vector2d& uv_in_image) const;

 private:
  Eigen::Matrix<double, 3, 4> projection_;
  Eigen::Matrix3d intrinsics_;
  Eigen::Matrix3d intrinsics_inverse_;
  Eigen::Vector3d translation_;
  int image_width_ = 0;
  int image_height_ = 0;
};

}  // namespace keylift
