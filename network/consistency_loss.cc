#include "network/consistency_loss.h"

#include <cmath>

#include <ceres/jet.h>

#include "solver/residuals.h"

namespace keylift::network {
namespace {

using Jet7 = ceres::Jet<double, 7>;

Jet7 SmoothL1(const Jet7& r, double beta) {
  const double a = std::abs(r.a);
  if (a < beta) return 0.5 * r * r / beta;
  return (r.a < 0 ? -r : r) - 0.5 * beta;
}

class ConsistencyFunction : public torch::autograd::Function<ConsistencyFunction> {
 public:
  static torch::Tensor forward(torch::autograd::AutogradContext* ctx,
                               const torch::Tensor& pose,
                               const torch::Tensor& dims,
                               const std::vector<ConsistencyTarget>* targets,
                               ConsistencyOptions options) {
    const int64_t n = pose.size(0);
    const torch::Tensor p = pose.detach().to(torch::kCPU, torch::kDouble).contiguous();
    const torch::Tensor d = dims.detach().to(torch::kCPU, torch::kDouble).contiguous();
    torch::Tensor loss = torch::zeros({n}, torch::kDouble);
    torch::Tensor gradient = torch::zeros({n, 7}, torch::kDouble);
    for (int64_t i = 0; i < n; ++i) {
      loss[i] = ConsistencyLossAndGradient((*targets)[i], options, p.data_ptr<double>() + 4 * i,
                                           d.data_ptr<double>() + 3 * i,
                                           gradient.data_ptr<double>() + 7 * i);
    }
    ctx->saved_data["gradient"] = gradient;
    ctx->saved_data["pose_dtype"] = static_cast<int64_t>(pose.scalar_type());
    return loss.to(pose.device(), pose.scalar_type());
  }

  static torch::autograd::tensor_list backward(torch::autograd::AutogradContext* ctx,
                                               torch::autograd::tensor_list grad_outputs) {
    const torch::Tensor gradient = ctx->saved_data["gradient"].toTensor();
    const auto dtype = static_cast<c10::ScalarType>(ctx->saved_data["pose_dtype"].toInt());
    const torch::Tensor g = grad_outputs[0].to(torch::kCPU, torch::kDouble).unsqueeze(1) * gradient;
    const auto device = grad_outputs[0].device();
    return {g.narrow(1, 0, 4).to(device, dtype), g.narrow(1, 4, 3).to(device, dtype),
            torch::Tensor(), torch::Tensor()};
  }
};

}  // namespace

double ConsistencyLossAndGradient(const ConsistencyTarget& target,
                                  const ConsistencyOptions& options,
                                  const double* pose,
                                  const double* dims,
                                  double* gradient7) {
  Jet7 pose_jet[4];
  Jet7 dims_jet[3];
  for (int k = 0; k < 4; ++k) pose_jet[k] = Jet7(pose[k], k);
  for (int k = 0; k < 3; ++k) dims_jet[k] = Jet7(dims[k], 4 + k);
  Jet7 total(0.0);
  int count = 0;
  Jet7 residuals[4];
  for (int i = 0; i < kNumKeypoints; ++i) {
    if (!target.visible[i]) continue;
    const KeypointReprojectionError error(target.projection, target.template_keypoints[i],
                                          target.uv_in_image[i], options.keypoint_sigma_px);
    error(pose_jet, dims_jet, residuals);
    total += SmoothL1(residuals[0], options.beta) + SmoothL1(residuals[1], options.beta);
    count += 2;
  }
  const BoxFitError box_error(target.projection, target.box2d, target.use_side,
                              options.box_sigma_px);
  box_error(pose_jet, dims_jet, residuals);
  for (int s = 0; s < 4; ++s) {
    if (!target.use_side[s]) continue;
    total += SmoothL1(residuals[s], options.beta);
    ++count;
  }
  const double scale = 1.0 / std::max(1, count);
  for (int k = 0; k < 7; ++k) {
    gradient7[k] = std::isfinite(total.v[k]) ? total.v[k] * scale : 0.0;
  }
  return std::isfinite(total.a) ? total.a * scale : 0.0;
}

torch::Tensor ConsistencyLoss(const torch::Tensor& pose,
                              const torch::Tensor& dims,
                              const std::vector<ConsistencyTarget>& targets,
                              const ConsistencyOptions& options) {
  TORCH_CHECK(pose.dim() == 2 && pose.size(1) == 4, "ConsistencyLoss: pose must be [N, 4]");
  TORCH_CHECK(dims.dim() == 2 && dims.size(1) == 3 && dims.size(0) == pose.size(0),
              "ConsistencyLoss: dims must be [N, 3]");
  TORCH_CHECK(static_cast<int64_t>(targets.size()) == pose.size(0),
              "ConsistencyLoss: one target per instance");
  return ConsistencyFunction::apply(pose, dims, &targets, options);
}

}  // namespace keylift::network
