// KeyliftNet: the meta-architecture that wires the parts of the paper's
// multi-head network (Fig. 2) — backbone + FPN (backbone.h), RPN (rpn.h),
// RoIAlign (ops.h), box / keypoint-orientation / dims-class heads
// (roi_heads.h) — and computes its training losses, including the
// reprojection consistency loss on the pose lifted from its own predictions
// (lift.h, consistency_loss.h).
//
// Pixels are those of the network input (config.input_width x input_height);
// callers resize images and scale P2 (network/data.h).
#pragma once

#include <map>
#include <set>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <torch/torch.h>

#include "network/backbone.h"
#include "network/config.h"
#include "network/data.h"
#include "network/roi_heads.h"
#include "network/rpn.h"
#include "solver/cad_template.h"

namespace keylift::network {

// Ground truth of one image (cars only), network-input pixels.
struct ImageTargets {
  torch::Tensor boxes;      // [G, 4] float (x1, y1, x2, y2)
  torch::Tensor keypoints;  // [G, 14, 2] float (u, v)
  torch::Tensor visible;    // [G, 14] bool
  torch::Tensor dims;       // [G, 3] float (h, w, l), metres
  torch::Tensor alpha;      // [G] float, rad
  torch::Tensor geo_class;  // [G] int64, template id
  Eigen::Matrix<double, 3, 4> projection = Eigen::Matrix<double, 3, 4>::Zero();  // P2
};

// What the network says about one image's detections (network-input pixels).
struct NetworkDetections {
  torch::Tensor boxes;           // [D, 4]
  torch::Tensor scores;          // [D] car probability of the box head
  torch::Tensor keypoints;       // [D, 14, 2] pixels
  torch::Tensor visibility;      // [D, 14] probability
  torch::Tensor keypoint_sigma;  // [D, 14] pixels
  torch::Tensor orientation;     // [D, 72] probabilities
  torch::Tensor class_probs;     // [D, C]
  torch::Tensor dims;            // [D, 3] (h, w, l) of the most likely class
  torch::Tensor dims_per_class;  // [D, C, 3] (h, w, l) of every class
};

class KeyliftNetImpl : public torch::nn::Module {
 public:
  // templates: the CAD template table (mean dims, keypoints), one per class.
  KeyliftNetImpl(const NetworkConfig& config, const std::vector<CadTemplate>& templates);

  // images [B, 3, H, W] normalised (NormaliseImages); one target per image.
  // enabled: the loss groups of the current stage (rpn, box, keypoint,
  // orientation, dims, consistency). Returns weighted loss terms by name
  // (rpn_class, rpn_box, box_class, box_regression, keypoint, visibility,
  // keypoint_nll, orientation, dims, geo_class, consistency).
  // `weights` are the loss weights to use (the trainer's, which may differ
  // from those stored with the network); the 3-argument form uses config().loss.
  std::map<std::string, torch::Tensor> Losses(const torch::Tensor& images,
                                              const std::vector<ImageTargets>& targets,
                                              const std::set<std::string>& enabled,
                                              const LossConfig& weights);
  std::map<std::string, torch::Tensor> Losses(const torch::Tensor& images,
                                              const std::vector<ImageTargets>& targets,
                                              const std::set<std::string>& enabled) {
    return Losses(images, targets, enabled, config_.loss);
  }

  // Inference (call eval() first). One entry per image. `projections`: P2 of
  // each image in network pixels (ScaleProjection), needed when the config has
  // roi.dims_geometry (std::invalid_argument without), else unused. With
  // `stage_ms`, the wall time of {backbone + FPN, RPN + NMS, RoIAlign + heads}
  // is written to stage_ms[0..2] (milliseconds). With `flip_average`, the
  // keypoint and dims heads also run on the mirrored images at the mirrored
  // boxes, and their outputs, mapped back, are averaged with the first pass's
  // (boxes and scores are the first pass's; the network takes about 1.5x the time).
  std::vector<NetworkDetections> Detect(const torch::Tensor& images,
                                        const std::vector<Eigen::Matrix<double, 3, 4>>& projections = {},
                                        double* stage_ms = nullptr,
                                        bool flip_average = false);

  const NetworkConfig& config() const { return config_; }
  const std::vector<CadTemplate>& templates() const { return templates_; }
  // Replaces the template table (keypoints and mean dims of each class, the
  // buffers included) with `templates`, one per geometric class; throws
  // std::invalid_argument for another count. The weights stay: the dims head's
  // offsets are then relative to the new mean dims.
  void SetTemplates(const std::vector<CadTemplate>& templates);
  Backbone backbone() const { return backbone_; }

 private:
  // The dims head's geometry input [K, kRoiGeometrySize] (RoiGeometry) of the
  // head RoIs `boxes` [K, 4] (x1, y1, x2, y2, network pixels), image by image
  // in order (batch_index[b]: image b's RoIs), with projections[b] image b's
  // P2 in network pixels; undefined without roi.dims_geometry.
  torch::Tensor HeadGeometry(const torch::Tensor& boxes, const std::vector<torch::Tensor>& batch_index,
                             const std::vector<Eigen::Matrix<double, 3, 4>>& projections) const;
  torch::Tensor DimsFromOffsets(const torch::Tensor& offsets, const torch::Tensor& classes) const;

  NetworkConfig config_;
  std::vector<CadTemplate> templates_;
  Backbone backbone_{nullptr};
  Rpn rpn_{nullptr};
  BoxHead box_head_{nullptr};
  KeypointHead keypoint_head_{nullptr};
  DimsHead dims_head_{nullptr};
  torch::Tensor mean_dims_;           // [C, 3] buffer
  torch::Tensor template_keypoints_;  // [C, 14, 3] buffer
};
TORCH_MODULE(KeyliftNet);

// The ground truth of a sample (network/data.h) as tensors on `device`.
ImageTargets MakeImageTargets(const TrainingSample& sample, const torch::Device& device);

// The samples' images as one normalised batch [B, 3, H, W] on `device`.
torch::Tensor MakeImageBatch(const std::vector<TrainingSample>& samples,
                             const PreprocessConfig& preprocess,
                             const torch::Device& device);

// BGR 8-bit pixels [B, H, W, 3] uint8 (OpenCV's order) -> the network's input
// [B, 3, H, W] float: channels in preprocess.channel_order, then
// (pixel / divisor - mean[c]) / std[c]. The model's config holds `preprocess`;
// pass that one.
torch::Tensor NormaliseImages(const torch::Tensor& bgr_uint8, const PreprocessConfig& preprocess);

}  // namespace keylift::network
