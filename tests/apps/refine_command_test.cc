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
    ASSERT_EQ(RunCommand(&RunDemo, {"demo", "--solver", "--cars", "6", "--seed", "3", "--sigma", "0.5",
                             "--objects-out", objects_, "--calib-out", calib_}),
              0);
  }
  void TearDown() override { fs::remove_all(dir_); }

  void WriteObjects(const std::string& text) {
    std::ofstream(objects_) << text;
  }

  fs::path dir_;
  std::string objects_, calib_;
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
  for (const auto& pose : poses["objects"]) {
    EXPECT_EQ(pose["status"], "ok");
    EXPECT_EQ(pose["location"].size(), 3u);
    EXPECT_EQ(pose["covariance_xyz_yaw"].size(), 4u);
    EXPECT_GT(pose["location"][2].get<double>(), 3.0);
  }
  const std::vector<kitti::Object> results = kitti::ReadLabelFile(kitti_out);
  ASSERT_EQ(results.size(), 6u);
  EXPECT_NEAR(results[0].box.location_in_cam.z(), poses["objects"][0]["location"][2].get<double>(),
              0.006);
  EXPECT_TRUE(results[0].score.has_value());
}

TEST_F(RefineCommandTest, BadFieldsNameTheField) {
  auto expect_error = [&](const std::string& text, const std::string& needle) {
    WriteObjects(text);
    try {
      RunCommand(&RunRefine, {"refine", "--objects", objects_, "--calib", calib_});
      ADD_FAILURE() << "no error for " << text;
    } catch (const std::exception& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(objects_), std::string::npos) << e.what();
    }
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

}  // namespace
}  // namespace keylift
