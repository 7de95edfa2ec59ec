// keylift templates / label / show on a small temporary KITTI root.
#include <gtest/gtest.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "apps/cli.h"
#include "apps/commands.h"
#include "tests/apps/run_command.h"
#include "cad_models/template_library.h"
#include "kitti/calib.h"
#include "kitti/keypoint_label.h"

namespace keylift {
namespace {

namespace fs = std::filesystem;

using keylift::testing::RunCommand;

std::string ReadAll(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

class CadCommandsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = fs::temp_directory_path() /
            ("keylift_cad_commands_" + std::to_string(::getpid()));
    fs::remove_all(root_);
    fs::create_directories(root_ / "training/label_2");
    fs::create_directories(root_ / "training/calib");
    Write("training/label_2/000000.txt",
          "Car 0.00 0 -1.58 587.01 173.33 614.12 200.12 1.65 1.67 3.64 -0.65 "
          "1.71 46.70 -1.59\n"
          "DontCare -1 -1 -10 503.89 169.71 590.61 190.13 -1 -1 -1 -1000 -1000 "
          "-1000 -10\n"
          "Van 0.00 0 1.85 387.63 181.54 423.81 203.12 2.2 1.9 5.0 -16.53 2.39 "
          "58.49 1.57\n");
    Write("training/label_2/000001.txt",
          "Car 0.00 0 1.55 614.24 181.78 727.31 284.77 1.57 1.73 4.15 1.00 "
          "1.75 13.22 1.62\n");
    Write("training/label_2/000002.txt", "Car 0.00 0 1.55 not a number\n");
    kitti::Calib calib;
    calib.P2 = Camera::KittiDefault().projection();
    kitti::WriteCalibFile((root_ / "training/calib/000000.txt").string(),
                          calib);
  }
  void TearDown() override { fs::remove_all(root_); }
  void Write(const std::string& name, const std::string& text) {
    std::ofstream(root_ / name) << text;
  }
  fs::path root_;
};

TEST_F(CadCommandsTest, LabelWritesEveryGoodFrameAndReportsTheBadOnes) {
  const fs::path out = root_ / "kp";
  // 000001 has no calib and there is no fallback, 000002 is malformed: both
  // fail, 000000 is still written, the exit code says partial (3).
  EXPECT_EQ(RunCommand(&RunLabel, {"label", "--kitti-root", root_.string(),
                                   "--out", out.string()}),
            3);
  ASSERT_TRUE(fs::exists(out / "000000.txt"));
  EXPECT_FALSE(fs::exists(out / "000001.txt"));
  EXPECT_FALSE(fs::exists(out / "000002.txt"));
  const auto labels = kitti::ReadKeypointFile((out / "000000.txt").string());
  ASSERT_EQ(labels.size(), 3u);
  EXPECT_TRUE(labels[0].labelled());
  EXPECT_FALSE(labels[1].labelled());
  EXPECT_FALSE(labels[2].labelled());  // a Van without --with-van

  // With the calib fallback and Vans, 000001 works too.
  const std::string fallback = (root_ / "training/calib/000000.txt").string();
  EXPECT_EQ(RunCommand(&RunLabel, {"label", "--kitti-root", root_.string(),
                                   "--out", out.string(), "--calib", fallback,
                                   "--with-van", "--threads", "1"}),
            3);  // 000002 still fails
  ASSERT_TRUE(fs::exists(out / "000001.txt"));
  EXPECT_TRUE(
      kitti::ReadKeypointFile((out / "000000.txt").string())[2].labelled());
  const auto near_car = kitti::ReadKeypointFile((out / "000001.txt").string());
  ASSERT_EQ(near_car.size(), 1u);
  EXPECT_GE(near_car[0].num_visible(), 5);
  // Only the good frames of a split.
  Write("split.txt", "000000\n000001\n");
  EXPECT_EQ(RunCommand(&RunLabel, {"label", "--kitti-root", root_.string(),
                                   "--out", out.string(), "--calib", fallback,
                                   "--split", (root_ / "split.txt").string()}),
            0);
  // A PNG whose header claims 40000 x 40000 pixels (under INT_MAX, so the
  // rasteriser would take it) is that frame's error, not three 1.6e9-pixel
  // renders.
  fs::create_directories(root_ / "training/image_2");
  std::string png("\x89PNG\r\n\x1a\n\0\0\0\x0dIHDR", 16);
  png += std::string("\x00\x00\x9c\x40\x00\x00\x9c\x40", 8);  // 40000 x 40000
  png += std::string(17, '\0');
  Write("training/image_2/000000.png", png);
  fs::remove(out / "000000.txt");
  EXPECT_EQ(RunCommand(&RunLabel, {"label", "--kitti-root", root_.string(),
                                   "--out", out.string(), "--calib", fallback,
                                   "--split", (root_ / "split.txt").string()}),
            3);
  EXPECT_FALSE(fs::exists(out / "000000.txt"));
  EXPECT_TRUE(fs::exists(out / "000001.txt"));
  fs::remove(root_ / "training/image_2/000000.png");
  // A thread count the machine cannot start is refused up front (a failed
  // std::thread start left the started ones joinable: std::terminate).
  EXPECT_NE(RunCommand(&RunLabel, {"label", "--kitti-root", root_.string(),
                                   "--out", out.string(), "--calib", fallback,
                                   "--split", (root_ / "split.txt").string(),
                                   "--threads", "100000"}),
            0);
  EXPECT_THROW(RunCommand(&RunLabel, {"label", "--kitti-root", root_.string(),
                                      "--image-size", "12by4"}),
               std::invalid_argument);
}

TEST_F(CadCommandsTest, ShowWritesAPng) {
  const fs::path png = root_ / "show.png";
  EXPECT_EQ(RunCommand(&RunShow, {"show", "--kitti-root", root_.string(),
                                  "--id", "000000", "--out", png.string()}),
            0);
  // Decoded, the picture is the 1242 x 375 stand-in frame (no image_2 here)
  // with frame 000000's labels drawn where they are (cv::Point2d rounds): the
  // Car's 2D box (587.01, 173.33)-(614.12, 200.12) in green, the DontCare box
  // from x1 503.89 in grey, the background untouched far from both. Keypoint
  // marks and the template name share the box's left and bottom edges, so the
  // test reads the right and top ones.
  const cv::Mat image = cv::imread(png.string(), cv::IMREAD_COLOR);
  ASSERT_FALSE(image.empty()) << png;
  ASSERT_EQ(image.cols, 1242);
  ASSERT_EQ(image.rows, 375);
  const auto pixel = [&](int x, int y) { return image.at<cv::Vec3b>(y, x); };
  EXPECT_EQ(pixel(5, 5), cv::Vec3b(40, 40, 40));
  EXPECT_EQ(pixel(1200, 350), cv::Vec3b(40, 40, 40));
  const cv::Vec3b green(0, 255, 0), grey(160, 160, 160);
  const auto count_on_column = [&](int x, int y0, int y1, const cv::Vec3b& colour) {
    int n = 0;
    for (int y = y0; y <= y1; ++y) n += pixel(x, y) == colour;
    return n;
  };
  const auto count_on_row = [&](int y, int x0, int x1, const cv::Vec3b& colour) {
    int n = 0;
    for (int x = x0; x <= x1; ++x) n += pixel(x, y) == colour;
    return n;
  };
  EXPECT_GE(count_on_column(614, 175, 198, green), 20);  // of 24
  EXPECT_GE(count_on_row(173, 590, 611, green), 15);     // of 22
  EXPECT_EQ(count_on_column(560, 175, 198, green), 0);
  EXPECT_GE(count_on_column(504, 171, 188, grey), 15);   // of 18
  EXPECT_EQ(count_on_column(500, 171, 188, grey), 0);
  EXPECT_THROW(RunCommand(&RunShow, {"show", "--kitti-root", root_.string(),
                                     "--id", "000001", "--out", png.string()}),
               std::runtime_error);  // no calib
  // A --keypoints file naming a template the library lacks is an error, not
  // an out-of-bounds read of the template list.
  std::string line = "Car 99";
  for (int k = 0; k < kNumKeypoints; ++k) line += " 10.00 10.00 1";
  fs::create_directories(root_ / "kp99");
  Write("kp99/000000.txt", line + "\n" + line + "\n" + line + "\n");
  try {
    RunCommand(&RunShow, {"show", "--kitti-root", root_.string(), "--id", "000000", "--out",
                          png.string(), "--keypoints", (root_ / "kp99").string()});
    ADD_FAILURE() << "no error for template_id 99";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("template_id 99"), std::string::npos) << e.what();
  }
}

// A 33-byte PNG claiming 16384 x 16384 pixels: label took 30 s and ended in
// std::bad_alloc (8192^2 alone took 2.45 GB); show decoded it first.
TEST_F(CadCommandsTest, HugePngHeadersAreRefusedBeforeAnyAllocation) {
  fs::create_directories(root_ / "training/image_2");
  std::string png("\x89PNG\r\n\x1a\n\0\0\0\x0dIHDR", 16);
  png += std::string("\x00\x00\x40\x00\x00\x00\x40\x00", 8);  // 16384 x 16384
  png += std::string(9, '\0');                                // 33 bytes in all
  Write("training/image_2/000000.png", png);
  const std::string image = (root_ / "training/image_2/000000.png").string();
  const fs::path out = root_ / "kp";
  Write("one.txt", "000000\n");
  ::testing::internal::CaptureStderr();
  const auto start = std::chrono::steady_clock::now();
  EXPECT_EQ(RunCommand(&RunLabel, {"label", "--kitti-root", root_.string(), "--out",
                                   out.string(), "--split", (root_ / "one.txt").string()}),
            1);  // every frame failed: bad input
  const std::string err = ::testing::internal::GetCapturedStderr();
  EXPECT_LT(std::chrono::steady_clock::now() - start, std::chrono::seconds(5));
  EXPECT_NE(err.find("label: frame 000000: " + image +
                     ": PNG header says 16384x16384: image size 16384x16384 is not within "
                     "1..16384 px a side and 16777216 pixels\n"),
            std::string::npos)
      << err;
  EXPECT_FALSE(fs::exists(out / "000000.txt"));
  try {
    RunCommand(&RunShow, {"show", "--kitti-root", root_.string(), "--id", "000000", "--out",
                          (root_ / "show.png").string()});
    ADD_FAILURE() << "show decoded a 16384^2 header";
  } catch (const std::runtime_error& e) {
    EXPECT_EQ(std::string(e.what()).find(image + ": PNG header says 16384x16384"), 0u)
        << e.what();
  }
  EXPECT_FALSE(fs::exists(root_ / "show.png"));
}

// Temporary names were unique per process, not per thread: two threads on
// the same id collided ("cannot rename temporary file").
TEST_F(CadCommandsTest, LabelWithOneIdManyTimesOnTwoThreads) {
  std::string split;
  for (int i = 0; i < 40; ++i) split += "000000\n";
  Write("repeated.txt", split);
  const fs::path out = root_ / "kp_repeated";
  EXPECT_EQ(RunCommand(&RunLabel, {"label", "--kitti-root", root_.string(), "--out",
                                   out.string(), "--split", (root_ / "repeated.txt").string(),
                                   "--threads", "2"}),
            0);
  std::vector<std::string> names;
  for (const auto& entry : fs::directory_iterator(out)) names.push_back(entry.path().filename());
  EXPECT_EQ(names, std::vector<std::string>{"000000.txt"});
}

TEST_F(CadCommandsTest, LabelRemovesStaleTemporariesOfAKilledRun) {
  const fs::path out = root_ / "kp_stale";
  fs::create_directories(out);
  // 2^22 + 1 is above Linux's default pid_max (4194304): no such process.
  Write("kp_stale/000000.txt.tmp.4194305.0", "half a fil");
  Write("split0.txt", "000000\n");
  EXPECT_EQ(RunCommand(&RunLabel, {"label", "--kitti-root", root_.string(), "--out",
                                   out.string(), "--split", (root_ / "split0.txt").string()}),
            0);
  EXPECT_FALSE(fs::exists(out / "000000.txt.tmp.4194305.0"));
  EXPECT_TRUE(fs::exists(out / "000000.txt"));
}

// show --out onto a directory left a stale .tmp behind.
TEST_F(CadCommandsTest, ShowOntoADirectoryIsAUsageErrorAndWritesNothing) {
  const fs::path dir = root_ / "a_folder";
  fs::create_directories(dir);
  try {
    RunCommand(&RunShow, {"show", "--kitti-root", root_.string(), "--id", "000000", "--out",
                          dir.string()});
    ADD_FAILURE() << "no error";
  } catch (const UsageError& e) {
    EXPECT_EQ(std::string(e.what()),
              dir.string() + ": --out is a directory; give the PNG file to write");
  }
  EXPECT_TRUE(fs::is_empty(dir));
  for (const auto& entry : fs::directory_iterator(root_)) {
    EXPECT_EQ(entry.path().string().find(".tmp"), std::string::npos) << entry.path();
  }
}

TEST_F(CadCommandsTest, CommittedTemplatesAreWhatTheGeneratorWrites) {
  const fs::path dir = root_ / "generated";
  ASSERT_EQ(
      RunCommand(&RunTemplates, {"templates", "--generate", dir.string()}), 0);
  const fs::path committed =
      fs::path(cad::DefaultTemplatesPath()).parent_path();
  const auto generated = cad::LoadTemplates((dir / "templates.json").string());
  const auto repo = cad::LoadTemplates((committed / "templates.json").string());
  ASSERT_EQ(generated.size(), repo.size());
  for (size_t t = 0; t < repo.size(); ++t) {
    EXPECT_EQ(ReadAll(dir / generated[t].mesh_file),
              ReadAll(committed / repo[t].mesh_file))
        << repo[t].mesh_file << " differs from the generator's output";
    for (int k = 0; k < kNumKeypoints; ++k) {
      EXPECT_TRUE(generated[t].cad.keypoints[k].isApprox(
          repo[t].cad.keypoints[k], 1e-12));
    }
    EXPECT_DOUBLE_EQ(generated[t].h_over_l, repo[t].h_over_l);
  }
}

}  // namespace
}  // namespace keylift
