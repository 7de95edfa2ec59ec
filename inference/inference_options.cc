#include "inference/inference_options.h"

#include <cmath>
#include <sstream>
#include <stdexcept>

namespace keylift::inference {
namespace {

template <typename Enum, size_t N>
bool FromName(const std::string& name, const std::pair<Enum, const char*> (&names)[N], Enum* value) {
  for (const auto& [v, n] : names) {
    if (name == n) {
      *value = v;
      return true;
    }
  }
  return false;
}

template <typename Enum, size_t N>
const char* ToName(Enum value, const std::pair<Enum, const char*> (&names)[N]) {
  for (const auto& [v, n] : names) {
    if (v == value) return n;
  }
  return "unknown";
}

const std::pair<LiftFit, const char*> kLiftFits[] = {
    {LiftFit::kPair, "pair"}, {LiftFit::kKeypoints, "keypoints"}, {LiftFit::kKeypointsBox, "keypoints_box"}};
const std::pair<DimsMode, const char*> kDimsModes[] = {{DimsMode::kMixture, "mixture"},
                                                       {DimsMode::kArgmax, "argmax"}};
const std::pair<ScoreMode, const char*> kScoreModes[] = {
    {ScoreMode::kClass, "class"}, {ScoreMode::kGeometric, "geometric"}, {ScoreMode::kClassGeometric, "class_geometric"}};
const std::pair<GeometricConfidenceMode, const char*> kGeometricModes[] = {
    {GeometricConfidenceMode::kExtent, "extent"}, {GeometricConfidenceMode::kDepth, "depth"}};

[[noreturn]] void Refuse(const std::string& field, double value, const std::string& range) {
  std::ostringstream msg;
  msg << "InferenceOptions." << field << " = " << value << " (" << range << ")";
  throw std::invalid_argument(msg.str());
}

}  // namespace

const char* LiftFitToString(LiftFit value) { return ToName(value, kLiftFits); }
const char* DimsModeToString(DimsMode value) { return ToName(value, kDimsModes); }
const char* ScoreModeToString(ScoreMode value) { return ToName(value, kScoreModes); }
const char* GeometricConfidenceModeToString(GeometricConfidenceMode value) { return ToName(value, kGeometricModes); }
bool StringToLiftFit(const std::string& name, LiftFit* value) { return FromName(name, kLiftFits, value); }
bool StringToDimsMode(const std::string& name, DimsMode* value) { return FromName(name, kDimsModes, value); }
bool StringToScoreMode(const std::string& name, ScoreMode* value) { return FromName(name, kScoreModes, value); }
bool StringToGeometricConfidenceMode(const std::string& name, GeometricConfidenceMode* value) {
  return FromName(name, kGeometricModes, value);
}

void InferenceOptions::Check() const {
  if (!(score_threshold >= 0.0 && score_threshold < 1.0)) Refuse("score_threshold", score_threshold, "[0, 1)");
  if (!(visibility_threshold > 0.0 && visibility_threshold < 1.0)) {
    Refuse("visibility_threshold", visibility_threshold, "(0, 1)");
  }
  if (!(cut_side_margin >= 0.0 && cut_side_margin <= 0.5)) Refuse("cut_side_margin", cut_side_margin, "[0, 0.5]");
  if (!(orientation_sigma_scale > 0.0 && std::isfinite(orientation_sigma_scale))) {
    Refuse("orientation_sigma_scale", orientation_sigma_scale, "finite, > 0");
  }
  if (!(lift_fit_huber >= 0.0 && std::isfinite(lift_fit_huber))) {
    Refuse("lift_fit_huber", lift_fit_huber, "finite, >= 0");
  }
  for (int k = 0; k < 3; ++k) {
    if (!(covariance_dims_sigmas(k) >= 0.0 && std::isfinite(covariance_dims_sigmas(k)))) {
      Refuse("covariance_dims_sigmas(" + std::to_string(k) + ")", covariance_dims_sigmas(k), "finite, >= 0");
    }
  }
  for (int k = 0; k < 2; ++k) {
    if (!(covariance_shift_sigmas(k) >= 0.0 && std::isfinite(covariance_shift_sigmas(k)))) {
      Refuse("covariance_shift_sigmas(" + std::to_string(k) + ")", covariance_shift_sigmas(k), "finite, >= 0");
    }
  }
  if (!(frame_ground_min_class_score >= 0.0 && frame_ground_min_class_score <= 1.0)) {
    Refuse("frame_ground_min_class_score", frame_ground_min_class_score, "[0, 1]");
  }
  refine_options.Check();
  frame_ground_options.Check();
  if (frame_ground && !refine && lift_fit == LiftFit::kPair) {
    throw std::invalid_argument("InferenceOptions.frame_ground needs refine or a lift fit (lift_fit keypoints or "
                                "keypoints_box)");
  }
}

}  // namespace keylift::inference
