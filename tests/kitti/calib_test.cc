#include "kitti/calib.h"

#include <gtest/gtest.h>

#include "tests/kitti/test_files.h"

namespace keylift::kitti {
namespace {

using testing::ExpectErrorContaining;
using testing::TempDir;

// Training frame 000001 of KITTI (calibration numbers, not image data).
constexpr const char* kCalib =
    "P0: 7.215377e+02 0 6.095593e+02 0 0 7.215377e+02 1.728540e+02 0 0 0 1 0\n"
    "P1: 7.215377e+02 0 6.095593e+02 -3.875744e+02 0 7.215377e+02 1.728540e+02 0 0 0 1 0\n"
    "P2: 7.215377e+02 0 6.095593e+02 4.485728e+01 0 7.215377e+02 1.728540e+02 2.163791e-01 0 0 1 2.745884e-03\n"
    "P3: 7.215377e+02 0 6.095593e+02 -3.395242e+02 0 7.215377e+02 1.728540e+02 2.199936e+00 0 0 1 2.729905e-03\n"
    "R0_rect: 9.999239e-01 9.837760e-03 -7.445048e-03 -9.869795e-03 9.999421e-01 -4.278459e-03 7.402527e-03 4.351614e-03 9.999631e-01\n"
    "Tr_velo_to_cam: 7.533745e-03 -9.999714e-01 -6.166020e-04 -4.069766e-03 1.480249e-02 7.280733e-04 -9.998902e-01 -7.631618e-02 9.998621e-01 7.523790e-03 1.480755e-02 -2.717806e-01\n"
    "Tr_imu_to_velo: 9.999976e-01 7.553071e-04 -2.035826e-03 -8.086759e-01 -7.854027e-04 9.998898e-01 -1.482298e-02 3.195559e-01 2.024406e-03 1.482454e-02 9.998881e-01 -7.997231e-01\n"
    "\n";

TEST(CalibTest, ParsesKittiFileRowMajor) {
  const Calib c = ParseCalibText(kCalib, "mem");
  EXPECT_DOUBLE_EQ(c.P2(0, 0), 721.5377);
  EXPECT_DOUBLE_EQ(c.P2(0, 3), 44.85728);
  EXPECT_DOUBLE_EQ(c.P2(1, 3), 0.2163791);
  EXPECT_DOUBLE_EQ(c.P2(2, 3), 2.745884e-03);
  EXPECT_DOUBLE_EQ(c.P1(0, 3), -387.5744);
  EXPECT_DOUBLE_EQ(c.R0_rect(0, 1), 9.837760e-03);
  EXPECT_DOUBLE_EQ(c.R0_rect(1, 0), -9.869795e-03);
  EXPECT_DOUBLE_EQ(c.Tr_velo_to_cam(2, 3), -2.717806e-01);
  EXPECT_DOUBLE_EQ(c.Tr_imu_to_velo(0, 3), -8.086759e-01);
  const Camera camera = c.camera2();
  EXPECT_DOUBLE_EQ(camera.fx(), 721.5377);
}

TEST(CalibTest, RoundTrip) {
  TempDir dir;
  const Calib c = ParseCalibText(kCalib, "mem");
  WriteCalibFile(dir.Path("c.txt"), c);
  const Calib back = ReadCalibFile(dir.Path("c.txt"));
  EXPECT_TRUE(back.P0.isApprox(c.P0, 1e-12));
  EXPECT_TRUE(back.P2.isApprox(c.P2, 1e-12));
  EXPECT_TRUE(back.R0_rect.isApprox(c.R0_rect, 1e-12));
  EXPECT_TRUE(back.Tr_velo_to_cam.isApprox(c.Tr_velo_to_cam, 1e-12));
  EXPECT_TRUE(back.Tr_imu_to_velo.isApprox(c.Tr_imu_to_velo, 1e-12));
}

TEST(CalibTest, AcceptsVariantsAndDefaultsImuToIdentity) {
  std::string text = kCalib;
  text.replace(text.find("R0_rect:"), 8, "R_rect:");
  text.replace(text.find("Tr_velo_to_cam:"), 15, "Tr_velo_cam:");
  text = text.substr(0, text.find("Tr_imu_to_velo:"));
  text = "calib_time: 09-Jan-2012 13:57:47\n" + text;
  const Calib c = ParseCalibText(text, "mem");
  EXPECT_DOUBLE_EQ(c.R0_rect(2, 2), 9.999631e-01);
  EXPECT_DOUBLE_EQ(c.Tr_velo_to_cam(0, 1), -9.999714e-01);
  EXPECT_TRUE(c.Tr_imu_to_velo.isApprox(Eigen::Matrix<double, 3, 4>::Identity()));
}

TEST(CalibTest, StrictOnCountNanAndMissingKeys) {
  std::string short_p2 = kCalib;
  short_p2.replace(short_p2.find(" 2.745884e-03"), 13, "");
  ExpectErrorContaining([&] { ParseCalibText(short_p2, "c.txt"); },
                        "c.txt:3: P2 needs 12 values, got 11");
  std::string nan = kCalib;
  nan.replace(nan.find("9.999421e-01"), 12, "nan");
  ExpectErrorContaining([&] { ParseCalibText(nan, "c.txt"); },
                        "c.txt:5: R0_rect 'nan' is not finite");
  std::string word = kCalib;
  word.replace(word.find("7.215377e+02"), 12, "seven");
  ExpectErrorContaining([&] { ParseCalibText(word, "c.txt"); },
                        "c.txt:1: P0 'seven' is not a number");
  std::string no_p2 = kCalib;
  no_p2.replace(no_p2.find("P2:"), 3, "PX:");
  ExpectErrorContaining([&] { ParseCalibText(no_p2, "c.txt"); }, "c.txt: missing P2");
  ExpectErrorContaining([&] { ParseCalibText(std::string(kCalib) + "P2: 1 2 3 4 5 6 7 8 9 10 11 12\n", "c.txt"); },
                        "c.txt:9: P2 given twice (first on line 3)");
  ExpectErrorContaining([&] { ParseCalibText("garbage line\n", "c.txt"); },
                        "c.txt:1: expected 'KEY: values'");
}

TEST(CalibTest, ImplausibleP2NamesFileLineAndField) {
  auto with_p2 = [](const std::string& p2) {
    std::string text = kCalib;
    const size_t begin = text.find("P2:");
    text.replace(begin, text.find('\n', begin) - begin, "P2: " + p2);
    return text;
  };
  ExpectErrorContaining(
      [&] {
        ParseCalibText(with_p2("-7.215377e+02 0 6.095593e+02 4.485728e+01 0 7.215377e+02 "
                               "1.728540e+02 2.163791e-01 0 0 1 2.745884e-03"),
                       "c.txt");
      },
      "c.txt:3: P2: focal length fx = -721.538 px is not in [1, 100000]");
  ExpectErrorContaining(
      [&] {
        ParseCalibText(with_p2("7.215377e+02 0 6.095593e+02 1e300 0 7.215377e+02 "
                               "1.728540e+02 2.163791e-01 0 0 1 2.745884e-03"),
                       "c.txt");
      },
      "c.txt:3: P2: translation t_x = 1.38593e+297 m is beyond +-100 m");
  ExpectErrorContaining(
      [&] {
        ParseCalibText(with_p2("7.215377e+02 0 6.095593e+02 4.485728e+01 0 7.215377e+02 "
                               "1.728540e+02 2.163791e-01 0 1 1 2.745884e-03"),
                       "c.txt");
      },
      "c.txt:3: P2: last row must be [0 0 k t] with k > 0");
  TempDir dir;
  ExpectErrorContaining([&] { ReadCalibFile(dir.path().string()); },
                        dir.path().string() + ": is a directory, not a file");
}

TEST(CalibTest, SkipsAUtf8ByteOrderMark) {
  const Calib c = ParseCalibText("\xEF\xBB\xBF" + std::string(kCalib), "mem");
  EXPECT_DOUBLE_EQ(c.P0(0, 0), 7.215377e+02);
}

}  // namespace
}  // namespace keylift::kitti
