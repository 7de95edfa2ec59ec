#include "kitti/evaluation_io.h"

#include <cstdlib>

#include <gtest/gtest.h>

#include "kitti/image_sets.h"
#include "tests/kitti/test_files.h"

namespace keylift::kitti {
namespace {

using testing::ExpectErrorContaining;
using testing::TempDir;

constexpr const char* kGt =
    "Car 0.00 0 1.85 387.63 181.54 423.81 203.12 1.67 1.87 3.69 -16.53 2.39 58.49 1.57\n"
    "DontCare -1 -1 -10 402.27 166.69 477.31 197.98 -1 -1 -1 -1000 -1000 -1000 -10\n";
constexpr const char* kResult =
    "Car -1 -1 0 387.0 181.0 424.0 203.0 1.6 1.8 3.7 -16.5 2.4 58.5 1.55 0.9\n";

EvalInputOptions Options(const TempDir& dir) {
  EvalInputOptions o;
  o.ground_truth = dir.Path("kitti");
  o.results = dir.Path("results");
  return o;
}

TEST(EvaluationIoTest, LoadsOnlyFramesWithResults) {
  TempDir dir;
  for (const char* id : {"000001", "000002", "000003"}) {
    dir.Write(std::string("kitti/training/label_2/") + id + ".txt", kGt);
  }
  dir.Write("results/000002.txt", kResult);
  dir.Write("results/000003.txt", "");  // a frame with no detections
  dir.Write("results/readme.md", "not a result");
  const EvalInput in = LoadEvalInput(Options(dir));
  ASSERT_EQ(in.frames.size(), 2u);
  EXPECT_EQ(in.frames[0].id, "000002");
  EXPECT_EQ(in.frames[0].ground_truth.size(), 2u);
  EXPECT_EQ(in.frames[0].detections.size(), 1u);
  EXPECT_TRUE(in.frames[1].detections.empty());
  EXPECT_EQ(in.num_split_frames, 3);
  EXPECT_EQ(in.num_result_files, 2);
  EXPECT_EQ(in.ground_truth_dir, dir.Path("kitti/training/label_2"));
}

TEST(EvaluationIoTest, SplitSkipsOtherFramesAndDevkitDataFolder) {
  TempDir dir;
  for (const char* id : {"000001", "000002", "000003"}) {
    dir.Write(std::string("kitti/training/label_2/") + id + ".txt", kGt);
    dir.Write(std::string("results/data/") + id + ".txt", kResult);
  }
  WriteImageSet(dir.Path("val.txt"), {"000002", "000003", "000004"});
  EvalInputOptions o = Options(dir);
  o.split_file = dir.Path("val.txt");
  o.num_threads = 3;
  const EvalInput in = LoadEvalInput(o);
  EXPECT_EQ(in.results_dir, dir.Path("results/data"));
  ASSERT_EQ(in.frames.size(), 2u);
  EXPECT_EQ(in.num_split_frames, 3);
  EXPECT_EQ(in.skipped_outside_split, (std::vector<std::string>{"000001"}));
}

TEST(EvaluationIoTest, BadInputsNameFileAndLine) {
  TempDir dir;
  dir.Write("kitti/label_2/000001.txt", kGt);
  dir.Write("kitti/label_2/000002.txt", kGt);
  EvalInputOptions o = Options(dir);
  // Empty results folder.
  std::filesystem::create_directories(dir.Path("results"));
  ExpectErrorContaining([&] { LoadEvalInput(o); }, dir.Path("results") + ": no result files");
  // Missing folders.
  EvalInputOptions missing = o;
  missing.results = dir.Path("nowhere");
  ExpectErrorContaining([&] { LoadEvalInput(missing); }, "nowhere: results folder not found");
  missing = o;
  missing.ground_truth = dir.Path("nogt");
  ExpectErrorContaining([&] { LoadEvalInput(missing); }, "nogt: ground-truth folder not found");
  // Wrong column count: a 15-column result line (score missing).
  const std::string r1 = dir.Write("results/000001.txt",
                                   std::string(kResult) + std::string(kGt).substr(0, 81) + "\n");
  ExpectErrorContaining([&] { LoadEvalInput(o); },
                        r1 + ":2: result line has 15 columns, expected 16");
  dir.Write("results/000001.txt", "Car 1 2 3\n");
  ExpectErrorContaining([&] { LoadEvalInput(o); }, r1 + ":1: expected 15 (label) or 16");
  // A NaN.
  dir.Write("results/000001.txt",
            "Car -1 -1 0 387.0 181.0 424.0 203.0 1.6 1.8 3.7 -16.5 nan 58.5 1.55 0.9\n");
  ExpectErrorContaining([&] { LoadEvalInput(o); }, r1 + ":1: y 'nan' is not finite");
  // An unknown frame id (no ground truth for it).
  dir.Write("results/000001.txt", kResult);
  const std::string r9 = dir.Write("results/000009.txt", kResult);
  ExpectErrorContaining([&] { LoadEvalInput(o); }, r9 + ": unknown frame id '000009'");
  std::filesystem::remove(r9);
  // A malformed ground-truth file.
  const std::string g2 = dir.Write("kitti/label_2/000002.txt", "Car 0 0 x\n");
  dir.Write("results/000002.txt", kResult);
  ExpectErrorContaining([&] { LoadEvalInput(o); }, g2 + ":1: expected 15 (label) or 16");
  // A split that has none of the results, and a missing split file.
  dir.Write("kitti/label_2/000002.txt", kGt);
  WriteImageSet(dir.Path("val.txt"), {"000005"});
  o.split_file = dir.Path("val.txt");
  ExpectErrorContaining([&] { LoadEvalInput(o); }, "is in the split");
  o.split_file = dir.Path("nosplit.txt");
  ExpectErrorContaining([&] { LoadEvalInput(o); }, "nosplit.txt: cannot open");
}

}  // namespace
}  // namespace keylift::kitti
