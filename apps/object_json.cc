#include "apps/object_json.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "solver/plausibility.h"
#include "util/json_file.h"

namespace keylift {
namespace {

using nlohmann::json;

class FieldError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

[[noreturn]] void Fail(const std::string& field, const std::string& problem) {
  throw FieldError(field + ": " + problem);
}

double Number(const json& value, const std::string& field) {
  if (!value.is_number()) Fail(field, "expected a number, got " + util::JsonExcerpt(value));
  const double x = value.get<double>();
  if (!std::isfinite(x)) Fail(field, "is not finite");
  return x;
}

// An integral number in [min, max]; JSON has no integer type, so 1242.0
// counts, 1242.5 and 1e30 do not (a cast would truncate or overflow).
int Integer(const json& value, const std::string& field, int min, int max) {
  const double x = Number(value, field);
  if (x != std::floor(x) || x < min || x > max) {
    Fail(field, "expected an integer in " + std::to_string(min) + ".." + std::to_string(max) +
                    ", got " + util::JsonExcerpt(value));
  }
  return static_cast<int>(x);
}

std::vector<double> Numbers(const json& value, const std::string& field, size_t count) {
  if (!value.is_array() || (count > 0 && value.size() != count)) {
    Fail(field, "expected an array of " + std::to_string(count) + " numbers, got " +
                    util::JsonExcerpt(value));
  }
  std::vector<double> numbers;
  for (size_t i = 0; i < value.size(); ++i) {
    numbers.push_back(Number(value[i], field + "[" + std::to_string(i) + "]"));
  }
  return numbers;
}

void ParseKeypoint(const json& value, const std::string& field, double keypoint_sigma_px, ObjectRecord* record, int k) {
  if (!value.is_array() || (value.size() != 2 && value.size() != 3)) {
    Fail(field, "expected [u, v] or [u, v, confidence], got " + util::JsonExcerpt(value));
  }
  const std::vector<double> numbers = Numbers(value, field, value.size());
  const double confidence = numbers.size() == 3 ? numbers[2] : 1.0;
  if (confidence < 0.0 || confidence > 1.0) {
    Fail(field + "[2]", "confidence must be in [0, 1], got " + std::to_string(confidence));
  }
  for (int i = 0; i < 2; ++i) {
    const std::string problem = limits::MagnitudeProblem(
        numbers[i], limits::kMaxPixelCoordinate, i == 0 ? "u" : "v", "px");
    if (!problem.empty()) Fail(field + "[" + std::to_string(i) + "]", problem);
  }
  record->observation.uv_in_image[k] = Eigen::Vector2d(numbers[0], numbers[1]);
  record->confidence[k] = confidence;
  // The solver's sigma of a keypoint at this confidence; 0: not visible.
  const double sigma = confidence > 0.0 ? keypoint_sigma_px / std::sqrt(confidence) : 0.0;
  if (confidence > 0.0 && !(sigma <= kMaxKeypointSigmaPx)) {
    Fail(field + "[2]", "confidence " + std::to_string(confidence) + " is too small: its sigma would exceed " +
                            std::to_string(kMaxKeypointSigmaPx) + " px (use 0 for a keypoint that is not visible)");
  }
  record->observation.sigma_px[k] = sigma;
}

int TemplateId(const json& value,
               const std::string& field,
               const std::vector<cad::TemplateEntry>& templates) {
  if (value.is_number_integer()) {
    // Compared as 64-bit integers: get<int>() would wrap 4294967296 to 0.
    const bool in_range = value.is_number_unsigned()
                              ? value.get<uint64_t>() < templates.size()
                              : value.get<int64_t>() >= 0 &&
                                    static_cast<uint64_t>(value.get<int64_t>()) < templates.size();
    if (!in_range) {
      Fail(field, "template id " + util::JsonExcerpt(value) + " is not in 0.." +
                      std::to_string(static_cast<int64_t>(templates.size()) - 1));
    }
    return static_cast<int>(value.get<int64_t>());
  }
  if (value.is_string()) {
    for (size_t i = 0; i < templates.size(); ++i) {
      if (templates[i].cad.name == value.get<std::string>()) return static_cast<int>(i);
    }
    Fail(field, "unknown template name " + util::JsonExcerpt(value));
  }
  Fail(field, "expected a template id or name, got " + util::JsonExcerpt(value));
}

ObjectRecord ParseObject(const json& value,
                         const std::string& field,
                         const std::vector<cad::TemplateEntry>& templates,
                         double keypoint_sigma_px) {
  if (!value.is_object()) Fail(field, "expected an object");
  for (const char* required : {"dims_hwl", "keypoints"}) {
    if (!value.contains(required)) Fail(field, std::string("missing field \"") + required + "\"");
  }
  ObjectRecord record;
  record.id = value.contains("id") ? (value["id"].is_string() ? value["id"].get<std::string>()
                                                               : util::JsonExcerpt(value["id"]))
                                   : field;
  ObjectObservation& obs = record.observation;
  // Dims are checked before AssignTemplate uses them: its own error knows
  // neither the file nor the field.
  const std::vector<double> dims = Numbers(value["dims_hwl"], field + ".dims_hwl", 3);
  obs.dims = Dimensions{dims[0], dims[1], dims[2]};
  if (!obs.dims.IsValid()) Fail(field + ".dims_hwl", "dimensions must be > 0");
  for (int i = 0; i < 3; ++i) {
    if (dims[i] > limits::kMaxDimensionM) {
      Fail(field + ".dims_hwl[" + std::to_string(i) + "]",
           limits::MagnitudeProblem(dims[i], limits::kMaxDimensionM, "dimension", "m"));
    }
  }
  record.template_id = value.contains("template")
                           ? TemplateId(value["template"], field + ".template", templates)
                           : cad::AssignTemplate(obs.dims, templates);

  const json& keypoints = value["keypoints"];
  if (keypoints.is_array()) {
    if (keypoints.size() != kNumKeypoints) {
      Fail(field + ".keypoints", "expected " + std::to_string(kNumKeypoints) +
                                     " entries in DESIGN order, got " +
                                     std::to_string(keypoints.size()));
    }
    for (int k = 0; k < kNumKeypoints; ++k) {
      ParseKeypoint(keypoints[k], field + ".keypoints[" + std::to_string(k) + "]", keypoint_sigma_px, &record, k);
    }
  } else if (keypoints.is_object()) {
    for (const auto& [name, entry] : keypoints.items()) {
      const int k = KeypointIndexFromName(name);
      if (k < 0) Fail(field + ".keypoints", "unknown keypoint name \"" + name.substr(0, 60) + "\"");
      ParseKeypoint(entry, field + ".keypoints." + name, keypoint_sigma_px, &record, k);
    }
  } else {
    Fail(field + ".keypoints", "expected an array of 14 [u, v, confidence] or an object by name");
  }

  if (value.contains("alpha") && value.contains("orientation_bins")) {
    Fail(field, "give either \"alpha\" or \"orientation_bins\", not both");
  }
  if (value.contains("alpha_sigma") && !value.contains("alpha")) {
    Fail(field + ".alpha_sigma", "given without \"alpha\"");
  }
  if (value.contains("alpha")) {
    OrientationPrior prior;
    prior.alpha = Number(value["alpha"], field + ".alpha");
    prior.sigma = value.contains("alpha_sigma")
                      ? Number(value["alpha_sigma"], field + ".alpha_sigma")
                      : 10.0 * kPi / 180.0;
    if (!(prior.sigma > 0.0)) Fail(field + ".alpha_sigma", "must be > 0");
    obs.orientation = prior;
  } else if (value.contains("orientation_bins")) {
    const std::vector<double> bins =
        Numbers(value["orientation_bins"], field + ".orientation_bins", kNumOrientationBins);
    try {
      obs.orientation = OrientationPrior::FromBins(bins);
    } catch (const std::invalid_argument& e) {
      Fail(field + ".orientation_bins", e.what());
    }
  }
  if (value.contains("box2d")) {
    const std::vector<double> b = Numbers(value["box2d"], field + ".box2d", 4);
    if (!(b[2] > b[0] && b[3] > b[1])) Fail(field + ".box2d", "needs x2 > x1 and y2 > y1");
    for (int i = 0; i < 4; ++i) {
      const std::string problem =
          limits::MagnitudeProblem(b[i], limits::kMaxPixelCoordinate, "coordinate", "px");
      if (!problem.empty()) Fail(field + ".box2d[" + std::to_string(i) + "]", problem);
    }
    obs.box2d = Eigen::Vector4d(b[0], b[1], b[2], b[3]);
  }
  if (value.contains("score")) record.score = Number(value["score"], field + ".score");
  return record;
}

json MaybeNumber(double x) { return std::isfinite(x) ? json(x) : json(nullptr); }

}  // namespace

ObjectsFile ParseObjectsJson(const json& document,
                             const std::string& path,
                             const std::vector<cad::TemplateEntry>& templates,
                             double keypoint_sigma_px) {
  try {
    if (!document.is_object() || !document.contains("objects") ||
        !document["objects"].is_array()) {
      Fail("(top level)", "expected {\"objects\": [...]}");
    }
    ObjectsFile file;
    if (document.contains("image_width")) {
      file.image_width = Integer(document["image_width"], "image_width", 1, limits::kMaxImageSide);
    }
    if (document.contains("image_height")) {
      file.image_height =
          Integer(document["image_height"], "image_height", 1, limits::kMaxImageSide);
    }
    const std::string size_problem = limits::ImageSizeProblem(file.image_width, file.image_height);
    if (!size_problem.empty()) Fail("image_width, image_height", size_problem);
    const json& objects = document["objects"];
    for (size_t i = 0; i < objects.size(); ++i) {
      file.objects.push_back(
          ParseObject(objects[i], "objects[" + std::to_string(i) + "]", templates, keypoint_sigma_px));
    }
    return file;
  } catch (const FieldError& e) {
    throw std::runtime_error(path + ": " + e.what());
  }
}

ObjectsFile ReadObjectsJson(const std::string& path,
                            const std::vector<cad::TemplateEntry>& templates,
                            double keypoint_sigma_px) {
  return ParseObjectsJson(util::ReadJsonFile(path, "objects file"), path, templates, keypoint_sigma_px);
}

json ObjectToJson(const ObjectRecord& record) {
  const ObjectObservation& obs = record.observation;
  json keypoints = json::array();
  for (int k = 0; k < kNumKeypoints; ++k) {
    keypoints.push_back({obs.uv_in_image[k].x(), obs.uv_in_image[k].y(), record.confidence[k]});
  }
  json value = {{"id", record.id},
                {"template", record.template_id},
                {"dims_hwl", {obs.dims.h, obs.dims.w, obs.dims.l}},
                {"keypoints", keypoints},
                {"score", record.score}};
  if (obs.orientation) {
    value["alpha"] = obs.orientation->alpha;
    value["alpha_sigma"] = obs.orientation->sigma;
  }
  if (obs.box2d) value["box2d"] = {(*obs.box2d)(0), (*obs.box2d)(1), (*obs.box2d)(2), (*obs.box2d)(3)};
  return value;
}

json PoseToJson(const ObjectRecord& record, const RefineResult& result) {
  json value = {{"id", record.id},
                {"template", record.template_id},
                {"status", RefineStatusName(result.status)},
                {"message", result.summary.message},
                {"quality_flags", QualityFlagsToString(result.quality_flags)}};
  value["lift"] = {{"status", LiftStatusName(result.lift.status)},
                   {"vertical_pair", result.lift.vertical_pair},
                   {"pair_height_px", result.lift.pair_height_px},
                   {"pair_depth_m", result.lift.pair_depth_m}};
  if (result.lift.from_box2d) value["lift"]["from_box2d"] = true;
  if (result.status != RefineStatus::kOk) return value;
  const Box3d& box = result.box;
  value["location"] = {box.location_in_cam.x(), box.location_in_cam.y(), box.location_in_cam.z()};
  value["yaw"] = box.yaw;
  value["alpha"] = box.Alpha();
  value["dims_hwl"] = {box.dims.h, box.dims.w, box.dims.l};
  json residuals = json::array();
  for (double r : result.summary.keypoint_residual_px) residuals.push_back(r < 0 ? json(nullptr) : json(r));
  value["summary"] = {{"converged", result.summary.converged},
                      {"iterations", result.summary.iterations},
                      {"num_starts", result.summary.num_starts},
                      {"num_visible_keypoints", result.summary.num_visible_keypoints},
                      {"initial_cost", MaybeNumber(result.summary.initial_cost)},
                      {"final_cost", MaybeNumber(result.summary.final_cost)},
                      {"keypoint_residual_px", residuals},
                      {"chi2", MaybeNumber(result.summary.chi2)},
                      {"dof", result.summary.dof},
                      {"residual_scale", MaybeNumber(result.summary.residual_scale)},
                      {"brief_report", result.summary.BriefReport()}};
  if (result.covariance) {
    json rows = json::array();
    for (int r = 0; r < 4; ++r) {
      rows.push_back({(*result.covariance)(r, 0), (*result.covariance)(r, 1),
                      (*result.covariance)(r, 2), (*result.covariance)(r, 3)});
    }
    value["covariance_xyz_yaw"] = rows;
  } else {
    value["covariance_xyz_yaw"] = nullptr;
  }
  return value;
}

kitti::Object ToKittiResult(const ObjectRecord& record,
                            const RefineResult& result,
                            const Camera& camera,
                            int image_width,
                            int image_height) {
  kitti::Object o;
  o.type = "Car";
  o.truncation = -1.0;
  o.occlusion = -1;
  o.box = result.box;
  o.alpha = result.box.Alpha();
  o.score = record.score;
  if (record.observation.box2d) {
    o.box2d = *record.observation.box2d;
  } else {
    // A box reaching behind the camera covers the image from its side: the
    // whole image is the honest rectangle.
    Eigen::Vector4d rect = ProjectedRectangle(result.box, camera)
                               .value_or(Eigen::Vector4d(0.0, 0.0, image_width, image_height));
    rect(0) = std::clamp(rect(0), 0.0, image_width - 1.0);
    rect(2) = std::clamp(rect(2), 0.0, image_width - 1.0);
    rect(1) = std::clamp(rect(1), 0.0, image_height - 1.0);
    rect(3) = std::clamp(rect(3), 0.0, image_height - 1.0);
    o.box2d = rect;
  }
  return o;
}

}  // namespace keylift
