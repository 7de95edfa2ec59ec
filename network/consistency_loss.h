// The paper's multi-head reprojection consistency loss (§3, DESIGN §5): the
// solver's own residual functors (solver/residuals.h: KeypointReprojectionError
// and BoxFitError) evaluated with ceres::Jet<double, 7> inside a
// torch::autograd::Function, on a pose lifted from the network's predictions,
// against the ground-truth keypoints and 2D box. There is no second
// implementation of the projection here: value and gradient are the functors'.
//
// Per instance i, with r the whitened residuals of its visible ground-truth
// keypoints (2 each) and of the box sides not cut by the image border (up to 4):
//   loss_i = sum_r SmoothL1_beta(r) / max(1, #r)
// and its gradient w.r.t. pose_i = [x, y, z, yaw] and dims_i = [h, w, l].
#pragma once

#include <array>
#include <vector>

#include <Eigen/Core>
#include <torch/torch.h>

#include "solver/cad_template.h"

namespace keylift::network {

struct ConsistencyTarget {
  Eigen::Matrix<double, 3, 4> projection;                    // P2 of the image
  std::array<Eigen::Vector3d, kNumKeypoints> template_keypoints;  // k_hat
  std::array<Eigen::Vector2d, kNumKeypoints> uv_in_image;    // ground truth
  std::array<bool, kNumKeypoints> visible{};
  Eigen::Vector4d box2d = Eigen::Vector4d::Zero();           // ground truth (x1, y1, x2, y2)
  std::array<bool, 4> use_side{};                            // BoxFitError::SidesInsideImage
};

struct ConsistencyOptions {
  double keypoint_sigma_px = 1.0;
  double box_sigma_px = 1.0;
  double beta = 1.0;  // smooth-L1 transition, in whitened units
};

// Value and gradient for one instance (double, no torch): loss and
// d loss / d [x, y, z, yaw, h, w, l]. Exposed for the tests.
double ConsistencyLossAndGradient(const ConsistencyTarget& target,
                                  const ConsistencyOptions& options,
                                  const double* pose,
                                  const double* dims,
                                  double* gradient7);

// pose [N, 4], dims [N, 3] (any float dtype, differentiable) -> [N] losses.
torch::Tensor ConsistencyLoss(const torch::Tensor& pose,
                              const torch::Tensor& dims,
                              const std::vector<ConsistencyTarget>& targets,
                              const ConsistencyOptions& options);

}  // namespace keylift::network
