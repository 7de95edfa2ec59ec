#include "solver/internal/residual_blocks.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

#include <glog/logging.h>

#include "solver/pose_refiner.h"

namespace keylift::internal {

ResidualBlocks BuildResidualBlocks(const ObjectObservation& observation,
                                   const CadTemplate& cad_template,
                                   const Camera& camera,
                                   const RefineOptions& options) {
  ResidualBlocks blocks;
  blocks.Reserve<KeypointReprojectionError>(kNumKeypoints);
  for (int i = 0; i < kNumKeypoints; ++i) {
    if (!observation.IsVisible(i)) continue;
    blocks.Add(KeypointReprojectionError(camera.projection(), cad_template.keypoints[i],
                                         observation.uv_in_image[i], observation.sigma_px[i]),
               options.noise.keypoint_huber);
  }
  if (options.noise.use_box_fit && observation.box2d) {
    // Refine() refuses a box fit with a camera that has no image size.
    CHECK(camera.has_image_size()) << "BuildResidualBlocks: box fit without an image size";
    const std::array<bool, 4> sides = BoxFitError::SidesInsideImage(
        *observation.box2d, camera.image_width(), camera.image_height(),
        options.noise.border_margin_px);
    if (std::any_of(sides.begin(), sides.end(), [](bool b) { return b; })) {
      const double sigma_v =
          options.noise.box_sigma_v_px > 0.0 ? options.noise.box_sigma_v_px : options.noise.box_sigma_px;
      blocks.Add(BoxFitError(camera.projection(), *observation.box2d, sides,
                             options.noise.box_sigma_px, sigma_v),
                 options.noise.box_huber);
    }
  }
  if (options.priors.use_orientation && observation.orientation) {
    blocks.Add(OrientationPriorError(observation.orientation->alpha,
                                     observation.orientation->sigma));
  }
  if (options.priors.use_ground_plane) {
    blocks.Add(GroundPlaneError(options.priors.ground_normal, options.priors.ground_offset_m,
                                options.priors.ground_sigma_m));
  }
  if (options.priors.refine_dimensions) {
    blocks.Add(DimensionPriorError(observation.dims.AsHwl(), options.priors.dims_sigma_m));
  }
  for (const auto& prior : options.priors.custom) blocks.AddCustom(prior);
  return blocks;
}

void AddToProblem(const ResidualBlocks& blocks, double* pose, double* dims, ceres::Problem* problem) {
  blocks.ForEach([&](const auto& block) {
    using Functor = std::decay_t<decltype(block.functor)>;
    constexpr int kN = Functor::kNumResiduals;
    ceres::LossFunction* loss = block.huber > 0.0 ? new ceres::HuberLoss(block.huber) : nullptr;
    Functor* functor = new Functor(block.functor);
    if constexpr (Functor::kParameters == ResidualParameters::kPoseAndDims) {
      problem->AddResidualBlock(new ceres::AutoDiffCostFunction<Functor, kN, 4, 3>(functor), loss,
                                pose, dims);
    } else if constexpr (Functor::kParameters == ResidualParameters::kPose) {
      problem->AddResidualBlock(new ceres::AutoDiffCostFunction<Functor, kN, 4>(functor), loss,
                                pose);
    } else {
      problem->AddResidualBlock(new ceres::AutoDiffCostFunction<Functor, kN, 3>(functor), loss,
                                dims);
    }
  });
  for (const auto& prior : blocks.custom()) {
    problem->AddResidualBlock(prior->NewCostFunction(), nullptr, pose);
  }
}

TinyCost::TinyCost(const ResidualBlocks* blocks, const Eigen::Vector3d& dims_hwl)
    : blocks(blocks), dims_hwl(dims_hwl) {
  CHECK_LE(blocks->num_residuals(), kMaxResiduals)
      << "TinyCost: the blocks do not fit TinySolver's fixed size (a dimension prior?)";
}

namespace {

// Every block at `at`, with the Jacobian rows when kWithJacobian; one
// instantiation per case so that each functor's value-only and Jacobian
// paths inline without the other.
template <bool kWithJacobian>
int EvaluateAll(const ResidualBlocks& blocks,
                const PoseValue& at,
                double* residuals,
                PoseJacobianRow* rows) {
  int k = 0;
  blocks.ForEach([&](const auto& block) {
    using Functor = std::decay_t<decltype(block.functor)>;
    PoseJacobianRow* block_rows = kWithJacobian ? rows + k : nullptr;
    block.functor.EvaluateWithJacobian(at, residuals + k, block_rows);
    if (block.huber > 0.0) {
      if constexpr (kWithJacobian) {
        ApplyHuberInPlace(block.huber, Functor::kNumResiduals, residuals + k, block_rows);
      } else {
        ApplyHuberInPlace(block.huber, Functor::kNumResiduals, residuals + k);
      }
    }
    k += Functor::kNumResiduals;
  });
  for (const auto& prior : blocks.custom()) {
    const int n = prior->num_residuals();
    if constexpr (kWithJacobian) {
      double jacobian[4 * kMaxCustomPriorResiduals];
      if (!prior->Evaluate(at.pose, residuals + k, jacobian)) return -1;
      for (int i = 0; i < n; ++i) rows[k + i] = Eigen::Map<const PoseJacobianRow>(jacobian + 4 * i);
    } else {
      if (!prior->Evaluate(at.pose, residuals + k, nullptr)) return -1;
    }
    k += n;
  }
  return k;
}

}  // namespace

bool TinyCost::operator()(const double* pose, double* residuals, double* jacobian) const {
  const PoseValue at(pose, dims_hwl);
  // A custom prior that cannot be evaluated: infinite residuals, so that
  // TinySolver rejects the step (it ignores the return value of a trial step)
  // and a start that fails there has an infinite cost.
  auto failed = [&] {
    std::fill(residuals, residuals + kMaxResiduals, std::numeric_limits<double>::infinity());
    if (jacobian != nullptr) std::fill(jacobian, jacobian + 4 * kMaxResiduals, 0.0);
    return false;
  };
  if (jacobian == nullptr) {
    const int used = EvaluateAll<false>(*blocks, at, residuals, nullptr);
    if (used < 0) return failed();
    std::fill(residuals + used, residuals + kMaxResiduals, 0.0);
    return true;
  }
  std::array<PoseJacobianRow, kMaxResiduals> rows;
  const int used = EvaluateAll<true>(*blocks, at, residuals, rows.data());
  if (used < 0) return failed();
  std::fill(residuals + used, residuals + kMaxResiduals, 0.0);
  Eigen::Map<Eigen::Matrix<double, kMaxResiduals, 4>> j(jacobian);
  for (int r = 0; r < used; ++r) j.row(r) = rows[r];
  j.bottomRows(kMaxResiduals - used).setZero();
  return true;
}

}  // namespace keylift::internal
