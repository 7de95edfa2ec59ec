#include "network/ops.h"

#include <algorithm>
#include <cmath>
#include <numeric>

namespace keylift::network {

torch::Tensor RoiAlign(const torch::Tensor& features,
                       const torch::Tensor& boxes,
                       const torch::Tensor& batch_index,
                       double spatial_scale,
                       int64_t output_size,
                       int64_t sampling_ratio) {
  TORCH_CHECK(features.dim() == 4, "RoiAlign: features must be [B, C, H, W]");
  TORCH_CHECK(boxes.dim() == 2 && boxes.size(1) == 4, "RoiAlign: boxes must be [K, 4]");
  TORCH_CHECK(batch_index.dim() == 1 && batch_index.size(0) == boxes.size(0),
              "RoiAlign: batch_index must be [K]");
  const int64_t channels = features.size(1);
  const int64_t height = features.size(2);
  const int64_t width = features.size(3);
  const int64_t k = boxes.size(0);
  const int64_t samples = output_size * sampling_ratio;
  torch::Tensor output = torch::zeros({k, channels, output_size, output_size}, features.options());
  if (k == 0) return output;
  const torch::Tensor batch_cpu = batch_index.to(torch::kCPU);
  // Sample positions in units of the box: (j + 1/2) / samples, j < samples.
  const torch::Tensor fraction =
      (torch::arange(samples, boxes.options()) + 0.5) / static_cast<double>(samples);
  std::vector<torch::Tensor> pieces;
  std::vector<torch::Tensor> piece_index;
  for (int64_t b = 0; b < features.size(0); ++b) {
    const torch::Tensor select = (batch_cpu == b).nonzero().flatten().to(boxes.device());
    if (select.numel() == 0) continue;
    const torch::Tensor roi = boxes.index_select(0, select).to(features.dtype()) * spatial_scale -
                              0.5;  // aligned: pixel centres at integer positions
    const torch::Tensor x1 = roi.select(1, 0).unsqueeze(1);
    const torch::Tensor y1 = roi.select(1, 1).unsqueeze(1);
    const torch::Tensor bw = (roi.select(1, 2) - roi.select(1, 0)).unsqueeze(1);
    const torch::Tensor bh = (roi.select(1, 3) - roi.select(1, 1)).unsqueeze(1);
    const torch::Tensor f = fraction.to(features.dtype()).unsqueeze(0);
    // Index coordinates -> grid_sample's normalised coordinates
    // (align_corners = false: -1 and 1 are the outer pixel edges).
    const torch::Tensor gx = ((x1 + f * bw) * 2.0 + 1.0) / static_cast<double>(width) - 1.0;
    const torch::Tensor gy = ((y1 + f * bh) * 2.0 + 1.0) / static_cast<double>(height) - 1.0;
    const int64_t kb = select.size(0);
    // grid [1, kb * samples, samples, 2] (x, y)
    const torch::Tensor grid =
        torch::stack({gx.unsqueeze(1).expand({kb, samples, samples}),
                      gy.unsqueeze(2).expand({kb, samples, samples})},
                     3)
            .reshape({1, kb * samples, samples, 2});
    torch::Tensor sampled = torch::grid_sampler(features.narrow(0, b, 1), grid,
                                                /*interpolation bilinear*/ 0,
                                                /*padding border*/ 1, /*align_corners*/ false);
    // [1, C, kb * samples, samples] -> [kb, C, samples, samples] -> average per bin.
    sampled = sampled.view({channels, kb, samples, samples}).permute({1, 0, 2, 3});
    if (sampling_ratio > 1) sampled = torch::avg_pool2d(sampled, sampling_ratio, sampling_ratio);
    pieces.push_back(sampled);
    piece_index.push_back(select);
  }
  if (pieces.size() == 1 && pieces[0].size(0) == k) {
    return output.index_copy(0, piece_index[0], pieces[0]);
  }
  return output.index_copy(0, torch::cat(piece_index), torch::cat(pieces));
}

torch::Tensor FpnLevels(const torch::Tensor& boxes) {
  const torch::Tensor area =
      ((boxes.select(1, 2) - boxes.select(1, 0)) * (boxes.select(1, 3) - boxes.select(1, 1)))
          .clamp_min(1e-6);
  return torch::floor(4.0 + torch::log2(torch::sqrt(area) / 224.0 + 1e-8))
      .clamp(2, 5)
      .to(torch::kLong);
}

torch::Tensor MultiLevelRoiAlign(const std::vector<torch::Tensor>& features,
                                 const torch::Tensor& boxes,
                                 const torch::Tensor& batch_index,
                                 int64_t output_size,
                                 int64_t sampling_ratio) {
  TORCH_CHECK(features.size() >= 4, "MultiLevelRoiAlign: needs P2..P5");
  const int64_t k = boxes.size(0);
  torch::Tensor output = torch::zeros({k, features[0].size(1), output_size, output_size},
                                      features[0].options());
  if (k == 0) return output;
  const torch::Tensor levels = FpnLevels(boxes.detach());
  std::vector<torch::Tensor> pieces, index;
  for (int level = 2; level <= 5; ++level) {
    const torch::Tensor select = (levels == level).nonzero().flatten();
    if (select.numel() == 0) continue;
    pieces.push_back(RoiAlign(features[level - 2], boxes.index_select(0, select),
                              batch_index.index_select(0, select), 1.0 / (1 << level),
                              output_size, sampling_ratio));
    index.push_back(select);
  }
  return output.index_copy(0, torch::cat(index), torch::cat(pieces));
}

torch::Tensor BoxIou(const torch::Tensor& a, const torch::Tensor& b) {
  const torch::Tensor area_a = (a.select(1, 2) - a.select(1, 0)).clamp_min(0) *
                               (a.select(1, 3) - a.select(1, 1)).clamp_min(0);
  const torch::Tensor area_b = (b.select(1, 2) - b.select(1, 0)).clamp_min(0) *
                               (b.select(1, 3) - b.select(1, 1)).clamp_min(0);
  const torch::Tensor lt = torch::max(a.unsqueeze(1).narrow(2, 0, 2), b.unsqueeze(0).narrow(2, 0, 2));
  const torch::Tensor rb = torch::min(a.unsqueeze(1).narrow(2, 2, 2), b.unsqueeze(0).narrow(2, 2, 2));
  const torch::Tensor wh = (rb - lt).clamp_min(0);
  const torch::Tensor inter = wh.select(2, 0) * wh.select(2, 1);
  const torch::Tensor uni = area_a.unsqueeze(1) + area_b.unsqueeze(0) - inter;
  return torch::where(uni > 0, inter / uni.clamp_min(1e-12), torch::zeros_like(inter));
}

torch::Tensor Nms(const torch::Tensor& boxes, const torch::Tensor& scores, double iou_threshold) {
  TORCH_CHECK(boxes.dim() == 2 && boxes.size(1) == 4, "Nms: boxes must be [N, 4]");
  TORCH_CHECK(scores.dim() == 1 && scores.size(0) == boxes.size(0), "Nms: scores must be [N]");
  const int64_t n = boxes.size(0);
  if (n == 0) return torch::empty({0}, torch::kLong);
  const torch::Tensor b = boxes.detach().to(torch::kCPU, torch::kDouble).contiguous();
  const torch::Tensor s = scores.detach().to(torch::kCPU, torch::kDouble).contiguous();
  const double* box = b.data_ptr<double>();
  const double* score = s.data_ptr<double>();
  std::vector<int64_t> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(),
                   [score](int64_t i, int64_t j) { return score[i] > score[j]; });
  std::vector<char> suppressed(n, 0);
  std::vector<int64_t> keep;
  for (int64_t oi = 0; oi < n; ++oi) {
    const int64_t i = order[oi];
    if (suppressed[i]) continue;
    keep.push_back(i);
    const double* bi = box + 4 * i;
    const double area_i = std::max(0.0, bi[2] - bi[0]) * std::max(0.0, bi[3] - bi[1]);
    for (int64_t oj = oi + 1; oj < n; ++oj) {
      const int64_t j = order[oj];
      if (suppressed[j]) continue;
      const double* bj = box + 4 * j;
      const double w = std::min(bi[2], bj[2]) - std::max(bi[0], bj[0]);
      const double h = std::min(bi[3], bj[3]) - std::max(bi[1], bj[1]);
      if (w <= 0 || h <= 0) continue;
      const double inter = w * h;
      const double area_j = std::max(0.0, bj[2] - bj[0]) * std::max(0.0, bj[3] - bj[1]);
      const double uni = area_i + area_j - inter;
      if (uni > 0 && inter / uni > iou_threshold) suppressed[j] = 1;
    }
  }
  return torch::tensor(keep, torch::kLong);
}

torch::Tensor BatchedNms(const torch::Tensor& boxes,
                         const torch::Tensor& scores,
                         const torch::Tensor& groups,
                         double iou_threshold) {
  if (boxes.size(0) == 0) return torch::empty({0}, torch::kLong);
  // Shift each group far apart so boxes of different groups never overlap.
  const torch::Tensor b = boxes.detach().to(torch::kCPU, torch::kDouble);
  const double span = (b.max().item<double>() - b.min().item<double>()) + 1.0;
  const torch::Tensor offset = groups.to(torch::kCPU, torch::kDouble).unsqueeze(1) * span;
  return Nms(b + offset, scores, iou_threshold);
}

torch::Tensor BoxCoder::Encode(const torch::Tensor& reference, const torch::Tensor& target) const {
  const torch::Tensor rw = reference.select(1, 2) - reference.select(1, 0);
  const torch::Tensor rh = reference.select(1, 3) - reference.select(1, 1);
  const torch::Tensor rx = reference.select(1, 0) + 0.5 * rw;
  const torch::Tensor ry = reference.select(1, 1) + 0.5 * rh;
  const torch::Tensor tw = target.select(1, 2) - target.select(1, 0);
  const torch::Tensor th = target.select(1, 3) - target.select(1, 1);
  const torch::Tensor tx = target.select(1, 0) + 0.5 * tw;
  const torch::Tensor ty = target.select(1, 1) + 0.5 * th;
  return torch::stack({wx * (tx - rx) / rw, wy * (ty - ry) / rh,
                       ww * torch::log(tw.clamp_min(1e-6) / rw),
                       wh * torch::log(th.clamp_min(1e-6) / rh)},
                      1);
}

torch::Tensor BoxCoder::Decode(const torch::Tensor& reference, const torch::Tensor& deltas) const {
  static const double kClamp = std::log(1000.0 / 16.0);
  const torch::Tensor rw = reference.select(1, 2) - reference.select(1, 0);
  const torch::Tensor rh = reference.select(1, 3) - reference.select(1, 1);
  const torch::Tensor rx = reference.select(1, 0) + 0.5 * rw;
  const torch::Tensor ry = reference.select(1, 1) + 0.5 * rh;
  const torch::Tensor cx = deltas.select(1, 0) / wx * rw + rx;
  const torch::Tensor cy = deltas.select(1, 1) / wy * rh + ry;
  const torch::Tensor w = torch::exp((deltas.select(1, 2) / ww).clamp_max(kClamp)) * rw;
  const torch::Tensor h = torch::exp((deltas.select(1, 3) / wh).clamp_max(kClamp)) * rh;
  return torch::stack({cx - 0.5 * w, cy - 0.5 * h, cx + 0.5 * w, cy + 0.5 * h}, 1);
}

torch::Tensor ClipBoxes(const torch::Tensor& boxes, int64_t width, int64_t height) {
  return torch::stack({boxes.select(1, 0).clamp(0, width), boxes.select(1, 1).clamp(0, height),
                       boxes.select(1, 2).clamp(0, width), boxes.select(1, 3).clamp(0, height)},
                      1);
}

std::pair<torch::Tensor, torch::Tensor> MatchBoxes(const torch::Tensor& iou,
                                                   double fg_iou,
                                                   double bg_iou,
                                                   bool allow_low_quality) {
  const int64_t m = iou.size(1);
  if (iou.size(0) == 0) {
    return {torch::zeros({m}, torch::kLong), torch::zeros({m}, torch::kLong)};
  }
  auto [best, matched] = iou.max(0);
  torch::Tensor labels = torch::full({m}, -1, torch::kLong);
  labels.masked_fill_(best < bg_iou, 0);
  labels.masked_fill_(best >= fg_iou, 1);
  if (allow_low_quality) {
    const torch::Tensor best_per_gt = std::get<0>(iou.max(1));
    const torch::Tensor is_best =
        ((iou == best_per_gt.unsqueeze(1)) & (best_per_gt.unsqueeze(1) > 0)).any(0);
    labels.masked_fill_(is_best, 1);
  }
  return {matched, labels};
}

std::pair<torch::Tensor, torch::Tensor> SampleLabels(const torch::Tensor& labels,
                                                     int64_t batch_size,
                                                     double positive_fraction) {
  const torch::Tensor positive = (labels == 1).nonzero().flatten();
  const torch::Tensor negative = (labels == 0).nonzero().flatten();
  const int64_t num_pos = std::min<int64_t>(
      positive.numel(), static_cast<int64_t>(batch_size * positive_fraction));
  const int64_t num_neg = std::min<int64_t>(negative.numel(), batch_size - num_pos);
  const torch::Tensor pos =
      positive.index_select(0, torch::randperm(positive.numel(), torch::kLong).narrow(0, 0, num_pos));
  const torch::Tensor neg =
      negative.index_select(0, torch::randperm(negative.numel(), torch::kLong).narrow(0, 0, num_neg));
  return {pos, neg};
}

}  // namespace keylift::network
