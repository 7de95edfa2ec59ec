#include "apps/detection_drawing.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

#include <opencv2/imgproc.hpp>

#include "apps/drawing.h"

namespace keylift {
namespace {

// Places a label near `anchor` (its bottom-left corner) where it overlaps no
// label already placed: the anchor first, then steps of one label height
// down, then up. False when no place within a few steps is free.
bool PlaceLabel(const cv::Mat& canvas, const std::string& text, cv::Point anchor, std::vector<cv::Rect>* placed,
                cv::Point* origin) {
  int baseline = 0;
  const cv::Size size = cv::getTextSize(text, cv::FONT_HERSHEY_SIMPLEX, 0.4, 1, &baseline);
  const int step = size.height + baseline + 1;
  for (int k : {0, 1, 2, 3, -1, -2, -3}) {
    cv::Point p(std::clamp(anchor.x, 0, std::max(0, canvas.cols - size.width)), anchor.y + k * step);
    p.y = std::clamp(p.y, size.height, std::max(size.height, canvas.rows - baseline));
    const cv::Rect r(p.x, p.y - size.height, size.width, size.height + baseline);
    if (std::none_of(placed->begin(), placed->end(), [&](const cv::Rect& q) { return (q & r).area() > 0; })) {
      placed->push_back(r);
      *origin = p;
      return true;
    }
  }
  return false;
}

}  // namespace

cv::Mat DrawDetections(const cv::Mat& image, const Camera& camera,
                       const std::vector<network::Detection>& detections,
                       const std::vector<Box3d>& ground_truth,
                       const DrawOptions& options) {
  cv::Mat canvas = network::ToBgr8(image).clone();
  const cv::Scalar truth_colour(80, 220, 80), refined_colour(0, 140, 255), lifted_colour(0, 230, 255);
  std::vector<BevBox> bev;
  std::vector<cv::Rect> labels;
  double farthest_m = 0.0;
  for (const Box3d& box : ground_truth) {
    DrawBox3d(&canvas, camera, box, truth_colour);
    bev.push_back({box, truth_colour, std::nullopt, 1});
    farthest_m = std::max(farthest_m, box.location_in_cam.z());
  }
  // Highest scores first, so that their labels get the first places.
  std::vector<const network::Detection*> shown;
  for (const network::Detection& d : detections) {
    if (d.score >= options.min_score) shown.push_back(&d);
  }
  std::stable_sort(shown.begin(), shown.end(),
                   [](const network::Detection* a, const network::Detection* b) { return a->score > b->score; });
  for (const network::Detection* detection : shown) {
    const network::Detection& d = *detection;
    const cv::Scalar colour = d.refined ? refined_colour : lifted_colour;
    cv::rectangle(canvas, cv::Point2d(d.box2d(0), d.box2d(1)), cv::Point2d(d.box2d(2), d.box2d(3)),
                  cv::Scalar(200, 200, 200), 1);
    for (int k = 0; k < kNumKeypoints; ++k) {
      const cv::Point2d p(d.keypoints[k].x(), d.keypoints[k].y());
      const bool visible = d.visibility[k] >= 0.5;
      cv::circle(canvas, p, visible ? 2 : 3, KeypointColour(k), visible ? cv::FILLED : 1, cv::LINE_AA);
    }
    char text[64];
    if (d.has_box3d) {
      DrawBox3d(&canvas, camera, d.box, colour, 2);
      std::optional<Eigen::Matrix2d> cov_xz;
      if (d.refined && d.refinement.covariance) {
        const Eigen::Matrix4d& c = *d.refinement.covariance;
        Eigen::Matrix2d m;
        m << c(0, 0), c(0, 2), c(2, 0), c(2, 2);
        cov_xz = m;
      }
      bev.push_back({d.box, colour, cov_xz, 2});
      if (std::isfinite(d.box.location_in_cam.z())) farthest_m = std::max(farthest_m, d.box.location_in_cam.z());
      std::snprintf(text, sizeof(text), "%.2f %.1fm", d.score, d.box.location_in_cam.z());
    } else {
      std::snprintf(text, sizeof(text), "%.2f", d.score);
    }
    cv::Point origin;
    const cv::Point anchor(static_cast<int>(std::lround(d.box2d(0))), static_cast<int>(std::lround(d.box2d(1))) - 3);
    if (PlaceLabel(canvas, text, anchor, &labels, &origin)) {
      cv::putText(canvas, text, origin, cv::FONT_HERSHEY_SIMPLEX, 0.4, colour, 1, cv::LINE_AA);
    }
  }
  BevOptions bev_options;
  bev_options.max_depth_m = std::clamp(farthest_m + 5.0, 20.0, 80.0);
  bev_options.half_width_m = std::max(10.0, bev_options.max_depth_m * 25.0 / 60.0);
  bev_options.grid_m = bev_options.max_depth_m > 40.0 ? 10.0 : 5.0;
  return SideBySide(canvas, DrawBirdsEye(canvas.rows, bev, camera, canvas.cols, bev_options));
}

}  // namespace keylift
