// One detection as the JSON object that `keylift detect` writes in
// OUT/json/<id>.json and keylift.Detector.detect() returns (one writer for
// both): the 2D box, scores, the 14 keypoints with visibility, sigma and use,
// orientation, dimensions, template, the lifted box (with its fit and
// covariance), and the refined or ground-corrected box with theirs. Needs
// nlohmann_json (header-only).
#pragma once

#include <vector>

#include <nlohmann/json.hpp>

#include "network/detector.h"
#include "solver/cad_template.h"

namespace keylift::network {

nlohmann::json DetectionJson(const Detection& detection, const std::vector<CadTemplate>& templates);

}  // namespace keylift::network
