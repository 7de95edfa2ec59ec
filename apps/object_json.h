// The JSON schema of `keylift refine` (documented in README.md): reading
// objects, writing refined poses, and the KITTI result line of a pose.
#pragma once

#include <array>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "cad_models/template_library.h"
#include "kitti/label.h"
#include "solver/camera.h"
#include "solver/pose_refiner.h"

namespace keylift {

struct ObjectRecord {
  std::string id;
  int template_id = 0;
  double score = 1.0;
  // The file's keypoint confidences c in [0, 1] (0: not visible), and the
  // observation with each visible keypoint's sigma_px = s / sqrt(c), s the
  // reader's keypoint_sigma_px (the pixel sigma at confidence 1).
  std::array<double, kNumKeypoints> confidence{};
  ObjectObservation observation;
};

struct ObjectsFile {
  int image_width = 1242;
  int image_height = 375;
  std::vector<ObjectRecord> objects;
};

// Throws std::runtime_error("path: objects[3].keypoints[5]: ...") naming the
// offending field, for malformed JSON (with the parser's byte position),
// missing or mistyped fields, NaN/inf, wrong counts and unknown templates.
// keypoint_sigma_px: the pixel sigma of a keypoint at confidence 1 (keylift
// refine --keypoint-sigma).
ObjectsFile ReadObjectsJson(const std::string& path,
                            const std::vector<cad::TemplateEntry>& templates,
                            double keypoint_sigma_px = 1.0);
ObjectsFile ParseObjectsJson(const nlohmann::json& document,
                             const std::string& path,
                             const std::vector<cad::TemplateEntry>& templates,
                             double keypoint_sigma_px = 1.0);

// The inverse of ParseObjectsJson for one object (used by `keylift demo`):
// the keypoints' confidences are the record's `confidence`.
nlohmann::json ObjectToJson(const ObjectRecord& record);

nlohmann::json PoseToJson(const ObjectRecord& record, const RefineResult& result);

// A KITTI result line: type Car, truncation/occlusion -1, the 2D box given in
// the input or else the projected box clipped to the image (the whole image
// when the box reaches behind the camera), the refined box and the input
// score.
kitti::Object ToKittiResult(const ObjectRecord& record,
                            const RefineResult& result,
                            const Camera& camera,
                            int image_width,
                            int image_height);

}  // namespace keylift
