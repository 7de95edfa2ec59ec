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

// The range of a visible keypoint's sigma_px that Lift() and Refine() accept
// (px): outside it the whitened residuals would overflow or vanish.
constexpr double kMinKeypointSigmaPx = 1e-6;
constexpr double kMaxKeypointSigmaPx = 1e6;

struct ObjectObservation {
  // Keypoint pixels in DESIGN §3 order.
  std::array<Eigen::Vector2d, kNumKeypoints> uv_in_image;
  // Each keypoint's standard deviation in pixels (isotropic, the same in u
  // and v), or 0 when the keypoint is not visible (then it is ignored).
  // Lift() and Refine() divide keypoint j's reprojection residual by
  // sigma_px[j]: it is the network's predicted uncertainty, or for a
  // pipeline with one noise level that level on every visible keypoint.
  // A visible keypoint needs kMinKeypointSigmaPx <= sigma_px <=
  // kMaxKeypointSigmaPx; other values (negative, NaN, inf) are rejected
  // (kInvalidInput). (Before issue 31 this was a confidence c in [0, 1] and
  // one RefineOptions::NoiseModel::keypoint_sigma_px s: sigma_px = s / sqrt(c).)
  std::array<double, kNumKeypoints> sigma_px;
  // Dimensions (h, w, l), metres: the dims head's output or known sizes.
  Dimensions dims;
  // Local orientation; absent means "unknown" (Refine then tries several yaws).
  std::optional<OrientationPrior> orientation;
  // 2D box (x1, y1, x2, y2) in pixels, optional; needs x2 > x1, y2 > y1.
  std::optional<Eigen::Vector4d> box2d;

  ObjectObservation() {
    uv_in_image.fill(Eigen::Vector2d::Zero());
    sigma_px.fill(0.0);
  }
  bool IsVisible(int keypoint) const { return sigma_px[keypoint] > 0.0; }
  int NumVisible() const;
};

// Why Lift() and Refine() cannot use `observation` with `cad_template`, in
// one line naming the value; "" when they can. The one rule both apply:
// dims finite and > 0; every sigma_px 0 or in [kMinKeypointSigmaPx,
// kMaxKeypointSigmaPx]; visible keypoints finite;
// an orientation prior finite with sigma > 0; a 2D box finite with x2 > x1
// and y2 > y1; the template passing CadTemplate::Check(). What each needs
// beyond that it checks itself (Lift: a visible vertical pair; Refine: >= 1
// visible keypoint and a finite start in front of the camera).
std::string ValidateObservation(const ObjectObservation& observation,
                                const CadTemplate& cad_template);

}  // namespace keylift
