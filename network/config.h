// NetworkConfig: every size, threshold, loss weight and training setting of
// the keylift network in one struct tree, with in-class defaults, read from and
// written to JSON in one place (config.cc). A copy is saved in every run folder
// (RUN_DIR/config.json) and inside every model file.
//
// The defaults are the shipped small configuration, sized for training on two
// CPU cores (docs/NETWORK.md); the paper's setting is
//   {"backbone": {"depth": 101, "width": 1.0, "fpn_channels": 256},
//    "roi": {"batch_size_per_image": 256, ...}}.
//
// Example:
//   keylift::network::NetworkConfig config =
//       keylift::network::ReadConfigFile("tiny.json");   // missing keys keep defaults
//   config.Check();
//   keylift::network::WriteConfigFile(run_dir + "/config.json", config);
//
// No torch in this header: apps and tests include it freely.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace keylift::network {

struct BackboneConfig {
  int depth = 18;          // ResNet 18, 34, 50 or 101
  double width = 0.5;      // channel multiplier (1.0 = torchvision's ResNet)
  // "group" (GroupNorm), "batch" (BatchNorm2d), "frozen_batch" (BatchNorm's
  // statistics and affine held as constants, detectron2's FrozenBatchNorm2d:
  // for imported ImageNet weights) or "none".
  std::string norm = "group";
  int norm_groups = 8;     // GroupNorm groups (reduced to a divisor of the channels)
  int fpn_channels = 64;   // FPN output channels (paper / detectron2: 256)
  double norm_eps = 1e-5;  // BatchNorm epsilon (Keras' ResNet50: 1e-3)
  // Where a downsampling bottleneck strides: "torchvision" on its 3x3 (ResNet
  // v1.5), "msra" on its first 1x1 (the original ResNet, Keras' ResNet50).
  std::string variant = "torchvision";
  // Stages whose weights do not train (detectron2's FREEZE_AT): 0 none, 1 the
  // stem (conv1), k >= 2 the stem and res2..res<k>.
  int freeze_at = 0;
  // The last ResNet stage built: 5 (C2..C5 feed the FPN) or 4 (cut after
  // res4: C2..C4 feed it, and the coarser levels come from max pooling).
  int last_stage = 5;
};

// How an 8-bit image becomes the network's input, part of the model so that
// nothing else guesses it: channels in `channel_order` ("rgb" or "bgr"), then
// (pixel / divisor - mean[c]) / std[c]. The defaults are torchvision's
// ImageNet convention; Keras' ResNet50 weights need bgr, divisor 1, mean
// (103.939, 116.779, 123.68), std (1, 1, 1).
struct PreprocessConfig {
  std::string channel_order = "rgb";
  double divisor = 255.0;
  std::vector<double> mean = {0.485, 0.456, 0.406};
  std::vector<double> std = {0.229, 0.224, 0.225};
};

struct RpnConfig {
  // One anchor size per FPN level P2..P6 (pixels of the network input) and
  // the aspect ratios h/w: five scales x three ratios (paper §4).
  std::vector<double> anchor_sizes = {16, 32, 64, 128, 256};
  std::vector<double> aspect_ratios = {0.5, 1.0, 2.0};
  int head_channels = 0;           // 0: the FPN channels
  int pre_nms_topk_train = 1000;   // per level
  int post_nms_topk_train = 300;   // per image
  int pre_nms_topk_test = 500;
  int post_nms_topk_test = 100;
  double nms_threshold = 0.7;
  double min_box_size = 2.0;       // px
  int batch_size_per_image = 256;  // sampled anchors for the loss
  double positive_fraction = 0.5;
  double fg_iou = 0.7;
  double bg_iou = 0.3;
};

struct RoiConfig {
  int batch_size_per_image = 128;  // sampled RoIs (paper: 256)
  double positive_fraction = 0.25; // paper: 1:3 positives to negatives
  double fg_iou = 0.5;
  int box_pool = 7;                // RoIAlign output of the box head
  int box_fc = 256;
  int head_pool = 14;              // RoIAlign output of the keypoint and dims heads
  int sampling_ratio = 2;          // RoIAlign samples per bin side
  int keypoint_convs = 4;          // 3x3 convs of the keypoint/orientation head
  int keypoint_channels = 64;
  int keypoint_fc = 512;
  int dims_convs = 2;              // 3x3 convs of the dimension/class head
  int dims_channels = 64;
  int dims_fc = 256;
  // The dims head also sees each RoI's geometry in the camera (DimsHead): the
  // box's aspect ratio, which RoIAlign's square grid discards, its angular
  // height and the rays of its top, bottom and centre. Off in models trained
  // before it; a model with it needs the camera at inference.
  bool dims_geometry = false;
  int max_head_rois_per_image = 32;  // positive RoIs the keypoint/dims heads train on
  double score_threshold = 0.05;   // inference
  double nms_threshold = 0.5;      // inference, per image
  int detections_per_image = 50;
};

// Loss weights (paper §3: equal weights) and their shapes.
struct LossConfig {
  double rpn_class = 1.0;
  double rpn_box = 1.0;
  double box_class = 1.0;
  double box_regression = 1.0;
  double keypoint = 1.0;          // smooth L1 on visible keypoints (RoI-normalised units)
  double keypoint_beta = 0.02;    // smooth-L1 transition, RoI fraction
  double visibility = 1.0;
  double keypoint_nll = 0.1;      // Gaussian NLL of the per-keypoint sigma (coordinates detached)
  double orientation = 1.0;       // 72-bin cross-entropy
  double dims = 1.0;              // smooth L1 of log(D_gt / mu_class) - prediction
  double geo_class = 1.0;
  double consistency = 1.0;       // reprojection consistency (solver residuals), smooth L1
  double consistency_beta = 1.0;  // px
  // Scale on the gradient the consistency loss sends into the dimension head
  // (1: the paper, every head; 0: dims learn from their own loss only). The
  // loss value is unchanged. With 1, the pixel-sized consistency gradient
  // outweighs the dims loss and pulls dims off their targets (models/README.md).
  double consistency_dims_grad = 1.0;
  // Weight of the 2D-box residuals inside the consistency loss (1: the paper;
  // 0: keypoints only; in between, the box residuals are whitened by
  // 1 / sqrt(weight) px, so the weight scales their quadratic part). The box term compares the tight 2D box with the
  // projected 3D box corners, which stick out of a car's silhouette: at the
  // true pose it is not zero, and it teaches the keypoint head to shorten the
  // vertical pairs so that the lift lands farther away (models/README.md).
  double consistency_box_weight = 1.0;
  // The pose the consistency loss scores: "pair", the paper's lift from the
  // tallest visible vertical pair (DifferentiableLift), or "fit", that lift
  // refitted to every visible keypoint (DifferentiableLiftFit: 5 rounds,
  // each keypoint at its predicted sigma, Huber at 0.5 sigmas, as the
  // detector's lift fit without the box sides), so that the loss trains the
  // heads through the pose the detector reports.
  std::string consistency_lift = "pair";
};

// A training stage: `iterations` steps with the losses named (the rest off).
// Loss names: rpn, box, keypoint, orientation, dims, consistency.
struct StageConfig {
  std::string name;
  int iterations = 0;
  std::vector<std::string> losses;
  double learning_rate = 0.0;  // Adam's learning rate in this stage; 0: train.learning_rate
  double consistency_dims_grad = -1.0;   // loss.consistency_dims_grad in this stage; -1: the loss's
  double consistency_box_weight = -1.0;  // loss.consistency_box_weight in this stage; -1: the loss's
};

// Photometric augmentation of training images (the labels do not change):
// with `probability`, each image gets a random brightness offset, contrast and
// saturation factor, then with their own probabilities a Gaussian blur, pixel
// noise and a JPEG round trip. Real cameras differ from the renderer in all of
// these. Off (probability 0) in models trained before it.
struct PhotometricConfig {
  double probability = 0.0;
  double brightness = 0.0;    // offset uniform in [-b, b], 8-bit levels
  double contrast = 0.0;      // factor uniform in [1 - c, 1 + c] about the image mean
  double saturation = 0.0;    // factor uniform in [1 - s, 1 + s] about the grey value
  double blur_probability = 0.0;
  double blur_sigma = 1.0;    // px, uniform in [0.3, blur_sigma]
  double noise_probability = 0.0;
  double noise_sigma = 4.0;   // 8-bit levels, uniform in [0, noise_sigma]
  double jpeg_probability = 0.0;
  int jpeg_quality_min = 40;  // quality uniform in [jpeg_quality_min, 95]
};

struct TrainConfig {
  int images_per_batch = 2;       // per micro-batch
  // Gradient accumulation: each optimizer step averages the losses of
  // micro_batches × world size micro-batches (docs/SCALE.md), so one process
  // with micro_batches = N computes the step of N processes with 1.
  int micro_batches = 1;
  double learning_rate = 1e-4;    // Adam
  double weight_decay = 1e-3;
  double grad_clip_norm = 10.0;   // 0: off
  uint64_t seed = 1;
  std::vector<StageConfig> stages = {
      {"detect2d", 2000, {"rpn", "box"}},
      {"keypoints", 3000, {"rpn", "box", "keypoint", "orientation", "dims"}},
      {"consistency", 5000, {"rpn", "box", "keypoint", "orientation", "dims", "consistency"}},
  };
  int log_every = 10;
  int checkpoint_every = 200;
  int val_every = 1000;         // with --val
  int val_frames = 100;         // frames of --val evaluated each time (0: all)
  // Scenes drawn on the fly by the synth library (keylift train --synth).
  uint64_t synth_seed = 1000;   // frame i of the stream is FrameSeed(synth_seed, i)
  double flip_probability = 0.5;  // horizontal flip augmentation
  PhotometricConfig photometric;
  int TotalIterations() const;
};

struct NetworkConfig {
  int input_width = 640;   // network input (images are resized, P2 scaled)
  int input_height = 192;
  int num_geo_classes = 5;  // CAD templates
  PreprocessConfig preprocess;
  BackboneConfig backbone;
  RpnConfig rpn;
  RoiConfig roi;
  LossConfig loss;
  TrainConfig train;
  // Throws std::invalid_argument naming the field and value.
  void Check() const;
};

// JSON I/O. Missing keys keep their defaults; an unknown key, a wrong type or
// a bad value is an error naming the file and the key (std::runtime_error).
NetworkConfig ParseConfigJson(const std::string& text, const std::string& path);
NetworkConfig ReadConfigFile(const std::string& path);
std::string ConfigToJson(const NetworkConfig& config);  // pretty, 2 spaces
void WriteConfigFile(const std::string& path, const NetworkConfig& config);  // atomic

}  // namespace keylift::network
