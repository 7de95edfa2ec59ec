// The backbone of the keylift network: a ResNet (18/34/50/101, channel width
// multiplier, GroupNorm / BatchNorm / frozen BatchNorm / no normalisation;
// the stride of a downsampling bottleneck on its 3x3 as torchvision or on its
// first 1x1 as the original MSRA ResNet) and a feature pyramid (FPN, Lin et
// al. 2017) on its stages C2..C5 (or C2..C4 when cut after res4), plus the
// coarser levels by max pooling, always five: P2..P6 for the RPN.
//
// Module names follow torchvision's resnet (conv1, bn1, layer1.0.conv1, ...,
// layer1.0.downsample.0) so that a torchvision state_dict loads by name
// (LoadTorchvisionWeights, network/model_file.h); Keras' ResNet50 loads
// through ImportKerasResnet50 (network/keras_resnet.h).
//
// Shapes:
//   input  [B, 3, H, W] float, normalised as the model's PreprocessConfig
//          says (NormaliseImages; H, W multiples of 32);
//   Resnet::forward -> {C2, C3, C4[, C5]} with strides 4, 8, 16[, 32];
//   Fpn::forward    -> {P2, P3, P4, P5, P6}, each [B, fpn_channels, H/s, W/s],
//                      s = 4, 8, 16, 32, 64.
#pragma once

#include <vector>

#include <torch/torch.h>

#include "network/config.h"

namespace keylift::network {

// A normalisation layer for `channels` as the config says (GroupNorm with
// the largest group count <= norm_groups that divides channels).
torch::nn::AnyModule MakeNorm(const BackboneConfig& config, int64_t channels);

// BatchNorm with its statistics and affine as constants (buffers, not
// parameters): y = (x - running_mean) / sqrt(running_var + eps) * weight +
// bias, the same in training and evaluation (detectron2's FrozenBatchNorm2d).
// A convolution's bias folded in is running_mean -= bias.
class FrozenBatchNorm2dImpl : public torch::nn::Module {
 public:
  FrozenBatchNorm2dImpl(int64_t channels, double eps);
  // [B, C, H, W] -> [B, C, H, W].
  torch::Tensor forward(const torch::Tensor& x);

 private:
  double eps_;
  torch::Tensor weight_, bias_, running_mean_, running_var_;
};
TORCH_MODULE(FrozenBatchNorm2d);

class ResidualBlockImpl : public torch::nn::Module {
 public:
  // Basic block (2 convs 3x3) when bottleneck is false, else 1x1-3x3-1x1 with
  // the stride on the 3x3 (config.variant "torchvision", ResNet v1.5) or on
  // the first 1x1 ("msra").
  ResidualBlockImpl(const BackboneConfig& config,
                    int64_t in_channels,
                    int64_t planes,
                    int64_t stride,
                    bool bottleneck);
  torch::Tensor forward(const torch::Tensor& x);
  int64_t out_channels() const { return out_channels_; }

 private:
  bool bottleneck_;
  int64_t out_channels_;
  torch::nn::Conv2d conv1_{nullptr}, conv2_{nullptr}, conv3_{nullptr};
  torch::nn::AnyModule bn1_, bn2_, bn3_;
  torch::nn::Sequential downsample_{nullptr};
};
TORCH_MODULE(ResidualBlock);

class ResnetImpl : public torch::nn::Module {
 public:
  explicit ResnetImpl(const BackboneConfig& config);
  // [B, 3, H, W] -> {C2, ..., C<last_stage>}. The weights of the stages
  // below config.freeze_at do not require gradients.
  std::vector<torch::Tensor> forward(const torch::Tensor& images);
  // Channels of C2..C<last_stage>.
  const std::vector<int64_t>& stage_channels() const { return stage_channels_; }

 private:
  torch::nn::Conv2d conv1_{nullptr};
  torch::nn::AnyModule bn1_;
  std::vector<torch::nn::Sequential> layers_;
  std::vector<int64_t> stage_channels_;
};
TORCH_MODULE(Resnet);

class FpnImpl : public torch::nn::Module {
 public:
  // One lateral and output convolution per input level; the levels above
  // them up to P6 by stride-2 max pooling of the last.
  FpnImpl(const std::vector<int64_t>& in_channels, int64_t out_channels);
  // {C2..C4 or C2..C5} -> {P2..P6}.
  std::vector<torch::Tensor> forward(const std::vector<torch::Tensor>& features);

 private:
  std::vector<torch::nn::Conv2d> lateral_;
  std::vector<torch::nn::Conv2d> output_;
};
TORCH_MODULE(Fpn);

class BackboneImpl : public torch::nn::Module {
 public:
  explicit BackboneImpl(const BackboneConfig& config);
  // [B, 3, H, W] -> {P2..P6}.
  std::vector<torch::Tensor> forward(const torch::Tensor& images);
  Resnet resnet() const { return resnet_; }

 private:
  Resnet resnet_{nullptr};
  Fpn fpn_{nullptr};
};
TORCH_MODULE(Backbone);

}  // namespace keylift::network
