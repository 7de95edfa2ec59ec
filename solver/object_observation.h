// ObjectObservation: what the network heads (or any other 2D pipeline) say
// about one car, the input of Lift() and Refine().
#pragma once

#include <array>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "solver/box3d.h"
#include "solver/cad_template.h"

namespace keylift {

// Number of local-orientation bins of the paper (5 degrees each).
constexpr int kNumOrientationBins = 72;

// A Gaussian belief about the observation angle alpha (the paper's local
// orientation), radians.
struct OrientationPrior {
  double alpha = 0.0;
  double sigma = 0.0;  // > 0

  // From a distribution over kNumOrientationBins (or any number of) equal bins
  // covering [0, 2 pi), bin i centred at (i + 1/2) * 2 pi / n. alpha is the
  // probability-weighted *circular* mean of the bin centres (the paper's
  // "weighted mean of bin medians"; a linear mean breaks at +-pi), sigma the
  // circular standard deviation sqrt(-2 ln R) of the resultant length R,
  // floored at half a bin. Throws std::invalid_argument for an empty vector,
  // negative or non-finite entries, or all-zero weights.
  static OrientationPrior FromBins(const std::vector<double>& probabilities);
};

struct ObjectObservation {
  // Keypoint pixels in DESIGN §3 order.
  std::array<Eigen::Vector2d, kNumKeypoints> uv_in_image;
  // 0 = not visible (ignored). In (0, 1]: visible, and the keypoint's pixel
  // sigma is RefineOptions::keypoint_sigma_px / sqrt(confidence). Lift and
  // Refine reject values outside [0, 1] (kInvalidInput).
  std::array<double, kNumKeypoints> confidence;
  // Dimensions (h, w, l), metres: the dims head's output or known sizes.
  Dimensions dims;
  // Local orientation; absent means "unknown" (Refine then tries several yaws).
  std::optional<OrientationPrior> orientation;
  // 2D box (x1, y1, x2, y2) in pixels, optional; needs x2 > x1, y2 > y1.
  std::optional<Eigen::Vector4d> box2d;

  ObjectObservation() {
    uv_in_image.fill(Eigen::Vector2d::Zero());
    confidence.fill(0.0);
  }
  bool IsVisible(int keypoint) const { return confidence[keypoint] > 0.0; }
  int NumVisible() const;
};

// Why Lift() and Refine() cannot use `observation` with `cad_template`, in
// one line naming the value; "" when they can. The one rule both apply:
// dims finite and > 0; every confidence in [0, 1]; visible keypoints finite;
// an orientation prior finite with sigma > 0; a 2D box finite with x2 > x1
// and y2 > y1; the template passing CadTemplate::Check(). What each needs
// beyond that it checks itself (Lift: a visible vertical pair; Refine: >= 1
// visible keypoint and a finite start in front of the camera).
std::string ValidateObservation(const ObjectObservation& observation,
                                const CadTemplate& cad_template);

}  // namespace keylift
