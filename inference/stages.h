// The inference stages, from one detection's decoded heads to its 3D box:
//
//   SelectKeypoints(heads) -> SelectedObservation   which keypoints, at which sigmas; dims, orientation, template
//   LiftObject(selected)   -> LiftedObject          closed-form lift (fit, hidden-pair fallback), its covariance
//   RefineObject(lifted)   -> RefinedObject         Ceres refinement, its chi-square and covariance
//   GroundFrame(objects)   -> GroundCorrection[]    one ground plane per frame, each car's scale corrected
//   GeometricConfidence / Scores                    the ranking score
//
// Each stage is a function of value types: it reads the results before it
// and returns a new value, never editing another stage's result. FromHeads
// (inference/from_heads.h) runs them in that order. The camera is the
// image's: it must have the image size (the box fit and the cut sides need it).
#pragma once

#include <array>
#include <optional>
#include <vector>

#include <Eigen/Core>

#include "inference/detection_heads.h"
#include "inference/inference_options.h"
#include "solver/camera.h"
#include "solver/lifting.h"
#include "solver/object_observation.h"
#include "solver/pose_refiner.h"

namespace keylift::inference {

struct SelectedObservation {
  int template_id = 0;  // the most likely class
  // The solver's observation: every keypoint's pixel position, sigma_px on
  // the used ones (the heads' sigma, at most 1000 times the smallest used),
  // dims (options.dims_mode), orientation (scaled spread) and the 2D box.
  ObjectObservation observation;
  std::array<bool, kNumKeypoints> used{};           // visible and not next to a cut side
  std::array<bool, kNumKeypoints> near_cut_side{};  // within cut_side_margin of a cut side
  int cut_side_keypoints = 0;  // visible ones left out for being near_cut_side
  double min_sigma_px = 1e30;  // smallest sigma of the used keypoints (1e30: none)
};

struct LiftedObject {
  LiftResult lift;
  // The observation the lift used and the refinement starts from: the
  // selection's, plus the hidden pair's points when from_hidden_pair.
  ObjectObservation observation;
  std::array<bool, kNumKeypoints> used{};
  bool from_hidden_pair = false;
  bool has_box3d = false;  // lifted, and the box is plausible (solver/plausibility.h)
  // With a lift fit (lift.keypoints_fitted > 0): the fit's chi2 and dof, and
  // its residual scale when options.residual_scale (else 1).
  double chi2 = 0.0;
  int dof = 0;
  double residual_scale = 1.0;
  // m: |Z| * hypot(the lift's relative depth sigma * sqrt(residual_scale),
  // covariance_dims_sigmas(0)); 0 without a box.
  double depth_sigma_m = 0.0;
  // With a box and a lift fit: the covariance of [x, y, z, yaw], the fit's
  // location covariance plus the height sigma's scale error along the ray
  // and the orientation's variance for yaw; `covariance` with the fit part
  // widened by residual_scale, `ground_weight` without (what the frame
  // ground weighs).
  std::optional<Eigen::Matrix4d> covariance;
  std::optional<Eigen::Matrix4d> ground_weight;
};

struct RefinedObject {
  RefineResult refinement;  // as the solver returned it (covariance not widened)
  bool refined = false;     // succeeded, in front of the camera, plausible
  // With refined and a covariance: RefineSummary's chi2 and dof, the residual
  // scale when options.residual_scale (else 1), the covariance widened by it
  // and the solver's (the frame ground's weight).
  double chi2 = 0.0;
  int dof = 0;
  double residual_scale = 1.0;
  std::optional<Eigen::Matrix4d> covariance;
  std::optional<Eigen::Matrix4d> ground_weight;
};

// One car of a frame for GroundFrame: its box, the covariance it reports and
// the one the update weighs, and whether it may fit the plane.
struct GroundInput {
  Box3d box;
  Eigen::Matrix4d covariance;
  std::optional<Eigen::Matrix4d> weight;
  bool fit = true;
};

struct GroundCorrection {
  Box3d box;
  Eigen::Matrix4d covariance;
  double scale = 1.0;
};

SelectedObservation SelectKeypoints(const DetectionHeads& heads, const Camera& camera, const InferenceOptions& options);

LiftedObject LiftObject(const SelectedObservation& selected,
                        const DetectionHeads& heads,
                        const CadTemplate& cad_template,
                        const Camera& camera,
                        const InferenceOptions& options);

// Needs lifted.has_box3d (CHECKed).
RefinedObject RefineObject(const LiftedObject& lifted,
                           const DetectionHeads& heads,
                           const CadTemplate& cad_template,
                           const Camera& camera,
                           const InferenceOptions& options);

// ApplyFrameGround over the cars; entry k is set where the plane corrected
// car k to a plausible box.
std::vector<std::optional<GroundCorrection>> GroundFrame(const std::vector<GroundInput>& cars,
                                                        const FrameGroundOptions& options);

// 1 / (1 + r) of a box whose bird's-eye location (x, z) has covariance
// cov_xz, r as `mode` says. 0 when the covariance is not finite or its
// variance along an axis of the box is negative, or (kExtent) the box has no
// length or width.
double GeometricConfidence(const Eigen::Matrix2d& cov_xz, const Box3d& box, GeometricConfidenceMode mode);
// The same from a covariance of [x, y, z, yaw] (its x, z block).
double GeometricConfidence(const Eigen::Matrix4d& cov_xyz_yaw, const Box3d& box, GeometricConfidenceMode mode);

// The frame's ranking scores from each detection's class score and
// geometric confidence (0: none; it then takes the smallest positive one of
// the frame, or 1 when there is none).
std::vector<double> Scores(const std::vector<double>& class_scores,
                           const std::vector<double>& geometric_confidences,
                           ScoreMode mode);

}  // namespace keylift::inference
