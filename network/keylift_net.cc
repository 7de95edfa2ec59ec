#include "network/keylift_net.h"

#include <chrono>
#include <cmath>
#include <stdexcept>

#include "network/consistency_loss.h"
#include "network/lift.h"
#include "network/ops.h"
#include "solver/object_observation.h"
#include "solver/residuals.h"

namespace keylift::network {
namespace {

const BoxCoder kRoiCoder{10.0, 10.0, 5.0, 5.0};

torch::Tensor Zero(const torch::Tensor& like) { return like.sum() * 0.0; }

}  // namespace

torch::Tensor NormaliseImages(const torch::Tensor& bgr_uint8, const PreprocessConfig& preprocess) {
  TORCH_CHECK(bgr_uint8.dim() == 4 && bgr_uint8.size(3) == 3, "NormaliseImages: need [B, H, W, 3]");
  TORCH_CHECK(preprocess.mean.size() == 3 && preprocess.std.size() == 3,
              "NormaliseImages: preprocess.mean and .std need 3 values");
  const torch::Tensor ordered = preprocess.channel_order == "rgb" ? bgr_uint8.flip({3}) : bgr_uint8;
  const torch::Tensor x = ordered.permute({0, 3, 1, 2}).to(torch::kFloat) / preprocess.divisor;
  auto per_channel = [&](const std::vector<double>& v) {
    return torch::tensor({static_cast<float>(v[0]), static_cast<float>(v[1]), static_cast<float>(v[2])})
        .view({1, 3, 1, 1})
        .to(x.device());
  };
  return ((x - per_channel(preprocess.mean)) / per_channel(preprocess.std)).contiguous();
}

ImageTargets MakeImageTargets(const TrainingSample& sample, const torch::Device& device) {
  const int64_t g = static_cast<int64_t>(sample.cars.size());
  std::vector<float> boxes, keypoints, dims, alpha;
  std::vector<uint8_t> visible;
  std::vector<int64_t> classes;
  for (const TrainingObject& car : sample.cars) {
    for (int s = 0; s < 4; ++s) boxes.push_back(static_cast<float>(car.box2d(s)));
    for (int j = 0; j < kNumKeypoints; ++j) {
      keypoints.push_back(static_cast<float>(car.uv_in_image[j].x()));
      keypoints.push_back(static_cast<float>(car.uv_in_image[j].y()));
      visible.push_back(car.visible[j] ? 1 : 0);
    }
    dims.insert(dims.end(), {static_cast<float>(car.dims.h), static_cast<float>(car.dims.w),
                             static_cast<float>(car.dims.l)});
    alpha.push_back(static_cast<float>(car.alpha));
    classes.push_back(car.template_id);
  }
  ImageTargets t;
  t.boxes = torch::tensor(boxes, torch::kFloat).view({g, 4}).to(device);
  t.keypoints = torch::tensor(keypoints, torch::kFloat).view({g, kNumKeypoints, 2}).to(device);
  t.visible = torch::tensor(visible, torch::kUInt8).view({g, kNumKeypoints}).to(torch::kBool).to(device);
  t.dims = torch::tensor(dims, torch::kFloat).view({g, 3}).to(device);
  t.alpha = torch::tensor(alpha, torch::kFloat).view({g}).to(device);
  t.geo_class = torch::tensor(classes, torch::kLong).view({g}).to(device);
  t.projection = sample.projection;
  return t;
}

torch::Tensor MakeImageBatch(const std::vector<TrainingSample>& samples,
                             const PreprocessConfig& preprocess,
                             const torch::Device& device) {
  std::vector<torch::Tensor> images;
  for (const TrainingSample& s : samples) {
    images.push_back(torch::from_blob(s.image.data, {s.image.rows, s.image.cols, 3}, torch::kUInt8).clone());
  }
  return NormaliseImages(torch::stack(images).to(device), preprocess);
}

KeyliftNetImpl::KeyliftNetImpl(const NetworkConfig& config, const std::vector<CadTemplate>& templates)
    : config_(config), templates_(templates) {
  config_.Check();
  backbone_ = register_module("backbone", Backbone(config.backbone));
  const int64_t channels = config.backbone.fpn_channels;
  rpn_ = register_module("rpn", Rpn(config.rpn, channels));
  box_head_ = register_module("box_head", BoxHead(config.roi, channels));
  keypoint_head_ = register_module("keypoint_head", KeypointHead(config.roi, channels));
  dims_head_ = register_module("dims_head", DimsHead(config.roi, channels, config.num_geo_classes));
  const int64_t c = config.num_geo_classes;
  mean_dims_ = register_buffer("mean_dims", torch::zeros({c, 3}));
  template_keypoints_ = register_buffer("template_keypoints", torch::zeros({c, kNumKeypoints, 3}));
  SetTemplates(templates);  // throws when templates.size() != num_geo_classes
}

void KeyliftNetImpl::SetTemplates(const std::vector<CadTemplate>& templates) {
  if (static_cast<int>(templates.size()) != config_.num_geo_classes) {
    throw std::invalid_argument("KeyliftNet: " + std::to_string(templates.size()) +
                                " templates for num_geo_classes = " +
                                std::to_string(config_.num_geo_classes));
  }
  std::vector<float> mean, keypoints;
  for (const CadTemplate& t : templates) {
    mean.insert(mean.end(), {static_cast<float>(t.mean_dims.h), static_cast<float>(t.mean_dims.w),
                             static_cast<float>(t.mean_dims.l)});
    for (const Eigen::Vector3d& k : t.keypoints) {
      keypoints.insert(keypoints.end(), {static_cast<float>(k.x()), static_cast<float>(k.y()),
                                         static_cast<float>(k.z())});
    }
  }
  const int64_t c = config_.num_geo_classes;
  torch::NoGradGuard no_grad;
  mean_dims_.copy_(torch::tensor(mean).view({c, 3}));
  template_keypoints_.copy_(torch::tensor(keypoints).view({c, kNumKeypoints, 3}));
  templates_ = templates;
}

torch::Tensor KeyliftNetImpl::DimsFromOffsets(const torch::Tensor& offsets,
                                              const torch::Tensor& classes) const {
  const torch::Tensor picked =
      offsets.gather(1, classes.view({-1, 1, 1}).expand({offsets.size(0), 1, 3})).squeeze(1);
  return mean_dims_.index_select(0, classes) * torch::exp(picked.clamp(-2.0, 2.0));
}

std::map<std::string, torch::Tensor> KeyliftNetImpl::Losses(const torch::Tensor& images,
                                                            const std::vector<ImageTargets>& targets,
                                                            const std::set<std::string>& enabled,
                                                            const LossConfig& w) {
  const int64_t batch = images.size(0);
  TORCH_CHECK(static_cast<int64_t>(targets.size()) == batch, "Losses: one target per image");
  const int64_t height = images.size(2), width = images.size(3);
  const std::vector<torch::Tensor> features = backbone_->forward(images);
  std::vector<torch::Tensor> gt_boxes;
  for (const ImageTargets& t : targets) gt_boxes.push_back(t.boxes);
  RpnImpl::Output rpn = rpn_->forward(features, height, width, &gt_boxes);
  std::map<std::string, torch::Tensor> losses;
  if (enabled.count("rpn")) {
    losses["rpn_class"] = w.rpn_class * rpn.loss_class;
    losses["rpn_box"] = w.rpn_box * rpn.loss_box;
  }

  // RoI sampling: proposals plus the ground truth, matched at fg_iou.
  std::vector<torch::Tensor> rois, roi_batch, roi_labels, roi_matched;
  std::vector<torch::Tensor> head_rois, head_batch, head_matched;
  {
    torch::NoGradGuard no_grad;
    for (int64_t b = 0; b < batch; ++b) {
      const torch::Tensor candidates = torch::cat({rpn.proposals[b], gt_boxes[b]});
      torch::Tensor matched, labels;
      std::tie(matched, labels) = MatchBoxes(BoxIou(gt_boxes[b], candidates), config_.roi.fg_iou,
                                             config_.roi.fg_iou, false);
      if (gt_boxes[b].size(0) == 0) labels.zero_();
      const auto [pos, neg] =
          SampleLabels(labels, config_.roi.batch_size_per_image, config_.roi.positive_fraction);
      const torch::Tensor index = torch::cat({pos, neg});
      rois.push_back(candidates.index_select(0, index));
      roi_batch.push_back(torch::full({index.size(0)}, b, torch::kLong));
      roi_labels.push_back(torch::cat({torch::ones({pos.size(0)}, torch::kLong),
                                       torch::zeros({neg.size(0)}, torch::kLong)}));
      roi_matched.push_back(matched.index_select(0, index));
      const int64_t heads = std::min<int64_t>(pos.size(0), config_.roi.max_head_rois_per_image);
      head_rois.push_back(candidates.index_select(0, pos.narrow(0, 0, heads)));
      head_batch.push_back(torch::full({heads}, b, torch::kLong));
      head_matched.push_back(matched.index_select(0, pos.narrow(0, 0, heads)));
    }
  }
  if (enabled.count("box")) {
    const torch::Tensor all_rois = torch::cat(rois);
    const torch::Tensor labels = torch::cat(roi_labels).to(images.device());
    const torch::Tensor pooled =
        MultiLevelRoiAlign(features, all_rois, torch::cat(roi_batch), config_.roi.box_pool,
                           config_.roi.sampling_ratio);
    const auto [logits, deltas] = box_head_->forward(pooled);
    losses["box_class"] = w.box_class * torch::cross_entropy_loss(logits, labels);
    std::vector<torch::Tensor> goals, picked;
    int64_t offset = 0;
    for (int64_t b = 0; b < batch; ++b) {
      const int64_t n = rois[b].size(0);
      const torch::Tensor pos = (roi_labels[b] == 1).nonzero().flatten();
      if (pos.numel() > 0) {
        goals.push_back(kRoiCoder.Encode(rois[b].index_select(0, pos),
                                         gt_boxes[b].index_select(0, roi_matched[b].index_select(0, pos))));
        picked.push_back(deltas.narrow(0, offset, n).index_select(0, pos));
      }
      offset += n;
    }
    losses["box_regression"] =
        goals.empty() ? Zero(deltas)
                      : w.box_regression *
                            torch::smooth_l1_loss(torch::cat(picked), torch::cat(goals),
                                                  at::Reduction::Sum, 1.0 / 9.0) /
                            std::max<int64_t>(1, labels.size(0));
  }

  const bool want_heads = enabled.count("keypoint") || enabled.count("orientation") ||
                          enabled.count("dims") || enabled.count("consistency");
  if (!want_heads) return losses;
  const torch::Tensor boxes = torch::cat(head_rois);
  const int64_t k = boxes.size(0);
  if (k == 0) {
    // No positive RoI in the batch: the enabled head losses are 0.
    const torch::Tensor zero = Zero(images) + Zero(boxes);
    const std::vector<std::pair<const char*, const char*>> names = {
        {"keypoint", "keypoint"}, {"keypoint", "visibility"}, {"keypoint", "keypoint_nll"},
        {"orientation", "orientation"}, {"dims", "dims"}, {"dims", "geo_class"},
        {"consistency", "consistency"}};
    for (const auto& [group, name] : names) {
      if (enabled.count(group)) losses[name] = zero;
    }
    return losses;
  }
  const torch::Tensor batch_index = torch::cat(head_batch);
  // Ground truth of each head RoI.
  std::vector<torch::Tensor> gt_kp, gt_vis, gt_dims, gt_alpha, gt_class, gt_box;
  for (int64_t b = 0; b < batch; ++b) {
    const torch::Tensor& m = head_matched[b];
    gt_kp.push_back(targets[b].keypoints.index_select(0, m));
    gt_vis.push_back(targets[b].visible.index_select(0, m));
    gt_dims.push_back(targets[b].dims.index_select(0, m));
    gt_alpha.push_back(targets[b].alpha.index_select(0, m));
    gt_class.push_back(targets[b].geo_class.index_select(0, m));
    gt_box.push_back(gt_boxes[b].index_select(0, m));
  }
  const torch::Tensor keypoints = torch::cat(gt_kp);        // [K, 14, 2]
  const torch::Tensor visible = torch::cat(gt_vis);         // [K, 14]
  const torch::Tensor classes = torch::cat(gt_class);       // [K]
  const torch::Tensor pooled = MultiLevelRoiAlign(features, boxes, batch_index,
                                                  config_.roi.head_pool, config_.roi.sampling_ratio);
  const KeypointHeadOutput kp = keypoint_head_->forward(pooled);
  std::vector<Eigen::Matrix<double, 3, 4>> projections(batch);
  for (int64_t b = 0; b < batch; ++b) projections[b] = targets[b].projection;
  const auto [offsets, class_logits] = dims_head_->forward(pooled, HeadGeometry(boxes, head_batch, projections));

  const torch::Tensor origin = boxes.narrow(1, 0, 2).unsqueeze(1);                   // [K, 1, 2]
  const torch::Tensor size = (boxes.narrow(1, 2, 2) - boxes.narrow(1, 0, 2)).clamp_min(1.0).unsqueeze(1);
  const torch::Tensor target_norm = (keypoints - origin) / size;                     // [K, 14, 2]
  const torch::Tensor vis_float = visible.to(torch::kFloat);
  const double num_visible = std::max(1.0, vis_float.sum().item<double>());
  if (enabled.count("keypoint")) {
    const torch::Tensor per = torch::smooth_l1_loss(kp.keypoints, target_norm, at::Reduction::None,
                                                    w.keypoint_beta)
                                  .sum(2);
    losses["keypoint"] = w.keypoint * (per * vis_float).sum() / num_visible;
    losses["visibility"] =
        w.visibility * torch::binary_cross_entropy_with_logits(kp.visibility_logits, vis_float);
    // Gaussian NLL of the per-keypoint sigma, in units of the RoI's mean side.
    const torch::Tensor side = size.mean(2, true);                                   // [K, 1, 1]
    const torch::Tensor r = ((kp.keypoints.detach() - target_norm) * size / side);   // [K, 14, 2]
    const torch::Tensor sigma2 = torch::exp(2.0 * kp.log_sigma);                     // [K, 14]
    const torch::Tensor nll = 0.5 * r.pow(2).sum(2) / sigma2 + 2.0 * kp.log_sigma;
    losses["keypoint_nll"] = w.keypoint_nll * (nll * vis_float).sum() / num_visible;
  }
  if (enabled.count("orientation")) {
    losses["orientation"] =
        w.orientation * torch::cross_entropy_loss(kp.orientation_logits,
                                                  AlphaToBin(torch::cat(gt_alpha), kNumOrientationBins));
  }
  if (enabled.count("dims")) {
    const torch::Tensor picked =
        offsets.gather(1, classes.view({-1, 1, 1}).expand({k, 1, 3})).squeeze(1);
    const torch::Tensor goal = torch::log(torch::cat(gt_dims) / mean_dims_.index_select(0, classes));
    losses["dims"] = w.dims * torch::smooth_l1_loss(picked, goal, at::Reduction::Mean, 0.05);
    losses["geo_class"] = w.geo_class * torch::cross_entropy_loss(class_logits, classes);
  }
  if (enabled.count("consistency")) {
    // Lift the network's own predictions (keypoints in pixels, visibility,
    // dims of the true class, alpha of the 72 bins) and score the lifted pose
    // with the solver's residuals against the ground truth.
    const torch::Tensor kp_px = origin + kp.keypoints * size;
    const torch::Tensor predicted_visible = kp.visibility_logits.detach() > 0.0;
    // Same values; the gradient into the dims head scaled by consistency_dims_grad.
    const torch::Tensor full_dims = DimsFromOffsets(offsets, classes);
    const torch::Tensor dims = full_dims.detach() + w.consistency_dims_grad * (full_dims - full_dims.detach());
    const torch::Tensor alpha = CircularMeanAlpha(torch::softmax(kp.orientation_logits, 1));
    std::vector<torch::Tensor> roi_projections;
    for (int64_t b = 0; b < batch; ++b) {
      const Eigen::Matrix<double, 3, 4, Eigen::RowMajor> p = targets[b].projection;
      const torch::Tensor pt = torch::from_blob(const_cast<double*>(p.data()), {1, 3, 4}, torch::kDouble).clone();
      roi_projections.push_back(pt.expand({head_batch[b].size(0), 3, 4}));
    }
    const torch::Tensor projections = torch::cat(roi_projections);
    const torch::Tensor roi_templates = template_keypoints_.index_select(0, classes).to(torch::kDouble);
    LiftedPose lifted = DifferentiableLift(kp_px.to(torch::kDouble), predicted_visible, dims.to(torch::kDouble),
                                           alpha.to(torch::kDouble), roi_templates, projections);
    if (w.consistency_lift == "fit") {
      // Each keypoint at its predicted sigma in network pixels (as Detect's).
      const torch::Tensor sigma_px = (torch::exp(kp.log_sigma) * size.mean(2)).detach().to(torch::kDouble);
      lifted = DifferentiableLiftFit(lifted, kp_px.to(torch::kDouble), predicted_visible, 1.0 / sigma_px.pow(2),
                                     dims.to(torch::kDouble), alpha.to(torch::kDouble), roi_templates, projections,
                                     /*iterations=*/5, /*huber=*/0.5);
    }
    const torch::Tensor valid = lifted.valid.nonzero().flatten();
    if (valid.numel() == 0) {
      losses["consistency"] = Zero(kp.keypoints);
    } else {
      const torch::Tensor boxes_cpu = torch::cat(gt_box).to(torch::kCPU, torch::kDouble);
      const torch::Tensor kp_cpu = keypoints.to(torch::kCPU, torch::kDouble);
      const torch::Tensor vis_cpu = visible.to(torch::kCPU);
      const torch::Tensor class_cpu = classes.to(torch::kCPU);
      const torch::Tensor batch_cpu = batch_index.to(torch::kCPU);
      std::vector<ConsistencyTarget> consistency_targets;
      for (int64_t v = 0; v < valid.size(0); ++v) {
        const int64_t i = valid[v].item<int64_t>();
        ConsistencyTarget t;
        t.projection = targets[batch_cpu[i].item<int64_t>()].projection;
        const CadTemplate& cad = templates_[class_cpu[i].item<int64_t>()];
        for (int j = 0; j < kNumKeypoints; ++j) {
          t.template_keypoints[j] = cad.keypoints[j];
          t.uv_in_image[j] = Eigen::Vector2d(kp_cpu[i][j][0].item<double>(), kp_cpu[i][j][1].item<double>());
          t.visible[j] = vis_cpu[i][j].item<bool>();
        }
        for (int s = 0; s < 4; ++s) t.box2d(s) = boxes_cpu[i][s].item<double>();
        t.use_side = BoxFitError::SidesInsideImage(t.box2d, static_cast<int>(width),
                                                   static_cast<int>(height), 2.0);
        if (w.consistency_box_weight == 0.0) t.use_side = {false, false, false, false};
        consistency_targets.push_back(t);
      }
      const torch::Tensor pose =
          torch::cat({lifted.location.index_select(0, valid), lifted.yaw.index_select(0, valid).unsqueeze(1)}, 1);
      ConsistencyOptions options;
      options.beta = w.consistency_beta;
      // Weight 1 / sigma^2 on the squared box residuals (0: no box term, above).
      if (w.consistency_box_weight > 0.0) options.box_sigma_px = 1.0 / std::sqrt(w.consistency_box_weight);
      const torch::Tensor per = ConsistencyLoss(pose, dims.to(torch::kDouble).index_select(0, valid),
                                                consistency_targets, options);
      losses["consistency"] = (w.consistency * per.mean()).to(torch::kFloat);
    }
  }
  return losses;
}

torch::Tensor KeyliftNetImpl::HeadGeometry(const torch::Tensor& boxes,
                                          const std::vector<torch::Tensor>& batch_index,
                                          const std::vector<Eigen::Matrix<double, 3, 4>>& projections) const {
  if (!config_.roi.dims_geometry) return {};
  std::vector<torch::Tensor> intrinsics;
  for (size_t b = 0; b < batch_index.size(); ++b) {
    const Eigen::Matrix<double, 3, 4>& p = projections[b];
    intrinsics.push_back(torch::tensor({p(0, 0), p(1, 1), p(0, 2), p(1, 2)}, torch::kDouble)
                             .view({1, 4})
                             .expand({batch_index[b].size(0), 4}));
  }
  return RoiGeometry(boxes, torch::cat(intrinsics));
}

std::vector<NetworkDetections> KeyliftNetImpl::Detect(const torch::Tensor& images,
                                                      const std::vector<Eigen::Matrix<double, 3, 4>>& projections,
                                                      double* stage_ms,
                                                      bool flip_average) {
  torch::NoGradGuard no_grad;
  const int64_t batch = images.size(0);
  if (config_.roi.dims_geometry && static_cast<int64_t>(projections.size()) != batch) {
    throw std::invalid_argument("KeyliftNet::Detect: the network's dims head sees the camera "
                                "(roi.dims_geometry): give one projection per image, got " +
                                std::to_string(projections.size()) + " for " + std::to_string(batch));
  }
  const int64_t height = images.size(2), width = images.size(3);
  auto clock = std::chrono::steady_clock::now();
  auto lap = [&](int stage) {
    if (stage_ms == nullptr) return;
    const auto now = std::chrono::steady_clock::now();
    stage_ms[stage] = std::chrono::duration<double, std::milli>(now - clock).count();
    clock = now;
  };
  const std::vector<torch::Tensor> features = backbone_->forward(images);
  lap(0);
  RpnImpl::Output rpn = rpn_->forward(features, height, width, nullptr);
  lap(1);
  std::vector<torch::Tensor> rois, roi_batch;
  for (int64_t b = 0; b < batch; ++b) {
    rois.push_back(rpn.proposals[b]);
    roi_batch.push_back(torch::full({rpn.proposals[b].size(0)}, b, torch::kLong));
  }
  const torch::Tensor all_rois = torch::cat(rois);
  const torch::Tensor pooled = MultiLevelRoiAlign(features, all_rois, torch::cat(roi_batch),
                                                  config_.roi.box_pool, config_.roi.sampling_ratio);
  const auto [logits, deltas] = box_head_->forward(pooled);
  const torch::Tensor scores_all = torch::softmax(logits, 1).select(1, 1);
  const torch::Tensor boxes_all = ClipBoxes(kRoiCoder.Decode(all_rois, deltas), width, height);
  std::vector<NetworkDetections> out(batch);
  std::vector<torch::Tensor> final_boxes, final_batch;
  int64_t offset = 0;
  for (int64_t b = 0; b < batch; ++b) {
    const int64_t n = rois[b].size(0);
    const torch::Tensor s = scores_all.narrow(0, offset, n);
    const torch::Tensor bx = boxes_all.narrow(0, offset, n);
    offset += n;
    const torch::Tensor keep = (s > config_.roi.score_threshold).nonzero().flatten();
    const torch::Tensor s_keep = s.index_select(0, keep);
    const torch::Tensor b_keep = bx.index_select(0, keep);
    torch::Tensor nms = Nms(b_keep, s_keep, config_.roi.nms_threshold).to(b_keep.device());
    nms = nms.narrow(0, 0, std::min<int64_t>(nms.size(0), config_.roi.detections_per_image));
    out[b].boxes = b_keep.index_select(0, nms);
    out[b].scores = s_keep.index_select(0, nms);
    final_boxes.push_back(out[b].boxes);
    final_batch.push_back(torch::full({nms.size(0)}, b, torch::kLong));
  }
  const torch::Tensor boxes = torch::cat(final_boxes);
  const int64_t k = boxes.size(0);
  const torch::Tensor head_batch = torch::cat(final_batch);
  // The keypoint and dims heads on RoIs `head_boxes` [K, 4] of `head_features`.
  struct HeadOutputs {
    torch::Tensor keypoints_px;   // [K, 14, 2]
    torch::Tensor visibility;     // [K, 14] probability
    torch::Tensor sigma_px;       // [K, 14]
    torch::Tensor orientation;    // [K, 72] probabilities
    torch::Tensor offsets;        // [K, C, 3] log dims offsets
    torch::Tensor class_probs;    // [K, C]
  };
  auto run_heads = [&](const std::vector<torch::Tensor>& head_features, const torch::Tensor& head_boxes,
                       const std::vector<Eigen::Matrix<double, 3, 4>>& head_projections) {
    const torch::Tensor head_pooled = MultiLevelRoiAlign(head_features, head_boxes, head_batch,
                                                         config_.roi.head_pool, config_.roi.sampling_ratio);
    const KeypointHeadOutput kp = keypoint_head_->forward(head_pooled);
    auto [offsets, class_logits] =
        dims_head_->forward(head_pooled, HeadGeometry(head_boxes, final_batch, head_projections));
    const torch::Tensor origin = head_boxes.narrow(1, 0, 2).unsqueeze(1);
    const torch::Tensor size =
        (head_boxes.narrow(1, 2, 2) - head_boxes.narrow(1, 0, 2)).clamp_min(1.0).unsqueeze(1);
    return HeadOutputs{origin + kp.keypoints * size, torch::sigmoid(kp.visibility_logits),
                       torch::exp(kp.log_sigma) * size.mean(2), torch::softmax(kp.orientation_logits, 1),
                       offsets, torch::softmax(class_logits, 1)};
  };
  HeadOutputs heads = run_heads(features, boxes, projections);
  double mirrored_backbone_ms = 0.0;  // counted as backbone time
  if (flip_average && k > 0) {
    // The heads once more on the mirrored image at the mirrored boxes (u ->
    // W - 1 - u), mapped back and averaged with the first pass: keypoints
    // (left/right names swapped), visibility, sigmas, orientation (alpha ->
    // pi - alpha: bin i <-> bin 35 - i), log dims offsets and class
    // probabilities. The box head's boxes and scores are the first pass's.
    const auto mirror_start = std::chrono::steady_clock::now();
    const std::vector<torch::Tensor> mirrored_features = backbone_->forward(images.flip({3}));
    mirrored_backbone_ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - mirror_start).count();
    const double last = static_cast<double>(width - 1);
    const torch::Tensor mirrored_boxes =
        torch::stack({last - boxes.select(1, 2), boxes.select(1, 1), last - boxes.select(1, 0), boxes.select(1, 3)}, 1);
    std::vector<Eigen::Matrix<double, 3, 4>> mirrored_projections;
    for (const Eigen::Matrix<double, 3, 4>& p : projections) {
      mirrored_projections.push_back(MirrorProjection(p, static_cast<int>(width)));
    }
    const HeadOutputs m = run_heads(mirrored_features, mirrored_boxes, mirrored_projections);
    // Index tensors on the network's device (index_select needs both on one).
    const torch::Tensor names =
        torch::tensor(std::vector<int64_t>(kMirroredKeypoint, kMirroredKeypoint + kNumKeypoints), torch::kLong)
            .to(boxes.device());
    std::vector<int64_t> bin_list(kNumOrientationBins);
    for (int i = 0; i < kNumOrientationBins; ++i) {
      bin_list[i] = (kNumOrientationBins / 2 - 1 - i + kNumOrientationBins) % kNumOrientationBins;
    }
    const torch::Tensor bins = torch::tensor(bin_list, torch::kLong).to(boxes.device());
    torch::Tensor keypoints_back = m.keypoints_px.index_select(1, names);
    keypoints_back = torch::stack({last - keypoints_back.select(2, 0), keypoints_back.select(2, 1)}, 2);
    heads.keypoints_px = 0.5 * (heads.keypoints_px + keypoints_back);
    heads.visibility = 0.5 * (heads.visibility + m.visibility.index_select(1, names));
    heads.sigma_px = 0.5 * (heads.sigma_px + m.sigma_px.index_select(1, names));
    heads.orientation = 0.5 * (heads.orientation + m.orientation.index_select(1, bins));
    heads.offsets = 0.5 * (heads.offsets + m.offsets);
    heads.class_probs = 0.5 * (heads.class_probs + m.class_probs);
  }
  const torch::Tensor& offsets = heads.offsets;
  const torch::Tensor& kp_px = heads.keypoints_px;
  const torch::Tensor& sigma_px = heads.sigma_px;
  const torch::Tensor& class_probs = heads.class_probs;
  const torch::Tensor classes = k > 0 ? class_probs.argmax(1) : torch::zeros({0}, torch::kLong);
  const torch::Tensor dims = DimsFromOffsets(offsets, classes);
  const torch::Tensor dims_per_class = mean_dims_.unsqueeze(0) * torch::exp(offsets.clamp(-2.0, 2.0));
  offset = 0;
  for (int64_t b = 0; b < batch; ++b) {
    const int64_t n = out[b].boxes.size(0);
    out[b].keypoints = kp_px.narrow(0, offset, n);
    out[b].visibility = heads.visibility.narrow(0, offset, n);
    out[b].keypoint_sigma = sigma_px.narrow(0, offset, n);
    out[b].orientation = heads.orientation.narrow(0, offset, n);
    out[b].class_probs = class_probs.narrow(0, offset, n);
    out[b].dims = dims.narrow(0, offset, n);
    out[b].dims_per_class = dims_per_class.narrow(0, offset, n);
    offset += n;
  }
  lap(2);
  if (stage_ms != nullptr) {
    stage_ms[0] += mirrored_backbone_ms;
    stage_ms[2] -= mirrored_backbone_ms;
  }
  return out;
}

}  // namespace keylift::network
