// DetectionHeads: what the network's heads say about one detection, decoded
// into the original image's pixels: the input of the inference stages
// (inference/stages.h). Nothing here knows the network; a test builds one
// from a known box (tests/inference/heads_test_util.h).
#pragma once

#include <array>
#include <vector>

#include <Eigen/Core>

#include "solver/box3d.h"
#include "solver/cad_template.h"

namespace keylift::inference {

struct DetectionHeads {
  Eigen::Vector4d box2d = Eigen::Vector4d::Zero();  // (x1, y1, x2, y2), px
  double class_score = 0.0;                          // the box head's car probability
  std::array<Eigen::Vector2d, kNumKeypoints> keypoints;  // px, DESIGN §3 order
  std::array<double, kNumKeypoints> visibility{};        // probability in [0, 1]
  std::array<double, kNumKeypoints> keypoint_sigma_px{}; // predicted sigma, px, > 0
  // kNumOrientationBins probabilities of the observation angle alpha
  // (OrientationPrior::FromBins convention).
  std::vector<double> orientation_bins;
  // Per geometric class c (index into the model's template table): its
  // probability and the dims head's (h, w, l) for it, metres.
  std::vector<double> class_probs;
  std::vector<Dimensions> dims_per_class;
  // (h, w, l) of the most likely class as the network computes it, metres.
  Dimensions dims;

  DetectionHeads() { keypoints.fill(Eigen::Vector2d::Zero()); }
};

}  // namespace keylift::inference
