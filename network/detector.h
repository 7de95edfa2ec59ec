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

// The detector's settings. Those of the geometry become the inference
// stages' InferenceOptions (inference/inference_options.h, which documents
// them); modes are named by the enums' names there. Measured figures behind
// the defaults: docs/NETWORK.md "History: the detector options' measured
// choices".
struct DetectorOptions {
  int threads = 2;                    // torch intra-op threads
  std::string device = "cpu";         // "cpu" or "cuda"
  double score_threshold = 0.05;      // class probability; detections below it are dropped
  double visibility_threshold = 0.5;  // probability: a keypoint is used at this visibility or above
  // No visible vertical pair: lift from the pair whose less visible point is
  // the most visible (Detection::lift_from_hidden_pair); off: no 3D box.
  bool hidden_pair_fallback = true;
  bool refine = false;  // Ceres refinement after the closed-form lift (from the pair lift)
  // The lift's location: "pair" (its vertical pair(s) alone, the paper's),
  // "keypoints" (then fitted to every used keypoint at its sigma) or
  // "keypoints_box" (and to the 2D box's uncut sides at refine_options.noise's
  // box sigmas); inference::LiftFit.
  std::string lift_fit = "keypoints_box";
  double lift_fit_huber = 0.5;  // sigmas: the lift fit's Huber threshold (keypoints and box sides); 0: none
  // "mixture" (geometric mean of the classes' (h, w, l) by their
  // probabilities) or "argmax" (the most likely class's); the template is
  // always the most likely class's. inference::DimsMode.
  std::string dims_mode = "mixture";
  // Detection::score: "class" (the box head's car probability), "geometric"
  // (Detection::geometric_confidence), "class_geometric" (their product) or
  // "auto" (= class_geometric). A detection without a geometric confidence
  // takes the smallest of its frame's others. inference::ScoreMode.
  std::string score_mode = "auto";
  // The geometric confidence 1 / (1 + r): "extent" (r = the bird's-eye
  // location sigma along the box's length and width over its length and
  // width, combined) or "depth" (r = sigma_z, metres).
  // inference::GeometricConfidenceMode.
  std::string geometric_confidence = "extent";
  // score_mode with "auto" resolved.
  std::string ResolvedScoreMode() const;
  // The solver's settings (the camera takes each image's size in Detect()):
  // box-term sigmas of 2 px (left, right) and 0.7 px (top, bottom); the
  // covariance's box sigma 1e6 px, which all but leaves the box term out of
  // the covariance. noise.box_sigma_v_px = 0 gives every side box_sigma_px.
  RefineOptions refine_options = [] {
    RefineOptions o;
    o.noise.box_sigma_px = 2.0;
    o.noise.box_sigma_v_px = 0.7;
    o.covariance.box_sigma_px = 1e6;
    return o;
  }();
  // Widen each fit's covariance (the fitted lift's keypoint part and its
  // depth sigma; the refined covariance) by its residual scale, max(1, chi2
  // / dof) (LiftResult, RefineSummary). The frame ground weighs the
  // unwidened ones and reports the widened ones.
  bool residual_scale = true;
  // The covariance's nuisances, errors the keypoints' sigmas do not
  // describe (RefineOptions::Covariance; TinySolver back end with held dims
  // only): covariance_dims_sigmas, the relative error of (h, w, l) (its h
  // also in the lift's depth sigma); covariance_shift_sigmas, a shift (u, v)
  // shared by an object's keypoints in units of its used keypoints' median
  // sigma. Unset: the model file's calibration (network/calibration.h,
  // keylift calibrate), or zeros.
  std::optional<Eigen::Vector3d> covariance_dims_sigmas;
  std::optional<Eigen::Vector2d> covariance_shift_sigmas;
  // Factor on the orientation head's spread (the yaw prior's sigma, the yaw
  // starts, the lift's yaw variance). Unset: the model's calibration
  // (CovarianceCalibration::orientation_sigma_scale), or 1.
  std::optional<double> orientation_sigma_scale;
  // One ground plane per frame (solver/frame_ground.h) from its refined cars,
  // or without refine its fitted lifts (needs lift_fit != "pair"); cars with
  // a class score >= frame_ground_min_class_score fit it. The reported
  // covariance assumes a plane height sigma of 0.1 m
  // (covariance_height_sigma_m), the update weighs it at height_sigma_m.
  bool frame_ground = false;
  FrameGroundOptions frame_ground_options = [] {
    FrameGroundOptions o;
    o.covariance_height_sigma_m = 0.1;
    return o;
  }();
  double frame_ground_min_class_score = 0.5;
  // Network input size, pixels, multiples of 32; 0 = the model's
  // (config.input_width/height). The network is fully convolutional up to
  // RoIAlign.
  int input_width = 0;
  int input_height = 0;
  // Test-time flip (KeyliftNet::Detect averages the keypoint and dims heads
  // over the image and its mirror, about 1.5x the network's time): "on",
  // "off", or "auto" (on when the model was trained with flips, config
  // train.flip_probability > 0).
  std::string flip_average = "auto";
  // Fraction of the 2D box's width (height, for the top and bottom sides),
  // in [0, 0.5]: keypoints predicted this close to a side that the image
  // border cuts (within refine_options.noise.border_margin_px) are not used
  // (Detection::cut_side_keypoints counts them). 0: off.
  double cut_side_margin = 0.3;
  void Check() const;  // throws std::invalid_argument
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
