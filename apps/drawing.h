// Drawing shared by keylift show, detect --draw and demo: 3D boxes projected
// into the image, keypoints, a bird's-eye view with covariance ellipses, and
// an atomic PNG writer. Colours are BGR.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "solver/box3d.h"
#include "solver/camera.h"

namespace keylift {

// Colour per keypoint family: wheels, windshield, rear window, lights.
cv::Scalar KeypointColour(int k);

// The 12 edges of box, with the front face (+l/2) crossed. A box with a
// corner behind the camera is skipped.
void DrawBox3d(cv::Mat* image, const Camera& camera, const Box3d& box, const cv::Scalar& colour,
               int thickness = 1);

// One box of the bird's-eye view: its footprint in camera x (right) and z
// (forward), with the heading drawn as a line to the front face, and the
// 2-sigma ellipse of cov_xz ([x, z] covariance, m^2) when given.
struct BevBox {
  Box3d box;
  cv::Scalar colour;
  std::optional<Eigen::Matrix2d> cov_xz;
  int thickness = 1;
};

struct BevOptions {
  double max_depth_m = 60.0;  // z range [0, max_depth_m]
  double half_width_m = 25.0; // x range [-half_width_m, half_width_m]
  double grid_m = 10.0;       // grid spacing
};

// A height x (height * 2 half_width / max_depth) image, camera at the bottom
// centre, with the field of view of camera for an image of image_width pixels.
cv::Mat DrawBirdsEye(int height, const std::vector<BevBox>& boxes, const Camera& camera, int image_width,
                     const BevOptions& options = BevOptions());

// left and right side by side (right is padded or cropped to left's height).
cv::Mat SideBySide(const cv::Mat& left, const cv::Mat& right);

// Encodes image as PNG into path.tmp and renames it onto path; throws
// std::runtime_error naming path on failure.
void WritePngAtomically(const std::string& path, const cv::Mat& image);

}  // namespace keylift
