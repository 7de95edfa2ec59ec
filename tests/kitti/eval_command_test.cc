// keylift eval end to end on a small hand-made folder: exit codes, JSON, PNGs.
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "apps/commands.h"
#include "tests/apps/run_command.h"
#include "kitti/label.h"
#include "tests/kitti/eval_test_util.h"
#include "tests/kitti/test_files.h"

namespace keylift {
namespace {

using kitti::testing::MakeObject;
using kitti::testing::TempDir;

int RunEvalWith(std::vector<std::string> args) {
  args.insert(args.begin(), "eval");
  return keylift::testing::RunCommand(&RunEval, std::move(args));
}

void MakeFolder(const TempDir& dir) {
  std::filesystem::create_directories(dir.Path("gt"));
  std::filesystem::create_directories(dir.Path("res"));
  for (int i = 0; i < 41; ++i) {
    char id[16];
    std::snprintf(id, sizeof(id), "%06d", i);
    kitti::Object gt = MakeObject("Car", 100, 100, 50, 0, 20);
    kitti::WriteLabelFile(dir.Path(std::string("gt/") + id + ".txt"), {gt});
    gt.score = 0.5 + 0.01 * i;
    kitti::WriteLabelFile(dir.Path(std::string("res/") + id + ".txt"), {gt});
  }
}

TEST(EvalCommandTest, WritesJsonAndPlots) {
  TempDir dir;
  MakeFolder(dir);
  ASSERT_EQ(RunEvalWith({"--gt", dir.Path("gt"), "--results", dir.Path("res"), "--json",
                 dir.Path("out/eval.json"), "--plots", dir.Path("plots"), "--threads", "2"}),
            0);
  std::ifstream in(dir.Path("out/eval.json"));
  ASSERT_TRUE(in) << "no JSON written";
  const nlohmann::json j = nlohmann::json::parse(in);
  EXPECT_EQ(j["frames_evaluated"], 41);
  EXPECT_DOUBLE_EQ(j["iou_0.7"]["Car"]["3D"]["moderate"]["ap_r40"].get<double>(), 100.0);
  EXPECT_DOUBLE_EQ(j["iou_0.5"]["Car"]["BEV"]["easy"]["ap_r11"].get<double>(), 100.0);
  EXPECT_EQ(j["pose_errors"]["num_matched"], 41);
  for (const char* png : {"car_3d_iou0.7.png", "car_bev_iou0.5.png", "car_2d_iou0.7.png",
                          "car_2d_aos_iou0.7.png"}) {
    EXPECT_GT(std::filesystem::file_size(dir.Path(std::string("plots/") + png)), 1000u) << png;
  }
}

// Paths are bytes; JSON strings must be UTF-8: eval printed its tables, then
// failed with a json type_error and wrote no JSON.
TEST(EvalCommandTest, NonUtf8PathsStillGiveTheJson) {
  TempDir dir;
  MakeFolder(dir);
  const std::string results = dir.Path("res\xff\xfe");
  std::filesystem::rename(dir.Path("res"), results);
  ASSERT_EQ(RunEvalWith({"--gt", dir.Path("gt"), "--results", results, "--json",
                         dir.Path("eval.json")}),
            0);
  std::ifstream in(dir.Path("eval.json"));
  const nlohmann::json j = nlohmann::json::parse(in);
  EXPECT_EQ(j["results"], dir.Path("res\xEF\xBF\xBD\xEF\xBF\xBD"));  // U+FFFD per bad byte
  EXPECT_EQ(j["frames_evaluated"], 41);
}

TEST(EvalCommandTest, ExitCodes) {
  TempDir dir;
  MakeFolder(dir);
  EXPECT_EQ(RunEvalWith({"--help"}), 0);
  EXPECT_EQ(RunEvalWith({"--results", dir.Path("res")}), 2);  // --gt missing
  EXPECT_EQ(RunEvalWith({"--gt", dir.Path("gt"), "--results", dir.Path("res"), "--iou", "0.6"}), 2);
  // Bad data throws; keylift's main prints it as one line and exits 1.
  std::filesystem::create_directories(dir.Path("empty"));
  EXPECT_THROW(RunEvalWith({"--gt", dir.Path("gt"), "--results", dir.Path("empty")}), std::runtime_error);
  // Results with no Car/Pedestrian/Cyclist at all: nothing to evaluate, bad input (1).
  kitti::Object truck = MakeObject("Truck", 100, 100, 50, 0, 20, 0.9);
  std::filesystem::create_directories(dir.Path("trucks"));
  kitti::WriteLabelFile(dir.Path("trucks/000001.txt"), {truck});
  EXPECT_EQ(RunEvalWith({"--gt", dir.Path("gt"), "--results", dir.Path("trucks")}), 1);
}

}  // namespace
}  // namespace keylift
