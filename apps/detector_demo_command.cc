// keylift demo (with the network): one generated street scene (fixed seed,
// from the held-out seed range), the shipped model with and without Ceres
// refinement, a per-car table against the scene's ground truth, and the
// picture (apps/detection_drawing.h). `keylift demo --solver` is the
// solver-only demo (apps/demo_command.cc).
#include <CLI/CLI.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "apps/cli.h"
#include "apps/commands.h"
#include "apps/detection_drawing.h"
#include "apps/drawing.h"
#include "cad_models/template_library.h"
#include "kitti/box_overlap.h"
#include "network/detector.h"
#include "solver/geometry.h"
#include "synth/dataset_generator.h"
#include "util/statistics.h"

namespace keylift {
namespace {

using keylift::util::Median;

struct Match {
  int truth = -1;      // index into the labels
  int detection = -1;  // index into the detections, -1 when missed
};

// Greedy by score, 2D IoU >= 0.5, as keylift eval's pose errors.
std::vector<Match> MatchCars(const std::vector<kitti::Object>& truth,
                             const std::vector<network::Detection>& detections) {
  std::vector<int> order(detections.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = static_cast<int>(i);
  std::sort(order.begin(), order.end(),
            [&](int a, int b) { return detections[a].score > detections[b].score; });
  std::vector<Match> matches(truth.size());
  for (size_t t = 0; t < truth.size(); ++t) matches[t].truth = static_cast<int>(t);
  for (int d : order) {
    int best = -1;
    double best_iou = 0.5;
    for (size_t t = 0; t < truth.size(); ++t) {
      if (matches[t].detection >= 0) continue;
      const double iou = kitti::ImageBoxOverlap(detections[d].box2d, truth[t].box2d);
      if (iou >= best_iou) best_iou = iou, best = static_cast<int>(t);
    }
    if (best >= 0) matches[best].detection = d;
  }
  return matches;
}

double Degrees(double rad) { return rad * 180.0 / kPi; }

}  // namespace

int RunDetectorDemo(int argc, char** argv) {
  CLI::App app{"The detector end to end on one generated street scene: the shipped model with and\n"
               "without refinement against the scene's ground truth, and the picture.",
               "keylift demo"};
  std::string model_path = network::DefaultModelPath();
  std::string templates_path = cad::DefaultTemplatesPath();
  std::string out = "keylift_demo.png";
  uint64_t seed = 900001;
  int frame_index = 21;  // 9 cars, near and far
  int threads = 2;
  app.add_option("--model", model_path, "model file")->capture_default_str();
  app.add_option("--templates", templates_path, "CAD templates.json of the scene")->capture_default_str();
  app.add_option("--seed", seed, "scene seed (900001 and up: never trained on)")->capture_default_str();
  app.add_option("--frame", frame_index, "frame of that seed")->capture_default_str()->check(CLI::Range(0, 1 << 30));
  app.add_option("--out", out, "the picture (PNG)")->capture_default_str();
  app.add_option("--threads", threads, "torch threads")->capture_default_str()->check(CLI::Range(1, 256));
  if (std::optional<int> code = ParseCommandLine(&app, argc, argv)) return *code;
  const std::vector<cad::TemplateEntry> templates = cad::LoadTemplates(templates_path);
  const synth::DatasetGenerator generator(templates, synth::CarDistribution::Default(), synth::DefaultSynthCalib(),
                                          {}, synth::GeneratorOptions());
  synth::SynthFrame frame;
  generator.Generate(seed, frame_index, &frame);
  const Camera& camera = generator.camera();
  const cv::Mat& image = frame.render.image;

  network::DetectorOptions options;
  options.threads = threads;
  const network::Detector lifter(model_path, options);
  options.refine = true;
  options.refine_options.covariance.compute = true;
  const network::Detector refiner(model_path, options);
  const auto t0 = std::chrono::steady_clock::now();
  const std::vector<network::Detection> lifted = lifter.Detect(image, camera);
  const auto t1 = std::chrono::steady_clock::now();
  const std::vector<network::Detection> refined = refiner.Detect(image, camera);
  const auto t2 = std::chrono::steady_clock::now();
  const auto ms = [](auto a, auto b) { return std::chrono::duration<double, std::milli>(b - a).count(); };

  std::printf("keylift demo: scene %d of seed %llu (%dx%d, %zu labelled cars), model %s\n", frame_index,
              static_cast<unsigned long long>(seed), image.cols, image.rows, frame.labels.size(),
              model_path.c_str());
  std::printf("detect %.0f ms (lift), %.0f ms (lift + refine); %zu detections\n\n", ms(t0, t1), ms(t1, t2),
              refined.size());
  std::printf("%4s %6s %6s %7s | %7s %7s %5s | %7s %7s %5s %6s\n", "car", "box_h", "z_true", "yaw_tru", "z_lift",
              "dyaw", "IoU3D", "z_ref", "dyaw", "IoU3D", "sd_z");
  const std::vector<Match> lift_matches = MatchCars(frame.labels, lifted);
  const std::vector<Match> refine_matches = MatchCars(frame.labels, refined);
  std::vector<double> lift_dz, refine_dz, lift_iou, refine_iou;
  int found = 0;
  for (size_t t = 0; t < frame.labels.size(); ++t) {
    const kitti::Object& truth = frame.labels[t];
    const double z = truth.box.location_in_cam.z();
    std::printf("%4zu %6.0f %6.1f %7.1f |", t, truth.box2d(3) - truth.box2d(1), z, Degrees(truth.box.yaw));
    for (const auto* pass : {&lift_matches, &refine_matches}) {
      const std::vector<network::Detection>& dets = pass == &lift_matches ? lifted : refined;
      const int d = (*pass)[t].detection;
      if (d < 0 || !dets[d].has_box3d) {
        std::printf(" %7s %7s %5s %s", d < 0 ? "missed" : "no 3D", "", "", pass == &lift_matches ? "|" : "");
        continue;
      }
      const Box3d& box = dets[d].box;
      const double iou = kitti::Box3dOverlap(box, truth.box);
      const double dz = (box.location_in_cam.z() - z) / z;
      (pass == &lift_matches ? lift_dz : refine_dz).push_back(std::abs(dz));
      (pass == &lift_matches ? lift_iou : refine_iou).push_back(iou);
      std::printf(" %7.1f %7.1f %5.2f", box.location_in_cam.z(), Degrees(WrapAngle(box.yaw - truth.box.yaw)), iou);
      if (pass == &lift_matches) {
        std::printf(" |");
      } else {
        ++found;
        const auto& cov = dets[d].refinement.covariance;
        if (dets[d].refined && cov) std::printf(" %6.2f", std::sqrt((*cov)(2, 2)));
      }
    }
    std::printf("\n");
  }
  const auto mean = [](const std::vector<double>& v) {
    double s = 0;
    for (double x : v) s += x;
    return v.empty() ? std::nan("") : s / v.size();
  };
  std::printf("\nfound %d of %zu cars; median |depth error| lift %.1f %% -> refine %.1f %%; "
              "mean 3D IoU lift %.2f -> refine %.2f\n",
              found, frame.labels.size(), 100 * Median(lift_dz), 100 * Median(refine_dz), mean(lift_iou),
              mean(refine_iou));
  std::vector<Box3d> truth_boxes;
  for (const kitti::Object& o : frame.labels) truth_boxes.push_back(o.box);
  const std::filesystem::path out_path(out);
  if (out_path.has_parent_path()) std::filesystem::create_directories(out_path.parent_path());
  WritePngAtomically(out, DrawDetections(image, camera, refined, truth_boxes));
  std::printf("picture (truth green, refined orange, bird's-eye view on the right): %s\n",
              std::filesystem::absolute(out_path).c_str());
  return 0;
}

}  // namespace keylift
