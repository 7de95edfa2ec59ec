#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "apps/commands.h"
#include "tests/apps/run_command.h"
#include "kitti/calib.h"
#include "kitti/label.h"
#include "solver/geometry.h"

namespace keylift {
namespace {

namespace fs = std::filesystem;

using keylift::testing::RunCommand;

class RefineCommandTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("keylift_refine_test_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_);
    objects_ = (dir_ / "objects.json").string();
    calib_ = (dir_ / "calib.txt").string();
    truth_ = (dir_ / "truth.txt").string();
    ASSERT_EQ(RunCommand(&RunDemo, {"demo", "--solver", "--cars", "6", "--seed", "3", "--sigma", "0.5",
                             "--objects-out", objects_, "--calib-out", calib_, "--truth-out",
                             truth_}),
              0);
  }
  void TearDown() override { fs::remove_all(dir_); }

  void WriteObjects(const std::string& text) {
    std::ofstream(objects_) << text;
  }

  // The error `refine` throws for an objects file holding `text` ("" and a
  // test failure when it throws none).
  std::string RefineError(const std::string& text) {
    WriteObjects(text);
    try {
      RunCommand(&RunRefine, {"refine", "--objects", objects_, "--calib", calib_});
    } catch (const std::exception& e) {
      return e.what();
    }
    ADD_FAILURE() << "no error for " << text;
    return "";
  }

  fs::path dir_;
  std::string objects_, calib_, truth_;
};

TEST_F(RefineCommandTest, RefinesDemoCarsToJsonAndKittiLines) {
  const std::string out = (dir_ / "poses.json").string();
  const std::string kitti_out = (dir_ / "000000.txt").string();
  ASSERT_EQ(RunCommand(&RunRefine, {"refine", "--objects", objects_, "--calib", calib_, "--out", out,
                             "--kitti-out", kitti_out, "--covariance"}),
            0);
  std::ifstream in(out);
  const nlohmann::json poses = nlohmann::json::parse(in);
  ASSERT_EQ(poses["objects"].size(), 6u);
  // The demo knows the true boxes: 0.5 px keypoint noise leaves the closed-form
  // lift 3 % off in depth (median over these cars, as `demo` prints), the
  // refinement well under 1 %.
  const std::vector<kitti::Object> truth = kitti::ReadLabelFile(truth_);
  ASSERT_EQ(truth.size(), 6u);
  std::vector<double> depth_errors;
  for (size_t i = 0; i < truth.size(); ++i) {
    const auto& pose = poses["objects"][i];
    EXPECT_EQ(pose["status"], "ok");
    ASSERT_EQ(pose["location"].size(), 3u);
    EXPECT_EQ(pose["covariance_xyz_yaw"].size(), 4u);
    const Eigen::Vector3d location(pose["location"][0].get<double>(),
                                   pose["location"][1].get<double>(),
                                   pose["location"][2].get<double>());
    const Box3d& true_box = truth[i].box;
    const double depth_error =
        std::abs(location.z() - true_box.location_in_cam.z()) / true_box.location_in_cam.z();
    depth_errors.push_back(depth_error);
    EXPECT_LT(depth_error, 0.01) << "car " << i;
    EXPECT_LT((location - true_box.location_in_cam).norm(), 0.01 * true_box.location_in_cam.z())
        << "car " << i;
    EXPECT_LT(std::abs(WrapAngle(pose["yaw"].get<double>() - true_box.yaw)), 3.0 * kPi / 180)
        << "car " << i;
  }
  std::sort(depth_errors.begin(), depth_errors.end());
  EXPECT_LT(depth_errors[depth_errors.size() / 2], 0.005);
  const std::vector<kitti::Object> results = kitti::ReadLabelFile(kitti_out);
  ASSERT_EQ(results.size(), 6u);
  EXPECT_NEAR(results[0].box.location_in_cam.z(), poses["objects"][0]["location"][2].get<double>(),
              0.006);
  EXPECT_TRUE(results[0].score.has_value());
}

TEST_F(RefineCommandTest, BadFieldsNameTheField) {
  auto expect_error = [&](const std::string& text, const std::string& needle) {
    const std::string error = RefineError(text);
    EXPECT_NE(error.find(needle), std::string::npos) << error;
    EXPECT_NE(error.find(objects_), std::string::npos) << error;
  };
  expect_error("{\"objects\": [", "malformed JSON");
  expect_error("{\"objects\": [{\"keypoints\": []}]}", "objects[0]: missing field \"dims_hwl\"");
  expect_error("{\"objects\": [{\"dims_hwl\": [1.5, 1.6], \"keypoints\": {}}]}",
               "objects[0].dims_hwl");
  expect_error(
      "{\"objects\": [{\"dims_hwl\": [1.5, 1.6, 4], \"keypoints\": {\"wheel_fl\": [1, \"x\"]}}]}",
      "objects[0].keypoints.wheel_fl[1]");
  expect_error(
      "{\"objects\": [{\"dims_hwl\": [1.5, 1.6, 4], \"keypoints\": {\"mirror\": [1, 2]}}]}",
      "unknown keypoint name \"mirror\"");
  expect_error("{\"objects\": [{\"dims_hwl\": [1.5, 1.6, 4], \"template\": 9, "
               "\"keypoints\": {}}]}",
               "objects[0].template");
  expect_error("{\"objects\": [{\"dims_hwl\": [1.5, 1.6, -4], \"keypoints\": {}}]}",
               "dimensions must be > 0");
  const std::string car = "\"dims_hwl\": [1.5, 1.6, 4], \"keypoints\": {\"wheel_fl\": [1, 2]}";
  // A number beyond double is a parser range error, not a parse_error.
  expect_error("{\"objects\": [{\"dims_hwl\": [1e400, 1.6, 4], \"keypoints\": {}}]}",
               "malformed JSON");
  // 2^32 must not wrap to template 0.
  expect_error("{\"objects\": [{" + car + ", \"template\": 4294967296}]}",
               "objects[0].template");
  expect_error("{\"objects\": [{" + car + ", \"template\": -1}]}", "objects[0].template");
  expect_error("{\"image_width\": 1242.5, \"objects\": []}", "image_width");
  expect_error("{\"image_height\": 1e30, \"objects\": []}", "image_height");
  expect_error("{\"image_width\": 0, \"objects\": []}", "image_width");
  expect_error("{\"objects\": [{" + car + ", \"alpha_sigma\": 0.2}]}",
               "objects[0].alpha_sigma");
  expect_error("{\"objects\": [{" + car + ", \"alpha\": 0.1, \"alpha_sigma\": 0}]}",
               "objects[0].alpha_sigma");
  expect_error("{\"objects\": [{\"dims_hwl\": [1.5, 1.6, 4], "
               "\"keypoints\": {\"wheel_fl\": [1, 2, 1.5]}}]}",
               "objects[0].keypoints.wheel_fl[2]");
  expect_error("{\"objects\": [{\"dims_hwl\": [1.5, 1.6, 4], \"keypoints\": [[1, 2]]}]}",
               "objects[0].keypoints");
  expect_error("{\"objects\": [{" + car + ", \"box2d\": [700, 100, 500, 300]}]}",
               "objects[0].box2d");
  expect_error("{\"objects\": [{" + car + ", \"orientation_bins\": [1, 2]}]}",
               "objects[0].orientation_bins");
  expect_error("{\"objects\": [{" + car + ", \"score\": \"high\"}]}", "objects[0].score");
  expect_error("{\"objects\": {}}", "expected {\"objects\": [...]}");
  expect_error("[1, 2]", "expected {\"objects\": [...]}");
}

TEST_F(RefineCommandTest, BadCalibOrFlagsNameTheProblem) {
  // A P2 that parses but is not a projection: the error names the calib file.
  const std::string singular = (dir_ / "singular.txt").string();
  kitti::Calib calib = kitti::ReadCalibFile(calib_);
  calib.P2.leftCols<3>().setZero();
  calib.P2(2, 2) = 1.0;
  kitti::WriteCalibFile(singular, calib);
  try {
    RunCommand(&RunRefine, {"refine", "--objects", objects_, "--calib", singular});
    ADD_FAILURE() << "no error for a singular P2";
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find(singular), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("P2"), std::string::npos) << e.what();
  }
  EXPECT_THROW(RunCommand(&RunRefine, {"refine", "--objects", objects_, "--calib", calib_, "--threads", "-2"}),
               std::invalid_argument);
}

TEST_F(RefineCommandTest, UnrefinableObjectGivesStatusAndNonZeroExit) {
  WriteObjects(
      "{\"objects\": [{\"dims_hwl\": [1.5, 1.6, 4], \"keypoints\": {\"wheel_fl\": [600, 200]}}]}");
  const std::string out = (dir_ / "poses.json").string();
  EXPECT_EQ(RunCommand(&RunRefine, {"refine", "--objects", objects_, "--calib", calib_, "--out", out}), 3);
  std::ifstream in(out);
  const nlohmann::json poses = nlohmann::json::parse(in);
  EXPECT_EQ(poses["objects"][0]["status"], "lift_failed");
  EXPECT_EQ(poses["objects"][0]["lift"]["status"], "no_visible_vertical_pair");
}

TEST_F(RefineCommandTest, MissingCalibNamesTheFile) {
  try {
    RunCommand(&RunRefine, {"refine", "--objects", objects_, "--calib", "/nonexistent/calib.txt"});
    ADD_FAILURE() << "no error";
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/calib.txt"), std::string::npos);
  }
}

// Found by a mutation fuzz: SIGSEGV (nlohmann's recursive dump() building
// the error text) for values nested ~70,000 deep; "ok" and 300-digit poses for
// a P2 translation of 1e300 or a negative focal length.
TEST_F(RefineCommandTest, DeepNestingAndImplausibleNumbersAreErrorsNotCrashes) {
  auto error_of = [&](const std::string& calib) -> std::string {
    try {
      RunCommand(&RunRefine, {"refine", "--objects", objects_, "--calib", calib});
    } catch (const std::exception& e) {
      return e.what();
    }
    return "(no error)";
  };
  const std::string good = [&] {
    std::ifstream in(objects_);
    return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  }();
  for (const char* field : {"\"image_width\": ", "\"id\": ", "\"template\": ", "\"dims_hwl\": "}) {
    std::string text = good;
    const size_t at = text.find(field) + std::string(field).size();
    const size_t end = text.find_first_of(",}", at);  // the value's end (a scalar or [..])
    text = text.substr(0, at) + std::string(70000, '[') + std::string(70000, ']') +
           text.substr(text[at] == '[' ? text.find(']', at) + 1 : end);
    WriteObjects(text);
    const std::string what = error_of(calib_);
    EXPECT_EQ(what.find(objects_ + ": JSON nested deeper than 64 levels at byte "), 0u) << field
                                                                                        << what;
    EXPECT_LT(what.size(), 200u);
  }
  WriteObjects(good);
  std::ifstream in(calib_);
  std::string calib_text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const kitti::Calib calib = kitti::ReadCalibFile(calib_);
  auto write_p2 = [&](const Eigen::Matrix<double, 3, 4>& p2) {
    kitti::Calib bad = calib;
    bad.P2 = p2;
    const std::string path = (dir_ / "bad_calib.txt").string();
    std::ofstream(path) << kitti::FormatCalibText(bad, path);
    return path;
  };
  Eigen::Matrix<double, 3, 4> p2 = calib.P2;
  p2(0, 3) = 1e300;
  std::string path = write_p2(p2);
  EXPECT_EQ(error_of(path).find(path + ":3: P2: translation t_x = "), 0u) << error_of(path);
  p2 = calib.P2;
  p2(1, 1) = -p2(1, 1);
  path = write_p2(p2);
  EXPECT_EQ(error_of(path).find(path + ":3: P2: focal length fy = -"), 0u) << error_of(path);
  EXPECT_FALSE(fs::exists(dir_ / "poses.json"));
}

TEST_F(RefineCommandTest, ImplausibleObjectNumbersNameTheField) {
  auto expect_error = [&](const std::string& text, const std::string& message) {
    EXPECT_EQ(RefineError(text), objects_ + ": " + message);
  };
  const std::string kp = "\"keypoints\": {\"wheel_fl\": [1, 2]}";
  expect_error("{\"objects\": [{\"dims_hwl\": [1.5, 1e308, 4], " + kp + "}]}",
               "objects[0].dims_hwl[1]: dimension = 1e+308 m is beyond +-100 m");
  expect_error("{\"objects\": [{\"dims_hwl\": [1.5, 1.6, 4], "
               "\"keypoints\": {\"wheel_fl\": [1e300, 2]}}]}",
               "objects[0].keypoints.wheel_fl[0]: u = 1e+300 px is beyond +-1e+07 px");
  expect_error("{\"image_width\": 16384, \"image_height\": 16384, \"objects\": []}",
               "image_width, image_height: image size 16384x16384 is not within 1..16384 px a "
               "side and 16777216 pixels");
}

// Objects are refined in chunks of 2000 (for progress output): results keep
// their order across a chunk boundary.
TEST_F(RefineCommandTest, ChunkedBatchKeepsTheOrder) {
  std::ifstream in(objects_);
  nlohmann::json document = nlohmann::json::parse(in);
  nlohmann::json objects = nlohmann::json::array();
  for (int i = 0; i < 2003; ++i) {
    nlohmann::json object = document["objects"][i % 6];
    object["id"] = "car_" + std::to_string(i);
    objects.push_back(object);
  }
  document["objects"] = objects;
  WriteObjects(document.dump());
  const std::string out = (dir_ / "poses.json").string();
  ASSERT_EQ(RunCommand(&RunRefine, {"refine", "--objects", objects_, "--calib", calib_, "--out",
                                    out, "--threads", "2"}),
            0);
  std::ifstream poses_in(out);
  const nlohmann::json poses = nlohmann::json::parse(poses_in);
  ASSERT_EQ(poses["objects"].size(), 2003u);
  for (int i : {0, 1999, 2000, 2002}) {
    EXPECT_EQ(poses["objects"][i]["id"], "car_" + std::to_string(i));
    EXPECT_EQ(poses["objects"][i]["location"], poses["objects"][i % 6]["location"]) << i;
  }
}

}  // namespace
}  // namespace keylift
