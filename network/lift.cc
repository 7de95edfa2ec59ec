#include "network/lift.h"

#include <cmath>

#include "solver/cad_template.h"

namespace keylift::network {
namespace {

constexpr double kTwoPi = 6.283185307179586476925;

torch::Tensor Wrap(const torch::Tensor& angle) {
  return torch::atan2(torch::sin(angle), torch::cos(angle));
}

}  // namespace

LiftedPose DifferentiableLift(const torch::Tensor& keypoints,
                              const torch::Tensor& visible,
                              const torch::Tensor& dims_hwl,
                              const torch::Tensor& alpha,
                              const torch::Tensor& template_keypoints,
                              const torch::Tensor& projection,
                              double min_pair_height_px,
                              double min_depth_m) {
  TORCH_CHECK(keypoints.dim() == 3 && keypoints.size(1) == kNumKeypoints && keypoints.size(2) == 2,
              "DifferentiableLift: keypoints must be [N, 14, 2]");
  const int64_t n = keypoints.size(0);
  TORCH_CHECK(visible.sizes() == torch::IntArrayRef({n, kNumKeypoints}),
              "DifferentiableLift: visible must be [N, 14]");
  TORCH_CHECK(dims_hwl.sizes() == torch::IntArrayRef({n, 3}), "DifferentiableLift: dims must be [N, 3]");
  TORCH_CHECK(alpha.sizes() == torch::IntArrayRef({n}), "DifferentiableLift: alpha must be [N]");
  TORCH_CHECK(template_keypoints.sizes() == torch::IntArrayRef({n, kNumKeypoints, 3}),
              "DifferentiableLift: template_keypoints must be [N, 14, 3]");
  TORCH_CHECK(projection.sizes() == torch::IntArrayRef({n, 3, 4}),
              "DifferentiableLift: projection must be [N, 3, 4]");
  const auto dtype = keypoints.scalar_type();
  const torch::Tensor p = projection.to(dtype);
  const torch::Tensor k_matrix = p.narrow(2, 0, 3);                       // [N, 3, 3]
  const torch::Tensor k_inverse = torch::inverse(k_matrix);
  const torch::Tensor t = torch::matmul(k_inverse, p.narrow(2, 3, 1)).squeeze(2);  // [N, 3]

  // Step 2: the tallest visible vertical pair.
  std::vector<int64_t> tops, bottoms;
  for (const VerticalPair& pair : kVerticalPairs) {
    tops.push_back(pair.top);
    bottoms.push_back(pair.bottom);
  }
  const torch::Tensor top_index = torch::tensor(tops, torch::kLong).to(keypoints.device());
  const torch::Tensor bottom_index = torch::tensor(bottoms, torch::kLong).to(keypoints.device());
  const torch::Tensor uv_top = keypoints.index_select(1, top_index);        // [N, 4, 2]
  const torch::Tensor uv_bottom = keypoints.index_select(1, bottom_index);
  const torch::Tensor heights = (uv_top.select(2, 1) - uv_bottom.select(2, 1)).abs();  // [N, 4]
  const torch::Tensor pair_visible =
      visible.index_select(1, top_index) & visible.index_select(1, bottom_index);
  const torch::Tensor usable = pair_visible & (heights.detach() >= min_pair_height_px);
  const torch::Tensor best =
      torch::where(pair_visible, heights.detach(), torch::full_like(heights, -1.0)).argmax(1);
  const torch::Tensor valid_pair = usable.any(1);
  const torch::Tensor pick = best.unsqueeze(1);
  const torch::Tensor h_p = heights.gather(1, pick).squeeze(1).clamp_min(min_pair_height_px);
  const torch::Tensor pick2 = pick.unsqueeze(2).expand({n, 1, 2});
  const torch::Tensor uv_mid =
      0.5 * (uv_top.gather(1, pick2) + uv_bottom.gather(1, pick2)).squeeze(1);  // [N, 2]
  const torch::Tensor pick3 = pick.unsqueeze(2).expand({n, 1, 3});
  const torch::Tensor k_top = template_keypoints.index_select(1, top_index).gather(1, pick3).squeeze(1);
  const torch::Tensor k_bottom =
      template_keypoints.index_select(1, bottom_index).gather(1, pick3).squeeze(1);
  const torch::Tensor h = dims_hwl.select(1, 0);
  const torch::Tensor w = dims_hwl.select(1, 1);
  const torch::Tensor l = dims_hwl.select(1, 2);
  const torch::Tensor metric_height = (k_bottom.select(1, 1) - k_top.select(1, 1)) * h;
  const torch::Tensor fy = k_matrix.select(1, 1).select(1, 1).abs();
  const torch::Tensor k22 = k_matrix.select(1, 2).select(1, 2);
  const torch::Tensor depth = fy * metric_height / (k22 * h_p) - t.select(1, 2);

  // Step 3: back-project the midpoint at that depth (Camera::BackProject).
  const torch::Tensor uv1 = torch::cat({uv_mid, torch::ones({n, 1}, keypoints.options())}, 1);
  const torch::Tensor d = torch::matmul(k_inverse, uv1.unsqueeze(2)).squeeze(2);  // [N, 3]
  const torch::Tensor s = (depth + t.select(1, 2)) / d.select(1, 2);
  const torch::Tensor mid_in_cam = s.unsqueeze(1) * d - t;
  const torch::Tensor k_mid = 0.5 * (k_top + k_bottom);
  const torch::Tensor mx = l * k_mid.select(1, 0);
  const torch::Tensor my = h * k_mid.select(1, 1);
  const torch::Tensor mz = w * k_mid.select(1, 2);

  // Steps 4-5: the yaw fixed point, first with the keypoint's ray.
  auto place = [&](const torch::Tensor& yaw) {
    const torch::Tensor c = torch::cos(yaw);
    const torch::Tensor sn = torch::sin(yaw);
    return torch::stack({mid_in_cam.select(1, 0) - (c * mx + sn * mz),
                         mid_in_cam.select(1, 1) - my,
                         mid_in_cam.select(1, 2) - (-sn * mx + c * mz)},
                        1);
  };
  torch::Tensor yaw = Wrap(alpha + torch::atan2(mid_in_cam.select(1, 0), mid_in_cam.select(1, 2)));
  torch::Tensor location = place(yaw);
  for (int iteration = 0; iteration < 20; ++iteration) {
    yaw = Wrap(alpha + torch::atan2(location.select(1, 0), location.select(1, 2)));
    location = place(yaw);
  }
  LiftedPose out;
  out.location = location;
  out.yaw = yaw;
  out.pair = best;
  out.valid = valid_pair & (depth.detach() > min_depth_m) &
              (location.select(1, 2).detach() > min_depth_m) &
              torch::isfinite(location.detach()).all(1) & torch::isfinite(yaw.detach());
  return out;
}

LiftedPose DifferentiableLiftFit(const LiftedPose& start,
                                 const torch::Tensor& keypoints,
                                 const torch::Tensor& visible,
                                 const torch::Tensor& weights,
                                 const torch::Tensor& dims_hwl,
                                 const torch::Tensor& alpha,
                                 const torch::Tensor& template_keypoints,
                                 const torch::Tensor& projection,
                                 int iterations,
                                 double huber,
                                 double min_depth_m) {
  TORCH_CHECK(keypoints.dim() == 3 && keypoints.size(1) == kNumKeypoints && keypoints.size(2) == 2,
              "DifferentiableLiftFit: keypoints must be [N, 14, 2]");
  const int64_t n = keypoints.size(0);
  TORCH_CHECK(start.location.sizes() == torch::IntArrayRef({n, 3}) && start.yaw.sizes() == torch::IntArrayRef({n}) &&
                  start.valid.sizes() == torch::IntArrayRef({n}),
              "DifferentiableLiftFit: start must be DifferentiableLift's pose of the same N instances");
  TORCH_CHECK(visible.sizes() == torch::IntArrayRef({n, kNumKeypoints}), "DifferentiableLiftFit: visible must be [N, 14]");
  TORCH_CHECK(weights.sizes() == torch::IntArrayRef({n, kNumKeypoints}), "DifferentiableLiftFit: weights must be [N, 14]");
  TORCH_CHECK(dims_hwl.sizes() == torch::IntArrayRef({n, 3}), "DifferentiableLiftFit: dims must be [N, 3]");
  TORCH_CHECK(alpha.sizes() == torch::IntArrayRef({n}), "DifferentiableLiftFit: alpha must be [N]");
  TORCH_CHECK(template_keypoints.sizes() == torch::IntArrayRef({n, kNumKeypoints, 3}),
              "DifferentiableLiftFit: template_keypoints must be [N, 14, 3]");
  TORCH_CHECK(projection.sizes() == torch::IntArrayRef({n, 3, 4}), "DifferentiableLiftFit: projection must be [N, 3, 4]");
  TORCH_CHECK(iterations >= 1 && huber >= 0.0, "DifferentiableLiftFit: iterations >= 1 and huber >= 0");
  const auto dtype = keypoints.scalar_type();
  const torch::Tensor p = projection.to(dtype);
  const torch::Tensor m = p.narrow(2, 0, 3);                    // [N, 3, 3]
  const torch::Tensor m4 = p.select(2, 3);                      // [N, 3]
  const torch::Tensor u = keypoints.select(2, 0), v = keypoints.select(2, 1);  // [N, 14]
  // Each keypoint's two equations (P_axis - uv_axis P_2) . [X; 1] = 0: the
  // rows' first three columns a [N, 14, 3] and last column c [N, 14].
  const torch::Tensor a_u = m.select(1, 0).unsqueeze(1) - u.unsqueeze(2) * m.select(1, 2).unsqueeze(1);
  const torch::Tensor a_v = m.select(1, 1).unsqueeze(1) - v.unsqueeze(2) * m.select(1, 2).unsqueeze(1);
  const torch::Tensor c_u = m4.select(1, 0).unsqueeze(1) - u * m4.select(1, 2).unsqueeze(1);
  const torch::Tensor c_v = m4.select(1, 1).unsqueeze(1) - v * m4.select(1, 2).unsqueeze(1);
  // The keypoints in the object frame (x along l, y along h, z along w).
  const torch::Tensor in_obj =
      torch::stack({template_keypoints.select(2, 0) * dims_hwl.select(1, 2).unsqueeze(1),
                    template_keypoints.select(2, 1) * dims_hwl.select(1, 0).unsqueeze(1),
                    template_keypoints.select(2, 2) * dims_hwl.select(1, 1).unsqueeze(1)},
                   2);  // [N, 14, 3]
  const torch::Tensor use = visible.to(dtype) * weights.to(dtype).detach();  // [N, 14]
  const torch::Tensor enough = visible.sum(1) >= 2;
  const torch::Tensor eye = torch::eye(3, keypoints.options()).expand({n, 3, 3});
  torch::Tensor location = start.location;
  torch::Tensor yaw = start.yaw;
  torch::Tensor ok = enough & start.valid;
  for (int iteration = 0; iteration < iterations; ++iteration) {
    const torch::Tensor c = torch::cos(yaw).unsqueeze(1), s = torch::sin(yaw).unsqueeze(1);
    const torch::Tensor ox = in_obj.select(2, 0), oy = in_obj.select(2, 1), oz = in_obj.select(2, 2);
    const torch::Tensor offset = torch::stack({c * ox + s * oz, oy, -s * ox + c * oz}, 2);  // [N, 14, 3]
    const torch::Tensor x = torch::matmul(location.unsqueeze(1) + offset, m.transpose(1, 2)) + m4.unsqueeze(1);
    const torch::Tensor depth = x.select(2, 2).detach();                                    // [N, 14]
    const torch::Tensor in_front = (depth > 0.0) | ~visible;
    ok = ok & in_front.all(1);
    const torch::Tensor safe_depth = torch::where(depth > 0.0, depth, torch::ones_like(depth));
    torch::Tensor weight = use / (safe_depth * safe_depth);
    if (huber > 0.0 && iteration > 0) {
      const torch::Tensor residual =
          ((x.narrow(2, 0, 2).detach() / safe_depth.unsqueeze(2) - keypoints.detach()).norm(2, 2)) *
          torch::sqrt(use);
      weight = weight * torch::where(residual > huber, huber / residual.clamp_min(1e-300), torch::ones_like(residual));
    }
    const torch::Tensor b_u = (a_u * offset).sum(2) + c_u, b_v = (a_v * offset).sum(2) + c_v;  // [N, 14]
    const torch::Tensor wu = weight.unsqueeze(2);
    const torch::Tensor normal = torch::matmul((a_u * wu).transpose(1, 2), a_u) +
                                 torch::matmul((a_v * wu).transpose(1, 2), a_v);            // [N, 3, 3]
    const torch::Tensor rhs = -((a_u * (weight * b_u).unsqueeze(2)).sum(1) + (a_v * (weight * b_v).unsqueeze(2)).sum(1));
    // The solver's rank test: the normal matrix's eigenvalues within 1e-12 of
    // the largest (a non-finite one, e.g. from a NaN keypoint, fails it).
    ok = ok & torch::isfinite(normal.detach()).flatten(1).all(1) & torch::isfinite(rhs.detach()).all(1);
    const torch::Tensor eigen =
        torch::linalg::eigvalsh(torch::where(ok.view({n, 1, 1}), normal.detach(), eye), "L");  // ascending
    ok = ok & (eigen.select(1, 0) > 1e-12 * eigen.select(1, 2));
    const torch::Tensor solvable = ok.view({n, 1, 1});
    const torch::Tensor next =
        torch::linalg::solve(torch::where(solvable, normal, eye),
                             torch::where(ok.unsqueeze(1), rhs, torch::zeros_like(rhs)).unsqueeze(2), /*left=*/true)
            .squeeze(2);
    ok = ok & torch::isfinite(next.detach()).all(1) & (next.select(1, 2).detach() > min_depth_m);
    location = torch::where(ok.unsqueeze(1), next, location);
    yaw = torch::where(ok, Wrap(alpha + torch::atan2(location.select(1, 0), location.select(1, 2))), yaw);
  }
  LiftedPose out;
  out.location = torch::where(ok.unsqueeze(1), location, start.location);
  out.yaw = torch::where(ok, yaw, start.yaw);
  out.pair = start.pair;
  out.valid = start.valid;
  out.fitted = ok;
  return out;
}

torch::Tensor CircularMeanAlpha(const torch::Tensor& probabilities) {
  const int64_t bins = probabilities.size(1);
  const torch::Tensor centres =
      (torch::arange(bins, probabilities.options()) + 0.5) * (kTwoPi / bins);
  const torch::Tensor sin_sum = (probabilities * torch::sin(centres)).sum(1);
  const torch::Tensor cos_sum = (probabilities * torch::cos(centres)).sum(1);
  return torch::atan2(sin_sum, cos_sum);
}

torch::Tensor AlphaToBin(const torch::Tensor& alpha, int64_t num_bins) {
  const torch::Tensor positive = torch::remainder(alpha, kTwoPi);
  return torch::floor(positive / (kTwoPi / num_bins)).clamp(0, num_bins - 1).to(torch::kLong);
}

}  // namespace keylift::network
