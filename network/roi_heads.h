// The RoI heads of the keylift network (paper §3, Fig. 2), each on RoIAlign
// features of the FPN (network/ops.h):
//   BoxHead            7x7 -> FC -> FC -> class logits [K, 2] (background, car)
//                      and box deltas [K, 4] (BoxCoder weights 10, 10, 5, 5);
//   KeypointHead       14x14 -> stacked 3x3 convs -> 2x2 max pool -> FC ->
//                      keypoints [K, 14, 2] normalised to the RoI ((u - x1) / w,
//                      (v - y1) / h), visibility logits [K, 14], log sigma [K, 14]
//                      (per-keypoint uncertainty, RoI-normalised units); from the
//                      same FC features 72 orientation logits [K, 72] (bins of
//                      5 degrees of alpha, bin i centred at (i + 1/2) * 5 deg in
//                      [0, 360), the convention of OrientationPrior::FromBins);
//   DimsHead           14x14 -> 3x3 convs -> pool -> FC -> log-space dimension
//                      offsets per class [K, C, 3] (log(D / mu_class), D = (h, w, l))
//                      and geometric-class logits [K, C]. With
//                      roi.dims_geometry, the RoI's geometry in the camera
//                      (RoiGeometry, [K, 5]) enters the FC through a small MLP
//                      whose last layer starts at zero, so a network given the
//                      input starts as the one without it.
#pragma once

#include <torch/torch.h>

#include "network/config.h"

namespace keylift::network {

class BoxHeadImpl : public torch::nn::Module {
 public:
  BoxHeadImpl(const RoiConfig& config, int64_t in_channels);
  // pooled [K, C, 7, 7] -> {class logits [K, 2], deltas [K, 4]}
  std::pair<torch::Tensor, torch::Tensor> forward(const torch::Tensor& pooled);

 private:
  torch::nn::Linear fc1_{nullptr}, fc2_{nullptr}, classes_{nullptr}, deltas_{nullptr};
};
TORCH_MODULE(BoxHead);

struct KeypointHeadOutput {
  torch::Tensor keypoints;          // [K, 14, 2] RoI-normalised
  torch::Tensor visibility_logits;  // [K, 14]
  torch::Tensor log_sigma;          // [K, 14]
  torch::Tensor orientation_logits; // [K, 72]
};

class KeypointHeadImpl : public torch::nn::Module {
 public:
  KeypointHeadImpl(const RoiConfig& config, int64_t in_channels);
  KeypointHeadOutput forward(const torch::Tensor& pooled);  // [K, C, 14, 14]

 private:
  torch::nn::Sequential convs_{nullptr};
  torch::nn::Linear fc_{nullptr}, keypoints_{nullptr}, visibility_{nullptr}, log_sigma_{nullptr},
      orientation_{nullptr};
};
TORCH_MODULE(KeypointHead);

class DimsHeadImpl : public torch::nn::Module {
 public:
  DimsHeadImpl(const RoiConfig& config, int64_t in_channels, int64_t num_classes);
  // pooled [K, C, 14, 14] -> {log offsets [K, classes, 3], class logits [K, classes]};
  // geometry [K, kRoiGeometrySize] (RoiGeometry) when the config has dims_geometry,
  // else undefined.
  std::pair<torch::Tensor, torch::Tensor> forward(const torch::Tensor& pooled,
                                                  const torch::Tensor& geometry = {});

 private:
  int64_t num_classes_;
  torch::nn::Sequential convs_{nullptr};
  torch::nn::Sequential geometry_{nullptr};  // dims_geometry only
  torch::nn::Linear fc_{nullptr}, offsets_{nullptr}, classes_{nullptr};
};
TORCH_MODULE(DimsHead);

constexpr int64_t kRoiGeometrySize = 5;

// The geometry of RoIs [K, 4] (x1, y1, x2, y2, network pixels) in the camera
// of their image: fx, fy, cx, cy [K, 4] of P2 in network pixels. Per RoI:
//   log(box width / box height)            (RoIAlign's square grid drops it)
//   log(box height / fy) + 2.5             (angular height; 0 for a 1.5 m tall
//                                           car at 18 m)
//   5 (y2 - cy) / fy, 5 (y1 - cy) / fy     (rays of the bottom and the top: the
//                                           ground below a camera at a known
//                                           height gives the distance)
//   ((x1 + x2) / 2 - cx) / fx              (ray of the centre)
// [K, kRoiGeometrySize], no gradient.
torch::Tensor RoiGeometry(const torch::Tensor& boxes, const torch::Tensor& intrinsics);

}  // namespace keylift::network
