// detect_bench: keylift detect's work per frame, stage by stage, at full
// KITTI resolution (1242 x 375 PNG in, the model's input size inside), on the
// torch threads given (default 2): PNG decode, network (preprocess, backbone
// + FPN, RPN, heads), closed-form lifting, Ceres refinement (with
// covariance), and drawing (DrawDetections + PNG encode). Frames are
// generated synthetic street scenes (held-out seed), encoded to PNG once.
// Peer, measured in the same run on the same detections: cv::solvePnP
// (SOLVEPNP_SQPNP) on each refined car's visible keypoints, so the
// refinement's cost reads as a ratio that survives a noisy machine.
//
//   GLIBC_TUNABLES=... OMP_WAIT_POLICY=PASSIVE ./build/bench/detect_bench --json detect_bench.json
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>

#include "apps/detection_drawing.h"
#include "cad_models/template_library.h"
#include "network/detector.h"
#include "synth/dataset_generator.h"
#include "util/file_io.h"

namespace {

using Clock = std::chrono::steady_clock;

double Ms(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

double Mean(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  return v.empty() ? 0.0 : s / v.size();
}

double Percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(p * (v.size() - 1) + 0.5))];
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"keylift detect per frame and per stage at full KITTI resolution", "detect_bench"};
  std::string model_path = keylift::network::DefaultModelPath();
  std::string json_path;
  int threads = 2, frames = 20, warmup = 2;
  uint64_t seed = 900001;
  app.add_option("--model", model_path, "model file")->capture_default_str();
  app.add_option("--threads", threads, "torch threads")->capture_default_str()->check(CLI::Range(1, 256));
  app.add_option("--frames", frames, "timed frames")->capture_default_str()->check(CLI::Range(1, 100000));
  app.add_option("--warmup", warmup, "untimed frames first")->capture_default_str()->check(CLI::Range(0, 1000));
  app.add_option("--seed", seed, "scene seed")->capture_default_str();
  app.add_option("--json", json_path, "write the results as JSON");
  bool no_nuisances = false;
  app.add_flag("--no-covariance-nuisances", no_nuisances,
               "leave the covariance nuisances out (DetectorOptions::covariance_dims_sigmas / "
               "covariance_shift_sigmas = 0), to time what they cost");
  bool frame_ground = false;
  app.add_flag("--frame-ground", frame_ground, "also fit one ground plane per frame (DetectorOptions::frame_ground)");
  std::string flip_average = "auto";
  app.add_option("--flip-average", flip_average, "auto|on|off (DetectorOptions::flip_average)")
      ->capture_default_str()
      ->check(CLI::IsMember({"auto", "on", "off"}));
  CLI11_PARSE(app, argc, argv);

  const auto templates = keylift::cad::LoadTemplates(keylift::cad::DefaultTemplatesPath());
  const keylift::synth::DatasetGenerator generator(templates, keylift::synth::CarDistribution::Default(),
                                                   keylift::synth::DefaultSynthCalib(), {},
                                                   keylift::synth::GeneratorOptions());
  const keylift::Camera& camera = generator.camera();
  std::vector<std::vector<unsigned char>> pngs(warmup + frames);
  keylift::synth::SynthFrame frame;
  for (int i = 0; i < warmup + frames; ++i) {
    generator.Generate(seed, i, &frame);
    cv::imencode(".png", frame.render.image, pngs[i]);
  }
  keylift::network::DetectorOptions options;
  options.threads = threads;
  options.refine = true;
  options.refine_options.covariance.compute = true;
  if (no_nuisances) {
    options.covariance_dims_sigmas = Eigen::Vector3d::Zero();
    options.covariance_shift_sigmas = Eigen::Vector2d::Zero();
  }
  options.frame_ground = frame_ground;
  options.flip_average = flip_average;
  const keylift::network::Detector detector(model_path, options);

  std::vector<double> decode, network, lift, refine, draw, total, pnp, cars;
  int pnp_failures = 0;
  for (int i = 0; i < warmup + frames; ++i) {
    const auto t0 = Clock::now();
    const cv::Mat image = cv::imdecode(pngs[i], cv::IMREAD_UNCHANGED);
    const auto t1 = Clock::now();
    keylift::network::DetectTimings timings;
    const std::vector<keylift::network::Detection> detections = detector.Detect(image, camera, &timings);
    const auto t2 = Clock::now();
    std::vector<unsigned char> out;
    cv::imencode(".png", keylift::DrawDetections(image, camera, detections), out);
    const auto t3 = Clock::now();
    // Peer: SQPNP on the same cars' visible keypoints (template points at the network's dims).
    double pnp_ms = 0;
    for (const auto& d : detections) {
      if (!d.refined) continue;
      std::vector<cv::Point3d> object_points;
      std::vector<cv::Point2d> image_points;
      for (int k = 0; k < keylift::kNumKeypoints; ++k) {
        if (d.visibility[k] < options.visibility_threshold) continue;
        const Eigen::Vector3d p = detector.templates()[d.template_id].KeypointInObject(k, d.dims);
        object_points.emplace_back(p.x(), p.y(), p.z());
        image_points.emplace_back(d.keypoints[k].x(), d.keypoints[k].y());
      }
      if (object_points.size() < 4) continue;
      cv::Mat rvec, tvec;
      const cv::Matx33d k(camera.fx(), 0, camera.cx(), 0, camera.fx(), camera.cy(), 0, 0, 1);
      const auto p0 = Clock::now();
      try {
        cv::solvePnP(object_points, image_points, k, cv::noArray(), rvec, tvec, false, cv::SOLVEPNP_SQPNP);
      } catch (const cv::Exception&) {
        ++pnp_failures;  // SQPNP asserts on (near-)degenerate point sets
      }
      pnp_ms += Ms(p0, Clock::now());
    }
    if (i < warmup) continue;
    decode.push_back(Ms(t0, t1));
    network.push_back(timings.preprocess_ms + timings.backbone_ms + timings.rpn_ms + timings.heads_ms);
    lift.push_back(timings.lift_ms);
    refine.push_back(timings.refine_ms);
    draw.push_back(Ms(t2, t3));
    total.push_back(Ms(t0, t3));
    pnp.push_back(pnp_ms);
    cars.push_back(static_cast<double>(detections.size()));
  }
  std::printf("keylift detect_bench: %d frames of %dx%d (seed %llu), %d threads, model %s (input %dx%d), "
              "test-time flip %s\n\n",
              frames, frame.render.image.cols, frame.render.image.rows, static_cast<unsigned long long>(seed), threads,
              model_path.c_str(), detector.config().input_width, detector.config().input_height,
              detector.flip_average() ? "on" : "off");
  std::printf("%-22s %9s %9s %9s\n", "stage (ms per frame)", "mean", "median", "p90");
  nlohmann::json stages;
  const auto row = [&](const char* name, const std::vector<double>& v) {
    std::printf("%-22s %9.2f %9.2f %9.2f\n", name, Mean(v), Percentile(v, 0.5), Percentile(v, 0.9));
    stages[name] = {{"mean_ms", Mean(v)}, {"median_ms", Percentile(v, 0.5)}, {"p90_ms", Percentile(v, 0.9)}};
  };
  row("decode", decode);
  row("network", network);
  row("lifting", lift);
  row("refinement", refine);
  row("drawing", draw);
  row("total", total);
  row("peer: solvePnP SQPNP", pnp);
  const double ratio = Mean(pnp) > 0 ? Mean(refine) / Mean(pnp) : 0.0;
  std::printf("\n%.1f detections per frame; refinement (with covariance) / SQPNP on the same cars: %.2fx "
              "(SQPNP threw on %d degenerate point sets); goal <= 300 ms per frame end to end: %s\n",
              Mean(cars), ratio, pnp_failures, Mean(total) <= 300.0 ? "met" : "NOT met");
  if (!json_path.empty()) {
    const nlohmann::json doc = {{"frames", frames},
                                {"threads", threads},
                                {"model", model_path},
                                {"input", {detector.config().input_width, detector.config().input_height}},
                                {"flip_average", detector.flip_average()},
                                {"detections_per_frame", Mean(cars)},
                                {"stages", stages},
                                {"refine_over_sqpnp", ratio},
                                {"sqpnp_failures", pnp_failures},
                                {"goal_300ms_met", Mean(total) <= 300.0}};
    keylift::util::WriteFileAtomically(json_path, doc.dump(2) + "\n");
  }
  return 0;
}
