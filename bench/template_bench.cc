// template_bench: what the CAD templates cost the geometry (issue 11,
// docs/CAD_TEMPLATES.md).
//
// On real KITTI Car labels (poses and dims of the frames of --split; frames
// without a calib use --calib), keypoints are placed on a car of a *true*
// shape (a template of --true-templates at the label's pose and dims),
// labelled visible by labelling::ComputeKeypointLabels (every labelled object
// of the frame occludes), perturbed by Gaussian pixel noise --sigma (seeded),
// and solved with each template of --templates by Lift and by Lift + Refine
// (keypoints only, orientation prior = the true alpha with sigma 0.1 rad, the
// label's dims). Printed: the median and the 10/90 % quantiles of the depth
// error (z_est - z_true) / z_true per (true shape, solving template), and the
// share of cars with a visible vertical pair.
//
// --class-stability: over the Car boxes of --split, the class histogram of
// cad::AssignTemplate and how often a +-5 % error (uniform, each of h, w, l
// on its own, 3 draws per car, seeded) changes the class, with the confusion
// counts and the mean keypoint displacement (metres, at the car's dims) a
// changed class causes.
//
// --oracle-out DIR: the "solver oracle": every Car of the split gets the
// keypoints of its own assigned template (of --templates) at its true pose,
// noise --sigma, Lift + Refine with that template, and DIR/<id>.txt gets KITTI
// result lines (score 1, the label's 2D box) for `keylift eval`.
//
//   ./build/bench/template_bench --kitti-root K --split K/ImageSets/val.txt --json t.json
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "cad_models/template_library.h"
#include "kitti/calib.h"
#include "kitti/dataset.h"
#include "kitti/image_sets.h"
#include "kitti/label.h"
#include "labelling/keypoint_labels.h"
#include "solver/geometry.h"
#include "solver/pose_refiner.h"
#include "synth/random.h"
#include "util/file_io.h"

namespace keylift {
namespace {

constexpr int kWidth = 1242;
constexpr int kHeight = 375;

double Quantile(std::vector<double> v, double q) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  const double pos = q * (v.size() - 1);
  const size_t lo = static_cast<size_t>(std::floor(pos));
  const size_t hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (pos - lo) * (v[hi] - v[lo]);
}

struct Frame {
  std::string id;
  std::vector<kitti::Object> objects;
  Camera camera;
};

// The observation of car `index` from a keypoint label, with pixel noise.
ObjectObservation Observe(const kitti::Object& car,
                          const kitti::KeypointLabel& label,
                          double sigma_px,
                          synth::Rng* rng) {
  ObjectObservation obs;
  for (int k = 0; k < kNumKeypoints; ++k) {
    obs.uv_in_image[k] = label.uv_in_image[k] +
                         Eigen::Vector2d(rng->Normal(0.0, sigma_px), rng->Normal(0.0, sigma_px));
    // The solver's sigma: the noise, at least 0.5 px; 0: not visible.
    obs.sigma_px[k] = label.visible[k] ? std::max(sigma_px, 0.5) : 0.0;
  }
  obs.dims = car.box.dims;
  obs.orientation = OrientationPrior{car.box.Alpha(), 0.1};
  return obs;
}

bool HasVisiblePair(const kitti::KeypointLabel& label) {
  for (const VerticalPair& pair : kVerticalPairs)
    if (label.visible[pair.top] && label.visible[pair.bottom]) return true;
  return false;
}

}  // namespace
}  // namespace keylift

int main(int argc, char** argv) {
  using namespace keylift;
  CLI::App app{"Depth bias of the CAD templates on real KITTI poses, and the solver oracle",
               "template_bench"};
  std::string kitti_root, split, calib_path, templates_path = cad::DefaultTemplatesPath();
  std::string true_templates_path, oracle_out, json_path;
  int max_frames = 300;
  double sigma = 2.0;
  uint64_t seed = 1;
  app.add_option("--kitti-root", kitti_root, "KITTI root (training/label_2)")->required();
  app.add_option("--split", split, "ImageSets file")->required();
  app.add_option("--calib", calib_path, "calib for frames without one (default: 000000's)");
  app.add_option("--templates", templates_path, "solving templates.json")->capture_default_str();
  app.add_option("--true-templates", true_templates_path,
                 "templates.json of the true shapes (default: --templates)");
  app.add_option("--max-frames", max_frames, "frames of the split (first ones; -1 = all)");
  app.add_option("--sigma", sigma, "keypoint pixel noise (sd)")->check(CLI::Range(0.0, 50.0));
  app.add_option("--seed", seed, "noise seed");
  app.add_option("--oracle-out", oracle_out, "write oracle KITTI results here instead");
  bool class_stability = false;
  app.add_flag("--class-stability", class_stability, "only the class histogram and its stability");
  app.add_option("--json", json_path, "write the figures as JSON (atomic)");
  CLI11_PARSE(app, argc, argv);
  try {
    const kitti::Dataset dataset(kitti_root);
    if (calib_path.empty()) calib_path = dataset.CalibPath("000000");
    const Camera fallback = kitti::ReadCalibFile(calib_path).camera2();
    // A frame's own calib when it has one (the five shared frames), else the fallback's.
    auto CameraOf = [&](const std::string& id) {
      return dataset.HasCalib(id) ? kitti::ReadCalibFile(dataset.CalibPath(id)).camera2() : fallback;
    };
    const auto solving = cad::LoadTemplates(templates_path);
    const auto truth =
        true_templates_path.empty() ? solving : cad::LoadTemplates(true_templates_path);
    std::vector<std::string> ids = kitti::ReadImageSet(split);
    if (max_frames >= 0 && static_cast<int>(ids.size()) > max_frames) ids.resize(max_frames);
    RefineOptions refine;
    refine.noise.use_box_fit = false;
    const labelling::KeypointLabelOptions label_options;

    if (class_stability) {
      const size_t n = solving.size();
      std::vector<int> histogram(n, 0);
      std::vector<std::vector<int>> confusion(n, std::vector<int>(n, 0));
      synth::Rng rng(seed);
      int draws = 0, flips = 0, cars = 0;
      double displacement = 0.0;
      for (const std::string& id : ids) {
        for (const kitti::Object& o : kitti::ReadLabelFile(dataset.LabelPath(id))) {
          if (o.type != "Car") continue;
          ++cars;
          const int a = cad::AssignTemplate(o.box.dims, solving);
          ++histogram[a];
          for (int r = 0; r < 3; ++r) {
            Dimensions noisy = o.box.dims;
            noisy.h *= rng.Uniform(0.95, 1.05);
            noisy.w *= rng.Uniform(0.95, 1.05);
            noisy.l *= rng.Uniform(0.95, 1.05);
            const int b = cad::AssignTemplate(noisy, solving);
            ++draws;
            ++confusion[a][b];
            if (a == b) continue;
            ++flips;
            double sum = 0.0;
            for (int k = 0; k < kNumKeypoints; ++k)
              sum += ScaledPointInObject<double>(
                         o.box.dims.AsHwl(), solving[a].cad.keypoints[k] - solving[b].cad.keypoints[k])
                         .norm();
            displacement += sum / kNumKeypoints;
          }
        }
      }
      std::printf("%d Car boxes of %s (%zu frames)\n| class | cars | share |\n|---|---|---|\n", cars,
                  split.c_str(), ids.size());
      nlohmann::json json;
      for (size_t t = 0; t < n; ++t) {
        std::printf("| %s | %d | %.1f %% |\n", solving[t].cad.name.c_str(), histogram[t],
                    100.0 * histogram[t] / std::max(1, cars));
        json["histogram"][solving[t].cad.name] = histogram[t];
      }
      std::printf("\n+-5 %% dims noise: class changed in %.1f %% of %d draws; mean keypoint "
                  "displacement of a change %.3f m\nconfusion (rows: class of the label dims, "
                  "columns: class of the noisy dims, %% of the row)\n",
                  100.0 * flips / std::max(1, draws), draws, displacement / std::max(1, flips));
      for (size_t a = 0; a < n; ++a) {
        int row = 0;
        for (int c : confusion[a]) row += c;
        std::printf("| %s |", solving[a].cad.name.c_str());
        for (size_t b = 0; b < n; ++b)
          std::printf(" %.1f |", 100.0 * confusion[a][b] / std::max(1, row));
        std::printf("\n");
      }
      json["flip_share"] = static_cast<double>(flips) / std::max(1, draws);
      json["mean_keypoint_displacement_m"] = displacement / std::max(1, flips);
      json["confusion"] = confusion;
      if (!json_path.empty()) util::WriteFileAtomically(json_path, json.dump(2) + "\n");
      return 0;
    }
    if (!oracle_out.empty()) {
      std::filesystem::create_directories(oracle_out);
      int cars = 0, solved = 0;
      std::vector<double> errors;
      for (size_t f = 0; f < ids.size(); ++f) {
        const std::string& id = ids[f];
        const auto objects = kitti::ReadLabelFile(dataset.LabelPath(id));
        const Camera camera = CameraOf(id);
        const auto labels = labelling::ComputeKeypointLabels(
            objects, camera.WithImageSize(kWidth, kHeight), solving, label_options);
        synth::Rng rng(synth::FrameSeed(seed, f));
        std::vector<kitti::Object> results;
        for (size_t i = 0; i < objects.size(); ++i) {
          if (!labels[i].labelled()) continue;
          ++cars;
          const ObjectObservation obs = Observe(objects[i], labels[i], sigma, &rng);
          RefineResult result;
          if (!LiftAndRefine(obs, solving[labels[i].template_id].cad, camera, refine, &result))
            continue;
          ++solved;
          kitti::Object r = objects[i];
          r.box = result.box;
          r.alpha = r.box.Alpha();
          r.truncation = -1;
          r.occlusion = -1;
          r.score = 1.0;
          results.push_back(r);
          errors.push_back((r.box.location_in_cam.z() - objects[i].box.location_in_cam.z()) /
                           objects[i].box.location_in_cam.z());
        }
        kitti::WriteLabelFile(oracle_out + "/" + id + ".txt", results);
      }
      std::printf("oracle: %zu frames, %d cars, %d solved (%.1f %%), depth error median %+.2f %%, "
                  "|error| median %.2f %%\n",
                  ids.size(), cars, solved, 100.0 * solved / std::max(1, cars),
                  100 * Quantile(errors, 0.5),
                  100 * [&] {
                    std::vector<double> a;
                    for (double e : errors) a.push_back(std::abs(e));
                    return Quantile(a, 0.5);
                  }());
      return 0;
    }

    // Shape-bias matrix.
    const size_t nt = truth.size(), ns = solving.size();
    std::vector<std::vector<std::vector<double>>> lift(nt, std::vector<std::vector<double>>(ns));
    auto refined = lift;
    std::vector<int> with_pair(nt, 0), total(nt, 0);
    for (size_t f = 0; f < ids.size(); ++f) {
      const std::string& id = ids[f];
      const auto objects = kitti::ReadLabelFile(dataset.LabelPath(id));
      const Camera camera = CameraOf(id);
      for (size_t t = 0; t < nt; ++t) {
        // Every car of the frame has the true shape t.
        const auto labels = labelling::ComputeKeypointLabels(
            objects, camera.WithImageSize(kWidth, kHeight), {truth[t]}, label_options);
        synth::Rng rng(synth::FrameSeed(seed, f * 64 + t));
        for (size_t i = 0; i < objects.size(); ++i) {
          if (!labels[i].labelled()) continue;
          ++total[t];
          if (!HasVisiblePair(labels[i])) continue;
          ++with_pair[t];
          const ObjectObservation obs = Observe(objects[i], labels[i], sigma, &rng);
          const double z = objects[i].box.location_in_cam.z();
          for (size_t s = 0; s < ns; ++s) {
            LiftResult lifted;
            if (Lift(obs, solving[s].cad, camera, LiftOptions(), &lifted))
              lift[t][s].push_back((lifted.box.location_in_cam.z() - z) / z);
            RefineResult result;
            if (LiftAndRefine(obs, solving[s].cad, camera, refine, &result))
              refined[t][s].push_back((result.box.location_in_cam.z() - z) / z);
          }
        }
      }
    }
    nlohmann::json json;
    json["frames"] = ids.size();
    json["sigma_px"] = sigma;
    json["templates"] = templates_path;
    json["true_templates"] = true_templates_path.empty() ? templates_path : true_templates_path;
    std::printf("%zu frames of %s, sigma %.1f px; depth error (z_est - z_true) / z_true, "
                "median [10 %%, 90 %%]\n",
                ids.size(), split.c_str(), sigma);
    for (const char* method : {"lift", "lift+refine"}) {
      const auto& m = std::string(method) == "lift" ? lift : refined;
      std::printf("\n%s: rows = true shape, columns = solving template\n| true \\ solved |",
                  method);
      for (size_t s = 0; s < ns; ++s) std::printf(" %s |", solving[s].cad.name.c_str());
      std::printf("\n|---|");
      for (size_t s = 0; s < ns; ++s) std::printf("---|");
      std::printf("\n");
      for (size_t t = 0; t < nt; ++t) {
        std::printf("| %s (%d cars, %.0f %% with a pair) |", truth[t].cad.name.c_str(), total[t],
                    100.0 * with_pair[t] / std::max(1, total[t]));
        for (size_t s = 0; s < ns; ++s) {
          const double med = Quantile(m[t][s], 0.5);
          std::printf(" %+.1f %% [%+.1f, %+.1f] |", 100 * med, 100 * Quantile(m[t][s], 0.1),
                      100 * Quantile(m[t][s], 0.9));
          json[method][truth[t].cad.name][solving[s].cad.name] = {
              {"median", med},
              {"q10", Quantile(m[t][s], 0.1)},
              {"q90", Quantile(m[t][s], 0.9)},
              {"n", m[t][s].size()}};
        }
        std::printf("\n");
      }
    }
    for (size_t t = 0; t < nt; ++t) {
      json["cars"][truth[t].cad.name] = total[t];
      json["with_visible_pair"][truth[t].cad.name] = with_pair[t];
    }
    if (!json_path.empty()) {
      util::WriteFileAtomically(json_path, json.dump(2) + "\n");
      std::printf("\nwrote %s\n", json_path.c_str());
    }
  } catch (const std::exception& e) {
    std::cerr << "template_bench: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
