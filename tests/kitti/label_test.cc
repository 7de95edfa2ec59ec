#include "kitti/label.h"

#include <gtest/gtest.h>

#include "tests/kitti/test_files.h"

namespace keylift::kitti {
namespace {

using testing::ExpectErrorContaining;
using testing::TempDir;

constexpr const char* kGtLine =
    "Car 0.00 0 1.85 387.63 181.54 423.81 203.12 1.67 1.87 3.69 -16.53 2.39 58.49 1.57";

TEST(LabelTest, ParsesAGroundTruthLine) {
  const auto objects = ParseLabelText(kGtLine, "mem");
  ASSERT_EQ(objects.size(), 1u);
  const Object& o = objects[0];
  EXPECT_EQ(o.type, "Car");
  EXPECT_EQ(o.truncation, 0.0);
  EXPECT_EQ(o.occlusion, 0);
  EXPECT_DOUBLE_EQ(o.alpha, 1.85);
  EXPECT_DOUBLE_EQ(o.box2d(0), 387.63);
  EXPECT_DOUBLE_EQ(o.box2d(3), 203.12);
  EXPECT_DOUBLE_EQ(o.box.dims.h, 1.67);
  EXPECT_DOUBLE_EQ(o.box.dims.w, 1.87);
  EXPECT_DOUBLE_EQ(o.box.dims.l, 3.69);
  EXPECT_DOUBLE_EQ(o.box.location_in_cam.x(), -16.53);
  EXPECT_DOUBLE_EQ(o.box.location_in_cam.z(), 58.49);
  EXPECT_DOUBLE_EQ(o.box.yaw, 1.57);
  EXPECT_FALSE(o.score.has_value());
}

TEST(LabelTest, ParsesResultLinesWithScoreBlankLinesAndTrailingSpace) {
  const std::string text =
      "Car -1 -1 0 389.46 183.02 420.28 202.58 1.47 1.52 4.19 -16.58 2.32 58.61 1.51 4.107 \n"
      "\n"
      "Pedestrian -1 -1 -10 1 2 3 4 1.7 0.6 0.8 1 1.5 10 0.1 0.5\r\n";
  const auto objects = ParseLabelText(text, "mem");
  ASSERT_EQ(objects.size(), 2u);
  ASSERT_TRUE(objects[0].score.has_value());
  EXPECT_DOUBLE_EQ(*objects[0].score, 4.107);
  EXPECT_EQ(objects[0].occlusion, -1);
  EXPECT_EQ(objects[1].type, "Pedestrian");
  EXPECT_DOUBLE_EQ(objects[1].alpha, -10.0);
  EXPECT_DOUBLE_EQ(*objects[1].score, 0.5);
}

TEST(LabelTest, EmptyFileIsAFrameWithoutObjects) {
  TempDir dir;
  EXPECT_TRUE(ReadLabelFile(dir.Write("e.txt", "")).empty());
  EXPECT_TRUE(ReadLabelFile(dir.Write("b.txt", "\n \n")).empty());
}

TEST(LabelTest, RoundTripKeepsEveryFieldToTwoDecimals) {
  TempDir dir;
  Object a;
  a.type = "Car";
  a.truncation = 0.12;
  a.occlusion = 2;
  a.alpha = -1.234;
  a.box2d = Eigen::Vector4d(10.111, 20.5, 110.0, 90.25);
  a.box.dims = Dimensions{1.52, 1.63, 3.88};
  a.box.location_in_cam = Eigen::Vector3d(-3.21, 1.7, 25.456);
  a.box.yaw = 3.1;
  Object b = a;
  b.type = "DontCare";
  b.score = 0.87654321;
  const std::string path = dir.Path("000007.txt");
  WriteLabelFile(path, {a, b});
  const auto back = ReadLabelFile(path);
  ASSERT_EQ(back.size(), 2u);
  EXPECT_EQ(back[0].type, "Car");
  EXPECT_NEAR(back[0].truncation, 0.12, 1e-9);
  EXPECT_EQ(back[0].occlusion, 2);
  EXPECT_NEAR(back[0].alpha, -1.23, 1e-9);
  EXPECT_NEAR(back[0].box2d(0), 10.11, 1e-9);
  EXPECT_NEAR(back[0].box.location_in_cam.z(), 25.46, 1e-9);
  EXPECT_FALSE(back[0].score.has_value());
  ASSERT_TRUE(back[1].score.has_value());
  EXPECT_NEAR(*back[1].score, 0.876543, 1e-9);
  EXPECT_EQ(FormatLabelLine(back[0]),
            "Car 0.12 2 -1.23 10.11 20.50 110.00 90.25 1.52 1.63 3.88 -3.21 1.70 25.46 3.10");
  // No temporary file is left behind.
  int files = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir.path())) {
    (void)entry;
    ++files;
  }
  EXPECT_EQ(files, 1);
}

TEST(LabelTest, WrongColumnCountNamesFileAndLine) {
  TempDir dir;
  const std::string path = dir.Write("bad.txt", std::string(kGtLine) + "\nCar 0 0 1 2 3\n");
  ExpectErrorContaining([&] { ReadLabelFile(path); },
                        path + ":2: expected 15 (label) or 16 (result) columns, got 6");
  ExpectErrorContaining([&] { ParseLabelText(std::string(kGtLine) + " 0.5 7", "f"); },
                        "f:1: expected 15 (label) or 16 (result) columns, got 17");
}

TEST(LabelTest, RejectsNanInfAndNonNumbers) {
  ExpectErrorContaining(
      [] { ParseLabelText("Car 0 0 nan 1 2 3 4 1 1 1 0 0 10 0", "f.txt"); },
      "f.txt:1: alpha 'nan' is not finite");
  ExpectErrorContaining(
      [] { ParseLabelText("\nCar 0 0 0 1 2 3 4 1 1 1 0 0 inf 0", "f.txt"); },
      "f.txt:2: z 'inf' is not finite");
  ExpectErrorContaining(
      [] { ParseLabelText("Car 0 0 0 1 2 3 4 1 1 1 0 0 10 0 -INF", "f.txt"); },
      "f.txt:1: score '-INF' is not finite");
  ExpectErrorContaining(
      [] { ParseLabelText("Car 0 0 0 1 2 3 4 1 1 1e999 0 0 10 0", "f.txt"); },
      "f.txt:1: l '1e999' is not finite");
  ExpectErrorContaining(
      [] { ParseLabelText("Car 0 0 0 1 2 abc 4 1 1 1 0 0 10 0", "f.txt"); },
      "f.txt:1: x2 'abc' is not a number");
  ExpectErrorContaining(
      [] { ParseLabelText("Car 0 0 0 1 2 3 4x 1 1 1 0 0 10 0", "f.txt"); },
      "f.txt:1: y2 '4x' is not a number");
  ExpectErrorContaining(
      [] { ParseLabelText("Car 0 1.5 0 1 2 3 4 1 1 1 0 0 10 0", "f.txt"); },
      "f.txt:1: occlusion '1.5' is not an integer");
}

TEST(LabelTest, MissingFileIsAClearError) {
  ExpectErrorContaining([] { ReadLabelFile("/nonexistent/000001.txt"); },
                        "/nonexistent/000001.txt: cannot open");
}

TEST(LabelTest, WriterRejectsValuesTheReaderWouldReject) {
  TempDir dir;
  Object o;
  o.type = "Car";
  o.box.yaw = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(WriteLabelFile(dir.Path("x.txt"), {o}), std::runtime_error);
  o.box.yaw = 0;
  o.type = "Two words";
  EXPECT_THROW(WriteLabelFile(dir.Path("x.txt"), {o}), std::runtime_error);
}

TEST(LabelTest, ImplausibleDimsAndLocationsNameFileLineAndField) {
  ExpectErrorContaining(
      [] {
        ParseLabelText(std::string(kGtLine) + "\nCar 0 0 1 1 2 3 4 1.5 1e308 4 1 1 10 0\n",
                       "l.txt");
      },
      "l.txt:2: w = 1e+308 m is beyond +-100 m");
  ExpectErrorContaining(
      [] { ParseResultText("Car 0 0 1 1 2 3 4 1.5 1.6 4 1 1 2e4 0 0.9\n", "r.txt"); },
      "r.txt:1: z = 20000 m is beyond +-10000 m");
  // KITTI's own DontCare markers stay accepted.
  EXPECT_EQ(ParseLabelText("DontCare -1 -1 -10 503.89 169.71 590.61 190.13 -1 -1 -1 -1000 "
                           "-1000 -1000 -10\n",
                           "l.txt")
                .size(),
            1u);
}

TEST(LabelTest, SkipsAUtf8ByteOrderMark) {
  const auto objects = ParseLabelText("\xEF\xBB\xBF" + std::string(kGtLine) + "\n", "l.txt");
  ASSERT_EQ(objects.size(), 1u);
  EXPECT_EQ(objects[0].type, "Car");  // not "\xEF\xBB\xBFCar"
}

TEST(LabelTest, DirectoryIsNotALabelFile) {
  TempDir dir;
  ExpectErrorContaining([&] { ReadLabelFile(dir.path().string()); },
                        dir.path().string() + ": is a directory, not a file");
}

}  // namespace
}  // namespace keylift::kitti
