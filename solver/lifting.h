// Lift(): the paper's closed-form geometric reasoning (§3, DESIGN §4 steps
// 1-5), from 2D keypoints, dimensions, a CAD template and the local
// orientation to a 3D box.
//
//   1. alpha_hat: the orientation prior's alpha (see OrientationPrior::FromBins).
//   2. The visible vertical pair with the largest image height
//      h_p = |v_top - v_bottom| (the closest one) gives the depth of that
//      vertical line: Z = f_y * (dk_y * h) / h_p - t_z, dk_y its normalised
//      height difference and t_z P2's translation along z (exact for P2 =
//      K [I | t] and a line parallel to camera y).
//   3. The pair's image midpoint is back-projected at depth Z through P2.
//   4. yaw = alpha_hat + atan2(X, Z), iterated with the ray of the box centre
//      from step 5 until it moves less than 1e-10 rad (a contraction by
//      ~offset / depth per iteration: 4-8 iterations).
//   5. location = midpoint_in_cam - R_y(yaw) * diag(l, h, w) * k_mid.
//   6. (LiftOptions::fit_keypoints, not the paper's) the location refitted to
//      every visible keypoint, and the 2D box's sides, at the yaw of step 4.
//
// Example:
//   keylift::LiftResult lifted;
//   if (keylift::Lift(observation, cad_template, camera, keylift::LiftOptions(),
//                     &lifted)) {
//     use(lifted.box);
//   } else {
//     std::cerr << keylift::LiftStatusName(lifted.status) << ": " << lifted.message;
//   }
#pragma once

#include <algorithm>
#include <string>

#include "solver/box3d.h"
#include "solver/cad_template.h"
#include "solver/camera.h"
#include "solver/object_observation.h"

namespace keylift {

enum class LiftStatus {
  kOk = 0,
  kInvalidInput,     // ValidateObservation() failed (non-finite keypoint, prior
                     // or box, prior sigma <= 0, keypoint sigma_px out of
                     // range, dims <= 0,
                     // template failing Check())
  kNoVisiblePair,    // needs >= 1 vertical pair with both keypoints visible
  kDegeneratePair,   // every visible pair has h_p below LiftOptions::min_pair_height_px
  kBehindCamera,     // the lifted point or box centre is not in front of the camera
};

const char* LiftStatusName(LiftStatus status);

struct LiftOptions {
  // px: pairs shorter than this in the image are too noisy to give a depth.
  double min_pair_height_px = 1.0;
  // m: camera-0 depth below which a lifted point counts as behind the camera.
  double min_depth_m = 0.1;
  // false: the paper's step 2, the tallest visible pair alone. true: every
  // visible pair at least min_pair_height_px tall whose line lies in front
  // of the camera gives that line's location (steps 2, 3, 5), and the lift
  // is their mean weighted by the inverse variance of each line's inverse
  // depth, (|K11| dY_p / K22)^2 / (sigma_top^2 + sigma_bottom^2), dY_p the
  // pair's metric height and sigma_j its points' ObjectObservation::sigma_px:
  // weights that do not depend on the measured heights, so the mean is not
  // pulled towards the pairs measured too tall. Yaw (step 4) follows from
  // the mean.
  bool combine_pairs = false;
  // true: after steps 2-5, the location is fitted to every visible keypoint
  // (not the pairs alone) at the yaw of its own ray (step 4), by weighted
  // linear least squares iterated from the pair lift's pose (a closed form
  // per iteration, no solver; at most 20 iterations, the last one kept):
  // each iteration solves for t with every residual divided by its point's
  // projective depth at the previous t and by its sigma_px, so the fixed
  // point has the whitened reprojection residuals sum_j |pi(t + R k_j) -
  // uv_j|^2 / sigma_j^2 (exact without noise), though not their minimiser in
  // t (the depths' and yaw's derivatives are left out). Dims and alpha stay
  // as given. The pair lift is kept (keypoints_fitted = 0) when a normal
  // matrix is singular or the fit leaves the front of the camera.
  bool fit_keypoints = false;
  // px, > 0 (both): the fit also holds each side of the observation's 2D box
  // that the image border does not cut (within fit_box_border_margin_px of
  // it; needs a camera with an image size) against the box corner extreme on
  // that side at the current pose, at this sigma (left and right; _v: top and
  // bottom): the refiner's box term (solver/residuals.h BoxFitError), linear
  // at a fixed extreme corner. 0 (either): no box sides.
  double fit_box_sigma = 0.0;
  double fit_box_sigma_v = 0.0;
  double fit_box_border_margin_px = 2.0;
  // sigmas (whitened units), > 0: Huber's loss on each keypoint's (2D) and
  // each box side's whitened residual, by iteratively reweighted least
  // squares from the second iteration on; 0: plain least squares.
  double fit_huber = 0.0;
  // true: an observation with no visible vertical pair but >= 1 visible
  // keypoint and a 2D box is lifted from the box instead (kNoVisiblePair
  // otherwise): at the orientation prior's alpha and the observation's dims,
  // the location whose projected 3D box has the 2D box's height (its width
  // when the border cuts the top or bottom; none when it cuts a side on both
  // axes) and, per image axis, its centre (or the uncut side), by a
  // fixed-point iteration (at most 50 steps). LiftResult::
  // from_box2d says so (vertical_pair -1); LiftAndRefine then refines it and
  // raises kQualityLiftFromBox. Off by default (the result used to be a
  // failure); keylift refine turns it on.
  bool box_fallback = false;
  void Check() const;  // throws std::invalid_argument
};

struct LiftResult {
  LiftStatus status = LiftStatus::kInvalidInput;
  std::string message;     // why, when status != kOk
  Box3d box;               // valid only when status == kOk
  int vertical_pair = -1;  // index into CadTemplate::vertical_pairs
  double pair_height_px = 0.0;
  double pair_depth_m = 0.0;  // the tallest pair's depth
  // The depth the lift used (pair_depth_m, or the weighted mean with
  // combine_pairs), the number of pairs in it, and the relative standard
  // deviation of that (projective) depth that the keypoints' sigma_px give
  // (unitless): hypot(sigma_top, sigma_bottom) / h_p for one pair, D /
  // sqrt(sum of the weights) combined. With fit_keypoints, depth_m is the
  // fitted location's z and the relative sigma sqrt(C_zz) / z, C =
  // location_covariance; keypoints_fitted the keypoints in the fit (0: not
  // fitted).
  double depth_m = 0.0;
  int pairs_combined = 0;
  double relative_depth_sigma = 0.0;
  int keypoints_fitted = 0;
  // With keypoints_fitted > 0: the fitted location's covariance from the
  // keypoints alone (no box sides), (J^T W J)^-1 with W = 1 / sigma_px^2, m^2
  // (zero otherwise).
  Eigen::Matrix3d location_covariance = Eigen::Matrix3d::Zero();
  // With keypoints_fitted > 0 (otherwise 0, 0 and 1): how well the template at
  // the fitted pose explains the measurements.
  //   chi2: the sum of squared whitened residuals there (keypoints at their
  //     sigma_px, box sides at fit_box_sigma(_v); no Huber weights);
  //   dof: its degrees of freedom, 2 per fitted keypoint + 1 per box side
  //     used (fit_box_sides) - 3 (the location);
  //   residual_scale: ResidualScale(chi2, dof), the factor by which the
  //     sigmas' covariance (location_covariance) would have to widen for the
  //     residuals to be as large as they are (1 at dof <= 0). Nothing here
  //     applies it.
  double chi2 = 0.0;
  int dof = 0;
  double residual_scale = 1.0;
  int fit_box_sides = 0;
  // LiftOptions::box_fallback: lifted from the 2D box (no visible vertical
  // pair); vertical_pair is -1, pair_height_px, pair_depth_m and
  // relative_depth_sigma 0 (the box's sigma is not the lift's to know).
  bool from_box2d = false;
  // True when the observation had no orientation prior and alpha = 0 was used.
  bool alpha_guessed = false;
};

// The Birge ratio's form of a fit's residual scale: max(1, chi2 / dof) for
// dof > 0, else 1. A covariance computed from the observation's sigmas,
// times this, is as wide as the residuals say it should be (never narrower).
// LiftResult and RefineSummary report it; applying it is the caller's choice.
inline double ResidualScale(double chi2, int dof) {
  return dof > 0 ? std::max(1.0, chi2 / dof) : 1.0;
}

// Inputs first, options, the result last; returns true when result->status
// is kOk, as Refine() does. Preconditions: ValidateObservation() passes
// (solver/object_observation.h) and >= 1 vertical pair of cad_template has both
// keypoints visible; a violated one gives false with a status and
// result->message, never a crash. Throws std::invalid_argument for bad options.
// Never returns a non-finite box with true.
bool Lift(const ObjectObservation& observation,
          const CadTemplate& cad_template,
          const Camera& camera,
          const LiftOptions& options,
          LiftResult* result);

}  // namespace keylift
