#include "network/rpn.h"

#include <cmath>

#include "network/ops.h"

namespace keylift::network {

torch::Tensor LevelAnchors(int64_t height,
                           int64_t width,
                           int64_t stride,
                           double size,
                           const std::vector<double>& aspect_ratios,
                           const torch::TensorOptions& options) {
  std::vector<float> cell;
  for (double ratio : aspect_ratios) {  // ratio = h / w, area size^2
    const double w = size / std::sqrt(ratio);
    const double h = size * std::sqrt(ratio);
    cell.insert(cell.end(), {static_cast<float>(-w / 2), static_cast<float>(-h / 2),
                             static_cast<float>(w / 2), static_cast<float>(h / 2)});
  }
  const int64_t a = static_cast<int64_t>(aspect_ratios.size());
  const torch::Tensor base = torch::tensor(cell).view({1, 1, a, 4}).to(options.device());
  const torch::Tensor xs = (torch::arange(width, options) + 0.5) * static_cast<double>(stride);
  const torch::Tensor ys = (torch::arange(height, options) + 0.5) * static_cast<double>(stride);
  const torch::Tensor cx = xs.view({1, width, 1}).expand({height, width, 1});
  const torch::Tensor cy = ys.view({height, 1, 1}).expand({height, width, 1});
  const torch::Tensor centres = torch::cat({cx, cy, cx, cy}, 2).unsqueeze(2);  // [H, W, 1, 4]
  return (centres + base.to(options.dtype())).reshape({-1, 4});
}

RpnImpl::RpnImpl(const RpnConfig& config, int64_t in_channels) : config_(config) {
  const int64_t channels = config.head_channels > 0 ? config.head_channels : in_channels;
  const int64_t a = static_cast<int64_t>(config.aspect_ratios.size());
  conv_ = register_module("conv", torch::nn::Conv2d(torch::nn::Conv2dOptions(in_channels, channels, 3).padding(1)));
  objectness_ = register_module("objectness", torch::nn::Conv2d(torch::nn::Conv2dOptions(channels, a, 1)));
  deltas_ = register_module("deltas", torch::nn::Conv2d(torch::nn::Conv2dOptions(channels, 4 * a, 1)));
  for (auto* conv : {&conv_, &objectness_, &deltas_}) {
    torch::nn::init::normal_((*conv)->weight, 0.0, 0.01);
    torch::nn::init::zeros_((*conv)->bias);
  }
}

RpnImpl::Output RpnImpl::forward(const std::vector<torch::Tensor>& features,
                                 int64_t image_height,
                                 int64_t image_width,
                                 const std::vector<torch::Tensor>* gt_boxes) {
  const int64_t batch = features[0].size(0);
  const int64_t a = static_cast<int64_t>(config_.aspect_ratios.size());
  std::vector<torch::Tensor> logits, deltas, anchors;
  for (size_t level = 0; level < features.size(); ++level) {
    const torch::Tensor& f = features[level];
    const torch::Tensor t = torch::relu(conv_->forward(f));
    const int64_t h = f.size(2), w = f.size(3);
    logits.push_back(objectness_->forward(t).permute({0, 2, 3, 1}).reshape({batch, -1}));
    deltas.push_back(deltas_->forward(t)
                         .view({batch, a, 4, h, w})
                         .permute({0, 3, 4, 1, 2})
                         .reshape({batch, -1, 4}));
    anchors.push_back(LevelAnchors(h, w, int64_t{4} << level, config_.anchor_sizes[level],
                                   config_.aspect_ratios, f.options()));
  }
  const BoxCoder coder;
  const bool training = is_training();
  const int64_t pre_nms = training ? config_.pre_nms_topk_train : config_.pre_nms_topk_test;
  const int64_t post_nms = training ? config_.post_nms_topk_train : config_.post_nms_topk_test;
  Output out;
  {
    torch::NoGradGuard no_grad;
    for (int64_t b = 0; b < batch; ++b) {
      std::vector<torch::Tensor> boxes, scores, levels;
      for (size_t level = 0; level < features.size(); ++level) {
        const torch::Tensor score = logits[level][b];
        const int64_t k = std::min<int64_t>(pre_nms, score.size(0));
        const auto [top, index] = score.topk(k);
        torch::Tensor box = coder.Decode(anchors[level].index_select(0, index),
                                         deltas[level][b].index_select(0, index));
        box = ClipBoxes(box, image_width, image_height);
        const torch::Tensor keep = ((box.select(1, 2) - box.select(1, 0) >= config_.min_box_size) &
                                    (box.select(1, 3) - box.select(1, 1) >= config_.min_box_size))
                                       .nonzero()
                                       .flatten();
        boxes.push_back(box.index_select(0, keep));
        scores.push_back(top.index_select(0, keep));
        levels.push_back(torch::full({keep.size(0)}, static_cast<int64_t>(level), torch::kLong));
      }
      const torch::Tensor all_boxes = torch::cat(boxes);
      const torch::Tensor all_scores = torch::cat(scores);
      torch::Tensor keep = BatchedNms(all_boxes, all_scores, torch::cat(levels), config_.nms_threshold)
                               .to(all_boxes.device());
      // BatchedNms orders by score over all levels: keep the best post_nms.
      keep = keep.narrow(0, 0, std::min<int64_t>(post_nms, keep.size(0)));
      out.proposals.push_back(all_boxes.index_select(0, keep));
    }
  }
  if (gt_boxes == nullptr) return out;

  const torch::Tensor all_anchors = torch::cat(anchors);
  const torch::Tensor all_logits = torch::cat(logits, 1);
  const torch::Tensor all_deltas = torch::cat(deltas, 1);
  std::vector<torch::Tensor> class_terms, box_terms;
  int64_t sampled = 0;
  for (int64_t b = 0; b < batch; ++b) {
    const torch::Tensor& gt = (*gt_boxes)[b];
    torch::Tensor labels, matched;
    {
      torch::NoGradGuard no_grad;
      std::tie(matched, labels) =
          MatchBoxes(BoxIou(gt, all_anchors), config_.fg_iou, config_.bg_iou, true);
      if (gt.size(0) == 0) labels.zero_();
    }
    const auto [pos, neg] =
        SampleLabels(labels, config_.batch_size_per_image, config_.positive_fraction);
    const torch::Tensor index = torch::cat({pos, neg});
    const torch::Tensor target = torch::cat({torch::ones({pos.size(0)}), torch::zeros({neg.size(0)})})
                                     .to(all_logits.options());
    class_terms.push_back(torch::binary_cross_entropy_with_logits(
        all_logits[b].index_select(0, index), target, {}, {}, at::Reduction::Sum));
    if (pos.size(0) > 0) {
      const torch::Tensor reference = all_anchors.index_select(0, pos);
      const torch::Tensor goal = coder.Encode(reference, gt.index_select(0, matched.index_select(0, pos)));
      box_terms.push_back(torch::smooth_l1_loss(all_deltas[b].index_select(0, pos), goal,
                                                at::Reduction::Sum, 1.0 / 9.0));
    }
    sampled += index.size(0);
  }
  const double normaliser = std::max<int64_t>(1, sampled);
  out.loss_class = torch::stack(class_terms).sum() / normaliser;
  out.loss_box = box_terms.empty() ? all_deltas.sum() * 0.0 : torch::stack(box_terms).sum() / normaliser;
  return out;
}

}  // namespace keylift::network
