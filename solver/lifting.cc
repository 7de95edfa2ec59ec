#include "solver/lifting.h"

#include <cmath>
#include <sstream>
#include <stdexcept>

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

  // Step 2: the visible vertical pair with the largest image height.
  int best = -1;
  double best_height = 0.0;
  bool any_visible = false;
  for (int p = 0; p < static_cast<int>(cad_template.vertical_pairs.size()); ++p) {
    const VerticalPair& pair = cad_template.vertical_pairs[p];
    if (!observation.IsVisible(pair.top) || !observation.IsVisible(pair.bottom)) continue;
    any_visible = true;
    const double height = std::abs(observation.uv_in_image[pair.top].y() -
                                   observation.uv_in_image[pair.bottom].y());
    if (height > best_height) {
      best_height = height;
      best = p;
    }
  }
  if (!any_visible) {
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
  const VerticalPair& pair = cad_template.vertical_pairs[best];
  const Eigen::Vector3d& k_top = cad_template.keypoints[pair.top];
  const Eigen::Vector3d& k_bottom = cad_template.keypoints[pair.bottom];
  const double metric_height = (k_bottom.y() - k_top.y()) * dims.h;
  if (!(metric_height > 0.0)) {
    return Fail(result, LiftStatus::kInvalidInput,
                "template '" + cad_template.name + "' vertical pair has no height");
  }
  // |Δv| = |K11| ΔY / (K22 (z + t_z)) for a segment parallel to camera y
  // (|K11|: a camera whose image v axis points up has K11 < 0).
  const double projective_depth = std::abs(camera.fy()) * metric_height /
                                  (camera.intrinsics()(2, 2) * best_height);
  const double depth = projective_depth - camera.translation().z();
  result->vertical_pair = best;
  result->pair_height_px = best_height;
  result->pair_depth_m = depth;
  if (!(depth > options.min_depth_m)) {
    std::ostringstream msg;
    msg << "lifted depth " << depth << " m is not in front of the camera";
    return Fail(result, LiftStatus::kBehindCamera, msg.str());
  }

  // Step 3: back-project the pair's image midpoint at that depth.
  const Eigen::Vector2d uv_mid =
      0.5 * (observation.uv_in_image[pair.top] + observation.uv_in_image[pair.bottom]);
  const Eigen::Vector3d mid_in_cam = camera.BackProject(uv_mid, depth);
  const Eigen::Vector3d k_mid = 0.5 * (k_top + k_bottom);
  const Eigen::Vector3d mid_in_obj = ScaledPointInObject<double>(dims.AsHwl(), k_mid);

  // Steps 4-5: yaw from the ray of the keypoint first, then of the centre.
  double yaw = YawFromAlpha(alpha, mid_in_cam.x(), mid_in_cam.z());
  Eigen::Vector3d location_in_cam = mid_in_cam - RotationY(yaw) * mid_in_obj;
  for (int iteration = 0; iteration < 20; ++iteration) {
    const double next_yaw = YawFromAlpha(alpha, location_in_cam.x(), location_in_cam.z());
    const double change = std::abs(WrapAngle(next_yaw - yaw));
    yaw = next_yaw;
    location_in_cam = mid_in_cam - RotationY(yaw) * mid_in_obj;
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
