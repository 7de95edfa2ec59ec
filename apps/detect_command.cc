// keylift detect: 3D cars in images with a trained model (network/detector.h).
//
//   keylift detect --kitti-root /data/synth_val --out /tmp/det        (the shipped model)
//   keylift detect --model m.pt --images frames/ --calib calib.txt --out /tmp/det --refine --draw
//   keylift eval --gt /data/synth_val --results /tmp/det/data
//
// Writes OUT/data/<id>.txt (KITTI result lines), OUT/json/<id>.json (every
// output per object) and with --draw OUT/vis/<id>.png (apps/detection_drawing.h). A frame that cannot be read (missing or corrupt image,
// missing calib) gets one message naming the file; the others complete and the
// exit code is 3 when some frames failed.
#include <CLI/CLI.hpp>

#include <cctype>
#include <cmath>
#include <chrono>
#include <cstdio>
#include <unistd.h>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "apps/cli.h"
#include "apps/commands.h"
#include "apps/detection_drawing.h"
#include "apps/drawing.h"
#include "apps/image_header.h"
#include "apps/shards.h"
#include "kitti/calib.h"
#include "kitti/dataset.h"
#include "kitti/image_sets.h"
#include "kitti/label.h"
#include "network/detection_json.h"
#include "network/detector.h"
#include "util/file_io.h"

namespace keylift {
namespace {

namespace fs = std::filesystem;

struct Frame {
  std::string id;
  std::string image_path;
  std::string calib_path;
};

// The file name's extension in lower case (".png").
std::string LowerExtension(const std::string& path) {
  std::string ext = fs::path(path).extension().string();
  for (char& ch : ext) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
  return ext;
}

// --images names a list (a .txt or .lst file) rather than one image.
bool IsImageList(const std::string& path) {
  const std::string ext = LowerExtension(path);
  return ext == ".txt" || ext == ".lst";
}

std::vector<Frame> ListFrames(const std::string& images, const std::string& calib,
                              const std::string& kitti_root, const std::string& split) {
  std::vector<Frame> frames;
  if (!kitti_root.empty()) {
    const kitti::Dataset dataset(kitti_root);
    const std::vector<std::string> ids =
        split.empty() ? dataset.IdsIn("image_2") : kitti::ReadImageSet(split);
    for (const std::string& id : ids) frames.push_back({id, dataset.ImagePath(id), dataset.CalibPath(id)});
    return frames;
  }
  if (images.empty() || calib.empty()) {
    throw std::runtime_error("give --kitti-root DIR, or --images FILE|DIR with --calib FILE|DIR or --intrinsics");
  }
  std::vector<std::string> paths;
  if (fs::is_directory(images)) {
    for (const auto& entry : fs::directory_iterator(images)) {
      const std::string ext = LowerExtension(entry.path().string());
      if (entry.is_regular_file() && (ext == ".png" || ext == ".jpg" || ext == ".jpeg")) {
        paths.push_back(entry.path().string());
      }
    }
    std::sort(paths.begin(), paths.end());
  } else if (IsImageList(images)) {
    // A list: one image path per line (relative to the list's folder), blank lines and # comments skipped.
    std::ifstream in(images);
    if (!in) throw std::runtime_error(images + ": cannot read the image list");
    std::string line;
    for (int number = 1; std::getline(in, line); ++number) {
      const size_t begin = line.find_first_not_of(" \t\r");
      if (begin == std::string::npos || line[begin] == '#') continue;
      const std::string path = line.substr(begin, line.find_last_not_of(" \t\r") - begin + 1);
      paths.push_back(fs::path(path).is_absolute() ? path : (fs::path(images).parent_path() / path).string());
    }
    if (paths.empty()) throw std::runtime_error(images + ": the image list names no image");
  } else {
    paths.push_back(images);
  }
  for (const std::string& p : paths) {
    const std::string id = fs::path(p).stem().string();
    const std::string c = fs::is_directory(calib) ? (fs::path(calib) / (id + ".txt")).string() : calib;
    frames.push_back({id, p, c});
  }
  return frames;
}

}  // namespace

int RunDetect(int argc, char** argv) {
  CLI::App app{"Finds cars in 3D with a trained keylift model; writes KITTI result lines\n"
               "(OUT/data/<id>.txt, for keylift eval) and every output as JSON (OUT/json/<id>.json).",
               "keylift detect"};
  std::string model_path = network::DefaultModelPath(), images, calib, kitti_root, split, out_dir;
  network::DetectorOptions options;
  bool draw = false;
  std::string shard_text;
  app.add_option("--model", model_path, "model file (keylift train's RUN_DIR/model.pt)")->capture_default_str();
  app.add_option("--images", images,
                 "an image file, a folder of PNG/JPEG images, or a list (.txt/.lst, one path per line)");
  app.add_option("--calib", calib, "a KITTI calib file for every image, or a folder of <id>.txt");
  std::vector<double> intrinsics;
  app.add_option("--intrinsics", intrinsics, "instead of --calib: fx,fy,cx,cy (pixels) of every image")
      ->delimiter(',')->expected(4);
  app.add_option("--kitti-root", kitti_root, "a KITTI-layout root (training/image_2, training/calib)");
  app.add_option("--split", split, "a file of frame ids (with --kitti-root)");
  app.add_option("--out", out_dir, "output folder")->required();
  app.add_flag("--refine", options.refine, "Ceres refinement of every lifted box");
  bool no_fallback = false;
  app.add_flag("--no-hidden-pair-fallback", no_fallback,
               "no 3D box when no vertical keypoint pair is visible (default: lift from the most visible pair)");
  app.add_flag("--draw", draw, "also write OUT/vis/<id>.png: boxes, keypoints and a bird's-eye view");
  DrawOptions draw_options;
  app.add_option("--draw-min-score", draw_options.min_score, "--draw shows the detections scoring at least this")
      ->capture_default_str()
      ->check(FiniteRange(0.0, 1.0));
  app.add_option("--visibility-threshold", options.visibility_threshold,
                 "a keypoint takes part in the lift and refinement at this visibility probability or above")
      ->capture_default_str()
      ->check(FiniteRange(0.01, 0.99));
  app.add_option("--cut-side-margin", options.cut_side_margin,
                 "leave out keypoints within this fraction of the box of a side the image border cuts\n"
                 "(the network squeezes a truncated car's keypoints beyond the border inside; 0: off)")
      ->capture_default_str()
      ->check(FiniteRange(0.0, 0.5));
  std::string lift_pairs = options.refine_options.lift.combine_pairs ? "combined" : "tallest";
  app.add_option("--lift-pairs", lift_pairs,
                 "lift depth from the tallest visible vertical keypoint pair (the paper's) or from every\n"
                 "visible pair combined, weighted by its depth's predicted variance")
      ->capture_default_str()->check(CLI::IsMember({"tallest", "combined"}));
  app.add_option("--lift-fit", options.lift_fit,
                 "the lift's location: from its vertical pair(s) alone (pair, the paper's), then fitted to every\n"
                 "visible keypoint (keypoints) or to them and the 2D box's sides at --box-sigma(-v) (keypoints_box),\n"
                 "by weighted linear least squares at the lift's yaw (closed form, no solver)")
      ->capture_default_str()->check(CLI::IsMember({"pair", "keypoints", "keypoints_box"}));
  app.add_option("--dims", options.dims_mode, "dimensions: mixture (over the class probabilities) or argmax")
      ->capture_default_str()->check(CLI::IsMember({"mixture", "argmax"}));
  app.add_option("--score", options.score_mode,
                 "detection score: class, geometric (1/(1+r), r from the reported box's location covariance,\n"
                 "the refined one with --refine, else the lift's; see --geometric-confidence), class_geometric\n"
                 "(their product), auto (= class_geometric)")
      ->capture_default_str()->check(CLI::IsMember({"auto", "class", "geometric", "class_geometric"}));
  app.add_option("--geometric-confidence", options.geometric_confidence,
                 "the geometric score's r: extent (the bird's-eye location sigma along the box's length and width\n"
                 "over its length and width, combined) or depth (sigma_z in metres, the earlier definition)")
      ->capture_default_str()->check(CLI::IsMember({"extent", "depth"}));
  CLI::Option* box_sigma_option =
      app.add_option("--box-sigma", options.refine_options.noise.box_sigma_px,
                     "refinement: pixel sigma of the 2D-box fit term on every side, or with --box-sigma-v on\n"
                     "the left and right ones (0: no box term; default 2 px left/right, 0.7 px top/bottom)")
          ->check(FiniteRange(0.0, 1000.0));
  CLI::Option* box_sigma_v_option =
      app.add_option("--box-sigma-v", options.refine_options.noise.box_sigma_v_px,
                     "refinement: pixel sigma of the 2D box's top and bottom sides (0: --box-sigma's)")
          ->check(FiniteRange(0.0, 1000.0));
  app.add_option("--residual-scale", options.residual_scale,
                 "widen each car's covariance (the fitted lift's, the refined one's; and the depth sigma that\n"
                 "ranks it) by its fit's reduced chi-square where that is above 1")
      ->capture_default_str();
  app.add_option("--covariance-box-sigma", options.refine_options.covariance.box_sigma_px,
                 "refinement: the box term's sigma in the covariance only, every side (0: the pose's sigmas)")
      ->capture_default_str()->check(FiniteRange(0.0, 1e6));
  std::ostringstream lift_fit_huber;
  lift_fit_huber << options.lift_fit_huber;
  app.add_option("--refine-huber", options.refine_options.noise.keypoint_huber,
                 "refinement: Huber threshold of each keypoint's residual, in its sigmas (the lift fit's\n"
                 "is " + lift_fit_huber.str() + ")")
      ->capture_default_str()->check(FiniteRange(0.01, 100.0));
  app.add_option("--refine-box-huber", options.refine_options.noise.box_huber,
                 "refinement: Huber threshold of each 2D-box side's residual, in its sigmas")
      ->capture_default_str()->check(FiniteRange(0.01, 100.0));
  app.add_flag("--refine-dims", options.refine_options.priors.refine_dimensions,
               "refinement: also refine (h, w, l) around the network's, sigma --dims-sigma (Ceres back end;\n"
               "its covariance keeps the box term)");
  app.add_option("--dims-sigma", options.refine_options.priors.dims_sigma_m, "refinement: dimension prior sigma, m")
      ->capture_default_str()->check(FiniteRange(0.001, 10.0));
  app.add_flag("--ground", options.refine_options.priors.use_ground_plane,
               "refinement: ground-plane prior, each box's bottom centre --camera-height below the camera\n"
               "(flat ground; with --refine-dims it sets the scale the image alone cannot)");
  app.add_option("--camera-height", options.refine_options.priors.ground_offset_m,
                 "refinement: camera height above the ground, m (KITTI 1.65)")
      ->capture_default_str()->check(FiniteRange(0.1, 100.0));
  app.add_flag("--frame-ground", options.frame_ground,
               "fit one ground plane per frame to its refined cars (without --refine, its fitted lifts;\n"
               "--camera-height below the camera, tilt fitted) and correct each car's scale towards the plane\n"
               "of the others (solver/frame_ground.h)");
  app.add_option("--frame-ground-sigma", options.frame_ground_options.height_sigma_m,
                 "--frame-ground: sigma of the ground's height under a car beyond what the fitted tilt explains, m")
      ->capture_default_str()->check(FiniteRange(0.001, 10.0));
  app.add_option("--frame-ground-covariance-sigma", options.frame_ground_options.covariance_height_sigma_m,
                 "--frame-ground: the ground height sigma the reported covariance assumes, m, an absolute\n"
                 "value (the boxes keep --frame-ground-sigma's update; 0: --frame-ground-sigma)")
      ->capture_default_str()->check(FiniteRange(0.0, 10.0));
  double tilt_sigma_deg = options.frame_ground_options.tilt_sigma_rad * 180.0 / M_PI;
  app.add_option("--frame-ground-tilt", tilt_sigma_deg, "--frame-ground: prior sigma of the plane's pitch and roll, degrees")
      ->capture_default_str()->check(FiniteRange(0.01, 45.0));
  app.add_option("--ground-sigma", options.refine_options.priors.ground_sigma_m,
                 "refinement: ground-plane prior sigma, m (slopes, pitch, suspension)")
      ->capture_default_str()->check(FiniteRange(0.001, 10.0));
  std::vector<double> covariance_dims, covariance_shift;
  app.add_option("--covariance-dims-sigma", covariance_dims,
                 "H,W,L relative uncertainty of the held dimensions, added to the refined covariance (H also\n"
                 "to the lift's depth sigma; 0,0,0: left out; default: the model file's calibration, see\n"
                 "keylift calibrate)")
      ->expected(3)->delimiter(',')->check(FiniteRange(0.0, 10.0));
  app.add_option("--covariance-shift-sigma", covariance_shift,
                 "refinement: U,V sigma of a shift shared by an object's keypoints, in its median predicted\n"
                 "keypoint sigma, added to the covariance (0,0: left out; default: the model file's calibration)")
      ->expected(2)->delimiter(',')->check(FiniteRange(0.0, 100.0));
  double orientation_scale = 0.0;
  CLI::Option* orientation_scale_option = app.add_option("--orientation-sigma-scale", orientation_scale,
                 "factor on the orientation head's spread (the refiner's yaw prior, its yaw starts, the lift's\n"
                 "yaw variance; default: the model file's calibration, or 1)")
      ->check(FiniteRange(1e-3, 100.0));
  app.add_option("--threads", options.threads, "torch threads")->check(CLI::Range(1, 256));
  app.add_option("--score-threshold", options.score_threshold, "drop detections below this box score")
      ->check(FiniteRange(0.0, 0.999999));
  app.add_option("--shard", shard_text,
                 "K/N: only the K-th of N contiguous blocks of the frame list (0 <= K < N); writes "
                 "OUT/shards/K-of-N.json for keylift merge");
  app.add_option("--device", options.device, "cpu or cuda")->check(CLI::IsMember({"cpu", "cuda"}));
  AddFlipAverageOption(&app, &options.flip_average);
  std::vector<int> input_size;
  app.add_option("--input-size", input_size,
                 "W,H: run the network at this input size (multiples of 32; default: the model's)")
      ->expected(2)->delimiter(',')->check(CLI::Range(32, 8192));
  if (std::optional<int> code = ParseCommandLine(&app, argc, argv)) return *code;
  if (!input_size.empty()) {  // DetectorOptions::Check refuses sizes that are not multiples of 32
    options.input_width = input_size[0];
    options.input_height = input_size[1];
  }
  options.hidden_pair_fallback = !no_fallback;
  options.frame_ground_options.camera_height_m = options.refine_options.priors.ground_offset_m;
  options.frame_ground_options.tilt_sigma_rad = tilt_sigma_deg * M_PI / 180.0;
  if (options.frame_ground && !options.refine && options.lift_fit == "pair") {
    throw UsageError("--frame-ground needs --refine or a lift fit (--lift-fit keypoints or keypoints_box)");
  }
  if (options.frame_ground && options.refine_options.priors.use_ground_plane) {
    throw UsageError("--frame-ground and --ground both use the ground: give one (the frame's plane would count "
                     "each car's ground prior twice)");
  }
  options.refine_options.lift.combine_pairs = lift_pairs == "combined";
  options.refine_options.covariance.compute = options.refine;
  if (!covariance_dims.empty()) {
    options.covariance_dims_sigmas = Eigen::Vector3d(covariance_dims[0], covariance_dims[1], covariance_dims[2]);
  }
  // Given, it is checked by DetectorOptions::Check (NaN passes CLI::Range).
  if (orientation_scale_option->count() > 0) options.orientation_sigma_scale = orientation_scale;
  if (!covariance_shift.empty()) {
    options.covariance_shift_sigmas = Eigen::Vector2d(covariance_shift[0], covariance_shift[1]);
  }
  if (options.refine_options.priors.refine_dimensions) {
    // The Ceres back end: its covariance keeps the box term and has the dimension prior.
    options.refine_options.covariance.box_sigma_px = 0.0;
    if (!covariance_dims.empty() || !covariance_shift.empty()) {
      throw UsageError("--covariance-dims-sigma / --covariance-shift-sigma need dims held (not --refine-dims)");
    }
  }
  if (box_sigma_option->count() > 0 && box_sigma_v_option->count() == 0) {
    options.refine_options.noise.box_sigma_v_px = 0.0;  // --box-sigma alone: every side
  }
  if (options.refine_options.noise.box_sigma_px == 0.0 && box_sigma_v_option->count() > 0 &&
      options.refine_options.noise.box_sigma_v_px > 0.0) {
    throw UsageError("--box-sigma 0 leaves the box term out: drop --box-sigma-v, or give the left and "
                     "right sides a sigma");
  }
  if (options.refine_options.noise.box_sigma_px == 0.0) {
    options.refine_options.noise.use_box_fit = false;
    options.refine_options.noise.box_sigma_px = 1.0;  // unused
  }
  std::optional<Camera> fixed_camera;
  if (!intrinsics.empty()) {
    if (!calib.empty() || !kitti_root.empty()) {
      throw UsageError("--intrinsics replaces --calib and needs --images");
    }
    Eigen::Matrix<double, 3, 4> p = Eigen::Matrix<double, 3, 4>::Zero();
    p << intrinsics[0], 0, intrinsics[2], 0, 0, intrinsics[1], intrinsics[3], 0, 0, 0, 1, 0;
    fixed_camera = Camera(p);  // throws std::invalid_argument for a bad K
    calib = "--intrinsics";
  }
  const std::optional<ShardSpec> shard =
      shard_text.empty() ? std::nullopt : std::optional<ShardSpec>(ParseShard(shard_text));
  const network::Detector detector(model_path, options);
  std::fprintf(stderr, "keylift detect: test-time flip %s (--flip-average %s)\n", detector.flip_average() ? "on" : "off",
               options.flip_average.c_str());
  if (options.refine && !options.refine_options.priors.refine_dimensions) {
    const Eigen::Vector3d& d = detector.covariance_dims_sigmas();
    const Eigen::Vector2d& u = detector.covariance_shift_sigmas();
    const bool flags = !covariance_dims.empty() || !covariance_shift.empty();
    std::fprintf(stderr, "keylift detect: covariance nuisances dims %.3f,%.3f,%.3f shift %.3f,%.3f (%s)\n", d(0), d(1),
                 d(2), u(0), u(1),
                 flags                  ? "the flags, and the model's calibration for what they leave out"
                 : detector.calibration() ? ("the model's calibration: " + detector.calibration()->source).c_str()
                                          : "none: the model has no calibration, so the covariance is overconfident; "
                                            "keylift calibrate measures one");
    if (options.frame_ground && !detector.calibration() && covariance_dims.empty()) {
      std::fprintf(stderr, "keylift detect: warning: --frame-ground weighs each car by its covariance, which without "
                   "the dims' error (calibration) is too narrow along the ray: the ground will move cars little\n");
    }
  }
  std::vector<Frame> frames = ListFrames(images, calib, kitti_root, split);
  if (frames.empty()) throw std::runtime_error("no images to detect on");
  std::vector<std::string> all_ids, failed_ids;
  for (const Frame& f : frames) all_ids.push_back(f.id);
  if (shard) {
    const auto [first, last] = ShardRange(frames.size(), *shard);
    frames = std::vector<Frame>(frames.begin() + first, frames.begin() + last);
  }
  fs::create_directories(fs::path(out_dir) / "data");
  fs::create_directories(fs::path(out_dir) / "json");
  if (draw) fs::create_directories(fs::path(out_dir) / "vis");
  int failed = 0, cars = 0;
  const bool tty = isatty(fileno(stderr));
  const char* line_start = tty ? "\r" : "";  // over the progress bar
  const auto begin = std::chrono::steady_clock::now();
  for (size_t f = 0; f < frames.size(); ++f) {
    const Frame& frame = frames[f];
    try {
      if (!fs::is_regular_file(frame.image_path)) throw std::runtime_error(frame.image_path + ": no such image");
      // A PNG header claiming an absurd size is refused before any decoding.
      if (LowerExtension(frame.image_path) == ".png") ReadPngSize(frame.image_path);
      const cv::Mat image = cv::imread(frame.image_path, cv::IMREAD_UNCHANGED);
      if (image.empty()) throw std::runtime_error(frame.image_path + ": cannot decode the image");
      if (!fixed_camera && !fs::is_regular_file(frame.calib_path)) {
        throw std::runtime_error(frame.calib_path + ": no such calib file");
      }
      const Camera camera = fixed_camera ? *fixed_camera : kitti::ReadCalibFile(frame.calib_path).camera2();
      if (camera.cx() < 0.2 * image.cols || camera.cx() > 0.8 * image.cols || camera.cy() < 0.1 * image.rows ||
          camera.cy() > 0.9 * image.rows) {
        std::fprintf(stderr, "%skeylift detect: frame %s: warning: principal point (%.1f, %.1f) of %s is far from "
                     "the centre of the %dx%d image %s: is the calib for this image size?\n",
                     line_start, frame.id.c_str(), camera.cx(), camera.cy(), frame.calib_path.c_str(), image.cols, image.rows,
                     frame.image_path.c_str());
      }
      const std::vector<network::Detection> detections = detector.Detect(image, camera);
      if (draw) {
        WritePngAtomically((fs::path(out_dir) / "vis" / (frame.id + ".png")).string(),
                           DrawDetections(image, camera, detections, {}, draw_options));
      }
      std::vector<kitti::Object> objects;
      nlohmann::json list = nlohmann::json::array();
      for (const network::Detection& d : detections) {
        objects.push_back(d.ToKittiObject());
        list.push_back(network::DetectionJson(d, detector.templates()));
      }
      cars += static_cast<int>(detections.size());
      kitti::WriteLabelFile((fs::path(out_dir) / "data" / (frame.id + ".txt")).string(), objects);
      util::WriteFileAtomically(
          (fs::path(out_dir) / "json" / (frame.id + ".json")).string(),
          nlohmann::json({{"id", frame.id}, {"image", frame.image_path}, {"objects", list}}).dump(1) + "\n");
    } catch (const std::exception& e) {
      std::fprintf(stderr, "%skeylift detect: frame %s: %s\n", line_start, frame.id.c_str(), e.what());
      ++failed;
      failed_ids.push_back(frame.id);
    }
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - begin).count();
    // A bar on a terminal; every 10 % of the frames otherwise (logs).
    if (!tty && (f + 1) % std::max<size_t>(1, frames.size() / 10) != 0 && f + 1 != frames.size()) continue;
    const int filled = static_cast<int>(30.0 * (f + 1) / frames.size());
    std::fprintf(stderr, "%s", line_start);
    std::fprintf(stderr, "detect [%-30s] %zu/%zu frames, %.2f frames/s%s", std::string(filled, '#').c_str(), f + 1,
                 frames.size(), (f + 1) / seconds, tty ? "" : "\n");
  }
  if (shard) {
    std::vector<std::string> ids;
    for (const Frame& f : frames) ids.push_back(f.id);
    WriteShardManifest(out_dir, *shard, all_ids, ids, failed_ids, model_path);
  }
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - begin).count();
  std::fprintf(stderr, "%skeylift detect: %zu frames (%d failed), %d cars, %.1f s, results in %s\n",
               tty ? "\n" : "", frames.size(), failed, cars, seconds,
               (fs::path(out_dir) / "data").c_str());
  return failed > 0 ? 3 : 0;
}

}  // namespace keylift
