// DetectionHeads of a car at a known box, made with the solver's test
// helpers (tests/solver/solver_test_util.h): what a perfect network would
// output, to test the inference stages without one.
#pragma once

#include <cmath>
#include <vector>

#include "inference/detection_heads.h"
#include "solver/camera.h"
#include "solver/geometry.h"
#include "solver/object_observation.h"
#include "solver_test_util.h"

namespace keylift::testing {

// Keypoints `visible` get visibility 0.9, the others 0.1; every keypoint is
// at its projection (plus seeded noise of noise_px) with sigma sigma_px. Two
// classes: the first (probability 0.8) with the true dims, the second with
// dims 10 % larger. The orientation bins peak at the true alpha (a von Mises
// shape of concentration 40).
inline inference::DetectionHeads MakeHeads(const Box3d& truth,
                                           const CadTemplate& t,
                                           const Camera& camera,
                                           const std::vector<int>& visible,
                                           double sigma_px = 1.5,
                                           double noise_px = 0.0,
                                           std::mt19937* rng = nullptr) {
  inference::DetectionHeads heads;
  std::normal_distribution<double> noise(0.0, 1.0);
  for (int j = 0; j < kNumKeypoints; ++j) {
    heads.keypoints[j] = camera.Project(truth.PointInCamera(t.keypoints[j]));
    if (noise_px > 0.0) heads.keypoints[j] += noise_px * Eigen::Vector2d(noise(*rng), noise(*rng));
    heads.visibility[j] = 0.1;
    heads.keypoint_sigma_px[j] = sigma_px;
  }
  for (int j : visible) heads.visibility[j] = 0.9;
  heads.box2d = *ProjectedRectangle(truth, camera);
  heads.class_score = 0.9;
  const double alpha = truth.Alpha();
  for (int i = 0; i < kNumOrientationBins; ++i) {
    const double centre = (i + 0.5) * 2.0 * kPi / kNumOrientationBins;
    heads.orientation_bins.push_back(std::exp(40.0 * (std::cos(centre - alpha) - 1.0)));
  }
  heads.class_probs = {0.8, 0.2};
  heads.dims = truth.dims;
  heads.dims_per_class = {truth.dims, Dimensions{1.1 * truth.dims.h, 1.1 * truth.dims.w, 1.1 * truth.dims.l}};
  return heads;
}

// The two templates of MakeHeads' classes (the exact sedan for both).
inline std::vector<CadTemplate> HeadsTemplates() { return {SedanTemplate(true), SedanTemplate(true)}; }

}  // namespace keylift::testing
