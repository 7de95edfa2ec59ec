// The picture of keylift detect --draw and keylift demo: the image with 2D
// boxes, projected 3D boxes and keypoints, beside a bird's-eye view of the
// same boxes (2-sigma covariance ellipses of refined ones). Needs the network.
#pragma once

#include <vector>

#include <opencv2/core.hpp>

#include "network/detector.h"
#include "solver/box3d.h"
#include "solver/camera.h"

namespace keylift {

struct DrawOptions {
  // Detections scoring below this are not drawn (the result files keep them).
  double min_score = 0.3;
};

// image: any type network::ToBgr8 accepts. ground_truth boxes, when given,
// are drawn in green in both panels; detections scoring at least
// options.min_score in orange (refined) or yellow (lifted only), with their
// score and depth in labels that do not overlap (a label that would cover
// another moves down, then up, or is dropped). The bird's-eye view reaches 5 m
// beyond the farthest box drawn, at least 20 m and at most 80 m, so that a
// scene of near cars is drawn large.
cv::Mat DrawDetections(const cv::Mat& image, const Camera& camera,
                       const std::vector<network::Detection>& detections,
                       const std::vector<Box3d>& ground_truth = {},
                       const DrawOptions& options = DrawOptions());

}  // namespace keylift
