// keylift demo --solver: the solver on seeded, generated KITTI-like cars. Each car gets
// a CAD template, its keypoints are projected through KITTI's P2 with pixel
// noise, and Lift + Refine recover the 3D box; a table compares with the
// truth. --objects-out/--calib-out write the same cars as input for
// `keylift refine`, --truth-out their true boxes as KITTI label lines (in
// --objects-out order) so that a caller can score what refine returns.
#include <CLI/CLI.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <numeric>
#include <random>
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
#include "util/statistics.h"

namespace keylift {
namespace {

using keylift::util::Median;

}  // namespace

int RunDemo(int argc, char** argv) {
  std::vector<char*> rest;
  bool solver = false;
  for (int i = 0; i < argc; ++i) {
    if (i > 0 && std::string(argv[i]) == "--solver") {
      solver = true;
    } else {
      rest.push_back(argv[i]);
    }
  }
#ifdef KEYLIFT_HAVE_NETWORK
  if (!solver) return RunDetectorDemo(argc, argv);
#else
  if (!solver) std::fprintf(stderr, "keylift demo: built without the network; the solver demo\n");
#endif
  return RunSolverDemo(static_cast<int>(rest.size()), rest.data());
}

int RunSolverDemo(int argc, char** argv) {
  CLI::App app{"Lift + Refine on seeded, generated KITTI-like cars (no data needed).",
               "keylift demo --solver"};
  int num_cars = 12;
  unsigned seed = 1;
  double sigma_px = 1.0;
  std::string templates_path = cad::DefaultTemplatesPath();
  std::string objects_out, calib_out, truth_out;
  app.add_option("--cars", num_cars, "number of cars")->capture_default_str()->check(CLI::Range(1, 1000000));
  app.add_option("--seed", seed, "random seed")->capture_default_str();
  app.add_option("--sigma", sigma_px, "keypoint pixel noise (sd)")->capture_default_str()->check(FiniteRange(0.0, 100.0));
  app.add_option("--templates", templates_path, "CAD templates.json")->capture_default_str();
  app.add_option("--objects-out", objects_out, "write the observations as `keylift refine` input");
  app.add_option("--calib-out", calib_out, "write the KITTI calib used");
  app.add_option("--truth-out", truth_out,
                 "write the true boxes as KITTI label lines, one per car in --objects-out order");
  if (std::optional<int> code = ParseCommandLine(&app, argc, argv)) return *code;

  const std::vector<cad::TemplateEntry> library = cad::LoadTemplates(templates_path);
  const Camera camera = Camera::KittiDefault();
  const int width = 1242, height = 375;
  std::mt19937 rng(seed);
  // Lateral offset as a fraction of depth keeps cars inside the ~80 deg view.
  std::uniform_real_distribution<double> x_over_z(-0.6, 0.6), z_dist(6.0, 45.0),
      yaw_dist(-kPi, kPi);
  std::uniform_int_distribution<int> template_dist(0, static_cast<int>(library.size()) - 1);
  std::normal_distribution<double> noise(0.0, 1.0);
  const double prior_sigma = 10.0 * kPi / 180.0;

  RefineOptions options;
  // Every visible keypoint's sigma in the solver (the noise, at least 0.5 px).
  const double keypoint_sigma_px = std::max(0.5, sigma_px);
  options.covariance.compute = true;

  std::printf("keylift demo: %d cars, seed %u, keypoint noise %.2f px, KITTI P2 (drive 0000)\n",
              num_cars, seed, sigma_px);
  std::printf("%4s %-10s %7s %7s %7s %8s %8s %6s %5s  %s\n", "car", "template", "z_true",
              "z_lift", "z_ref", "dz_ref%", "dyaw_deg", "sd_z", "iter", "flags");
  std::vector<double> depth_errors, yaw_errors, lift_errors;
  nlohmann::json objects = nlohmann::json::array();
  std::vector<kitti::Object> truths;
  int failures = 0;
  for (int i = 0; i < num_cars; ++i) {
    ObjectRecord record;
    record.id = "car_" + std::to_string(i);
    Box3d truth;
    // Redraw until at least 4 keypoints land in the image.
    for (int attempt = 0; attempt < 100; ++attempt) {
      record.template_id = template_dist(rng);
      record.observation = ObjectObservation();
      const CadTemplate& cad = library[record.template_id].cad;
      truth.dims = cad.mean_dims;
      const double z = z_dist(rng);
      truth.location_in_cam = Eigen::Vector3d(x_over_z(rng) * z, 1.65, z);
      truth.yaw = yaw_dist(rng);
      // Visible: the 8 keypoints nearest to the camera that land in the image.
      std::vector<int> ids(kNumKeypoints);
      std::iota(ids.begin(), ids.end(), 0);
      std::sort(ids.begin(), ids.end(), [&](int a, int b) {
        return truth.PointInCamera(cad.keypoints[a]).norm() <
               truth.PointInCamera(cad.keypoints[b]).norm();
      });
      int shown = 0;
      for (int id : ids) {
        const Eigen::Vector2d uv = camera.Project(truth.PointInCamera(cad.keypoints[id]));
        const Eigen::Vector2d noisy = uv + sigma_px * Eigen::Vector2d(noise(rng), noise(rng));
        if (shown >= 8 || noisy.x() < 0 || noisy.y() < 0 || noisy.x() > width - 1 ||
            noisy.y() > height - 1) {
          continue;
        }
        record.observation.uv_in_image[id] = noisy;
        record.observation.sigma_px[id] = keypoint_sigma_px;
        record.confidence[id] = 1.0;
        ++shown;
      }
      if (shown >= 4) break;
    }
    const CadTemplate& cad = library[record.template_id].cad;
    ObjectObservation& obs = record.observation;
    obs.dims = truth.dims;
    obs.orientation = OrientationPrior{WrapAngle(truth.Alpha() + prior_sigma * noise(rng)), prior_sigma};
    objects.push_back(ObjectToJson(record));
    kitti::Object truth_label;
    truth_label.type = "Car";
    truth_label.box = truth;
    truth_label.alpha = truth.Alpha();
    if (const auto rect = ProjectedRectangle(truth, camera)) truth_label.box2d = *rect;
    truths.push_back(truth_label);

    RefineResult result;
    const bool ok = LiftAndRefine(obs, cad, camera, options, &result);
    if (!ok) {
      ++failures;
      std::printf("%4d %-10s %7.2f %7s %7s %8s %8s %6s %5s  %s: %s\n", i, cad.name.c_str(),
                  truth.location_in_cam.z(), "-", "-", "-", "-", "-", "-",
                  RefineStatusName(result.status), result.summary.message.c_str());
      continue;
    }
    const double z = truth.location_in_cam.z();
    const double dz = 100.0 * (result.box.location_in_cam.z() - z) / z;
    const double dyaw = WrapAngle(result.box.yaw - truth.yaw) * 180.0 / kPi;
    const double sd_z = result.covariance ? std::sqrt((*result.covariance)(2, 2)) : std::nan("");
    depth_errors.push_back(std::abs(dz));
    yaw_errors.push_back(std::abs(dyaw));
    lift_errors.push_back(100.0 * std::abs(result.lift.box.location_in_cam.z() - z) / z);
    std::printf("%4d %-10s %7.2f %7.2f %7.2f %8.2f %8.2f %6.3f %5d  %s\n", i, cad.name.c_str(), z,
                result.lift.box.location_in_cam.z(), result.box.location_in_cam.z(), dz, dyaw,
                sd_z, result.summary.iterations,
                QualityFlagsToString(result.quality_flags).c_str());
  }
  std::printf("\nrefined %zu of %d cars; median |depth error| lift %.2f%% -> refine %.2f%%, "
              "median |yaw error| %.2f deg\n",
              depth_errors.size(), num_cars, Median(lift_errors), Median(depth_errors),
              Median(yaw_errors));
  if (!objects_out.empty()) {
    const nlohmann::json document = {{"image_width", width}, {"image_height", height},
                                     {"objects", objects}};
    util::WriteFileAtomically(objects_out, document.dump(2) + "\n");
    std::printf("wrote %s\n", objects_out.c_str());
  }
  if (!truth_out.empty()) {
    kitti::WriteLabelFile(truth_out, truths);
    std::printf("wrote %s\n", truth_out.c_str());
  }
  if (!calib_out.empty()) {
    kitti::Calib calib;
    calib.P0 = calib.P1 = calib.P2 = calib.P3 = camera.projection();
    kitti::WriteCalibFile(calib_out, calib);
    std::printf("wrote %s\n", calib_out.c_str());
  }
  return failures == num_cars ? 1 : 0;
}

}  // namespace keylift
