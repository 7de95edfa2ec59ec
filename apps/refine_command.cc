// keylift refine: Lift + Refine for objects given as JSON (schema in
// README.md, "keylift refine"), writing poses as JSON and KITTI result lines.
#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iostream>
#include <sstream>
#include <stdexcept>
#include <optional>
#include <string>
#include <vector>

#include "apps/cli.h"
#include "apps/commands.h"
#include "apps/object_json.h"
#include "cad_models/template_library.h"
#include "kitti/calib.h"
#include "kitti/label.h"
#include "solver/pose_refiner.h"
#include "util/file_io.h"

namespace keylift {

int RunRefine(int argc, char** argv) {
  CLI::App app{
      "Refines the 3D pose of cars from 2D keypoints: the paper's closed-form lifting, then a "
      "Ceres problem over [x, y, z, yaw] (README.md documents the JSON schema).",
      "keylift refine"};
  std::string objects_path, calib_path, out_path, kitti_out_path;
  std::string templates_path = cad::DefaultTemplatesPath();
  RefineOptions options;
  int threads = 1;
  app.add_option("--objects", objects_path, "input objects (JSON)")->required();
  app.add_option("--calib", calib_path, "KITTI calib file (P2 is used)")->required();
  app.add_option("--out", out_path, "output poses as JSON (default: stdout)");
  app.add_option("--kitti-out", kitti_out_path, "also write KITTI result lines (16 columns)");
  app.add_option("--templates", templates_path, "CAD templates.json")->capture_default_str();
  // Each keypoint's sigma is keypoint_sigma_px / sqrt(its confidence).
  double keypoint_sigma_px = 1.0;
  app.add_option("--keypoint-sigma", keypoint_sigma_px, "keypoint pixel sigma at confidence 1")
      ->capture_default_str()
      ->check(FiniteRange(1e-3, 1e4));
  app.add_option("--huber", options.noise.keypoint_huber, "per-keypoint Huber threshold (sigmas)")
      ->capture_default_str();
  app.add_flag("!--no-box-fit", options.noise.use_box_fit, "ignore the 2D boxes");
  // A car with no visible vertical pair starts from its 2D box (flagged lift_from_box).
  options.lift.box_fallback = true;
  app.add_flag("!--no-box-fallback", options.lift.box_fallback,
               "no pose for a car without a visible vertical keypoint pair (default: lift it from its 2D box,\n"
               "quality flag lift_from_box)");
  app.add_flag("--refine-dims", options.priors.refine_dimensions,
               "also refine (h, w, l) around the given dims (prior --dims-sigma)");
  app.add_option("--dims-sigma", options.priors.dims_sigma_m, "dimension prior sigma (m)")
      ->capture_default_str();
  app.add_flag("--ground", options.priors.use_ground_plane, "ground-plane prior (camera height)");
  app.add_option("--camera-height", options.priors.ground_offset_m, "camera height above ground (m)")
      ->capture_default_str();
  app.add_flag("--covariance", options.covariance.compute,
               "report the 4x4 covariance of [x, y, z, yaw]");
  app.add_option("--threads", threads, "threads for the batch")->capture_default_str();
  if (const std::optional<int> code = ParseCommandLine(&app, argc, argv)) return *code;

  if (threads < 0) throw UsageError("--threads must be >= 0 (0 = all cores)");
  // The reader refuses implausible P2s with file and line (solver/plausibility.h).
  const Camera calib_camera = kitti::ReadCalibFile(calib_path).camera2();
  const std::vector<cad::TemplateEntry> library = cad::LoadTemplates(templates_path);
  const ObjectsFile input = ReadObjectsJson(objects_path, library, keypoint_sigma_px);
  // The objects file says the image size (default KITTI's 1242 x 375); the
  // box fit needs it to know which sides the border cuts.
  const Camera camera = calib_camera.WithImageSize(input.image_width, input.image_height);
  options.Check();

  // In chunks, for progress on large inputs (100,000 objects: ~9 s); each
  // object's result depends on that object alone.
  constexpr size_t kChunk = 2000;
  std::vector<RefineResult> results;
  results.reserve(input.objects.size());
  {
    Progress progress("refine: objects", static_cast<int64_t>(input.objects.size()));
    for (size_t begin = 0; begin < input.objects.size(); begin += kChunk) {
      const size_t end = std::min(input.objects.size(), begin + kChunk);
      std::vector<LiftAndRefineItem> items;
      for (size_t i = begin; i < end; ++i) {
        items.push_back({input.objects[i].observation,
                         &library[input.objects[i].template_id].cad, &camera});
      }
      std::vector<RefineResult> chunk = LiftAndRefineBatch(items, options, threads);
      for (RefineResult& r : chunk) results.push_back(std::move(r));
      progress.Update(static_cast<int64_t>(end));
    }
  }

  int failed = 0;
  nlohmann::json out = {{"format", "keylift-poses-1"}, {"objects", nlohmann::json::array()}};
  std::vector<kitti::Object> kitti_objects;
  for (size_t i = 0; i < results.size(); ++i) {
    const RefineResult& result = results[i];
    out["objects"].push_back(PoseToJson(input.objects[i], result));
    if (result.status != RefineStatus::kOk) {
      ++failed;
      std::cerr << "keylift refine: " << objects_path << ": objects[" << i << "] ("
                << input.objects[i].id << "): " << RefineStatusName(result.status) << ": "
                << result.summary.message << "\n";
      continue;
    }
    kitti_objects.push_back(ToKittiResult(input.objects[i], result, camera, input.image_width,
                                          input.image_height));
  }
  // Strings come from parsed JSON (valid UTF-8); replace guards the rest.
  const std::string text = out.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) + "\n";
  if (out_path.empty()) {
    std::cout << text;
  } else {
    util::WriteFileAtomically(out_path, text);
  }
  if (!kitti_out_path.empty()) kitti::WriteLabelFile(kitti_out_path, kitti_objects);
  std::cerr << "keylift refine: " << results.size() - failed << " of " << results.size()
            << " objects refined\n";
  return failed == 0 ? 0 : 3;
}

}  // namespace keylift
