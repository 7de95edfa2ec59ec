// InferenceOptions: how the inference stages (inference/stages.h) turn a
// detection's heads into a 3D box, and the enums of their modes with one
// StringToX / XToString pair each (the names used in configs and on the
// command line). Options say what a setting means and its unit; measured
// figures live in docs/NETWORK.md.
#pragma once

#include <string>

#include <Eigen/Core>

#include "solver/frame_ground.h"
#include "solver/pose_refiner.h"

namespace keylift::inference {

// Where the lift's location comes from.
enum class LiftFit {
  kPair,          // "pair": its vertical pair(s) alone (the paper's)
  kKeypoints,     // "keypoints": then fitted to every used keypoint at its sigma
  kKeypointsBox,  // "keypoints_box": and to the 2D box's uncut sides at the refiner's box sigmas
};
// The detection's dimensions.
enum class DimsMode {
  kMixture,  // "mixture": geometric mean of every class's (h, w, l), weighted by the class probabilities
  kArgmax,   // "argmax": the most likely class's
};
// Detection score.
enum class ScoreMode {
  kClass,           // "class": the box head's car probability
  kGeometric,       // "geometric": the geometric confidence
  kClassGeometric,  // "class_geometric": their product
};
// The geometric confidence 1 / (1 + r) of a box with location covariance C.
enum class GeometricConfidenceMode {
  kExtent,  // "extent": r = sqrt(s_l^2 / l^2 + s_w^2 / w^2), s_l, s_w C's sigmas along the box's length and width
  kDepth,   // "depth": r = sqrt(C_zz), metres
};

const char* LiftFitToString(LiftFit value);
const char* DimsModeToString(DimsMode value);
const char* ScoreModeToString(ScoreMode value);
const char* GeometricConfidenceModeToString(GeometricConfidenceMode value);
// False (value untouched) for a name that is not one of the enum's.
bool StringToLiftFit(const std::string& name, LiftFit* value);
bool StringToDimsMode(const std::string& name, DimsMode* value);
bool StringToScoreMode(const std::string& name, ScoreMode* value);
bool StringToGeometricConfidenceMode(const std::string& name, GeometricConfidenceMode* value);

struct InferenceOptions {
  // Detections whose class score (car probability) is below this are dropped.
  double score_threshold = 0.05;
  // A keypoint is used by the lift and the refinement at this visibility
  // probability or above (and when not next to a cut side, below).
  double visibility_threshold = 0.5;
  // When no vertical pair is visible, lift from the pair whose less visible
  // point is the most visible (its points then count as used); off: no 3D box.
  bool hidden_pair_fallback = true;
  // Fraction of the 2D box's width (height, for the top and bottom sides):
  // keypoints predicted this close to a side that the image border cuts are
  // not used (a truncated car's keypoints beyond the border are predicted
  // inside it). 0: off; at most 0.5.
  double cut_side_margin = 0.3;
  DimsMode dims_mode = DimsMode::kMixture;
  // Factor on the orientation head's circular spread (the yaw prior's sigma).
  double orientation_sigma_scale = 1.0;
  LiftFit lift_fit = LiftFit::kKeypointsBox;
  // sigmas: Huber threshold of the lift fit's keypoint and box-side residuals; 0: none.
  double lift_fit_huber = 0.5;
  // Ceres refinement of every lifted box (LiftAndRefine from the pair lift).
  bool refine = false;
  // The solver's options: the box term's sigmas, Huber thresholds, priors,
  // and (with refine) the covariance. The keypoints' sigmas are the heads'.
  RefineOptions refine_options = [] {
    RefineOptions o;
    o.noise.box_sigma_px = 2.0;
    o.noise.box_sigma_v_px = 0.7;
    o.covariance.box_sigma_px = 1e6;  // px: the covariance all but leaves the box term out
    return o;
  }();
  // Widen a fit's covariance (the fitted lift's, the refined one) by its
  // residual scale, max(1, chi2 / dof) (LiftResult / RefineSummary).
  bool residual_scale = true;
  // Errors the keypoints' sigmas do not describe, added to the covariances
  // (RefineOptions::Covariance): the relative error of (h, w, l) (its h also
  // in the lift's depth sigma), and a shift (u, v) shared by an object's
  // keypoints in units of its used keypoints' median sigma. Zeros: none.
  Eigen::Vector3d covariance_dims_sigmas = Eigen::Vector3d::Zero();
  Eigen::Vector2d covariance_shift_sigmas = Eigen::Vector2d::Zero();
  // One ground plane per frame from its cars (solver/frame_ground.h): the
  // refined ones, or without refine the fitted lifts (needs lift_fit other
  // than kPair). Cars with a class score >= frame_ground_min_class_score fit it.
  bool frame_ground = false;
  FrameGroundOptions frame_ground_options = [] {
    FrameGroundOptions o;
    o.covariance_height_sigma_m = 0.1;  // m
    return o;
  }();
  double frame_ground_min_class_score = 0.5;
  ScoreMode score_mode = ScoreMode::kClassGeometric;
  GeometricConfidenceMode geometric_confidence = GeometricConfidenceMode::kExtent;

  void Check() const;  // throws std::invalid_argument naming the field and value
};

}  // namespace keylift::inference
