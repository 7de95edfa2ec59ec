#include "apps/drawing.h"

#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <string_view>

#include <Eigen/Eigenvalues>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "solver/cad_template.h"
#include "util/file_io.h"

namespace keylift {
namespace {

cv::Point2d ToCv(const Eigen::Vector2d& p) { return cv::Point2d(p.x(), p.y()); }

}  // namespace

cv::Scalar KeypointColour(int k) {
  if (k <= kWheelRr) return cv::Scalar(255, 80, 0);
  if (k <= kWindshieldBottomR) return cv::Scalar(0, 220, 0);
  if (k <= kRearwindowBottomR) return cv::Scalar(255, 0, 255);
  return cv::Scalar(0, 255, 255);
}

void DrawBox3d(cv::Mat* image, const Camera& camera, const Box3d& box, const cv::Scalar& colour,
               int thickness) {
  const auto corners = box.CornersInCamera();
  for (const Eigen::Vector3d& c : corners) {
    if (!(camera.ProjectiveDepth(c) > 0.1)) return;  // behind the camera
  }
  std::array<cv::Point2d, 8> p;
  for (int i = 0; i < 8; ++i) p[i] = ToCv(camera.Project(corners[i]));
  const int edges[12][2] = {{0, 1}, {1, 2}, {2, 3}, {3, 0}, {4, 5}, {5, 6},
                            {6, 7}, {7, 4}, {0, 4}, {1, 5}, {2, 6}, {3, 7}};
  for (const auto& e : edges) cv::line(*image, p[e[0]], p[e[1]], colour, thickness, cv::LINE_AA);
  // Front face (corners 0, 1, 4, 5 are at +l/2) crossed.
  cv::line(*image, p[0], p[5], colour, thickness, cv::LINE_AA);
  cv::line(*image, p[1], p[4], colour, thickness, cv::LINE_AA);
}

cv::Mat DrawBirdsEye(int height, const std::vector<BevBox>& boxes, const Camera& camera, int image_width,
                     const BevOptions& options) {
  if (height < 16 || !(options.max_depth_m > 0) || !(options.half_width_m > 0) || !(options.grid_m > 0)) {
    throw std::invalid_argument("DrawBirdsEye: height >= 16 and positive ranges needed");
  }
  const double scale = height / options.max_depth_m;  // px per metre
  const int width = static_cast<int>(std::lround(2.0 * options.half_width_m * scale));
  cv::Mat bev(height, width, CV_8UC3, cv::Scalar(30, 30, 30));
  const auto to_px = [&](double x, double z) {
    return cv::Point2d(width / 2.0 + x * scale, height - z * scale);
  };
  const cv::Scalar grid(70, 70, 70);
  for (double z = options.grid_m; z < options.max_depth_m; z += options.grid_m) {
    cv::line(bev, to_px(-options.half_width_m, z), to_px(options.half_width_m, z), grid, 1);
    cv::putText(bev, std::to_string(static_cast<int>(z)) + " m", to_px(-options.half_width_m, z) + cv::Point2d(3, -3),
                cv::FONT_HERSHEY_SIMPLEX, 0.35, cv::Scalar(140, 140, 140), 1, cv::LINE_AA);
  }
  for (double x = -options.half_width_m + std::fmod(options.half_width_m, options.grid_m); x <= options.half_width_m;
       x += options.grid_m) {
    cv::line(bev, to_px(x, 0), to_px(x, options.max_depth_m), grid, 1);
  }
  // Field of view: the rays through the image's left and right columns.
  for (double u : {0.0, static_cast<double>(image_width)}) {
    const Eigen::Vector3d far_point = camera.BackProject(Eigen::Vector2d(u, camera.cy()), options.max_depth_m);
    cv::line(bev, to_px(0, 0), to_px(far_point.x(), far_point.z()), cv::Scalar(110, 110, 110), 1, cv::LINE_AA);
  }
  for (const BevBox& b : boxes) {
    const auto corners = b.box.CornersInCamera();
    // Corners 0..3 are the bottom face (y = 0 in the object frame).
    std::array<cv::Point2d, 4> p;
    for (int i = 0; i < 4; ++i) p[i] = to_px(corners[i].x(), corners[i].z());
    for (int i = 0; i < 4; ++i) cv::line(bev, p[i], p[(i + 1) % 4], b.colour, b.thickness, cv::LINE_AA);
    const Eigen::Vector3d& c = b.box.location_in_cam;
    const Eigen::Vector3d front = b.box.PointInCamera(Eigen::Vector3d(0.5, 0.0, 0.0));
    cv::line(bev, to_px(c.x(), c.z()), to_px(front.x(), front.z()), b.colour, b.thickness, cv::LINE_AA);
    if (b.cov_xz && b.cov_xz->allFinite()) {
      const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(*b.cov_xz);
      if (eig.info() == Eigen::Success && eig.eigenvalues().minCoeff() >= 0.0) {
        // 2-sigma ellipse: semi-axes 2 sqrt(lambda) along the eigenvectors.
        const Eigen::Vector2d major = eig.eigenvectors().col(1);
        const double angle_deg = std::atan2(-major.y(), major.x()) * 180.0 / M_PI;  // image y points up in z
        const cv::Size2d axes(std::min(2.0 * std::sqrt(eig.eigenvalues()(1)) * scale, 4.0 * height),
                              std::min(2.0 * std::sqrt(eig.eigenvalues()(0)) * scale, 4.0 * height));
        cv::ellipse(bev, cv::RotatedRect(to_px(c.x(), c.z()), cv::Size2f(2 * axes.width, 2 * axes.height),
                                         static_cast<float>(angle_deg)),
                    b.colour, 1, cv::LINE_AA);
      }
    }
  }
  return bev;
}

cv::Mat SideBySide(const cv::Mat& left, const cv::Mat& right) {
  cv::Mat r(left.rows, right.cols, left.type(), cv::Scalar::all(0));
  right.rowRange(0, std::min(left.rows, right.rows)).copyTo(r.rowRange(0, std::min(left.rows, right.rows)));
  cv::Mat out;
  cv::hconcat(left, r, out);
  return out;
}

void WritePngAtomically(const std::string& path, const cv::Mat& image) {
  std::vector<unsigned char> png;
  if (!cv::imencode(".png", image, png)) throw std::runtime_error(path + ": PNG encoding failed");
  util::WriteFileAtomically(
      path, std::string_view(reinterpret_cast<const char*>(png.data()), png.size()));
}

}  // namespace keylift
