#include "solver/internal/residual_blocks.h"

#include <algorithm>
#include <array>
#include <cmath>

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
    const double sigma =
        options.keypoint_sigma_px / std::sqrt(std::min(1.0, observation.confidence[i]));
    blocks.Add(KeypointReprojectionError(camera.projection(), cad_template.keypoints[i],
                                         observation.uv_in_image[i], sigma),
               options.keypoint_huber);
  }
  if (options.use_box_fit && observation.box2d) {
    const std::array<bool, 4> sides = BoxFitError::SidesInsideImage(
        *observation.box2d, options.image_width, options.image_height,
        options.border_margin_px);
    if (std::any_of(sides.begin(), sides.end(), [](bool b) { return b; })) {
      blocks.Add(BoxFitError(camera.projection(), *observation.box2d, sides,
                             options.box_sigma_px),
                 options.box_huber);
    }
  }
  if (options.use_orientation_prior && observation.orientation) {
    blocks.Add(OrientationPriorError(observation.orientation->alpha,
                                     observation.orientation->sigma));
  }
  if (options.use_ground_prior) {
    blocks.Add(GroundPlaneError(options.ground_normal, options.ground_offset_m,
                                options.ground_sigma_m));
  }
  if (options.refine_dimensions) {
    blocks.Add(DimensionPriorError(observation.dims.AsHwl(), options.dims_sigma_m));
  }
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
  return k;
}

}  // namespace

bool TinyCost::operator()(const double* pose, double* residuals, double* jacobian) const {
  const PoseValue at(pose, dims_hwl);
  if (jacobian == nullptr) {
    const int used = EvaluateAll<false>(*blocks, at, residuals, nullptr);
    std::fill(residuals + used, residuals + kMaxResiduals, 0.0);
    return true;
  }
  std::array<PoseJacobianRow, kMaxResiduals> rows;
  const int used = EvaluateAll<true>(*blocks, at, residuals, rows.data());
  std::fill(residuals + used, residuals + kMaxResiduals, 0.0);
  Eigen::Map<Eigen::Matrix<double, kMaxResiduals, 4>> j(jacobian);
  for (int r = 0; r < used; ++r) j.row(r) = rows[r];
  j.bottomRows(kMaxResiduals - used).setZero();
  return true;
}

}  // namespace keylift::internal
