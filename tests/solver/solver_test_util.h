// Test fixtures for the solver tests: a sedan-like CAD template and helpers
// that synthesise observations of a car at a known pose.
#pragma once

#include <algorithm>
#include <numeric>
#include <random>

#include "solver/box3d.h"
#include "solver/cad_template.h"
#include "solver/camera.h"
#include "solver/object_observation.h"

namespace keylift::testing {

// exact_vertical_pairs: top and bottom of every pair share x and z, so the
// closed form is exact; otherwise the pillars lean like a real windshield.
inline CadTemplate SedanTemplate(bool exact_vertical_pairs = true) {
  const double lean = exact_vertical_pairs ? 0.0 : 0.04;
  CadTemplate t;
  t.name = exact_vertical_pairs ? "test_sedan_vertical" : "test_sedan";
  t.keypoints[kWheelFl] = {0.33, -0.2, 0.45};
  t.keypoints[kWheelFr] = {0.33, -0.2, -0.45};
  t.keypoints[kWheelRl] = {-0.33, -0.2, 0.45};
  t.keypoints[kWheelRr] = {-0.33, -0.2, -0.45};
  t.keypoints[kWindshieldTopL] = {0.10 - lean, -0.95, 0.40};
  t.keypoints[kWindshieldTopR] = {0.10 - lean, -0.95, -0.40};
  t.keypoints[kWindshieldBottomL] = {0.10 + lean, -0.62, 0.42};
  t.keypoints[kWindshieldBottomR] = {0.10 + lean, -0.62, -0.42};
  t.keypoints[kRearwindowTopL] = {-0.22 + lean, -0.95, 0.40};
  t.keypoints[kRearwindowTopR] = {-0.22 + lean, -0.95, -0.40};
  t.keypoints[kRearwindowBottomL] = {-0.22 - lean, -0.64, 0.42};
  t.keypoints[kRearwindowBottomR] = {-0.22 - lean, -0.64, -0.42};
  t.keypoints[kHeadlightL] = {0.5, -0.45, 0.35};
  t.keypoints[kHeadlightR] = {0.5, -0.45, -0.35};
  if (exact_vertical_pairs) {
    for (const VerticalPair& pair : kVerticalPairs) {
      t.keypoints[pair.bottom].z() = t.keypoints[pair.top].z();
    }
  }
  t.mean_dims = {1.52, 1.63, 3.88};
  return t;
}

inline Box3d MakeBox(double x, double z, double yaw, Dimensions dims = {1.52, 1.63, 3.88}) {
  Box3d box;
  box.location_in_cam = Eigen::Vector3d(x, 1.65, z);
  box.dims = dims;
  box.yaw = yaw;
  return box;
}

// The n keypoints nearest to the camera centre (a stand-in for the
// camera-facing ones).
inline std::vector<int> NearestKeypoints(const Box3d& box, const CadTemplate& t, int n) {
  std::vector<int> ids(kNumKeypoints);
  std::iota(ids.begin(), ids.end(), 0);
  std::sort(ids.begin(), ids.end(), [&](int a, int b) {
    return box.PointInCamera(t.keypoints[a]).norm() < box.PointInCamera(t.keypoints[b]).norm();
  });
  ids.resize(n);
  return ids;
}

// Projects the chosen keypoints (noise sigma_px, seeded) and the box; the
// visible keypoints' ObjectObservation::sigma_px is 1 px (WithSigma sets
// another).
inline ObjectObservation Observe(const Box3d& box,
                                 const CadTemplate& t,
                                 const Camera& camera,
                                 const std::vector<int>& visible,
                                 double sigma_px = 0.0,
                                 std::mt19937* rng = nullptr) {
  ObjectObservation obs;
  std::normal_distribution<double> noise(0.0, 1.0);
  for (int id : visible) {
    Eigen::Vector2d uv = camera.Project(box.PointInCamera(t.keypoints[id]));
    if (sigma_px > 0.0) uv += sigma_px * Eigen::Vector2d(noise(*rng), noise(*rng));
    obs.uv_in_image[id] = uv;
    obs.sigma_px[id] = 1.0;
  }
  obs.dims = box.dims;
  if (const auto rect = ProjectedRectangle(box, camera)) obs.box2d = *rect;
  return obs;
}

// The observation with every visible keypoint's sigma_px = sigma_px.
inline ObjectObservation WithSigma(ObjectObservation obs, double sigma_px) {
  for (double& sigma : obs.sigma_px) {
    if (sigma > 0.0) sigma = sigma_px;
  }
  return obs;
}

}  // namespace keylift::testing
