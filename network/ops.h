// Detection operators that libtorch lacks (torchvision's are not in Debian's
// libtorch): RoIAlign, greedy NMS, box IoU, the box coder, the IoU matcher
// and the positive/negative sampler.
//
// Boxes are [N, 4] float tensors (x1, y1, x2, y2) in pixels of the network
// input, continuous coordinates (pixel i covers [i, i + 1)).
//
// RoIAlign is Mask R-CNN's with aligned = true (torchvision's
// roi_align(..., aligned=True)): a box is shifted by half a pixel, each output
// bin averages sampling_ratio^2 bilinear samples at the sub-bin centres. It is
// built on grid_sample, so its gradient w.r.t. the features is autograd's.
// Inside the feature map it equals torchvision's; samples farther than half a
// pixel outside are clamped to the border (torchvision gives 0 beyond one
// pixel), which suits truncated cars.
#pragma once

#include <vector>

#include <torch/torch.h>

namespace keylift::network {

// features [B, C, H, W]; boxes [K, 4] in input pixels; batch_index [K] int64;
// spatial_scale = 1 / stride. Returns [K, C, output_size, output_size].
torch::Tensor RoiAlign(const torch::Tensor& features,
                       const torch::Tensor& boxes,
                       const torch::Tensor& batch_index,
                       double spatial_scale,
                       int64_t output_size,
                       int64_t sampling_ratio);

// FPN level of each box (2..5), Mask R-CNN eq. 1: floor(4 + log2(sqrt(wh) / 224)).
torch::Tensor FpnLevels(const torch::Tensor& boxes);

// RoIAlign over P2..P5 ({features[0..3]}, strides 4..32), each box on its level.
torch::Tensor MultiLevelRoiAlign(const std::vector<torch::Tensor>& features,
                                 const torch::Tensor& boxes,
                                 const torch::Tensor& batch_index,
                                 int64_t output_size,
                                 int64_t sampling_ratio);

// [N, M] IoU of two box sets (0 for empty boxes).
torch::Tensor BoxIou(const torch::Tensor& a, const torch::Tensor& b);

// Greedy NMS: indices (int64) of the kept boxes by decreasing score; a box is
// dropped when its IoU with a kept higher-scored box is > iou_threshold.
// Equal scores keep the lower index first. CPU or any device (runs on CPU).
torch::Tensor Nms(const torch::Tensor& boxes, const torch::Tensor& scores, double iou_threshold);

// NMS independently per group (groups [N] int64), same output order rule.
torch::Tensor BatchedNms(const torch::Tensor& boxes,
                         const torch::Tensor& scores,
                         const torch::Tensor& groups,
                         double iou_threshold);

// Faster R-CNN box parametrisation (dx, dy, dw, dh) with weights.
struct BoxCoder {
  double wx = 1.0, wy = 1.0, ww = 1.0, wh = 1.0;
  torch::Tensor Encode(const torch::Tensor& reference, const torch::Tensor& target) const;
  torch::Tensor Decode(const torch::Tensor& reference, const torch::Tensor& deltas) const;
};

// Clips boxes to [0, width] x [0, height].
torch::Tensor ClipBoxes(const torch::Tensor& boxes, int64_t width, int64_t height);

// For each of M candidates, the index of its best ground truth (of N) and a
// label: 1 (IoU >= fg), 0 (< bg), -1 (in between, ignored). With
// allow_low_quality, each ground truth's best candidates are positive too.
// iou [N, M]; returns {matched_index [M], labels [M]} (int64).
std::pair<torch::Tensor, torch::Tensor> MatchBoxes(const torch::Tensor& iou,
                                                   double fg_iou,
                                                   double bg_iou,
                                                   bool allow_low_quality);

// Random subset of positives (label 1, at most batch * fraction) and negatives
// (label 0) filling the batch; uses torch's global generator (seeded by the
// trainer). Returns {positive indices, negative indices}.
std::pair<torch::Tensor, torch::Tensor> SampleLabels(const torch::Tensor& labels,
                                                     int64_t batch_size,
                                                     double positive_fraction);

}  // namespace keylift::network
