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

#include <string>

#include "solver/box3d.h"
#include "solver/cad_template.h"
#include "solver/camera.h"
#include "solver/object_observation.h"

namespace keylift {

enum class LiftStatus {
  kOk = 0,
  kInvalidInput,     // ValidateObservation() failed (non-finite keypoint, prior
                     // or box, sigma <= 0, confidence outside [0, 1], dims <= 0,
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
  // pair's metric height and sigma_j = 1 / sqrt(confidence_j): weights that
  // do not depend on the measured heights, so the mean is not pulled
  // towards the pairs measured too tall. Yaw (step 4) follows from the mean.
  bool combine_pairs = false;
  // true: after steps 2-5, the location is fitted to every visible keypoint
  // (not the pairs alone) at the yaw of its own ray (step 4), by weighted
  // linear least squares iterated from the pair lift's pose (a closed form
  // per iteration, no solver; at most 20 iterations, the last one kept):
  // each iteration solves for t with every residual divided by its point's
  // projective depth at the previous t, so the fixed point has the
  // whitened reprojection residuals sum_j confidence_j |pi(t + R k_j) -
  // uv_j|^2 (exact without noise), though not their minimiser in t (the
  // depths' and yaw's derivatives are left out). Dims and alpha stay as
  // given. The pair lift is kept (keypoints_fitted = 0) when a normal matrix
  // is singular or the fit leaves the front of the camera.
  bool fit_keypoints = false;
  // > 0 (both): the fit also holds each side of the observation's 2D box
  // that the image border does not cut (within fit_box_border_margin_px of
  // it; needs a camera with an image size) against the box corner extreme on
  // that side at the current pose, at this sigma (left and right; _v: top and
  // bottom), in units of a confidence-1 keypoint's sigma: the refiner's box
  // term (solver/residuals.h BoxFitError), linear at a fixed extreme corner.
  double fit_box_sigma = 0.0;
  double fit_box_sigma_v = 0.0;
  double fit_box_border_margin_px = 2.0;
  // > 0: Huber's loss on each keypoint's (2D) and each box side's residual,
  // by iteratively reweighted least squares from the second iteration on,
  // with this threshold in pixels of a confidence-1 keypoint (a point of
  // confidence c is whitened by 1 / sqrt(c)): k sigmas of keypoints whose
  // confidence-1 sigma is s px is k * s (keylift detect: its
  // DetectorOptions::lift_fit_huber, 0.5, times its smallest keypoint sigma,
  // for the keypoints and the box sides alike); 0: plain least squares.
  double fit_huber = 0.0;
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
  // deviation of the (projective) depth per pixel of keypoint sigma at
  // confidence 1: hypot(sigma_top, sigma_bottom) / h_p for one pair, D /
  // sqrt(sum of the weights) combined. Multiply by the keypoint sigma of
  // RefineOptions::noise for the relative depth sigma the keypoints give.
  // With fit_keypoints, depth_m is the fitted location's z and the sigma
  // sqrt(C_zz) / z, C the fit's (J^T W J)^-1; keypoints_fitted the keypoints
  // in it (0: not fitted).
  double depth_m = 0.0;
  int pairs_combined = 0;
  double relative_depth_sigma_per_px = 0.0;
  int keypoints_fitted = 0;
  // With keypoints_fitted > 0: the fitted location's covariance from the
  // keypoints alone, (J^T W J)^-1 in m^2 per px^2 of keypoint sigma at
  // confidence 1 (zero otherwise).
  Eigen::Matrix3d location_covariance_per_px2 = Eigen::Matrix3d::Zero();
  // With keypoints_fitted > 0: the sums of squared whitened residuals at the
  // fitted pose (no Huber weights), in px^2 of keypoint sigma at confidence
  // 1 (divide by that sigma squared for chi-square): over the fitted
  // keypoints (2 per keypoint) and over the fit_box_sides box sides used.
  double fit_keypoint_chi2_per_px2 = 0.0;
  double fit_box_chi2_per_px2 = 0.0;
  int fit_box_sides = 0;
  // True when the observation had no orientation prior and alpha = 0 was used.
  bool alpha_guessed = false;
};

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
