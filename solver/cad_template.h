// CadTemplate: one of the geometric classes' CAD keypoint templates, as plain
// data. Reading templates from templates.json and meshes lives in cad_models/
// (keylift::cad); the solver only needs the numbers.
//
// Keypoints are normalised (DESIGN §2): k_hat in [-1/2, 1/2] x [-1, 0] x
// [-1/2, 1/2] by (length, height, width), so keypoint_in_obj =
// diag(l, h, w) * k_hat. The 14 keypoints have the fixed order of DESIGN §3.
#pragma once

#include <array>
#include <string>
#include <utility>

#include <Eigen/Core>

#include "solver/box3d.h"

namespace keylift {

constexpr int kNumKeypoints = 14;

enum KeypointId : int {
  kWheelFl = 0,
  kWheelFr = 1,
  kWheelRl = 2,
  kWheelRr = 3,
  kWindshieldTopL = 4,
  kWindshieldTopR = 5,
  kWindshieldBottomL = 6,
  kWindshieldBottomR = 7,
  kRearwindowTopL = 8,
  kRearwindowTopR = 9,
  kRearwindowBottomL = 10,
  kRearwindowBottomR = 11,
  kHeadlightL = 12,
  kHeadlightR = 13,
};

// Names used in files, index = KeypointId.
extern const std::array<const char*, kNumKeypoints> kKeypointNames;

// Returns the index of a keypoint name, or -1 when unknown.
int KeypointIndexFromName(const std::string& name);

// A (top, bottom) pair of keypoints forming a near-vertical line.
struct VerticalPair {
  int top = 0;
  int bottom = 0;
};

// The four vertical pairs: the two windshield sides and the two rear-window
// sides, top first.
constexpr int kNumVerticalPairs = 4;
extern const std::array<VerticalPair, kNumVerticalPairs> kVerticalPairs;

struct CadTemplate {
  std::string name;
  // Normalised keypoints, DESIGN §3 order.
  std::array<Eigen::Vector3d, kNumKeypoints> keypoints;
  std::array<VerticalPair, kNumVerticalPairs> vertical_pairs = kVerticalPairs;
  // Class mean dimensions (h, w, l) in metres.
  Dimensions mean_dims;

  // Throws std::invalid_argument naming the template and the offending
  // keypoint when a keypoint is non-finite or outside the normalised box, or
  // when a vertical pair has zero normalised height difference.
  void Check() const;
  // Keypoint in metres in the object frame for the given dimensions:
  // ScaledPointInObject (solver/geometry.h) of keypoints[index].
  Eigen::Vector3d KeypointInObject(int index, const Dimensions& dims) const;
};

}  // namespace keylift
