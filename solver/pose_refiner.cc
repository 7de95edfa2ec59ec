#include "solver/pose_refiner.h"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <limits>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <thread>

#include <ceres/ceres.h>
#include <ceres/tiny_solver.h>
#include <Eigen/Eigenvalues>

#include "solver/geometry.h"
#include "solver/internal/lifting_steps.h"
#include "solver/internal/residual_blocks.h"
#include "solver/residuals.h"
#include "util/parallel.h"

namespace keylift {
namespace {

using internal::BuildResidualBlocks;
using internal::kMaxResiduals;
using internal::ResidualBlocks;
using internal::TinyCost;

// A covariance (or information matrix) whose smallest eigenvalue is below
// this fraction of its largest is rank deficient: kQualityCovarianceFailed.
constexpr double kMinReciprocalCondition = 1e-12;

struct Solution {
  Eigen::Vector4d pose;
  Eigen::Vector3d dims_hwl;
  double initial_cost = 0.0;
  double final_cost = 0.0;
  int iterations = 0;
  bool converged = false;
  bool ok = false;
};

// TinySolver applies its tolerances differently from ceres::Solver: the
// function tolerance on the absolute change of |f|^2, the gradient tolerance
// on the Jacobi-scaled J^T f. This wrapper re-arms them at every linearisation
// (TinySolver evaluates the Jacobian only at accepted points, and reads its
// options afresh at each test) so that they mean what ceres::Solver::Options
// says: stop when |dcost| < function_tolerance * cost, or when the unscaled
// max |J^T f| < gradient_tolerance.
struct TinyCostWithCeresTolerances {
  using Scalar = double;
  enum { NUM_RESIDUALS = kMaxResiduals, NUM_PARAMETERS = 4 };

  bool operator()(const double* pose, double* residuals, double* jacobian) const {
    if (!cost(pose, residuals, jacobian)) return false;  // residuals +inf: the step is rejected
    if (jacobian != nullptr) {
      const Eigen::Map<const Eigen::Matrix<double, kMaxResiduals, 1>> f(residuals);
      const Eigen::Map<const Eigen::Matrix<double, kMaxResiduals, 4>> j(jacobian);
      // TinySolver compares |f_old|^2 - |f_new|^2 = 2 dcost with its value.
      *tiny_function_tolerance = function_tolerance * f.squaredNorm();
      const double gradient = (j.transpose() * f).lpNorm<Eigen::Infinity>();
      *tiny_gradient_tolerance =
          gradient < gradient_tolerance ? std::numeric_limits<double>::infinity() : 0.0;
    }
    return true;
  }

  const TinyCost& cost;
  double function_tolerance;
  double gradient_tolerance;
  // solver.options.function_tolerance and .gradient_tolerance of the
  // TinySolver that calls this.
  double* tiny_function_tolerance;
  double* tiny_gradient_tolerance;
};

Solution SolveTiny(const ResidualBlocks& blocks,
                   const Eigen::Vector4d& start,
                   const Eigen::Vector3d& dims_hwl,
                   const RefineOptions& options) {
  const TinyCost cost(&blocks, dims_hwl);
  ceres::TinySolver<TinyCostWithCeresTolerances> solver;
  const TinyCostWithCeresTolerances function{cost, options.solver.function_tolerance,
                                             options.solver.gradient_tolerance,
                                             &solver.options.function_tolerance,
                                             &solver.options.gradient_tolerance};
  // TinySolver counts the initial evaluation as an iteration: + 1 so that
  // both back ends take at most max_iterations steps.
  solver.options.max_num_iterations = options.solver.max_iterations + 1;
  solver.options.parameter_tolerance = options.solver.parameter_tolerance;
  // A small initial damping: the Lift start is close, and heavy damping
  // slows the ill-conditioned depth direction to linear convergence.
  solver.options.initial_trust_region_radius = 1e8;
  Eigen::Vector4d pose = start;
  Solution solution;
  if (!blocks.custom().empty()) {
    // TinySolver does not check its first evaluation; only a custom prior can fail one.
    Eigen::Matrix<double, kMaxResiduals, 1> residuals;
    if (!cost(start.data(), residuals.data(), nullptr)) return solution;  // ok = false
  }
  const auto& summary = solver.Solve(function, &pose);
  solution.pose = pose;
  solution.dims_hwl = dims_hwl;
  solution.initial_cost = summary.initial_cost;
  solution.final_cost = summary.final_cost;
  solution.iterations = summary.iterations;
  solution.converged =
      summary.status != ceres::TinySolver<TinyCostWithCeresTolerances>::HIT_MAX_ITERATIONS;
  solution.ok = pose.allFinite() && std::isfinite(summary.final_cost);
  return solution;
}

// One ceres::Problem and the parameter blocks it points into, kept after the
// solve so that the winning start's covariance needs no second solve.
struct CeresRun {
  Eigen::Vector4d pose;
  Eigen::Vector3d dims_hwl;
  ceres::Problem problem;
};

Solution SolveCeres(const ResidualBlocks& blocks,
                    const Eigen::Vector4d& start,
                    const Eigen::Vector3d& dims_hwl,
                    const RefineOptions& options,
                    std::unique_ptr<CeresRun>* kept_run) {
  auto run = std::make_unique<CeresRun>();
  run->pose = start;
  run->dims_hwl = dims_hwl;
  ceres::Problem& problem = run->problem;
  double* pose = run->pose.data();
  double* dims = run->dims_hwl.data();
  problem.AddParameterBlock(pose, 4);
  problem.AddParameterBlock(dims, 3);
  internal::AddToProblem(blocks, pose, dims, &problem);
  if (options.priors.refine_dimensions) {
    for (int i = 0; i < 3; ++i) problem.SetParameterLowerBound(dims, i, 0.05);
  } else {
    problem.SetParameterBlockConstant(dims);
  }
  ceres::Solver::Options solver_options;
  solver_options.linear_solver_type = ceres::DENSE_QR;
  solver_options.max_num_iterations = options.solver.max_iterations;
  solver_options.function_tolerance = options.solver.function_tolerance;
  solver_options.gradient_tolerance = options.solver.gradient_tolerance;
  solver_options.parameter_tolerance = options.solver.parameter_tolerance;
  solver_options.num_threads = 1;
  solver_options.logging_type = ceres::SILENT;
  solver_options.minimizer_progress_to_stdout = false;
  ceres::Solver::Summary summary;
  ceres::Solve(solver_options, &problem, &summary);
  Solution solution;
  solution.pose = run->pose;
  solution.dims_hwl = run->dims_hwl;
  solution.initial_cost = summary.initial_cost;
  solution.final_cost = summary.final_cost;
  solution.iterations = static_cast<int>(summary.iterations.size());
  solution.converged = summary.termination_type == ceres::CONVERGENCE;
  // IsSolutionUsable() holds for a converged run whose cost overflowed to inf
  // (a keypoint at 1e160 px); that is no solution either.
  solution.ok = summary.IsSolutionUsable() && std::isfinite(summary.final_cost) &&
                solution.pose.allFinite() && solution.dims_hwl.allFinite();
  if (kept_run != nullptr) *kept_run = std::move(run);
  return solution;
}

// ceres::Covariance of [x, y, z, yaw] at a solved run's optimum.
void CeresCovariance(CeresRun* run,
                     std::optional<Eigen::Matrix4d>* covariance,
                     bool* covariance_failed) {
  ceres::Covariance::Options covariance_options;
  covariance_options.algorithm_type = ceres::DENSE_SVD;
  covariance_options.num_threads = 1;
  ceres::Covariance estimator(covariance_options);
  const double* pose = run->pose.data();
  const std::vector<std::pair<const double*, const double*>> blocks = {{pose, pose}};
  Eigen::Matrix<double, 4, 4, Eigen::RowMajor> matrix;
  // Compute() checks the singular values of J, of which there are only
  // min(rows, 4): with fewer than 4 residuals it returns the rank-deficient
  // pseudo-inverse as a success. The eigenvalues of the result are checked
  // with the TinySolver path's rule, so both back ends fail alike.
  if (estimator.Compute(blocks, &run->problem) &&
      estimator.GetCovarianceBlock(pose, pose, matrix.data()) && matrix.allFinite()) {
    const Eigen::Vector4d values =
        Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d>(Eigen::Matrix4d(matrix)).eigenvalues();
    if (values(0) > kMinReciprocalCondition * values(3)) {
      *covariance = Eigen::Matrix4d(matrix);
      return;
    }
  }
  *covariance_failed = true;
}

// (J^T J)^-1 of the TinySolver residuals at the solution.
void TinyCovariance(const ResidualBlocks& blocks,
                    const Solution& solution,
                    std::optional<Eigen::Matrix4d>* covariance,
                    bool* covariance_failed) {
  const TinyCost function(&blocks, solution.dims_hwl);
  Eigen::Matrix<double, kMaxResiduals, 1> residuals;
  Eigen::Matrix<double, kMaxResiduals, 4> jacobian;
  if (!function(solution.pose.data(), residuals.data(), jacobian.data())) {
    *covariance_failed = true;  // a custom prior cannot be evaluated at the solution
    return;
  }
  const Eigen::Matrix4d information = jacobian.transpose() * jacobian;
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d> eigen(information);
  const Eigen::Vector4d values = eigen.eigenvalues();
  if (eigen.info() != Eigen::Success || !(values(0) > kMinReciprocalCondition * values(3))) {
    *covariance_failed = true;
    return;
  }
  *covariance = eigen.eigenvectors() * values.cwiseInverse().asDiagonal() *
                eigen.eigenvectors().transpose();
}

// RefineOptions::Covariance's nuisances: for each error n outside the residual
// model with a standard deviation s_n, the minimiser moves by -H^-1 J^T g_n
// per unit of n (g_n = d residuals / d n, central differences of the same
// blocks), so the covariance H^-1 gains s_n^2 a_n a_n^T, a_n = H^-1 J^T g_n.
// `blocks` are those the covariance was computed from, so with
// covariance.box_sigma_px the gain is that of the covariance's residual model
// (box term at that sigma). False when a custom prior cannot be evaluated.
bool AddNuisanceSpread(const ObjectObservation& observation,
                       const CadTemplate& cad_template,
                       const Camera& camera,
                       const RefineOptions& options,
                       const ResidualBlocks& blocks,
                       const Solution& at,
                       Eigen::Matrix4d* covariance) {
  using Residuals = Eigen::Matrix<double, kMaxResiduals, 1>;
  bool ok = true;
  auto evaluate = [&](const ResidualBlocks& with, const Eigen::Vector3d& dims_hwl) {
    Residuals residuals;
    ok = TinyCost(&with, dims_hwl)(at.pose.data(), residuals.data(), nullptr) && ok;
    return residuals;
  };
  Residuals residuals;
  Eigen::Matrix<double, kMaxResiduals, 4> jacobian;
  if (!TinyCost(&blocks, at.dims_hwl)(at.pose.data(), residuals.data(), jacobian.data())) return false;
  const Eigen::Matrix<double, 4, kMaxResiduals> gain = *covariance * jacobian.transpose();
  Eigen::Matrix4d added = Eigen::Matrix4d::Zero();
  auto add = [&](const Residuals& derivative, double sigma) {
    const Eigen::Vector4d shift = gain * derivative;
    added += sigma * sigma * shift * shift.transpose();
  };
  for (int k = 0; k < 3; ++k) {
    const double sigma = options.covariance.dims_sigma_fraction(k);
    if (!(sigma > 0.0)) continue;
    // Per unit of relative change: d r / d log(dim) = dim * d r / d dim.
    const double step = 1e-5 * at.dims_hwl(k);
    Eigen::Vector3d plus = at.dims_hwl, minus = at.dims_hwl;
    plus(k) += step;
    minus(k) -= step;
    add((evaluate(blocks, plus) - evaluate(blocks, minus)) * (at.dims_hwl(k) / (2.0 * step)),
        sigma);
  }
  for (int k = 0; k < 2; ++k) {
    const double sigma = options.covariance.keypoint_shift_sigma_px(k);
    if (!(sigma > 0.0)) continue;
    constexpr double kStepPx = 1e-3;
    ObjectObservation plus = observation, minus = observation;
    for (int i = 0; i < kNumKeypoints; ++i) {
      plus.uv_in_image[i](k) += kStepPx;
      minus.uv_in_image[i](k) -= kStepPx;
    }
    // Same visible set and box, so the blocks line up with `blocks` one for one.
    add((evaluate(BuildResidualBlocks(plus, cad_template, camera, options), at.dims_hwl) -
         evaluate(BuildResidualBlocks(minus, cad_template, camera, options), at.dims_hwl)) /
            (2.0 * kStepPx),
        sigma);
  }
  if (!ok || !added.allFinite()) return false;
  *covariance += added;
  return true;
}

bool HasNuisances(const RefineOptions& options) {
  return (options.covariance.dims_sigma_fraction.array() > 0.0).any() ||
         (options.covariance.keypoint_shift_sigma_px.array() > 0.0).any();
}

bool UseCeres(const RefineOptions& options) {
  switch (options.solver.backend) {
    case RefineOptions::Backend::kTinySolver: return false;
    case RefineOptions::Backend::kCeresProblem: return true;
    case RefineOptions::Backend::kAuto: return options.priors.refine_dimensions;
  }
  return true;
}

bool WeakOrientation(const ObjectObservation& observation, const RefineOptions& options) {
  return !options.priors.use_orientation || !observation.orientation ||
         observation.orientation->sigma > options.solver.weak_orientation_sigma;
}

// ValidateObservation plus what the refinement needs beyond Lift: a visible
// keypoint, and an image size on the camera when the box fit will run.
bool CheckInputs(const ObjectObservation& observation,
                 const CadTemplate& cad_template,
                 const Camera& camera,
                 const RefineOptions& options,
                 RefineResult* result) {
  std::string problem = ValidateObservation(observation, cad_template);
  if (problem.empty() && observation.NumVisible() == 0) {
    problem = "needs >= 1 visible keypoint, got none";
  }
  if (problem.empty() && options.noise.use_box_fit && observation.box2d &&
      !camera.has_image_size()) {
    problem =
        "the box fit needs the camera's image size to drop box sides cut by the border; "
        "build the Camera with (projection, image_width, image_height) or set "
        "noise.use_box_fit = false";
  }
  if (problem.empty()) return true;
  result->status = RefineStatus::kInvalidInput;
  result->summary.message = problem;
  return false;
}

// RefineSummary::chi2, dof and residual_scale at `box` (the solution), from
// summary->keypoint_residual_px (filled) and the projected box's rectangle.
void FitStatistics(const ObjectObservation& observation,
                   const Camera& camera,
                   const RefineOptions& options,
                   const Box3d& box,
                   RefineSummary* summary) {
  double chi2 = 0.0;
  int residuals = 0;
  for (int i = 0; i < kNumKeypoints; ++i) {
    const double r = summary->keypoint_residual_px[i];
    if (!observation.IsVisible(i) || r < 0.0) continue;
    chi2 += std::pow(r / observation.sigma_px[i], 2);
    residuals += 2;
  }
  if (options.noise.use_box_fit && observation.box2d && camera.has_image_size()) {
    if (const std::optional<Eigen::Vector4d> rect = ProjectedRectangle(box, camera)) {
      const std::array<bool, 4> inside = BoxFitError::SidesInsideImage(
          *observation.box2d, camera.image_width(), camera.image_height(), options.noise.border_margin_px);
      const double sigma_v =
          options.noise.box_sigma_v_px > 0.0 ? options.noise.box_sigma_v_px : options.noise.box_sigma_px;
      for (int side = 0; side < 4; ++side) {
        if (!inside[side]) continue;
        chi2 += std::pow(((*rect)(side) - (*observation.box2d)(side)) / (side % 2 == 0 ? options.noise.box_sigma_px
                                                                                        : sigma_v),
                         2);
        ++residuals;
      }
    }
  }
  summary->chi2 = chi2;
  summary->dof = residuals - 4 - (options.priors.refine_dimensions ? 3 : 0);
  summary->residual_scale = ResidualScale(summary->chi2, summary->dof);
}

bool RefineFromStarts(const ObjectObservation& observation,
                      const CadTemplate& cad_template,
                      const Camera& camera,
                      const std::vector<Box3d>& starts,
                      const RefineOptions& options,
                      RefineResult* result) {
  const ResidualBlocks blocks = BuildResidualBlocks(observation, cad_template, camera, options);
  const bool use_ceres = UseCeres(options);
  const bool keep_runs = use_ceres && options.covariance.compute;
  std::vector<Solution> solutions;
  std::vector<std::unique_ptr<CeresRun>> runs(keep_runs ? starts.size() : 0);
  solutions.reserve(starts.size());
  for (size_t i = 0; i < starts.size(); ++i) {
    const Box3d& start = starts[i];
    const Eigen::Vector4d pose(start.location_in_cam.x(), start.location_in_cam.y(),
                               start.location_in_cam.z(), start.yaw);
    const Eigen::Vector3d dims = observation.dims.AsHwl();
    solutions.push_back(
        use_ceres ? SolveCeres(blocks, pose, dims, options, keep_runs ? &runs[i] : nullptr)
                  : SolveTiny(blocks, pose, dims, options));
  }
  int best = -1;
  for (int i = 0; i < static_cast<int>(solutions.size()); ++i) {
    if (!solutions[i].ok) continue;
    if (best < 0 || solutions[i].final_cost < solutions[best].final_cost) best = i;
  }
  RefineSummary& summary = result->summary;
  summary.num_starts = static_cast<int>(starts.size());
  summary.num_visible_keypoints =
      static_cast<int>(blocks.blocks<KeypointReprojectionError>().size());
  if (best < 0) {
    result->status = RefineStatus::kSolverFailed;
    summary.message = "the solver returned no finite solution from any start";
    return false;
  }
  const Solution& solution = solutions[best];
  for (int i = 0; i < static_cast<int>(solutions.size()); ++i) {
    if (i == best || !solutions[i].ok) continue;
    const double yaw_gap = std::abs(WrapAngle(solutions[i].pose(3) - solution.pose(3)));
    if (yaw_gap > options.quality.ambiguous_yaw_gap_rad &&
        solutions[i].final_cost <=
            options.quality.ambiguous_cost_ratio * solution.final_cost + 1e-9) {
      result->quality_flags |= kQualityYawAmbiguous;
    }
  }
  summary.converged = solution.converged;
  summary.iterations = solution.iterations;
  summary.initial_cost = solution.initial_cost;
  summary.final_cost = solution.final_cost;

  Box3d& box = result->box;
  box.location_in_cam = solution.pose.head<3>();
  box.yaw = WrapAngle(solution.pose(3));
  box.dims = Dimensions::FromHwl(solution.dims_hwl);

  double max_residual = 0.0;
  const Eigen::Matrix3d cam_from_obj_rotation = RotationY(box.yaw);
  const Eigen::Vector3d dims_hwl = box.dims.AsHwl();
  for (int i = 0; i < kNumKeypoints; ++i) {
    if (!observation.IsVisible(i)) continue;
    const Eigen::Vector3d keypoint_in_cam = ObjectPointInCamera(
        box.location_in_cam, cam_from_obj_rotation, dims_hwl, cad_template.keypoints[i]);
    const double residual =
        (camera.Project(keypoint_in_cam) - observation.uv_in_image[i]).norm();
    summary.keypoint_residual_px[i] = residual;
    max_residual = std::max(max_residual, residual);
  }
  FitStatistics(observation, camera, options, box, &summary);
  if (!summary.converged) result->quality_flags |= kQualityNotConverged;
  if (summary.num_visible_keypoints < options.quality.min_visible_keypoints) {
    result->quality_flags |= kQualityFewKeypoints;
  }
  if (max_residual > options.quality.max_keypoint_residual_px) {
    result->quality_flags |= kQualityHighResidual;
  }
  if (!(camera.ProjectiveDepth(box.CentreInCamera()) > 0.0)) {
    result->quality_flags |= kQualityBehindCamera;
  }

  if (options.covariance.compute) {
    bool failed = false;
    if (use_ceres) {
      CeresCovariance(runs[best].get(), &result->covariance, &failed);
    } else {
      Solution at_optimum = solution;
      at_optimum.pose(3) = box.yaw;
      RefineOptions covariance_options = options;
      ResidualBlocks own_blocks;
      const ResidualBlocks* covariance_blocks = &blocks;
      if (options.covariance.box_sigma_px > 0.0 && !blocks.blocks<BoxFitError>().empty()) {
        // One sigma for the covariance's box term, every side.
        covariance_options.noise.box_sigma_px = options.covariance.box_sigma_px;
        covariance_options.noise.box_sigma_v_px = 0.0;
        own_blocks = BuildResidualBlocks(observation, cad_template, camera, covariance_options);
        covariance_blocks = &own_blocks;
      }
      TinyCovariance(*covariance_blocks, at_optimum, &result->covariance, &failed);
      if (!failed && HasNuisances(options) &&
          !AddNuisanceSpread(observation, cad_template, camera, covariance_options,
                             *covariance_blocks, at_optimum, &*result->covariance)) {
        result->covariance.reset();
        failed = true;
      }
    }
    if (failed) result->quality_flags |= kQualityCovarianceFailed;
  }
  summary.message = std::string(use_ceres ? "ceres::Problem" : "ceres::TinySolver") +
                    (summary.converged ? ", converged" : ", not converged");
  result->status = RefineStatus::kOk;
  return true;
}

std::vector<double> YawOffsets(const ObjectObservation& observation,
                               const RefineOptions& options) {
  std::vector<double> offsets = {0.0};
  if (WeakOrientation(observation, options)) {
    for (int k = 1; k < options.solver.num_yaw_starts; ++k) {
      offsets.push_back(2.0 * kPi * k / options.solver.num_yaw_starts);
    }
  }
  return offsets;
}

}  // namespace

void RefineOptions::Check() const {
  auto require = [](bool ok, const char* field, double value) {
    if (!ok) {
      std::ostringstream msg;
      msg << "RefineOptions." << field << " = " << value << " is out of range";
      throw std::invalid_argument(msg.str());
    }
  };
  auto positive = [&](double v, const char* field) {
    require(std::isfinite(v) && v > 0.0, field, v);
  };
  positive(noise.keypoint_huber, "noise.keypoint_huber");
  positive(noise.box_sigma_px, "noise.box_sigma_px");
  require(std::isfinite(noise.box_sigma_v_px) && noise.box_sigma_v_px >= 0.0, "noise.box_sigma_v_px",
          noise.box_sigma_v_px);
  positive(noise.box_huber, "noise.box_huber");
  require(std::isfinite(noise.border_margin_px) && noise.border_margin_px >= 0.0,
          "noise.border_margin_px", noise.border_margin_px);
  positive(priors.dims_sigma_m, "priors.dims_sigma_m");
  positive(priors.ground_sigma_m, "priors.ground_sigma_m");
  int custom_residuals = 0;
  for (size_t i = 0; i < priors.custom.size(); ++i) {
    if (priors.custom[i] == nullptr) {
      throw std::invalid_argument("RefineOptions.priors.custom[" + std::to_string(i) + "] is null");
    }
    const int n = priors.custom[i]->num_residuals();
    if (n < 1 || n > kMaxCustomPriorResiduals) {
      throw std::invalid_argument("RefineOptions.priors.custom[" + std::to_string(i) + "] has " +
                                  std::to_string(n) + " residuals (1.." +
                                  std::to_string(kMaxCustomPriorResiduals) + ")");
    }
    custom_residuals += n;
  }
  if (custom_residuals > kMaxCustomPriorResiduals) {
    throw std::invalid_argument("RefineOptions.priors.custom: " + std::to_string(custom_residuals) +
                                " residuals in all, more than kMaxCustomPriorResiduals = " +
                                std::to_string(kMaxCustomPriorResiduals));
  }
  require(std::isfinite(priors.ground_offset_m), "priors.ground_offset_m", priors.ground_offset_m);
  require(priors.ground_normal.allFinite() && priors.ground_normal.norm() > 1e-9,
          "priors.ground_normal.norm()", priors.ground_normal.norm());
  positive(quality.max_keypoint_residual_px, "quality.max_keypoint_residual_px");
  require(quality.min_visible_keypoints >= 0, "quality.min_visible_keypoints",
          quality.min_visible_keypoints);
  require(std::isfinite(quality.ambiguous_yaw_gap_rad) && quality.ambiguous_yaw_gap_rad >= 0.0 &&
              quality.ambiguous_yaw_gap_rad <= kPi,
          "quality.ambiguous_yaw_gap_rad", quality.ambiguous_yaw_gap_rad);
  require(std::isfinite(quality.ambiguous_cost_ratio) && quality.ambiguous_cost_ratio >= 1.0,
          "quality.ambiguous_cost_ratio", quality.ambiguous_cost_ratio);
  positive(solver.weak_orientation_sigma, "solver.weak_orientation_sigma");
  require(solver.num_yaw_starts >= 1 && solver.num_yaw_starts <= 72, "solver.num_yaw_starts",
          solver.num_yaw_starts);
  require(solver.max_iterations >= 1, "solver.max_iterations", solver.max_iterations);
  require(std::isfinite(solver.function_tolerance) && solver.function_tolerance >= 0.0,
          "solver.function_tolerance", solver.function_tolerance);
  require(std::isfinite(solver.gradient_tolerance) && solver.gradient_tolerance >= 0.0,
          "solver.gradient_tolerance", solver.gradient_tolerance);
  require(std::isfinite(solver.parameter_tolerance) && solver.parameter_tolerance >= 0.0,
          "solver.parameter_tolerance", solver.parameter_tolerance);
  if (priors.refine_dimensions && solver.backend == Backend::kTinySolver) {
    throw std::invalid_argument(
        "RefineOptions.priors.refine_dimensions needs solver.backend kCeresProblem or kAuto");
  }
  require(std::isfinite(covariance.box_sigma_px) && covariance.box_sigma_px >= 0.0,
          "covariance.box_sigma_px", covariance.box_sigma_px);
  if (covariance.box_sigma_px > 0.0 &&
      (priors.refine_dimensions || solver.backend == Backend::kCeresProblem)) {
    throw std::invalid_argument(
        "RefineOptions.covariance.box_sigma_px needs the TinySolver back end "
        "(priors.refine_dimensions = false, solver.backend kAuto or kTinySolver)");
  }
  for (int k = 0; k < 3; ++k) {
    require(std::isfinite(covariance.dims_sigma_fraction(k)) &&
                covariance.dims_sigma_fraction(k) >= 0.0,
            k == 0 ? "covariance.dims_sigma_fraction(0) (h)"
                   : k == 1 ? "covariance.dims_sigma_fraction(1) (w)"
                            : "covariance.dims_sigma_fraction(2) (l)",
            covariance.dims_sigma_fraction(k));
  }
  for (int k = 0; k < 2; ++k) {
    require(std::isfinite(covariance.keypoint_shift_sigma_px(k)) &&
                covariance.keypoint_shift_sigma_px(k) >= 0.0,
            k == 0 ? "covariance.keypoint_shift_sigma_px(0) (u)"
                   : "covariance.keypoint_shift_sigma_px(1) (v)",
            covariance.keypoint_shift_sigma_px(k));
  }
  if (HasNuisances(*this) &&
      (priors.refine_dimensions || solver.backend == Backend::kCeresProblem)) {
    throw std::invalid_argument(
        "RefineOptions.covariance.dims_sigma_fraction / keypoint_shift_sigma_px need the "
        "TinySolver back end (priors.refine_dimensions = false, solver.backend kAuto or "
        "kTinySolver); with refine_dimensions the dimension prior is in the covariance already");
  }
  try {
    lift.Check();
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(std::string("RefineOptions.lift: ") + e.what());
  }
}

std::string QualityFlagsToString(uint32_t flags) {
  if (flags == kQualityOk) return "ok";
  static const std::pair<uint32_t, const char*> kNames[] = {
      {kQualityLiftFailed, "lift_failed"},
      {kQualityNotConverged, "not_converged"},
      {kQualityFewKeypoints, "few_keypoints"},
      {kQualityHighResidual, "high_residual"},
      {kQualityYawAmbiguous, "yaw_ambiguous"},
      {kQualityCovarianceFailed, "covariance_failed"},
      {kQualityBehindCamera, "behind_camera"},
      {kQualityLiftFromBox, "lift_from_box"}};
  std::string text;
  for (const auto& [bit, name] : kNames) {
    if (flags & bit) text += (text.empty() ? "" : ",") + std::string(name);
  }
  return text;
}

const char* RefineStatusName(RefineStatus status) {
  switch (status) {
    case RefineStatus::kOk: return "ok";
    case RefineStatus::kInvalidInput: return "invalid_input";
    case RefineStatus::kLiftFailed: return "lift_failed";
    case RefineStatus::kSolverFailed: return "solver_failed";
  }
  return "unknown";
}

std::string RefineSummary::BriefReport() const {
  double max_residual = 0.0;
  for (double r : keypoint_residual_px) max_residual = std::max(max_residual, r);
  std::ostringstream out;
  out << std::setprecision(6) << message << ": cost " << initial_cost << " -> "
      << final_cost << ", " << iterations << " iterations, " << num_starts
      << (num_starts == 1 ? " start, " : " starts, ") << num_visible_keypoints
      << " keypoints, max residual " << std::setprecision(3) << max_residual << " px";
  return out.str();
}

bool Refine(const ObjectObservation& observation,
            const CadTemplate& cad_template,
            const Camera& camera,
            const Box3d& initial,
            const RefineOptions& options,
            RefineResult* result) {
  options.Check();
  *result = RefineResult();
  if (!CheckInputs(observation, cad_template, camera, options, result)) return false;
  if (!initial.location_in_cam.allFinite() || !std::isfinite(initial.yaw)) {
    result->status = RefineStatus::kInvalidInput;
    result->summary.message = "initial box is not finite";
    return false;
  }
  // The refinement uses the observation's dims, whatever initial.dims holds.
  Box3d initial_with_dims = initial;
  initial_with_dims.dims = observation.dims;
  if (!(camera.ProjectiveDepth(initial_with_dims.CentreInCamera()) > 0.0)) {
    std::ostringstream msg;
    msg << "initial box centre (" << initial_with_dims.CentreInCamera().transpose()
        << ") is behind the camera";
    result->status = RefineStatus::kInvalidInput;
    result->summary.message = msg.str();
    return false;
  }
  std::vector<Box3d> starts;
  for (double offset : YawOffsets(observation, options)) {
    Box3d start = initial;
    start.yaw = WrapAngle(initial.yaw + offset);
    starts.push_back(start);
  }
  return RefineFromStarts(observation, cad_template, camera, starts, options, result);
}

bool LiftAndRefine(const ObjectObservation& observation,
                   const CadTemplate& cad_template,
                   const Camera& camera,
                   const RefineOptions& options,
                   RefineResult* result) {
  options.Check();
  *result = RefineResult();
  if (!CheckInputs(observation, cad_template, camera, options, result)) return false;
  // CheckInputs has run Lift()'s ValidateObservation, so the lifts below skip
  // it.
  const double alpha = observation.orientation ? observation.orientation->alpha : 0.0;
  const bool alpha_guessed = !observation.orientation;
  LiftResult lifted;
  if (internal::LiftValidated(observation, cad_template, camera, alpha, alpha_guessed,
                              options.lift, &lifted) != LiftStatus::kOk) {
    result->status = RefineStatus::kLiftFailed;
    result->quality_flags |= kQualityLiftFailed;
    result->summary.message = "lift failed: " + lifted.message;
    result->lift = lifted;
    return false;
  }
  // Each yaw start is a full lift with a rotated alpha, so the location stays
  // consistent with the vertical pair.
  std::vector<Box3d> starts = {lifted.box};
  const std::vector<double> offsets = YawOffsets(observation, options);
  for (size_t k = 1; k < offsets.size(); ++k) {
    LiftResult other;
    if (internal::LiftValidated(observation, cad_template, camera,
                                WrapAngle(alpha + offsets[k]), alpha_guessed, options.lift,
                                &other) == LiftStatus::kOk) {
      starts.push_back(other.box);
    }
  }
  const bool ok =
      RefineFromStarts(observation, cad_template, camera, starts, options, result);
  result->lift = lifted;
  if (lifted.from_box2d) result->quality_flags |= kQualityLiftFromBox;
  return ok;
}

std::vector<RefineResult> LiftAndRefineBatch(const std::vector<LiftAndRefineItem>& items,
                                             const RefineOptions& options,
                                             int num_threads) {
  options.Check();
  for (size_t i = 0; i < items.size(); ++i) {
    if (items[i].cad_template == nullptr || items[i].camera == nullptr) {
      throw std::invalid_argument("LiftAndRefineBatch: item " + std::to_string(i) + " has a null " +
                                  (items[i].cad_template == nullptr ? "template" : "camera"));
    }
  }
  std::vector<RefineResult> results(items.size());
  if (num_threads <= 0) num_threads = std::max(1u, std::thread::hardware_concurrency());
  util::ParallelFor(static_cast<int>(items.size()), num_threads, [&](int i) {
    const LiftAndRefineItem& item = items[i];
    LiftAndRefine(item.observation, *item.cad_template, *item.camera, options, &results[i]);
  });
  return results;
}

}  // namespace keylift
