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
// Two back ends minimise the same list of residual blocks
// (solver/internal/residual_blocks.h) and give the same minimum
// (tests/solver/pose_refiner_test.cc):
//   kTinySolver    ceres::TinySolver over 4 parameters, the fast path; robust
//                  losses enter as rescaled residuals sqrt(rho(s)) r / |r|, and
//                  each functor's analytic Jacobian is used (checked against
//                  autodiff of the same functors).
//   kCeresProblem  a ceres::Problem with per-keypoint HuberLoss blocks; needed
//                  for refine_dimensions and used for ceres::Covariance.
// The tolerances of RefineOptions::Solver mean the same for both (Ceres'
// definitions; TinySolver is driven to apply them).
//
// Example:
//   keylift::Camera camera(P2, image_width, image_height);
//   keylift::RefineOptions options;
//   options.covariance.compute = true;
//   keylift::RefineResult result;
//   if (keylift::LiftAndRefine(observation, cad_template, camera, options,
//                              &result)) {
//     std::cout << result.summary.BriefReport() << "\n";
//   }
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "solver/box3d.h"
#include "solver/cad_template.h"
#include "solver/camera.h"
#include "solver/lifting.h"
#include "solver/pose_prior.h"
#include "solver/object_observation.h"

namespace keylift {

struct RefineOptions {
  enum class Backend { kAuto, kTinySolver, kCeresProblem };

  // How the observation is weighted: residuals are whitened by their sigmas
  // (each keypoint's is the observation's own, ObjectObservation::sigma_px;
  // the box's are below) and robust (Huber) beyond their thresholds.
  struct NoiseModel {
    // sigmas (whitened units): each keypoint block's own Huber threshold.
    double keypoint_huber = 2.0;
    // The 8 projected corners' bounding rectangle against the 2D box.
    bool use_box_fit = true;
    double box_sigma_px = 3.0;  // px; the left and right sides'
    // px, the top and bottom sides' sigma; 0: box_sigma_px.
    double box_sigma_v_px = 0.0;
    double box_huber = 2.0;     // sigmas
    // px: a box side within this distance of the border of the camera's image
    // (Camera::image_width/height) is cut by it and dropped.
    double border_margin_px = 2.0;
  };

  struct Priors {
    // The observation's orientation prior (when it has one).
    bool use_orientation = true;
    // Refine [h, w, l] around the observation's dims. One image fixes the
    // car's shape but not its scale ((dims, location) and (s dims, s
    // location) project alike), so the prior sets the scale.
    bool refine_dimensions = false;
    double dims_sigma_m = 0.15;  // m, each of h, w, l
    // Ground plane: normal . location = offset (KITTI: (0, 1, 0) . p = 1.65).
    bool use_ground_plane = false;
    Eigen::Vector3d ground_normal = Eigen::Vector3d(0.0, 1.0, 0.0);  // camera-0 axes, normalised
    double ground_offset_m = 1.65;  // m
    double ground_sigma_m = 0.15;   // m
    // Priors of your own on [x, y, z, yaw] (solver/pose_prior.h: one
    // templated functor, MakePosePrior); both back ends and the covariance
    // use them. At most kMaxCustomPriorResiduals residuals in all.
    std::vector<std::shared_ptr<const PosePrior>> custom;
  };

  // When RefineResult::quality_flags raise a warning.
  struct QualityThresholds {
    double max_keypoint_residual_px = 8.0;  // px: kQualityHighResidual above
    int min_visible_keypoints = 4;          // count: kQualityFewKeypoints below
    // kQualityYawAmbiguous: another start whose yaw is more than
    // ambiguous_yaw_gap_rad from the winner's reached a cost within
    // ambiguous_cost_ratio of it (cost <= ratio * best + 1e-9).
    double ambiguous_yaw_gap_rad = 0.5235987755982988;  // rad (30 deg)
    double ambiguous_cost_ratio = 1.1;                  // unitless (10 %)
  };

  struct Solver {
    // kAuto: kCeresProblem when priors.refine_dimensions, else kTinySolver.
    Backend backend = Backend::kAuto;
    // Without an orientation prior, or with one whose sigma exceeds
    // weak_orientation_sigma, num_yaw_starts starts spread evenly over 2 pi
    // are tried and the lowest cost kept.
    double weak_orientation_sigma = 0.6;  // rad (~35 deg)
    int num_yaw_starts = 4;               // count, 1..72
    // Both back ends, Ceres' definitions (ceres::Solver::Options):
    int max_iterations = 50;            // solver iterations per start
    double function_tolerance = 1e-6;   // unitless: stop when |dcost| < tol * cost
    double gradient_tolerance = 1e-10;  // cost per parameter unit: stop when max |J^T r| < tol
    double parameter_tolerance = 1e-8;  // unitless: stop when |dx| < tol * (|x| + tol)
  };

  struct Covariance {
    // 4x4 covariance of [x, y, z, yaw] (m^2, m rad, rad^2) at the solution.
    bool compute = false;
    // px: the box-fit term's sigma in the covariance only, every side (0:
    // the pose's, noise.box_sigma_px and box_sigma_v_px). The box term fits the min/max of the 8 projected
    // corners, so a few pixels of error in the 2D box or in the box's shape
    // move the pose more than its sigma says, and the covariance with it
    // comes out overconfident; a larger value here lets the covariance lean
    // on the keypoints while the pose still uses the box. Needs the
    // TinySolver back end (refine_dimensions = false).
    double box_sigma_px = 0.0;
    // Errors the residuals treat as independent per keypoint, or do not model
    // at all, move the pose the estimator returns: with held dims, a wrong
    // (h, w, l) rescales the whole solution, and keypoint errors that an
    // object's keypoints share (a common 2D shift) do not average out over
    // them. Each nuisance n below with a standard deviation s_n adds
    //   s_n^2 (H^-1 J^T g_n) (H^-1 J^T g_n)^T
    // to the covariance H^-1 (J: the residuals' Jacobian in the pose at the
    // solution, g_n their derivative in n, by central differences), the
    // first-order spread of the minimiser under that error. H, J and g are
    // those of the covariance's residuals: with box_sigma_px above, the box
    // term at that sigma (so the spread of a minimiser that leans on the box
    // less than the solved one does). 0 leaves a nuisance out. Both need the
    // TinySolver back end (dims held).
    //   dims_sigma_fraction: of each of (h, w, l), relative (0.06 = 6 %).
    //   keypoint_shift_sigma_px: of a shift (u, v) shared by every keypoint, px.
    Eigen::Vector3d dims_sigma_fraction = Eigen::Vector3d::Zero();
    Eigen::Vector2d keypoint_shift_sigma_px = Eigen::Vector2d::Zero();
  };

  NoiseModel noise;
  Priors priors;
  QualityThresholds quality;
  Solver solver;
  Covariance covariance;
  // LiftAndRefine's closed-form lifts (one per yaw start).
  LiftOptions lift;

  void Check() const;  // throws std::invalid_argument naming the field and value
};

// Bits of RefineResult::quality_flags.
enum QualityFlag : uint32_t {
  kQualityOk = 0,
  kQualityLiftFailed = 1u << 0,        // LiftAndRefine: Lift() failed, nothing refined
  kQualityNotConverged = 1u << 1,
  kQualityFewKeypoints = 1u << 2,      // < quality.min_visible_keypoints visible
  kQualityHighResidual = 1u << 3,      // a keypoint residual > quality.max_keypoint_residual_px
  kQualityYawAmbiguous = 1u << 4,      // another start far in yaw tied (QualityThresholds)
  kQualityCovarianceFailed = 1u << 5,  // requested but rank deficient
  kQualityBehindCamera = 1u << 6,      // the refined box centre is not in front
  kQualityLiftFromBox = 1u << 7,       // LiftAndRefine started from the 2D box (LiftOptions::box_fallback)
};

std::string QualityFlagsToString(uint32_t flags);

enum class RefineStatus {
  kOk = 0,
  kInvalidInput,   // ValidateObservation() failed (solver/object_observation.h),
                   // no visible keypoint, a start not finite or behind the
                   // camera, or a box fit with a camera that has no image size
                   // (bad options throw instead)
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
  // How well the refined box explains the measurements, at the solution:
  //   chi2: the sum of squared whitened residuals of the visible keypoints
  //     (keypoint_residual_px / sigma_px) and, with the box fit, of the 2D
  //     box sides the border does not cut (the projected box's side against
  //     the observation's, over noise.box_sigma_px or box_sigma_v_px); no
  //     Huber weights, no priors;
  //   dof: the number of those residuals (2 per keypoint, 1 per side) less
  //     the free parameters (4, 7 with priors.refine_dimensions);
  //   residual_scale: ResidualScale(chi2, dof) (solver/lifting.h), the factor
  //     by which the covariance would have to widen for the residuals to be as
  //     large as they are (1 at dof <= 0). RefineResult::covariance is not
  //     widened by it; applying it is the caller's choice.
  // Filled whenever the status is kOk.
  double chi2 = 0.0;
  int dof = 0;
  double residual_scale = 1.0;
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
// start, its dims are ignored (observation.dims are the dims used). Needs
// ValidateObservation() to pass, >= 1 visible keypoint, a finite initial box
// whose centre is in front of the camera, and, for the box fit, a camera with
// an image size; returns false and fills result->status/summary.message
// otherwise. Throws std::invalid_argument for bad options. Never returns a
// non-finite box with true.
bool Refine(const ObjectObservation& observation,
            const CadTemplate& cad_template,
            const Camera& camera,
            const Box3d& initial,
            const RefineOptions& options,
            RefineResult* result);

// Lift() (with options.lift) then Refine(). When Lift fails (e.g. no visible
// vertical pair) the result has status kLiftFailed and result->lift says why.
bool LiftAndRefine(const ObjectObservation& observation,
                   const CadTemplate& cad_template,
                   const Camera& camera,
                   const RefineOptions& options,
                   RefineResult* result);

// One object of a batch: its observation, its template and the camera of its
// frame (objects of many frames, with their own cameras, share one batch).
// The template and camera must outlive the call.
struct LiftAndRefineItem {
  ObjectObservation observation;
  const CadTemplate* cad_template = nullptr;
  const Camera* camera = nullptr;
};

// LiftAndRefine of every item on num_threads threads (0 = hardware
// concurrency) that take the next item as they finish one, so objects that
// need 4 yaw starts do not hold up a fixed share. results[i] is item i's; the
// output is the same whatever the thread count. Throws std::invalid_argument
// for a null template or camera (naming the item) and for bad options.
std::vector<RefineResult> LiftAndRefineBatch(const std::vector<LiftAndRefineItem>& items,
                                             const RefineOptions& options,
                                             int num_threads);

}  // namespace keylift
