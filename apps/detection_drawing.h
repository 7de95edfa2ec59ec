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

// image: any type network::ToBgr8 accepts. ground_truth boxes, when given,
// are drawn in green in both panels; detections in orange (refined) or
// yellow (lifted only), with their score and depth.
cv::Mat DrawDetections(const cv::Mat& image, const Camera& camera,
                       const std::vector<network::Detection>& detections,
                       const std::vector<Box3d>& ground_truth = {});

}  // namespace keylift
