// keylift calibrate: measures a model's covariance calibration on labelled
// frames and writes the model with it (network/calibration.h).
//
//   keylift calibrate --model runs/mine/model.pt --kitti-root data/val --out models/mine.pt
//   keylift detect --model models/mine.pt ... --refine     (uses it)
//
// The frames need label_2 and keypoints_2 (keylift synth writes both; keylift
// label makes keypoints_2 for real KITTI). A frame that cannot be read gets
// one message naming the file; the others count, and the exit code is 3.
#include <CLI/CLI.hpp>

#include <cstdio>
#include <filesystem>
#include <optional>
#include <string>
#include <unistd.h>
#include <vector>

#include <opencv2/imgcodecs.hpp>

#include "apps/cli.h"
#include "apps/commands.h"
#include "kitti/calib.h"
#include "kitti/dataset.h"
#include "kitti/image_sets.h"
#include "kitti/keypoint_label.h"
#include "kitti/label.h"
#include "network/calibration.h"
#include "network/data.h"
#include "network/detector.h"
#include "network/model_file.h"
#include "util/file_io.h"

namespace keylift {
namespace {

namespace fs = std::filesystem;

std::string Triple(const Eigen::Vector3d& v) {
  char text[64];
  std::snprintf(text, sizeof(text), "%.3f,%.3f,%.3f", v(0), v(1), v(2));
  return text;
}

std::string Pair(const Eigen::Vector2d& v) {
  char text[48];
  std::snprintf(text, sizeof(text), "%.3f,%.3f", v(0), v(1));
  return text;
}

}  // namespace

int RunCalibrate(int argc, char** argv) {
  CLI::App app{"Measures a model's covariance calibration on labelled frames (KITTI layout with\n"
               "label_2 and keypoints_2) and writes the model with it: the relative error of its\n"
               "dimensions and the keypoint shift its cars share, which keylift detect --refine adds\n"
               "to the covariance (the height's also widens the lift's depth sigma that ranks unrefined\n"
               "detections), and the scale of its orientation spreads, which the detector applies\n"
               "(network/calibration.h). Use frames the model was not trained on,\n"
               "and not the frames you report on.",
               "keylift calibrate"};
  std::string model_path = network::DefaultModelPath(), kitti_root, split, out_path, report_path;
  int max_frames = 0;
  network::DetectorOptions options;
  app.add_option("--model", model_path, "model file to calibrate")->capture_default_str();
  app.add_option("--kitti-root", kitti_root, "KITTI-layout root with training/{image_2,calib,label_2,keypoints_2}")
      ->required();
  app.add_option("--split", split, "a file of frame ids (default: every label_2 file)");
  app.add_option("--max-frames", max_frames, "use at most this many frames (0: all)")->check(CLI::Range(0, 1 << 30));
  app.add_option("--out", out_path, "the calibrated model file (may be --model itself)")->required();
  app.add_option("--report", report_path, "also write the calibration as JSON here");
  app.add_option("--threads", options.threads, "torch threads")->check(CLI::Range(1, 256));
  app.add_option("--score-threshold", options.score_threshold, "drop detections below this box score")
      ->capture_default_str()->check(FiniteRange(0.0, 0.999999));
  app.add_option("--device", options.device, "cpu or cuda")->check(CLI::IsMember({"cpu", "cuda"}));
  AddFlipAverageOption(&app, &options.flip_average);
  if (std::optional<int> code = ParseCommandLine(&app, argc, argv)) return *code;
  if (fs::is_directory(out_path)) throw UsageError("--out " + out_path + " is a folder; give the model file to write");

  // The orientation spreads as the heads give them: the calibration
  // measures their scale (a model calibrated before keeps no say in it).
  options.orientation_sigma_scale = 1.0;
  const network::Detector detector(model_path, options);
  const kitti::Dataset dataset(kitti_root);
  std::vector<std::string> ids = split.empty() ? dataset.IdsIn("label_2") : kitti::ReadImageSet(split);
  if (max_frames > 0 && static_cast<int>(ids.size()) > max_frames) ids.resize(max_frames);
  if (ids.empty()) throw std::runtime_error(kitti_root + ": no labelled frames (training/label_2)");

  network::CalibrationAccumulator accumulator;  // over the keypoints the detector used
  int failed = 0;
  const char* line_start = isatty(fileno(stderr)) ? "\n" : "";  // below the progress line
  {
    Progress progress("calibrate", static_cast<int64_t>(ids.size()));
    for (size_t f = 0; f < ids.size(); ++f) {
      const std::string& id = ids[f];
      try {
        const network::LabelledFrame frame = network::ReadLabelledFrame(dataset, id, cv::IMREAD_UNCHANGED, true);
        accumulator.Add(detector.Detect(frame.image, frame.calib.camera2()), frame.labels, frame.keypoints);
      } catch (const std::exception& e) {
        std::fprintf(stderr, "%skeylift calibrate: frame %s: %s\n", line_start, id.c_str(), e.what());
        ++failed;
      }
      progress.Update(static_cast<int64_t>(f + 1), " frames, " + std::to_string(accumulator.matched_cars()) + " cars matched");
    }
  }
  const std::string source = kitti_root + (split.empty() ? "" : " split " + split) + ", " +
                             std::to_string(accumulator.frames()) + " frames, test-time flip " +
                             (detector.flip_average() ? "on" : "off");
  const network::CovarianceCalibration c = accumulator.Finish(source);

  std::printf("keylift calibrate: %s on %s\n", model_path.c_str(), source.c_str());
  std::printf("  matched cars             %d (%d with >= %d shared visible keypoints)\n", c.matched_cars,
              c.shift_cars, network::CalibrationAccumulator::kMinShiftKeypoints);
  std::printf("  dims h,w,l  robust std of log(predicted/true)  %s   (mean %+.3f,%+.3f,%+.3f)\n",
              Triple(c.dims_sigmas).c_str(), c.dims_log_bias(0), c.dims_log_bias(1), c.dims_log_bias(2));
  std::printf("  shift u,v   per-car weighted mean error / median sigma: robust std %s, independent errors\n"
              "              alone %s, shared part %s\n",
              Pair(c.measured_shift).c_str(), Pair(c.independent_shift).c_str(), Pair(c.shift_sigmas).c_str());
  std::printf("  keypoint sigmas: spread about each car's mean / sigma^2 = %.3f (1 = calibrated, < 1 too wide)\n",
              c.keypoint_sigma_ratio);
  std::printf("  orientation: rms of |alpha error| / spread (errors < 90 deg) = %.3f, the spreads' scale (1 = calibrated)\n",
              c.orientation_sigma_scale);
  if (const auto& previous = detector.calibration()) {
    std::printf("  replaces dims %s, shift %s, orientation scale %.3f (%s)\n", Triple(previous->dims_sigmas).c_str(),
                Pair(previous->shift_sigmas).c_str(), previous->orientation_sigma_scale, previous->source.c_str());
  }
  network::WriteCalibratedModel(model_path, c, out_path);
  if (!report_path.empty()) {
    util::WriteFileAtomically(report_path, network::CalibrationToJson(c) + "\n");
  }
  std::printf("keylift calibrate: wrote %s%s%s (%d frames failed)\n", out_path.c_str(),
              report_path.empty() ? "" : " and ", report_path.c_str(), failed);
  return failed > 0 ? kExitPartial : kExitOk;
}

}  // namespace keylift
