#include "apps/detection_drawing.h"

#include <cstdio>

#include <opencv2/imgproc.hpp>

#include "apps/drawing.h"

namespace keylift {

cv::Mat DrawDetections(const cv::Mat& image, const Camera& camera,
                       const std::vector<network::Detection>& detections,
                       const std::vector<Box3d>& ground_truth) {
  cv::Mat canvas = network::ToBgr8(image).clone();
  const cv::Scalar truth_colour(80, 220, 80), refined_colour(0, 140, 255), lifted_colour(0, 230, 255);
  std::vector<BevBox> bev;
  for (const Box3d& box : ground_truth) {
    DrawBox3d(&canvas, camera, box, truth_colour);
    bev.push_back({box, truth_colour, std::nullopt, 1});
  }
  for (const network::Detection& d : detections) {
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
      std::snprintf(text, sizeof(text), "%.2f %.1fm", d.score, d.box.location_in_cam.z());
    } else {
      std::snprintf(text, sizeof(text), "%.2f", d.score);
    }
    cv::putText(canvas, text, cv::Point2d(d.box2d(0), d.box2d(1) - 3), cv::FONT_HERSHEY_SIMPLEX, 0.4, colour, 1,
                cv::LINE_AA);
  }
  return SideBySide(canvas, DrawBirdsEye(canvas.rows, bev, camera, canvas.cols));
}

}  // namespace keylift
