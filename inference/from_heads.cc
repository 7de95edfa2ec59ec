#include "inference/from_heads.h"

#include <chrono>
#include <stdexcept>
#include <string>

namespace keylift::inference {
namespace {

using Clock = std::chrono::steady_clock;

double Ms(Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double, std::milli>(b - a).count(); }

void CheckHeads(const DetectionHeads& heads, size_t index, size_t num_templates) {
  if (heads.class_probs.size() != num_templates || heads.dims_per_class.size() != num_templates ||
      heads.orientation_bins.empty()) {
    throw std::invalid_argument("FromHeads: detection " + std::to_string(index) + " has " +
                                std::to_string(heads.class_probs.size()) + " class probabilities, " +
                                std::to_string(heads.dims_per_class.size()) + " class dims and " +
                                std::to_string(heads.orientation_bins.size()) + " orientation bins for " +
                                std::to_string(num_templates) + " templates");
  }
}

// The frame ground's cars: the refined ones with a covariance, or without
// refine the lifts with one.
void ApplyGround(const InferenceOptions& options, std::vector<DetectedObject>* objects) {
  std::vector<GroundInput> cars;
  std::vector<DetectedObject*> owners;
  for (DetectedObject& o : *objects) {
    const std::optional<Eigen::Matrix4d>& covariance =
        options.refine ? (o.is_refined() ? o.refined->covariance : std::nullopt) : o.lifted.covariance;
    if (!o.has_box3d() || (options.refine && !o.is_refined()) || !covariance) continue;
    const std::optional<Eigen::Matrix4d>& weight = options.refine ? o.refined->ground_weight : o.lifted.ground_weight;
    cars.push_back({o.box(), *covariance, weight, o.heads.class_score >= options.frame_ground_min_class_score});
    owners.push_back(&o);
  }
  const std::vector<std::optional<GroundCorrection>> corrections = GroundFrame(cars, options.frame_ground_options);
  for (size_t k = 0; k < owners.size(); ++k) owners[k]->ground = corrections[k];
}

}  // namespace

const Box3d& DetectedObject::box() const {
  if (ground) return ground->box;
  if (is_refined()) return refined->refinement.box;
  return lifted.lift.box;
}

std::optional<Eigen::Matrix4d> DetectedObject::covariance(const InferenceOptions& options) const {
  if (ground) return ground->covariance;
  if (options.refine) return is_refined() ? refined->covariance : std::nullopt;
  return has_box3d() ? lifted.covariance : std::nullopt;
}

std::vector<DetectedObject> FromHeads(const std::vector<DetectionHeads>& heads,
                                      const std::vector<CadTemplate>& templates,
                                      const Camera& camera,
                                      const InferenceOptions& options,
                                      InferenceTimings* timings) {
  options.Check();
  if (!camera.has_image_size()) throw std::invalid_argument("FromHeads: the camera needs the image size");
  std::vector<DetectedObject> objects;
  for (size_t i = 0; i < heads.size(); ++i) {
    if (heads[i].class_score < options.score_threshold) continue;
    CheckHeads(heads[i], i, templates.size());
    DetectedObject o;
    o.heads = heads[i];
    o.selected = SelectKeypoints(o.heads, camera, options);
    const auto lift_start = Clock::now();
    const CadTemplate& cad_template = templates[o.selected.template_id];
    o.lifted = LiftObject(o.selected, o.heads, cad_template, camera, options);
    const auto refine_start = Clock::now();
    if (options.refine && o.lifted.has_box3d) {
      o.refined = RefineObject(o.lifted, o.heads, cad_template, camera, options);
    }
    if (timings != nullptr) {
      timings->lift_ms += Ms(lift_start, refine_start);
      timings->refine_ms += Ms(refine_start, Clock::now());
    }
    objects.push_back(std::move(o));
  }
  if (options.frame_ground) {
    const auto ground_start = Clock::now();
    ApplyGround(options, &objects);
    if (timings != nullptr) timings->refine_ms += Ms(ground_start, Clock::now());
  }
  // The geometric confidence of the reported box: from its covariance, or a
  // pair lift's from its depth sigma alone (along z).
  std::vector<double> class_scores, geometric;
  for (DetectedObject& o : objects) {
    const std::optional<Eigen::Matrix4d> covariance = o.covariance(options);
    if (covariance) {
      o.geometric_confidence = GeometricConfidence(*covariance, o.box(), options.geometric_confidence);
    } else if (!options.refine && o.has_box3d()) {
      const double s2 = o.lifted.depth_sigma_m * o.lifted.depth_sigma_m;
      o.geometric_confidence = GeometricConfidence(Eigen::Matrix2d(Eigen::Vector2d(0.0, s2).asDiagonal()), o.box(),
                                                   options.geometric_confidence);
    }
    class_scores.push_back(o.heads.class_score);
    geometric.push_back(o.geometric_confidence);
  }
  const std::vector<double> scores = Scores(class_scores, geometric, options.score_mode);
  for (size_t k = 0; k < objects.size(); ++k) objects[k].score = scores[k];
  return objects;
}

}  // namespace keylift::inference
