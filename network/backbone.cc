#include "network/backbone.h"

#include <numeric>
#include <stdexcept>
#include <string>

namespace keylift::network {
namespace {

constexpr size_t kNumLevels = 5;  // P2..P6

int64_t Scaled(double width, int64_t channels) {
  return std::max<int64_t>(8, static_cast<int64_t>(std::lround(width * channels)));
}

torch::nn::Conv2d Conv(int64_t in, int64_t out, int64_t kernel, int64_t stride, bool bias) {
  return torch::nn::Conv2d(torch::nn::Conv2dOptions(in, out, kernel)
                               .stride(stride)
                               .padding(kernel / 2)
                               .bias(bias));
}

}  // namespace

FrozenBatchNorm2dImpl::FrozenBatchNorm2dImpl(int64_t channels, double eps) : eps_(eps) {
  weight_ = register_buffer("weight", torch::ones({channels}));
  bias_ = register_buffer("bias", torch::zeros({channels}));
  running_mean_ = register_buffer("running_mean", torch::zeros({channels}));
  running_var_ = register_buffer("running_var", torch::ones({channels}));
}

torch::Tensor FrozenBatchNorm2dImpl::forward(const torch::Tensor& x) {
  const torch::Tensor scale = weight_ * torch::rsqrt(running_var_ + eps_);
  const torch::Tensor shift = bias_ - running_mean_ * scale;
  return x * scale.view({1, -1, 1, 1}) + shift.view({1, -1, 1, 1});
}

torch::nn::AnyModule MakeNorm(const BackboneConfig& config, int64_t channels) {
  if (config.norm == "batch") {
    return torch::nn::AnyModule(
        torch::nn::BatchNorm2d(torch::nn::BatchNormOptions(channels).eps(config.norm_eps)));
  }
  if (config.norm == "frozen_batch") {
    return torch::nn::AnyModule(FrozenBatchNorm2d(channels, config.norm_eps));
  }
  if (config.norm == "none") return torch::nn::AnyModule(torch::nn::Identity());
  int64_t groups = std::min<int64_t>(config.norm_groups, channels);
  while (channels % groups != 0) --groups;
  return torch::nn::AnyModule(torch::nn::GroupNorm(torch::nn::GroupNormOptions(groups, channels)));
}

ResidualBlockImpl::ResidualBlockImpl(const BackboneConfig& config,
                                     int64_t in_channels,
                                     int64_t planes,
                                     int64_t stride,
                                     bool bottleneck)
    : bottleneck_(bottleneck), out_channels_(bottleneck ? planes * 4 : planes) {
  const bool bias = config.norm == "none";
  if (bottleneck) {
    const int64_t stride_1x1 = config.variant == "msra" ? stride : 1;
    conv1_ = register_module("conv1", Conv(in_channels, planes, 1, stride_1x1, bias));
    conv2_ = register_module("conv2", Conv(planes, planes, 3, stride / stride_1x1, bias));
    conv3_ = register_module("conv3", Conv(planes, out_channels_, 1, 1, bias));
    bn3_ = MakeNorm(config, out_channels_);
  } else {
    conv1_ = register_module("conv1", Conv(in_channels, planes, 3, stride, bias));
    conv2_ = register_module("conv2", Conv(planes, planes, 3, 1, bias));
  }
  bn1_ = MakeNorm(config, planes);
  bn2_ = MakeNorm(config, bottleneck ? planes : out_channels_);
  register_module("bn1", bn1_.ptr());
  register_module("bn2", bn2_.ptr());
  if (bottleneck) register_module("bn3", bn3_.ptr());
  if (stride != 1 || in_channels != out_channels_) {
    downsample_ = torch::nn::Sequential();
    downsample_->push_back(Conv(in_channels, out_channels_, 1, stride, bias));
    downsample_->push_back(MakeNorm(config, out_channels_));
    register_module("downsample", downsample_);
  }
}

torch::Tensor ResidualBlockImpl::forward(const torch::Tensor& x) {
  torch::Tensor y = torch::relu(bn1_.forward(conv1_->forward(x)));
  y = bn2_.forward(conv2_->forward(y));
  if (bottleneck_) y = bn3_.forward(conv3_->forward(torch::relu(y)));
  const torch::Tensor identity = downsample_ ? downsample_->forward(x) : x;
  return torch::relu(y + identity);
}

ResnetImpl::ResnetImpl(const BackboneConfig& config) {
  std::vector<int> blocks;
  bool bottleneck = false;
  switch (config.depth) {
    case 18: blocks = {2, 2, 2, 2}; break;
    case 34: blocks = {3, 4, 6, 3}; break;
    case 50: blocks = {3, 4, 6, 3}; bottleneck = true; break;
    case 101: blocks = {3, 4, 23, 3}; bottleneck = true; break;
    default: throw std::invalid_argument("ResNet depth " + std::to_string(config.depth));
  }
  const int64_t stem = Scaled(config.width, 64);
  conv1_ = register_module("conv1", torch::nn::Conv2d(torch::nn::Conv2dOptions(3, stem, 7)
                                                          .stride(2)
                                                          .padding(3)
                                                          .bias(config.norm == "none")));
  bn1_ = MakeNorm(config, stem);
  register_module("bn1", bn1_.ptr());
  int64_t channels = stem;
  for (int stage = 0; stage + 1 < config.last_stage; ++stage) {
    const int64_t planes = Scaled(config.width, 64 << stage);
    torch::nn::Sequential layer;
    for (int b = 0; b < blocks[stage]; ++b) {
      const int64_t stride = (b == 0 && stage > 0) ? 2 : 1;
      ResidualBlock block(config, channels, planes, stride, bottleneck);
      channels = block->out_channels();
      layer->push_back(block);
    }
    layers_.push_back(register_module("layer" + std::to_string(stage + 1), layer));
    stage_channels_.push_back(channels);
  }
  // Frozen stages: the stem is stage 1, layer<k> is stage k + 1.
  if (config.freeze_at >= 1) {
    for (torch::Tensor& p : conv1_->parameters()) p.set_requires_grad(false);
    for (torch::Tensor& p : bn1_.ptr()->parameters()) p.set_requires_grad(false);
  }
  for (int stage = 2; stage <= config.freeze_at; ++stage) {
    for (torch::Tensor& p : layers_[stage - 2]->parameters()) p.set_requires_grad(false);
  }
}

std::vector<torch::Tensor> ResnetImpl::forward(const torch::Tensor& images) {
  torch::Tensor x = torch::relu(bn1_.forward(conv1_->forward(images)));
  x = torch::max_pool2d(x, 3, 2, 1);
  std::vector<torch::Tensor> stages;
  for (torch::nn::Sequential& layer : layers_) {
    x = layer->forward(x);
    stages.push_back(x);
  }
  return stages;
}

FpnImpl::FpnImpl(const std::vector<int64_t>& in_channels, int64_t out_channels) {
  for (size_t i = 0; i < in_channels.size(); ++i) {
    const std::string level = std::to_string(i + 2);
    lateral_.push_back(register_module("fpn_lateral" + level,
                                       Conv(in_channels[i], out_channels, 1, 1, true)));
    output_.push_back(register_module("fpn_output" + level,
                                      Conv(out_channels, out_channels, 3, 1, true)));
  }
}

std::vector<torch::Tensor> FpnImpl::forward(const std::vector<torch::Tensor>& features) {
  const size_t n = features.size();
  std::vector<torch::Tensor> outputs(kNumLevels);
  torch::Tensor top = lateral_[n - 1]->forward(features[n - 1]);
  outputs[n - 1] = output_[n - 1]->forward(top);
  for (int i = static_cast<int>(n) - 2; i >= 0; --i) {
    const torch::Tensor lateral = lateral_[i]->forward(features[i]);
    top = lateral + torch::upsample_nearest2d(top, {lateral.size(2), lateral.size(3)});
    outputs[i] = output_[i]->forward(top);
  }
  // The levels above the inputs (P6, and P5 too when cut after res4) for the
  // largest anchors (detectron2 LastLevelMaxPool).
  for (size_t i = n; i < kNumLevels; ++i) outputs[i] = torch::max_pool2d(outputs[i - 1], 1, 2, 0);
  return outputs;
}

BackboneImpl::BackboneImpl(const BackboneConfig& config) {
  resnet_ = register_module("resnet", Resnet(config));
  fpn_ = register_module("fpn", Fpn(resnet_->stage_channels(), config.fpn_channels));
}

std::vector<torch::Tensor> BackboneImpl::forward(const torch::Tensor& images) {
  return fpn_->forward(resnet_->forward(images));
}

}  // namespace keylift::network
