// keylift detect and keylift demo end to end with the shipped model
// (models/keylift_small.pt, network::DefaultModelPath()): synth -> detect
// --refine --draw -> evaluation against the scenes' truth, and a folder of
// bad frames.
#include <gtest/gtest.h>

#include <filesystem>
#include <map>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "apps/cli.h"
#include "apps/commands.h"
#include "apps/shards.h"
#include "kitti/evaluation.h"
#include "kitti/label.h"
#include "network/config.h"
#include "network/detector.h"
#include "network/validation.h"
#include "network/trainer.h"
#include "tests/apps/run_command.h"
#include "tests/synth/synth_test_util.h"

namespace keylift {
namespace {

namespace fs = std::filesystem;
using keylift::testing::RunCommand;

// Held-out scenes (seed 900001, never trained on) in KITTI layout; synth's exit code.
int WriteScenes(const std::string& root, int frames) {
  return RunCommand(&RunSynth, {"synth", "--out", root, "--frames", std::to_string(frames), "--seed", "900001",
                                "--threads", "2", "--val-fraction", "0"});
}

std::vector<kitti::EvalFrame> ReadFrames(const std::string& gt_dir, const std::string& results_dir) {
  std::vector<kitti::EvalFrame> frames;
  for (const auto& entry : fs::directory_iterator(gt_dir)) {
    kitti::EvalFrame f;
    f.id = entry.path().stem().string();
    f.ground_truth = kitti::ReadLabelFile(entry.path().string());
    const fs::path result = fs::path(results_dir) / entry.path().filename();
    if (fs::exists(result)) f.detections = kitti::ReadLabelFile(result.string());
    frames.push_back(std::move(f));
  }
  return frames;
}

// 40 held-out scenes (seed 900001 is never trained on): the shipped model
// finds the cars in 2D and places them in 3D. Measured with the first
// shipped model on these 40 frames: AP2D 80.7, AP_BEV 4.9 (R40, moderate); a
// detector that lost the camera scaling, the keypoint mapping or the
// refinement would fall far below the floors.
TEST(DetectCommand, SynthToDetectToEval) {
  synth::testing::TempDir dir("detect_e2e");
  const std::string root = dir.path() + "/scenes", out = dir.path() + "/out";
  ASSERT_EQ(WriteScenes(root, 40), 0);
  ASSERT_EQ(RunCommand(&RunDetect, {"detect", "--kitti-root", root, "--out", out, "--refine", "--draw",
                                    "--threads", "2"}),
            0);
  const std::vector<kitti::EvalFrame> frames = ReadFrames(root + "/training/label_2", out + "/data");
  ASSERT_EQ(frames.size(), 40u);
  kitti::EvaluationOptions strict;
  strict.num_threads = 2;
  const kitti::EvaluationResult at07 = kitti::Evaluate(frames, strict);
  kitti::EvaluationOptions loose = strict;
  loose.thresholds = kitti::OverlapThresholds::Loose();
  const kitti::EvaluationResult at05 = kitti::Evaluate(frames, loose);
  const auto ap = [](const kitti::EvaluationResult& r, kitti::EvalMetric m, kitti::Difficulty d) {
    return r.Get(kitti::EvalClass::kCar, m).curves[static_cast<int>(d)].ApR40();
  };
  const double ap2d = ap(at07, kitti::EvalMetric::kImage, kitti::Difficulty::kModerate);
  const double bev05 = ap(at05, kitti::EvalMetric::kBev, kitti::Difficulty::kModerate);
  RecordProperty("ap2d_moderate_r40_iou07", std::to_string(ap2d));
  RecordProperty("apbev_moderate_r40_iou05", std::to_string(bev05));
  EXPECT_GT(ap2d, 60.0);
  EXPECT_GT(bev05, 2.0);
  // Every frame has its JSON and picture; refined cars carry a covariance.
  int refined = 0, with_confidence = 0, fitted_cars = 0;
  for (const kitti::EvalFrame& f : frames) {
    const std::string json_path = out + "/json/" + f.id + ".json";
    std::ifstream in(json_path);
    ASSERT_TRUE(in.good()) << json_path;
    const nlohmann::json doc = nlohmann::json::parse(in);
    for (const auto& o : doc.at("objects")) {
      // Each keypoint says whether the geometry used it; a car without
      // keypoints in use has no lifted box (the lift needs a vertical pair).
      int used = 0;
      for (const auto& k : o.at("keypoints")) used += k.at("used").get<bool>();
      if (o.contains("lifted")) {
        EXPECT_GE(used, 2) << json_path;
        // The default lift fit uses every keypoint in use, or none (kept the pair lift).
        const int fitted = o.at("lift_keypoints_fitted").get<int>();
        EXPECT_TRUE(fitted == 0 || fitted == used) << json_path << ": " << fitted << " of " << used;
        fitted_cars += fitted > 0;
      }
      // A car with a 3D box (a KITTI row with dims) carries the lift's depth
      // sigma and the geometric confidence that ranks it, in (0, 1).
      if (o.contains("geometric_confidence")) {
        ++with_confidence;
        EXPECT_TRUE(o.contains("lifted")) << json_path;
        EXPECT_GT(o.at("lift_depth_sigma_m").get<double>(), 0.0) << json_path;
        const double g = o.at("geometric_confidence").get<double>();
        EXPECT_TRUE(g >= 0.0 && g < 1.0) << json_path << ": " << g;
      }
      if (!o.contains("refined")) continue;
      ++refined;
      EXPECT_EQ(o.at("covariance_xyz_yaw").size(), 16u);
    }
    const cv::Mat vis = cv::imread(out + "/vis/" + f.id + ".png");
    ASSERT_FALSE(vis.empty()) << f.id;
    EXPECT_EQ(vis.rows, 375);
    EXPECT_GT(vis.cols, 1242);  // the bird's-eye view beside the image
  }
  EXPECT_GT(refined, 100);
  EXPECT_GE(with_confidence, refined);
  EXPECT_GT(fitted_cars, 0);
}

// One folder: a good frame, a corrupt PNG, a frame without calib, a smaller
// image (same camera, P2 scaled by nothing: any size is accepted) and a
// greyscale one. The bad two get one message naming the file; the others
// complete; the exit code is 3.
TEST(DetectCommand, BadFramesFailAloneWithTheirFileNamed) {
  synth::testing::TempDir dir("detect_bad");
  const std::string root = dir.path() + "/scenes";
  ASSERT_EQ(WriteScenes(root, 1), 0);
  const std::string images = dir.path() + "/images", calib = dir.path() + "/calib", out = dir.path() + "/out";
  fs::create_directories(images);
  fs::create_directories(calib);
  const cv::Mat frame = cv::imread(root + "/training/image_2/000000.png");
  ASSERT_FALSE(frame.empty());
  cv::imwrite(images + "/good.png", frame);
  cv::Mat grey, small;
  cv::cvtColor(frame, grey, cv::COLOR_BGR2GRAY);
  cv::imwrite(images + "/grey.png", grey);
  cv::resize(frame, small, cv::Size(), 0.5, 0.5, cv::INTER_AREA);
  cv::imwrite(images + "/small.png", small);
  {
    std::ifstream in(images + "/good.png", std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    std::ofstream(images + "/corrupt.png", std::ios::binary) << bytes.substr(0, bytes.size() / 3);
  }
  cv::imwrite(images + "/nocalib.png", frame);
  for (const std::string id : {"good", "grey", "small", "corrupt"}) {
    fs::copy_file(root + "/training/calib/000000.txt", calib + "/" + id + ".txt");
  }
  ::testing::internal::CaptureStderr();
  const int code = RunCommand(&RunDetect, {"detect", "--images", images, "--calib", calib, "--out", out});
  const std::string err = ::testing::internal::GetCapturedStderr();
  EXPECT_EQ(code, 3) << err;
  EXPECT_NE(err.find(images + "/corrupt.png: cannot decode the image"), std::string::npos) << err;
  EXPECT_NE(err.find(calib + "/nocalib.txt: no such calib file"), std::string::npos) << err;
  EXPECT_NE(err.find("5 frames (2 failed)"), std::string::npos) << err;
  for (const std::string id : {"good", "grey", "small"}) {
    EXPECT_TRUE(fs::exists(out + "/data/" + id + ".txt")) << id;
    EXPECT_TRUE(fs::exists(out + "/json/" + id + ".json")) << id;
  }
  EXPECT_FALSE(fs::exists(out + "/data/corrupt.txt"));
  EXPECT_FALSE(fs::exists(out + "/data/nocalib.txt"));
  // The greyscale frame still finds cars (the good one does).
  EXPECT_FALSE(kitti::ReadLabelFile(out + "/data/good.txt").empty());
  EXPECT_FALSE(kitti::ReadLabelFile(out + "/data/grey.txt").empty());
}

// Any camera from its four intrinsics, without a KITTI calib file; the
// results match those of the same camera given as a calib file with P2 = K [I | 0].
TEST(DetectCommand, IntrinsicsInsteadOfACalibFile) {
  synth::testing::TempDir dir("detect_intrinsics");
  const std::string root = dir.path() + "/scenes";
  ASSERT_EQ(WriteScenes(root, 1), 0);
  const std::string image = root + "/training/image_2/000000.png";
  ASSERT_EQ(RunCommand(&RunDetect, {"detect", "--images", image, "--intrinsics", "700,710,600,180", "--out",
                                    dir.path() + "/a"}),
            0);
  std::ofstream(dir.path() + "/calib.txt")
      << "P0: 700 0 600 0 0 710 180 0 0 0 1 0\nP1: 700 0 600 0 0 710 180 0 0 0 1 0\n"
         "P2: 700 0 600 0 0 710 180 0 0 0 1 0\nP3: 700 0 600 0 0 710 180 0 0 0 1 0\n"
         "R0_rect: 1 0 0 0 1 0 0 0 1\nTr_velo_to_cam: 0 -1 0 0 0 0 -1 0 1 0 0 0\n";
  ASSERT_EQ(RunCommand(&RunDetect, {"detect", "--images", image, "--calib", dir.path() + "/calib.txt", "--out",
                                    dir.path() + "/b"}),
            0);
  const auto a = kitti::ReadLabelFile(dir.path() + "/a/data/000000.txt");
  const auto b = kitti::ReadLabelFile(dir.path() + "/b/data/000000.txt");
  ASSERT_FALSE(a.empty());
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) EXPECT_NEAR(a[i].box.location_in_cam.z(), b[i].box.location_in_cam.z(), 1e-9);
  // A list of images (relative to the list's folder) gives the same results.
  std::ofstream(root + "/training/list.txt") << "# one frame\n\nimage_2/000000.png\n";
  ASSERT_EQ(RunCommand(&RunDetect, {"detect", "--images", root + "/training/list.txt", "--intrinsics",
                                    "700,710,600,180", "--out", dir.path() + "/d"}),
            0);
  EXPECT_EQ(kitti::ReadLabelFile(dir.path() + "/d/data/000000.txt").size(), a.size());
  // A usage error (keylift_main turns UsageError into exit 2).
  EXPECT_THROW(RunCommand(&RunDetect, {"detect", "--images", image, "--intrinsics", "700,710,600,180", "--calib",
                                       dir.path() + "/calib.txt", "--out", dir.path() + "/c"}),
               UsageError);
}

TEST(DetectCommand, DemoRunsTheShippedModelAndWritesThePicture) {
  synth::testing::TempDir dir("detect_demo");
  const std::string png = dir.path() + "/demo.png";
  ::testing::internal::CaptureStdout();
  const int code = RunCommand(&RunDemo, {"demo", "--out", png});
  const std::string text = ::testing::internal::GetCapturedStdout();
  EXPECT_EQ(code, 0) << text;
  EXPECT_NE(text.find("found "), std::string::npos) << text;
  const cv::Mat vis = cv::imread(png);
  EXPECT_FALSE(vis.empty());
}

// Every file under dir/sub, by name, with its bytes.
std::map<std::string, std::string> Files(const std::string& dir) {
  std::map<std::string, std::string> files;
  for (const auto& entry : fs::recursive_directory_iterator(dir)) {
    if (!entry.is_regular_file()) continue;
    std::ifstream in(entry.path(), std::ios::binary);
    std::stringstream ss;
    ss << in.rdbuf();
    files[fs::relative(entry.path(), dir).string()] = ss.str();
  }
  return files;
}

TEST(DetectCommand, ShardedDetectionMergedEqualsOneRunByteForByte) {
  synth::testing::TempDir dir("detect_shards");
  const std::string root = dir.path() + "/scenes";
  ASSERT_EQ(WriteScenes(root, 5), 0);
  auto detect = [&](const std::string& out, const std::vector<std::string>& extra) {
    std::vector<std::string> args = {"detect", "--kitti-root", root, "--out", out, "--refine", "--threads", "2"};
    args.insert(args.end(), extra.begin(), extra.end());
    return RunCommand(&RunDetect, args);
  };
  ASSERT_EQ(detect(dir.path() + "/whole", {}), 0);
  ASSERT_EQ(detect(dir.path() + "/s0", {"--shard", "0/2"}), 0);
  ASSERT_EQ(detect(dir.path() + "/s1", {"--shard", "1/2"}), 0);
  // 5 frames in 2 contiguous blocks: 2 + 3.
  EXPECT_EQ(Files(dir.path() + "/s0/data").size(), 2u);
  EXPECT_EQ(Files(dir.path() + "/s1/data").size(), 3u);
  ASSERT_EQ(RunCommand(&RunMerge, {"merge", "--out", dir.path() + "/merged", dir.path() + "/s0", dir.path() + "/s1"}),
            0);
  for (const std::string sub : {"data", "json"}) {
    const auto whole = Files(dir.path() + "/whole/" + sub), merged = Files(dir.path() + "/merged/" + sub);
    EXPECT_EQ(whole.size(), 5u);
    EXPECT_TRUE(whole == merged) << sub << " differs after the merge";
  }
  // Shards written into one folder: merge only checks.
  ASSERT_EQ(detect(dir.path() + "/shared", {"--shard", "0/2"}), 0);
  ASSERT_EQ(detect(dir.path() + "/shared", {"--shard", "1/2"}), 0);
  EXPECT_EQ(RunCommand(&RunMerge, {"merge", "--out", dir.path() + "/shared", dir.path() + "/shared"}), 0);
  EXPECT_TRUE(Files(dir.path() + "/whole/data") == Files(dir.path() + "/shared/data"));

  // An incomplete or inconsistent set of shards is refused, naming what is wrong.
  auto merge_error = [&](const std::vector<std::string>& shards) -> std::string {
    try {
      MergeShards(shards, dir.path() + "/bad");
    } catch (const std::exception& e) {
      return e.what();
    }
    return "(merged)";
  };
  EXPECT_NE(merge_error({dir.path() + "/s0"}).find("shard 1 of 2 is missing"), std::string::npos);
  EXPECT_NE(merge_error({dir.path() + "/s0", dir.path() + "/s0"}).find("given twice"), std::string::npos);
  std::ofstream(dir.path() + "/four.txt") << "000000\n000001\n000002\n000003\n";
  ASSERT_EQ(detect(dir.path() + "/other", {"--shard", "1/2", "--split", dir.path() + "/four.txt"}), 0);
  EXPECT_NE(merge_error({dir.path() + "/s0", dir.path() + "/other"}).find("another frame list"), std::string::npos);
  fs::remove(dir.path() + "/s1/data/000004.txt");
  EXPECT_NE(merge_error({dir.path() + "/s0", dir.path() + "/s1"}).find("000004.txt is missing"), std::string::npos);
  EXPECT_THROW(ParseShard("2/2"), UsageError);
  EXPECT_THROW(ParseShard("1/0"), UsageError);
  EXPECT_THROW(ParseShard("a/b"), UsageError);
  EXPECT_THROW(ParseShard("1/2x"), UsageError);
  EXPECT_EQ(ShardRange(5, {0, 2}), std::make_pair(size_t{0}, size_t{2}));
  EXPECT_EQ(ShardRange(5, {1, 2}), std::make_pair(size_t{2}, size_t{5}));
}

// keylift calibrate on held-out scenes writes a model whose calibration the
// detector then uses; a frame without keypoint labels fails alone (exit 3),
// too few cars is an error, and --out may not be a folder.
TEST(CalibrateCommand, WritesTheModelTheDetectorUses) {
  synth::testing::TempDir dir("calibrate");
  const std::string root = dir.path() + "/scenes", out = dir.path() + "/calibrated.pt";
  ASSERT_EQ(WriteScenes(root, 24), 0);
  const std::string report = dir.path() + "/calibration.json";
  ASSERT_EQ(RunCommand(&RunCalibrate, {"calibrate", "--kitti-root", root, "--out", out, "--report", report,
                                       "--threads", "2"}),
            0);
  const network::Detector detector(out);
  ASSERT_TRUE(detector.calibration().has_value());
  const network::CovarianceCalibration& c = *detector.calibration();
  EXPECT_EQ(c.frames, 24);
  EXPECT_GE(c.matched_cars, 24);
  EXPECT_NE(c.source.find(root), std::string::npos) << c.source;
  // The shipped model's dims are good to a few per cent, not perfect.
  for (int k = 0; k < 3; ++k) {
    EXPECT_GT(c.dims_sigmas(k), 0.01) << k;
    EXPECT_LT(c.dims_sigmas(k), 0.3) << k;
  }
  EXPECT_GT(c.measured_shift(0), c.independent_shift(0));
  EXPECT_EQ(detector.covariance_dims_sigmas(), c.dims_sigmas);
  std::ifstream in(report);
  const nlohmann::json saved = nlohmann::json::parse(in);
  EXPECT_EQ(saved.at("dims_sigmas").at(2).get<double>(), c.dims_sigmas(2));
  // The orientation spreads' scale: measured, applied, and measured on the
  // heads' own spreads (calibrating the calibrated model again gives the same
  // scale, not its square).
  EXPECT_GT(c.orientation_sigma_scale, 0.1);
  EXPECT_LT(c.orientation_sigma_scale, 1.5);
  EXPECT_EQ(saved.at("orientation_sigma_scale").get<double>(), c.orientation_sigma_scale);
  EXPECT_EQ(detector.orientation_sigma_scale(), c.orientation_sigma_scale);
  const std::string again = dir.path() + "/again.pt";
  ASSERT_EQ(RunCommand(&RunCalibrate, {"calibrate", "--model", out, "--kitti-root", root, "--out", again,
                                       "--threads", "2"}),
            0);
  EXPECT_EQ(network::Detector(again).orientation_sigma_scale(), c.orientation_sigma_scale);
  // keylift train's validation (which calibrates the final model.pt) measures the same.
  network::DetectorOptions options;
  options.threads = 2;
  const network::ValidationResult v = network::Validate(network::DefaultModelPath(), root, "", 0, options);
  ASSERT_TRUE(v.calibration.has_value()) << v.calibration_error;
  EXPECT_EQ(v.calibration->dims_sigmas, c.dims_sigmas);
  EXPECT_EQ(v.calibration->shift_sigmas, c.shift_sigmas);
  EXPECT_EQ(v.calibration->matched_cars, c.matched_cars);
  EXPECT_EQ(v.calibration->orientation_sigma_scale, c.orientation_sigma_scale);

  // keylift train --val stores the last validation's calibration in model.pt:
  // one iteration from the shipped model's weights at a negligible rate.
  network::NetworkConfig config = network::ReadConfigFile(fs::path(network::DefaultModelPath()).parent_path() /
                                                          "keylift_small.json");
  config.train.stages = {{"one", 1, {"rpn", "box"}, 1e-12}};
  config.train.val_frames = 0;
  network::TrainOptions train;
  train.out_dir = dir.path() + "/run";
  train.data_dirs = {root};
  train.val_dir = root;
  train.init_model = network::DefaultModelPath();
  train.threads = 2;
  train.quiet = true;
  const network::TrainSummary summary = network::Train(config, train);
  const network::Detector trained(summary.model_path);
  ASSERT_TRUE(trained.calibration().has_value()) << "keylift train wrote model.pt without a calibration";
  EXPECT_NE(trained.calibration()->source.find(root), std::string::npos);
  EXPECT_EQ(trained.calibration()->frames, 24);

  // One frame without its keypoints file: reported, the rest still calibrate.
  const fs::path keypoints = fs::path(root) / "training" / "keypoints_2" / "000003.txt";
  ASSERT_TRUE(fs::exists(keypoints));
  fs::remove(keypoints);
  EXPECT_EQ(RunCommand(&RunCalibrate, {"calibrate", "--kitti-root", root, "--out", out}), 3);
  EXPECT_EQ(network::Detector(out).calibration()->frames, 23);
  try {
    RunCommand(&RunCalibrate, {"calibrate", "--kitti-root", root, "--max-frames", "2", "--out", out});
    ADD_FAILURE() << "two frames calibrated";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("calibration needs"), std::string::npos) << e.what();
  }
  EXPECT_THROW(RunCommand(&RunCalibrate, {"calibrate", "--kitti-root", root, "--out", dir.path()}), UsageError);
  EXPECT_EQ(RunCommand(&RunCalibrate, {"calibrate", "--out", out}), 2);  // --kitti-root is required
}

TEST(DetectCommand, UsageErrors) {
  synth::testing::TempDir dir("detect_usage");
  EXPECT_EQ(RunCommand(&RunDetect, {"detect", "--images", dir.path(), "--calib", dir.path(), "--out",
                                     dir.path(), "--lift-pairs", "median"}),
            2);
  EXPECT_EQ(RunCommand(&RunDetect, {"detect", "--no-such-flag"}), 2);
  // The covariance nuisances: three and two values, not negative, dims held.
  // Every other argument is valid, so exit code 2 is the flag's doing (the
  // same command with good values gets past parsing).
  auto args_with = [&](std::vector<std::string> extra) {
    std::vector<std::string> args = {"detect", "--images", dir.path(), "--calib", dir.path(), "--out",
                                     dir.path() + "/out"};
    args.insert(args.end(), extra.begin(), extra.end());
    return args;
  };
  auto run = [&](std::vector<std::string> extra) {
    try {
      return RunCommand(&RunDetect, args_with(std::move(extra)));
    } catch (const std::exception&) {
      return -1;  // past parsing: the empty folder has no frames
    }
  };
  // Refused as usage (exit 2 or UsageError), or not.
  auto usage_error = [&](std::vector<std::string> extra) {
    try {
      return RunCommand(&RunDetect, args_with(std::move(extra))) == 2;
    } catch (const UsageError&) {
      return true;
    } catch (const std::exception&) {
      return false;  // past the flags: the empty folder has no frames
    }
  };
  EXPECT_FALSE(usage_error({"--lift-pairs", "combined"}));
  EXPECT_FALSE(usage_error({"--lift-fit", "pair"}));
  EXPECT_FALSE(usage_error({"--lift-fit", "keypoints"}));
  EXPECT_TRUE(usage_error({"--lift-fit", "box"}));
  EXPECT_FALSE(usage_error({"--orientation-sigma-scale", "0.5"}));
  EXPECT_TRUE(usage_error({"--orientation-sigma-scale", "0"}));
  EXPECT_FALSE(usage_error({"--score", "geometric"}));  // the lift's sigma without --refine
  EXPECT_FALSE(usage_error({"--geometric-confidence", "depth"}));
  EXPECT_TRUE(usage_error({"--geometric-confidence", "volume"}));
  EXPECT_FALSE(usage_error({"--refine", "--refine-huber", "0.5", "--refine-box-huber", "1"}));
  EXPECT_TRUE(usage_error({"--refine", "--refine-huber", "0"}));
  // NaN is refused at parsing (apps/cli.h FiniteRange), as usage.
  for (const std::string flag : {"--refine-box-huber", "--refine-huber", "--orientation-sigma-scale", "--box-sigma",
                                  "--frame-ground-sigma", "--covariance-dims-sigma"}) {
    EXPECT_TRUE(usage_error({"--refine", flag, flag == "--covariance-dims-sigma" ? "0.1,nan,0.1" : "nan"})) << flag;
  }
  EXPECT_FALSE(usage_error({"--frame-ground"}));  // the default lift fit gives it a covariance
  EXPECT_TRUE(usage_error({"--frame-ground", "--lift-fit", "pair"}));  // the control: this needs --refine
  EXPECT_NE(run({"--covariance-dims-sigma", "0.1,0.1,0.1", "--covariance-shift-sigma", "0.5,0.2"}), 2);
  EXPECT_EQ(run({"--covariance-dims-sigma", "0.1,0.1"}), 2);
  EXPECT_EQ(run({"--covariance-shift-sigma", "-1,0"}), 2);
  EXPECT_NE(run({"--ground", "--camera-height", "1.2", "--ground-sigma", "0.3"}), 2);
  EXPECT_EQ(run({"--ground", "--ground-sigma", "0"}), 2);
  EXPECT_EQ(run({"--camera-height", "-1"}), 2);
  EXPECT_THROW(RunCommand(&RunDetect, {"detect", "--images", dir.path(), "--calib", dir.path(), "--out",
                                       dir.path(), "--refine", "--frame-ground", "--ground"}),
               UsageError);
  EXPECT_THROW(RunCommand(&RunDetect, {"detect", "--images", dir.path(), "--calib", dir.path(), "--out",
                                       dir.path(), "--frame-ground", "--lift-fit", "pair"}),
               UsageError);
  // No box term on the sides but one on the top and bottom: refused.
  EXPECT_THROW(RunCommand(&RunDetect, {"detect", "--images", dir.path(), "--calib", dir.path(), "--out",
                                       dir.path(), "--refine", "--box-sigma", "0", "--box-sigma-v", "0.7"}),
               UsageError);
  EXPECT_EQ(run({"--refine", "--box-sigma-v", "-1"}), 2);
  EXPECT_EQ(run({"--flip-average", "sideways"}), 2);
  EXPECT_NE(run({"--flip-average", "off"}), 2);
  EXPECT_EQ(run({"--visibility-threshold", "1.5"}), 2);
  EXPECT_EQ(run({"--cut-side-margin", "0.7"}), 2);
  EXPECT_EQ(run({"--cut-side-margin", "-0.1"}), 2);
  EXPECT_NE(run({"--cut-side-margin", "0"}), 2);
  EXPECT_NE(run({"--visibility-threshold", "0.7"}), 2);
  EXPECT_EQ(run({"--refine", "--frame-ground", "--frame-ground-covariance-sigma", "-0.1"}), 2);
  EXPECT_NE(run({"--refine", "--frame-ground", "--frame-ground-covariance-sigma", "0"}), 2);
  EXPECT_NE(run({"--refine", "--frame-ground", "--frame-ground-covariance-sigma", "0.2"}), 2);
  EXPECT_EQ(run({"--input-size", "640"}), 2);
  EXPECT_NE(run({"--input-size", "960,288"}), 2);
  try {  // not multiples of 32: the detector's options name the size
    RunCommand(&RunDetect, {"detect", "--images", dir.path(), "--calib", dir.path(), "--out", dir.path() + "/out",
                            "--input-size", "100,64"});
    ADD_FAILURE() << "--input-size 100,64 was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("100x64"), std::string::npos) << e.what();
  }
  EXPECT_THROW(RunCommand(&RunDetect, {"detect", "--images", dir.path(), "--calib", dir.path(), "--out",
                                       dir.path(), "--refine", "--refine-dims", "--covariance-shift-sigma",
                                       "0.5,0.2"}),
               UsageError);
  EXPECT_THROW(RunCommand(&RunDetect, {"detect", "--model", dir.path() + "/missing.pt", "--images", dir.path(),
                                       "--calib", dir.path(), "--out", dir.path()}),
               std::runtime_error);
}

}  // namespace
}  // namespace keylift
