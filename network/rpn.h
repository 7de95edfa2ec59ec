// The region proposal network (Faster R-CNN / FPN): anchors of one size per
// level P2..P6 and three aspect ratios (paper §4: five scales x three ratios),
// a shared 3x3 conv head, objectness + box deltas, proposals by top-k + NMS,
// and its training loss (IoU matching 0.7 / 0.3, 256 anchors per image 1:1,
// binary cross-entropy + smooth L1).
#pragma once

#include <vector>

#include <torch/torch.h>

#include "network/config.h"

namespace keylift::network {

// Anchors of one level, [H * W * A, 4], ordered (y, x, ratio).
torch::Tensor LevelAnchors(int64_t height,
                           int64_t width,
                           int64_t stride,
                           double size,
                           const std::vector<double>& aspect_ratios,
                           const torch::TensorOptions& options);

class RpnImpl : public torch::nn::Module {
 public:
  RpnImpl(const RpnConfig& config, int64_t in_channels);

  struct Output {
    std::vector<torch::Tensor> proposals;  // per image [P, 4], detached, input pixels
    torch::Tensor loss_class;              // scalar (training with ground truth)
    torch::Tensor loss_box;
  };
  // features {P2..P6} [B, C, H/s, W/s]; gt_boxes per image [G, 4] (null: no loss).
  Output forward(const std::vector<torch::Tensor>& features,
                 int64_t image_height,
                 int64_t image_width,
                 const std::vector<torch::Tensor>* gt_boxes);

 private:
  RpnConfig config_;
  torch::nn::Conv2d conv_{nullptr}, objectness_{nullptr}, deltas_{nullptr};
};
TORCH_MODULE(Rpn);

}  // namespace keylift::network
