#include "solver/lifting.h"

#include <cmath>
#include <sstream>
#include <stdexcept>
#include <vector>

#include "solver/geometry.h"
#include "solver/internal/lifting_steps.h"

namespace keylift {
namespace {

LiftStatus Fail(LiftResult* result, LiftStatus status, const std::string& message) {
  result->status = status;
  result->message = message;
  return status;
}

}  // namespace

const char* LiftStatusName(LiftStatus status) {
  switch (status) {
    case LiftStatus::kOk: return "ok";
    case LiftStatus::kInvalidInput: return "invalid_input";
    case LiftStatus::kNoVisiblePair: return "no_visible_vertical_pair";
    case LiftStatus::kDegeneratePair: return "degenerate_vertical_pair";
    case LiftStatus::kBehindCamera: return "behind_camera";
  }
  return "unknown";
}

void LiftOptions::Check() const {
  if (!(min_pair_height_px > 0.0) || !std::isfinite(min_pair_height_px)) {
    throw std::invalid_argument("LiftOptions.min_pair_height_px must be > 0");
  }
  if (!(min_depth_m > 0.0) || !std::isfinite(min_depth_m)) {
    throw std::invalid_argument("LiftOptions.min_depth_m must be > 0");
  }
}

bool Lift(const ObjectObservation& observation,
          const CadTemplate& cad_template,
          const Camera& camera,
          const LiftOptions& options,
          LiftResult* result) {
  options.Check();
  *result = LiftResult();
  const std::string problem = ValidateObservation(observation, cad_template);
  if (!problem.empty()) {
    Fail(result, LiftStatus::kInvalidInput, problem);
    return false;
  }
  const double alpha = observation.orientation ? observation.orientation->alpha : 0.0;
  return internal::LiftValidated(observation, cad_template, camera, alpha,
                                 !observation.orientation, options, result) == LiftStatus::kOk;
}

namespace internal {

LiftStatus LiftValidated(const ObjectObservation& observation,
                         const CadTemplate& cad_template,
                         const Camera& camera,
                         double alpha,
                         bool alpha_guessed,
                         const LiftOptions& options,
                         LiftResult* result) {
  *result = LiftResult();
  result->alpha_guessed = alpha_guessed;
  const Dimensions& dims = observation.dims;

  // Step 2: the visible vertical pair with the largest image height (the
  // visible pairs and their heights are kept for combine_pairs).
  std::vector<std::pair<int, double>> visible_pairs;  // (pair, h_p)
  int best = -1;
  double best_height = 0.0;
  for (int p = 0; p < static_cast<int>(cad_template.vertical_pairs.size()); ++p) {
    const VerticalPair& pair = cad_template.vertical_pairs[p];
    if (!observation.IsVisible(pair.top) || !observation.IsVisible(pair.bottom)) continue;
    const double height = std::abs(observation.uv_in_image[pair.top].y() -
                                   observation.uv_in_image[pair.bottom].y());
    visible_pairs.emplace_back(p, height);
    if (height > best_height) {
      best_height = height;
      best = p;
    }
  }
  if (visible_pairs.empty()) {
    return Fail(result, LiftStatus::kNoVisiblePair,
                "needs >= 1 vertical pair (windshield or rear-window side) with both "
                "keypoints visible");
  }
  if (best < 0 || best_height < options.min_pair_height_px) {
    std::ostringstream msg;
    msg << "every visible vertical pair is shorter than "
        << options.min_pair_height_px << " px in the image (longest "
        << best_height << " px)";
    return Fail(result, LiftStatus::kDegeneratePair, msg.str());
  }

  // One pair's line: its depth from the pinhole model (step 2), its image
  // midpoint back-projected at that depth (step 3), and its relative depth
  // error per pixel of keypoint sigma at confidence 1.
  struct PairLine {
    double depth = 0.0;
    Eigen::Vector3d mid_in_cam, mid_in_obj;
    double relative_sigma_per_px = 0.0;
    // The weight of the line in a combination: the inverse variance of its
    // inverse projective depth, h_p / A_p with A_p = |K11| dY / K22 (a
    // constant of the template), in pixels of keypoint sigma at confidence 1.
    double weight = 0.0;
  };
  auto line_of = [&](int p, double height, PairLine* line) -> bool {
    const VerticalPair& pair = cad_template.vertical_pairs[p];
    const Eigen::Vector3d& k_top = cad_template.keypoints[pair.top];
    const Eigen::Vector3d& k_bottom = cad_template.keypoints[pair.bottom];
    const double metric_height = (k_bottom.y() - k_top.y()) * dims.h;
    if (!(metric_height > 0.0)) return false;
    // |Δv| = |K11| ΔY / (K22 (z + t_z)) for a segment parallel to camera y
    // (|K11|: a camera whose image v axis points up has K11 < 0).
    const double projective_depth = std::abs(camera.fy()) * metric_height /
                                    (camera.intrinsics()(2, 2) * height);
    line->depth = projective_depth - camera.translation().z();
    const Eigen::Vector2d uv_mid =
        0.5 * (observation.uv_in_image[pair.top] + observation.uv_in_image[pair.bottom]);
    line->mid_in_cam = camera.BackProject(uv_mid, line->depth);
    line->mid_in_obj = ScaledPointInObject<double>(dims.AsHwl(), 0.5 * (k_top + k_bottom));
    // A confidence far below 1 (a subnormal one passes validation) is
    // floored so that its sigma stays finite.
    const double variance = 1.0 / std::max(observation.confidence[pair.top], 1e-12) +
                            1.0 / std::max(observation.confidence[pair.bottom], 1e-12);
    line->relative_sigma_per_px = std::sqrt(variance) / height;
    const double a = projective_depth * height;
    line->weight = a * a / variance;
    return true;
  };
  PairLine tallest;
  if (!line_of(best, best_height, &tallest)) {
    return Fail(result, LiftStatus::kInvalidInput,
                "template '" + cad_template.name + "' vertical pair has no height");
  }
  result->vertical_pair = best;
  result->pair_height_px = best_height;
  result->pair_depth_m = tallest.depth;
  if (!(tallest.depth > options.min_depth_m)) {
    std::ostringstream msg;
    msg << "lifted depth " << tallest.depth << " m is not in front of the camera";
    return Fail(result, LiftStatus::kBehindCamera, msg.str());
  }
  // LiftOptions::combine_pairs: every visible pair at least
  // min_pair_height_px tall, with a finite line in front of the camera,
  // weighted by PairLine::weight. The weights do not depend on the measured
  // heights (1 / (Z_p * sigma_rel_p)^2 would: it favours the pairs measured
  // too tall, and so too near), only on the template and the confidences.
  std::vector<PairLine> lines = {tallest};
  if (options.combine_pairs && std::isfinite(tallest.weight) && tallest.weight > 0.0) {
    for (const auto& [p, height] : visible_pairs) {
      if (p == best) continue;
      PairLine line;
      if (height >= options.min_pair_height_px && line_of(p, height, &line) &&
          line.depth > options.min_depth_m && std::isfinite(line.depth) && line.mid_in_cam.allFinite() &&
          std::isfinite(line.weight) && line.weight > 0.0) {
        lines.push_back(line);
      }
    }
  }
  // The weighted mean of a quantity of the lines; one line's own value, bit
  // for bit, when it is alone (the paper's lift).
  double weight_sum = 0.0;
  for (const PairLine& line : lines) weight_sum += line.weight;
  auto mean_of = [&](auto value_of) {
    if (lines.size() == 1) return value_of(lines[0]);
    decltype(value_of(lines[0])) sum = lines[0].weight * value_of(lines[0]);
    for (size_t k = 1; k < lines.size(); ++k) sum = sum + lines[k].weight * value_of(lines[k]);
    return decltype(value_of(lines[0]))(sum / weight_sum);
  };
  const double depth = mean_of([](const PairLine& line) { return line.depth; });
  result->pairs_combined = static_cast<int>(lines.size());
  result->depth_m = depth;
  // sigma(D) / D = D * sigma(1 / D) = D / sqrt(sum of weights), D the
  // projective depth (s_p / h_p for one line).
  result->relative_depth_sigma_per_px =
      lines.size() == 1 ? tallest.relative_sigma_per_px
                        : (depth + camera.translation().z()) / std::sqrt(weight_sum);
  // Steps 4-5 for the weighted mean of the lines' locations: yaw from the
  // ray of the (mean) keypoint midpoint first, then of the centre.
  auto location_at = [&](double yaw) {
    const Eigen::Matrix3d rotation = RotationY(yaw);
    return mean_of([&](const PairLine& line) -> Eigen::Vector3d {
      return line.mid_in_cam - rotation * line.mid_in_obj;
    });
  };
  const Eigen::Vector3d mid_in_cam = mean_of([](const PairLine& line) { return line.mid_in_cam; });
  double yaw = YawFromAlpha(alpha, mid_in_cam.x(), mid_in_cam.z());
  Eigen::Vector3d location_in_cam = location_at(yaw);
  for (int iteration = 0; iteration < 20; ++iteration) {
    const double next_yaw = YawFromAlpha(alpha, location_in_cam.x(), location_in_cam.z());
    const double change = std::abs(WrapAngle(next_yaw - yaw));
    yaw = next_yaw;
    location_in_cam = location_at(yaw);
    if (change < 1e-10) break;
  }
  if (!location_in_cam.allFinite() || !std::isfinite(yaw)) {
    return Fail(result, LiftStatus::kInvalidInput, "lifted pose is not finite");
  }
  if (!(location_in_cam.z() > options.min_depth_m)) {
    std::ostringstream msg;
    msg << "lifted box centre depth " << location_in_cam.z()
        << " m is not in front of the camera";
    return Fail(result, LiftStatus::kBehindCamera, msg.str());
  }
  result->box.location_in_cam = location_in_cam;
  result->box.dims = dims;
  result->box.yaw = yaw;
  result->status = LiftStatus::kOk;
  return LiftStatus::kOk;
}

}  // namespace internal
}  // namespace keylift
