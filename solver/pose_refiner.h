// Refine(): joint refinement of a car's location and yaw (optionally its
// dimensions) by minimising the reprojection-consistency residuals of
// solver/residuals.h over the visible CAD keypoints and the 2D box, with
// orientation, dimension and ground-plane priors (DESIGN §4).
//
// Parameter blocks: pose = [x, y, z, yaw]: location_in_cam is the box's
// bottom centre in camera 0 (metres), yaw is KITTI rotation_y (rad);
// dims = [h, w, l] (metres), held constant unless refine_dimensions.
//
// Cost = 1/2 sum_i rho(|r_i|^2) over one block per visible keypoint (each with
// its own Huber loss), one box-fit block and the prior blocks.
//
// Two back ends give the same minimum (tests/solver/pose_refiner_test.cc):
//   kTinySolver    ceres::TinySolver over 4 parameters, the fast path; robust
//                  losses enter as rescaled residuals sqrt(rho(s)) r / |r|, and
//                  the Jacobian is hand-derived (solver/pose_cost.h, checked
//                  against autodiff of the same functors).
//   kCeresProblem  a ceres::Problem with per-keypoint HuberLoss blocks; needed
//                  for refine_dimensions and used for ceres::Covariance.
//
// Example:
//   keylift::RefineOptions options;
//   options.compute_covariance = true;
//   keylift::RefineResult result;
//   if (keylift::LiftAndRefine(observation, cad_template, camera, options,
//                              &result)) {
//     std::cout << result.summary.BriefReport() << "\n";
//   }
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "solver/box3d.h"
#include "solver/cad_template.h"
#include "solver/camera.h"
#include "solver/lifting.h"
#include "solver/object_observation.h"

namespace keylift {

struct RefineOptions {
  enum class Backend { kAuto, kTinySolver, kCeresProblem };
  // kAuto: kCeresProblem when refine_dimensions, else kTinySolver (the
  // covariance is then (J^T J)^-1 of the same whitened residuals).
  Backend backend = Backend::kAuto;

  // Keypoints: pixel sigma at confidence 1; Huber threshold in sigmas.
  double keypoint_sigma_px = 1.0;
  double keypoint_huber = 2.0;

  // Box fit: the 8 projected corners' bounding rectangle against the 2D box.
  // Sides within border_margin_px of the image border are cut by it and
  // dropped.
  bool use_box_fit = true;
  double box_sigma_px = 3.0;
  double box_huber = 2.0;
  int image_width = 1242;
  int image_height = 375;
  double border_margin_px = 2.0;

  // Orientation prior from the observation (if present). When it is absent
  // or its sigma exceeds weak_orientation_sigma, num_yaw_starts starts spread
  // evenly over 2 pi are tried and the lowest cost kept.
  bool use_orientation_prior = true;
  double weak_orientation_sigma = 0.6;  // rad (~35 deg)
  int num_yaw_starts = 4;

  // Dimensions: refine [h, w, l] around the observation's dims. One image
  // fixes the car's shape but not its scale ((dims, location) and
  // (s dims, s location) project alike), so the prior sets the scale.
  bool refine_dimensions = false;
  double dims_sigma_m = 0.15;

  // Ground plane: normal . location = offset, KITTI: (0, 1, 0) . p = 1.65.
  bool use_ground_prior = false;
  Eigen::Vector3d ground_normal = Eigen::Vector3d(0.0, 1.0, 0.0);
  double ground_offset_m = 1.65;
  double ground_sigma_m = 0.15;

  // Stop when a step lowers the cost by less than function_tolerance times
  // the cost the residuals have at their noise level ((m - 4) / 2 for m
  // residuals): relative, as in ceres::Solver::Options, for noisy data, while
  // noise-free data still converge to the exact pose.
  int max_iterations = 50;
  double function_tolerance = 1e-6;
  double gradient_tolerance = 1e-10;
  double parameter_tolerance = 1e-8;

  // 4x4 covariance of [x, y, z, yaw] at the solution.
  bool compute_covariance = false;
  // The box-fit term's sigma in the covariance only (0: box_sigma_px). The
  // box term fits the min/max of the 8 projected corners, so a few pixels of
  // error in the 2D box or in the box's shape move the pose more than its
  // sigma says, and the covariance with it comes out overconfident; a larger
  // value here lets the covariance lean on the keypoints while the pose still
  // uses the box. Needs the TinySolver back end (refine_dimensions = false).
  double covariance_box_sigma_px = 0.0;

  // Quality flag thresholds.
  double max_keypoint_residual_px = 8.0;
  int min_visible_keypoints = 4;

  void Check() const;  // throws std::invalid_argument naming the field
};

// Bits of RefineResult::quality_flags.
enum QualityFlag : uint32_t {
  kQualityOk = 0,
  kQualityLiftFailed = 1u << 0,        // LiftAndRefine: Lift() failed, nothing refined
  kQualityNotConverged = 1u << 1,
  kQualityFewKeypoints = 1u << 2,      // < min_visible_keypoints visible
  kQualityHighResidual = 1u << 3,      // a keypoint residual > max_keypoint_residual_px
  kQualityYawAmbiguous = 1u << 4,      // a start > 30 deg of yaw away reached a cost within 10%
  kQualityCovarianceFailed = 1u << 5,  // requested but rank deficient
  kQualityBehindCamera = 1u << 6,      // the refined box centre is not in front
};

std::string QualityFlagsToString(uint32_t flags);

enum class RefineStatus {
  kOk = 0,
  kInvalidInput,   // non-finite input, dims <= 0, no visible keypoint, confidence
                   // outside [0, 1], 2D box with x2 <= x1 or y2 <= y1, template
                   // failing CadTemplate::Check() (bad options throw instead)
  kLiftFailed,     // LiftAndRefine only: Lift() failed (see RefineResult::lift)
  kSolverFailed,   // the solver returned a non-finite or no solution
};

const char* RefineStatusName(RefineStatus status);

struct RefineSummary {
  bool converged = false;
  int iterations = 0;
  int num_starts = 0;
  int num_visible_keypoints = 0;
  double initial_cost = 0.0;
  double final_cost = 0.0;
  // Reprojection error (px) of each keypoint at the solution; -1 when not visible.
  std::array<double, kNumKeypoints> keypoint_residual_px;
  std::string message;

  RefineSummary() { keypoint_residual_px.fill(-1.0); }
  // One line: status, cost initial -> final, iterations, starts, max residual.
  std::string BriefReport() const;
};

struct RefineResult {
  RefineStatus status = RefineStatus::kInvalidInput;
  Box3d box;  // refined pose (and dims when refined); valid when status == kOk
  RefineSummary summary;
  uint32_t quality_flags = kQualityOk;
  std::optional<Eigen::Matrix4d> covariance;  // of [x, y, z, yaw]
  LiftResult lift;  // filled by LiftAndRefine
};

// Refines from `initial` (usually Lift()'s box): its location and yaw are the
// start, its dims are ignored (observation.dims are the dims used). Needs >= 1
// visible keypoint, valid dims and an initial box centre in front of the
// camera; returns false and fills result->status/summary.message otherwise.
// Throws std::invalid_argument for bad options. Never returns a non-finite box
// with true.
bool Refine(const ObjectObservation& observation,
            const CadTemplate& cad_template,
            const Camera& camera,
            const Box3d& initial,
            const RefineOptions& options,
            RefineResult* result);

// Lift() then Refine(). When Lift fails (e.g. no visible vertical pair) the
// result has status kLiftFailed and result->lift says why.
bool LiftAndRefine(const ObjectObservation& observation,
                   const CadTemplate& cad_template,
                   const Camera& camera,
                   const RefineOptions& options,
                   RefineResult* result);

// LiftAndRefine over many objects on num_threads threads (0 = hardware
// concurrency). templates[i] is the template of observations[i]. The output
// is the same whatever the thread count.
std::vector<RefineResult> LiftAndRefineBatch(
    const std::vector<ObjectObservation>& observations,
    const std::vector<const CadTemplate*>& templates,
    const Camera& camera,
    const RefineOptions& options,
    int num_threads);

}  // namespace keylift
