// keylift::network::Detector: the trained network plus the solver, from an
// image and its camera to 3D boxes (paper §3).
//
//   keylift::network::Detector detector("models/keylift_small.pt");
//   cv::Mat image = cv::imread("000042.png");
//   std::vector<keylift::network::Detection> cars =
//       detector.Detect(image, calib.camera2());
//   for (const auto& car : cars) if (car.has_box3d) use(car.box, car.score);
//
// Images of any size, colour or greyscale, 8 or 16 bit: the image is converted
// to 8-bit BGR, resized to the network input and P2 scaled to match
// (network/data.h); every output is in the original image's pixels and in
// camera 0 metres. Detect() runs the network, decodes its tensors into
// inference::DetectionHeads and calls inference::FromHeads (inference/, the
// torch-free stages: select keypoints -> lift -> refine -> frame ground ->
// score); DetectorOptions become its InferenceOptions. Validate() lives in
// network/validation.h. No torch in this header.
#pragma once

#include <array>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "kitti/label.h"
#include "network/calibration.h"
#include "network/config.h"
#include "solver/box3d.h"
#include "solver/camera.h"
#include "solver/frame_ground.h"
#include "solver/lifting.h"
#include "solver/object_observation.h"
#include "solver/pose_refiner.h"

namespace keylift::network {

struct DetectorOptions {
  int threads = 2;               // torch intra-op threads
  std::string device = "cpu";    // "cpu" or "cuda"
  double score_threshold = 0.05; // detections with a lower box score are dropped
  double visibility_threshold = 0.5;  // a keypoint counts as visible at this probability or above
  // When no vertical pair is visible, lift from the pair whose less visible
  // point is the most visible (its two points then count as visible, with
  // their own sigmas); Detection::lift_from_hidden_pair says so. Off: such a
  // detection has no 3D box (a 2D-only result row).
  bool hidden_pair_fallback = true;
  bool refine = false;           // Ceres refinement after the closed-form lift
  // The lift's location (LiftOptions::fit_keypoints): "pair" = from its
  // vertical pair(s) alone (the paper's); "keypoints" = then fitted to every
  // visible keypoint at its sigma, by linear least squares at the lift's yaw;
  // "keypoints_box" (default) = also to the 2D box's sides at the
  // refinement's box sigmas (refine_options.noise, when its box fit is on).
  // Either fit sets the lift's LiftOptions::fit_keypoints (a copy of
  // refine_options.lift) with Huber's loss at lift_fit_huber predicted
  // sigmas (keypoints and box sides; 0: none), and its depth sigma ranks
  // unrefined detections. The refinement still starts from the pair
  // lift. On the 200 synth_val_p frames, lift only, AP3D R40 IoU 0.5: pair
  // 26.91 / 22.40 / 19.82, keypoints 35.40 / 24.39 / 21.72 (no Huber),
  // keypoints_box 51.39 / 40.54 / 35.45 (docs/NETWORK.md "Lift fit").
  std::string lift_fit = "keypoints_box";
  // Chosen on the 200 synth_val_p frames by the rule that chose lift_fit,
  // among 0, 0.5, 1 and 2 (the refiner's): AP3D R40 IoU 0.5 moderate 36.09,
  // 40.54, 39.82, 36.36, IoU 0.7 moderate 14.75, 12.64, 12.51, 14.03
  // (docs/NETWORK.md "Lift fit"). The predicted sigmas are wide (the
  // calibration's keypoint_sigma_ratio, 0.48 for the shipped model).
  double lift_fit_huber = 0.5;
  // Dimensions: "mixture" = the geometric mean of every class's (h, w, l)
  // weighted by the class probabilities; "argmax" = those of the most likely
  // class (the template is always the most likely class's).
  std::string dims_mode = "mixture";
  // Detection::score: "class" = the box head's car probability; "geometric"
  // = Detection::geometric_confidence, 1 / (1 + r) with r from the reported
  // box's location covariance (with refine the refined one, else the lift's;
  // geometric_confidence below says how); "class_geometric" = their product;
  // "auto" = class_geometric. A detection with no geometric confidence (no
  // 3D box, or with refine no refined covariance) takes the smallest of its
  // frame's others. Without refine, on the 200 synth_val_p frames, AP3D IoU
  // 0.5 R11 / R40 (easy) with the pair lift (depth confidence): class 26.66 / 22.42, geometric
  // 29.50 / 26.11, class_geometric 30.06 / 26.91; with the keypoints_box fit
  // (no Huber) class 43.26 / 43.52, class_geometric 48.34 / 47.31
  // (docs/NETWORK.md).
  std::string score_mode = "auto";
  // The geometric confidence 1 / (1 + r): "extent" = r the box's bird's-eye
  // location sigma in units of its own extent, sqrt(s_l^2 / l^2 + s_w^2 / w^2)
  // with s_l, s_w the location's standard deviations along the box's length
  // and width axes (IoU falls with the error relative to the box, so a car
  // seen end-on tolerates more depth error than one seen side-on); "depth" =
  // r = sigma_z in metres (the earlier definition). On the 800 synth_val2_p
  // frames, without refinement, AP3D R40 IoU 0.5 50.84 / 33.31 / 29.00
  // (depth) against 53.65 / 34.57 / 29.96 (extent), IoU 0.7 14.75 / 9.30 /
  // 7.49 against 16.29 / 9.98 / 8.03 (models/README.md).
  std::string geometric_confidence = "extent";
  // score_mode with "auto" resolved.
  std::string ResolvedScoreMode() const;
  // The camera takes each image's size in Detect(). The covariance leaves the box term out
  // (covariance.box_sigma_px = 1e6): on 100 synth_val frames that took the
  // shipped model's mean NEES of [x, y, z, yaw] from 423 to 37 (median 16.1
  // to 4.0) and, through the geometric score, AP3D at IoU 0.5 (easy, R40)
  // from 10.7 to 11.6 (models/README.md).
  // The box term's sigmas are 2 px for the left and right sides and 0.7 px for
  // the top and bottom (the solver's default is 3 px on every side): the
  // network's 2D box is better than its keypoints (edges within a robust
  // 1.2-1.5 px of the truth at the top and bottom, 2.8-3.4 px at the sides;
  // keypoints ~7 px). On the 200 synth_val_p frames the shipped model's AP3D
  // at IoU 0.7 (R40 easy) was 7.71 at 3 px, 12.46 at 1 px and 14.71 at
  // 2 / 0.7 px (docs/NETWORK.md). For one sigma on every side set
  // noise.box_sigma_px and noise.box_sigma_v_px = 0 (keylift detect
  // --box-sigma S alone does that).
  RefineOptions refine_options = [] {
    RefineOptions o;
    o.noise.box_sigma_px = 2.0;
    o.noise.box_sigma_v_px = 0.7;
    o.covariance.box_sigma_px = 1e6;
    return o;
  }();
  // The covariances (neither has the box term) assume the keypoints'
  // predicted sigmas. Where a car's residuals say they were too narrow for
  // it, its covariance is widened by the fit's reduced chi-square when that
  // is above 1 (the Birge ratio's form; the chi-square counts the box sides
  // at the sigmas above and no Huber weights, so the factor is an empirical
  // correction, not the exact posterior): the fitted lift's keypoint part
  // (Detection::lift_covariance and the depth sigma that ranks the
  // detections; Detection::lift_residual_scale) and, with refine, the whole
  // refined covariance (Detection::refine_residual_scale). The frame
  // ground's update still weighs the unwidened ones (its boxes do not
  // change) and reports the widened ones through it. On the 200 synth_val_p
  // frames AP3D R40 lift-only rose in every cell, IoU 0.5 51.39 / 40.54 /
  // 35.45 -> 52.86 / 41.37 / 35.88, IoU 0.7 17.47 / 12.64 / 11.30 -> 20.10 /
  // 14.12 / 12.45, and the lift's NEES (no flip) fell from 6.02 to 4.67;
  // refined IoU 0.5 50.79 / 37.99 / 32.93 -> 51.73 / 38.50 / 33.53, NEES 5.60
  // -> 4.65 (docs/NETWORK.md "Residual scale").
  bool residual_scale = true;
  // The covariance's nuisances (RefineOptions::Covariance), errors of the
  // network that the per-keypoint sigmas do not describe. They replace
  // refine_options.covariance's nuisance fields; zeros leave them out, and
  // they are not used with refine_options.priors.refine_dimensions (the
  // dimension prior is in that covariance) or the kCeresProblem back end
  // (they need TinySolver's).
  //   covariance_dims_sigmas: relative error of (h, w, l), the robust std of
  //     log(predicted / true) -> dims_sigma_fraction; its h also enters the
  //     lift's depth sigma (Detection::lift_depth_sigma_m), with or without
  //     refine.
  //   covariance_shift_sigmas: a shift (u, v) shared by an object's
  //     keypoints, in units of the median predicted sigma of its visible
  //     keypoints -> keypoint_shift_sigma_px of each object.
  // Unset (the default): the model file's calibration (network/calibration.h,
  // `keylift calibrate`), or zeros for a model without one. The shipped
  // model's, measured on 200 frames of keylift synth seed 800001, took the
  // mean NEES of [x, y, z, yaw] over the cars without a front/back flip from
  // 11.4 to 5.0 (median 5.6 to 2.5; models/README.md).
  std::optional<Eigen::Vector3d> covariance_dims_sigmas;
  std::optional<Eigen::Vector2d> covariance_shift_sigmas;
  // The factor on the orientation head's spread (OrientationPrior::sigma:
  // the refiner's yaw prior, its yaw starts, the lift's yaw variance). Unset:
  // the model's calibration (CovarianceCalibration::orientation_sigma_scale),
  // or 1. The shipped model's, on the 200 synth_val_p frames, is 0.591: its
  // spreads are 1.7 times too wide, and refinement at the calibrated prior
  // (docs/NETWORK.md "Orientation") is better at IoU 0.7.
  std::optional<double> orientation_sigma_scale;
  // One ground plane per frame from all its refined cars (solver/frame_ground.h):
  // each refined car with a covariance takes the plane fitted to the others
  // (those with class score >= frame_ground_min_class_score) as a measurement
  // of its scale, which corrects its location, dims and covariance. Needs
  // refine and the covariance (refine_options.covariance.compute, which the
  // geometric scores imply), or, without refine, a lift fit (lift_fit !=
  // "pair"): then the cars are the fitted lifts, with the covariance
  // Detection::lift_covariance. The update weighs each car's covariance
  // before residual_scale widens it, and reports the widened one.
  bool frame_ground = false;
  // The covariance assumes a plane height sigma of 0.1 m where the update
  // weighs it at 0.05 m: on the 200 synth_val_p frames the frame ground's
  // x and z errors were 1.44 and 1.84 of their reported variances with 0.05,
  // 1.04 and 1.14 with 0.1 (same boxes; docs/NETWORK.md).
  FrameGroundOptions frame_ground_options = [] {
    FrameGroundOptions o;
    o.covariance_height_sigma_m = 0.1;
    return o;
  }();
  double frame_ground_min_class_score = 0.5;
  // Network input size; 0 = the model's (config.input_width/height). The
  // network is fully convolutional up to RoIAlign, so a model trained at one
  // size runs at another (multiples of 32).
  int input_width = 0;
  int input_height = 0;
  // Test-time flip: the keypoint and dims heads also run on the mirrored
  // image, and the two passes are averaged (KeyliftNet::Detect). About 1.5x
  // the network's time; measured in docs/NETWORK.md (keypoint error -17 %,
  // AP3D up at every difficulty on held-out frames). "auto": on when the
  // model was trained with flips (config train.flip_probability > 0: a model
  // that never saw a mirrored car gets worse from it), "on", "off".
  std::string flip_average = "auto";
  // A box side that the image border cuts (within
  // refine_options.noise.border_margin_px of it) belongs to a car that runs
  // out of the image. The network puts that car's keypoints beyond the border
  // inside the image, next to the cut side, and often calls them visible:
  // keypoints predicted within cut_side_margin of the box's width (height,
  // for the top and bottom sides) of a cut side are left out of the lift and
  // the refinement (Detection::cut_side_keypoints counts them; their
  // positions and visibilities are reported as predicted). 0: off. On the
  // 200 synth_val_p frames 0 / 0.1 / 0.2 / 0.3 / 0.5 gave AP3D R40 IoU 0.5 easy
  // 44.55 / 45.34 / 45.59 / 45.76 / 46.14 and IoU 0.7 hard 7.84 / 7.94 / 7.76 /
  // 7.85 / 7.23 (docs/NETWORK.md).
  double cut_side_margin = 0.3;
  void Check() const;            // throws std::invalid_argument
};

struct Detection {
  Eigen::Vector4d box2d = Eigen::Vector4d::Zero();  // x1, y1, x2, y2, image pixels
  double score = 0.0;             // ranking score, DetectorOptions::score_mode
  double class_score = 0.0;       // the box head's car probability
  // 1 / (1 + r), r from the reported box's location covariance
  // (DetectorOptions::geometric_confidence): with DetectorOptions::refine the
  // refined covariance (0 when the refinement failed or has none), without it
  // the lift's (lift_covariance, or with the pair lift lift_depth_sigma_m
  // alone, along z); 0 without a 3D box.
  double geometric_confidence = 0.0;
  // The lift's depth sigma (m): |Z| * hypot(relative sigma of its pair
  // heights, dims sigma of h); one pair's relative sigma is
  // hypot(sigma_top, sigma_bottom) / h_p (LiftResult::relative_depth_sigma,
  // which covers every pair with LiftOptions::combine_pairs; with a lift fit
  // the fit's sqrt(C_zz) / z, times sqrt(lift_residual_scale)). 0 without a 3D box.
  double lift_depth_sigma_m = 0.0;
  // With a lift fit: its chi-square at the fitted pose (keypoints and box
  // sides whitened by their sigmas), its degrees of freedom (2 per keypoint,
  // 1 per box side, less the 3 of the location; 0 without a fit): the lift's
  // LiftResult::chi2 and dof; and the factor on the fit's keypoint
  // covariance, LiftResult::residual_scale (max(1, chi2 / dof)) with
  // DetectorOptions::residual_scale, else 1.
  double lift_chi2 = 0.0;
  int lift_dof = 0;
  double lift_residual_scale = 1.0;
  // With refine and a refined covariance: the same for the refined pose
  // (RefineSummary::chi2, dof and residual_scale: keypoints and box sides at
  // the refined box, the priors left out; 4 parameters, 7 with refined dims),
  // and the factor on its covariance (DetectorOptions::residual_scale):
  // refinement.covariance is the widened one.
  double refine_chi2 = 0.0;
  int refine_dof = 0;
  double refine_residual_scale = 1.0;
  std::array<Eigen::Vector2d, kNumKeypoints> keypoints;  // image pixels
  std::array<double, kNumKeypoints> visibility{};        // probability
  std::array<double, kNumKeypoints> keypoint_sigma_px{}; // predicted uncertainty
  std::vector<double> orientation_bins;  // 72 probabilities (OrientationPrior::FromBins convention)
  OrientationPrior orientation;          // their circular mean and std
  std::vector<double> template_probs;    // per geometric class
  int template_id = 0;
  Dimensions dims;                       // (h, w, l), metres
  LiftResult lift;                       // the closed-form lift
  bool lift_from_hidden_pair = false;    // lifted by DetectorOptions::hidden_pair_fallback
  int cut_side_keypoints = 0;            // visible ones left out by DetectorOptions::cut_side_margin
  // The keypoints the lift and the refinement use: visible by
  // DetectorOptions::visibility_threshold and not next to a cut side, plus
  // the hidden pair's when lift_from_hidden_pair. A user who reads the
  // keypoints the geometry rests on reads these.
  std::array<bool, kNumKeypoints> keypoint_used{};
  bool refined = false;                  // refinement ran, succeeded and gave a plausible box
  RefineResult refinement;               // with options.refine
  // Without refine, with a lift fit: the covariance of the fitted lift's
  // [x, y, z, yaw], the fit's (keypoints at their sigmas, no box sides,
  // times lift_residual_scale) plus a scale error of the calibrated height
  // sigma along the location's ray, and the orientation's sigma for yaw
  // (uncorrelated). frame_ground weighs it without lift_residual_scale and
  // reports it through the update. Unset otherwise. When frame_ground
  // corrects the lift, ground_covariance is the corrected box's.
  std::optional<Eigen::Matrix4d> lift_covariance;
  std::optional<Eigen::Matrix4d> ground_covariance;
  // DetectorOptions::frame_ground corrected the refined box (without refine,
  // the lifted one; and its covariance) by this factor of scale.
  bool ground_corrected = false;
  double ground_scale = 1.0;
  bool has_box3d = false;                // lift (or refinement) succeeded
  Box3d box;                             // refined when refined, else lifted
  // A KITTI result line (type Car, alpha, 2D box, 3D box, score); without a 3D
  // box the 3D fields are the devkit's -1000 / -1 placeholders.
  kitti::Object ToKittiObject() const;
};

// Wall time of each stage of one Detect() call, milliseconds.
struct DetectTimings {
  double preprocess_ms = 0;  // colour conversion, resize, normalisation
  double backbone_ms = 0;    // ResNet + FPN
  double rpn_ms = 0;         // RPN + proposal NMS
  double heads_ms = 0;       // RoIAlign + box head + NMS + keypoint and dims heads
  double lift_ms = 0;        // closed-form lift of every detection
  double refine_ms = 0;      // Ceres refinement (options.refine), and frame_ground
};

class Detector {
 public:
  // Throws std::runtime_error naming the file for a missing, truncated or
  // incompatible model file.
  explicit Detector(const std::string& model_path, DetectorOptions options = DetectorOptions());
  ~Detector();
  Detector(const Detector&) = delete;
  Detector& operator=(const Detector&) = delete;

  // Throws std::invalid_argument for an empty image or an unsupported pixel type.
  std::vector<Detection> Detect(const cv::Mat& image,
                                const Camera& camera,
                                DetectTimings* timings = nullptr) const;

  const NetworkConfig& config() const;
  const std::vector<CadTemplate>& templates() const;
  const DetectorOptions& options() const;
  // The model file's calibration, if it has one.
  const std::optional<CovarianceCalibration>& calibration() const;
  // DetectorOptions::flip_average resolved for this model.
  bool flip_average() const;
  // The nuisances Detect() uses: the options' where set, else the model's,
  // else zero.
  const Eigen::Vector3d& covariance_dims_sigmas() const;
  const Eigen::Vector2d& covariance_shift_sigmas() const;
  double orientation_sigma_scale() const;  // resolved

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// inference::GeometricConfidence by the name of its mode: the geometric
// confidence 1 / (1 + r) of a box whose bird's-eye location (x, z) has
// covariance cov_xz, r as DetectorOptions::geometric_confidence ("extent" or
// "depth") says; throws std::invalid_argument for another name.
double GeometricConfidence(const Eigen::Matrix2d& cov_xz, const Box3d& box, const std::string& mode);
// The same from a covariance of [x, y, z, yaw] (its x, z block).
double GeometricConfidence(const Eigen::Matrix4d& cov_xyz_yaw, const Box3d& box, const std::string& mode);

// The shipped model: $KEYLIFT_MODEL if set, else models/keylift_small.pt of
// the source tree, else the installed copy (share/keylift/models).
std::string DefaultModelPath();

// 8-bit BGR of any image OpenCV reads (grey, BGRA, 16 bit); throws
// std::invalid_argument for an empty or unsupported image.
cv::Mat ToBgr8(const cv::Mat& image);

}  // namespace keylift::network
