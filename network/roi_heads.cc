#include "network/roi_heads.h"

#include "solver/cad_template.h"
#include "solver/object_observation.h"

namespace keylift::network {
namespace {

torch::nn::Sequential ConvStack(int64_t in_channels, int64_t channels, int count) {
  torch::nn::Sequential stack;
  for (int i = 0; i < count; ++i) {
    stack->push_back(torch::nn::Conv2d(
        torch::nn::Conv2dOptions(i == 0 ? in_channels : channels, channels, 3).padding(1)));
    stack->push_back(torch::nn::ReLU());
  }
  stack->push_back(torch::nn::MaxPool2d(torch::nn::MaxPool2dOptions(2)));
  return stack;
}

torch::nn::Linear Output(int64_t in, int64_t out, double std) {
  torch::nn::Linear layer(in, out);
  torch::nn::init::normal_(layer->weight, 0.0, std);
  torch::nn::init::zeros_(layer->bias);
  return layer;
}

}  // namespace

BoxHeadImpl::BoxHeadImpl(const RoiConfig& config, int64_t in_channels) {
  const int64_t flat = in_channels * config.box_pool * config.box_pool;
  fc1_ = register_module("fc1", torch::nn::Linear(flat, config.box_fc));
  fc2_ = register_module("fc2", torch::nn::Linear(config.box_fc, config.box_fc));
  classes_ = register_module("classes", Output(config.box_fc, 2, 0.01));
  deltas_ = register_module("deltas", Output(config.box_fc, 4, 0.001));
}

std::pair<torch::Tensor, torch::Tensor> BoxHeadImpl::forward(const torch::Tensor& pooled) {
  torch::Tensor x = torch::relu(fc1_->forward(pooled.flatten(1)));
  x = torch::relu(fc2_->forward(x));
  return {classes_->forward(x), deltas_->forward(x)};
}

KeypointHeadImpl::KeypointHeadImpl(const RoiConfig& config, int64_t in_channels) {
  convs_ = register_module("convs", ConvStack(in_channels, config.keypoint_channels,
                                              config.keypoint_convs));
  const int64_t channels = config.keypoint_convs > 0 ? config.keypoint_channels : in_channels;
  const int64_t flat = channels * (config.head_pool / 2) * (config.head_pool / 2);
  fc_ = register_module("fc", torch::nn::Linear(flat, config.keypoint_fc));
  keypoints_ = register_module("keypoints", Output(config.keypoint_fc, 2 * kNumKeypoints, 0.001));
  visibility_ = register_module("visibility", Output(config.keypoint_fc, kNumKeypoints, 0.01));
  log_sigma_ = register_module("log_sigma", Output(config.keypoint_fc, kNumKeypoints, 0.001));
  orientation_ = register_module("orientation", Output(config.keypoint_fc, kNumOrientationBins, 0.01));
  // Start at the RoI centre and sigma ~ 0.1 of the RoI.
  torch::NoGradGuard no_grad;
  keypoints_->bias.fill_(0.5);
  log_sigma_->bias.fill_(std::log(0.1));
}

KeypointHeadOutput KeypointHeadImpl::forward(const torch::Tensor& pooled) {
  const torch::Tensor x = torch::relu(fc_->forward(convs_->forward(pooled).flatten(1)));
  KeypointHeadOutput out;
  out.keypoints = keypoints_->forward(x).view({-1, kNumKeypoints, 2});
  out.visibility_logits = visibility_->forward(x);
  out.log_sigma = log_sigma_->forward(x).clamp(-7.0, 3.0);
  out.orientation_logits = orientation_->forward(x);
  return out;
}

DimsHeadImpl::DimsHeadImpl(const RoiConfig& config, int64_t in_channels, int64_t num_classes)
    : num_classes_(num_classes) {
  convs_ = register_module("convs", ConvStack(in_channels, config.dims_channels, config.dims_convs));
  const int64_t channels = config.dims_convs > 0 ? config.dims_channels : in_channels;
  const int64_t flat = channels * (config.head_pool / 2) * (config.head_pool / 2);
  fc_ = register_module("fc", torch::nn::Linear(flat, config.dims_fc));
  offsets_ = register_module("offsets", Output(config.dims_fc, 3 * num_classes, 0.001));
  classes_ = register_module("classes", Output(config.dims_fc, num_classes, 0.01));
  if (config.dims_geometry) {
    constexpr int64_t kHidden = 64;
    geometry_ = register_module(
        "geometry", torch::nn::Sequential(torch::nn::Linear(kRoiGeometrySize, kHidden), torch::nn::ReLU(),
                                          Output(kHidden, config.dims_fc, 0.0)));
  }
}

std::pair<torch::Tensor, torch::Tensor> DimsHeadImpl::forward(const torch::Tensor& pooled,
                                                              const torch::Tensor& geometry) {
  torch::Tensor x = fc_->forward(convs_->forward(pooled).flatten(1));
  if (geometry_) {
    if (!geometry.defined() || geometry.dim() != 2 || geometry.size(0) != x.size(0) ||
        geometry.size(1) != kRoiGeometrySize) {
      throw std::invalid_argument("DimsHead: the config has dims_geometry, so the head needs the RoIs' "
                                  "geometry [K, " + std::to_string(kRoiGeometrySize) + "]");
    }
    x = x + geometry_->forward(geometry);
  }
  x = torch::relu(x);
  return {offsets_->forward(x).view({-1, num_classes_, 3}), classes_->forward(x)};
}

torch::Tensor RoiGeometry(const torch::Tensor& boxes, const torch::Tensor& intrinsics) {
  torch::NoGradGuard no_grad;
  const torch::Tensor b = boxes.to(torch::kFloat);
  const torch::Tensor k = intrinsics.to(b.device(), torch::kFloat);
  const torch::Tensor fx = k.select(1, 0), fy = k.select(1, 1), cx = k.select(1, 2), cy = k.select(1, 3);
  const torch::Tensor x1 = b.select(1, 0), y1 = b.select(1, 1), x2 = b.select(1, 2), y2 = b.select(1, 3);
  const torch::Tensor bw = (x2 - x1).clamp_min(1.0), bh = (y2 - y1).clamp_min(1.0);
  return torch::stack({torch::log(bw / bh), torch::log(bh / fy) + 2.5, 5.0 * (y2 - cy) / fy,
                       5.0 * (y1 - cy) / fy, (0.5 * (x1 + x2) - cx) / fx},
                      1);
}

}  // namespace keylift::network
