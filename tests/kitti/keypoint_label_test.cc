#include "kitti/keypoint_label.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <stdexcept>

namespace keylift::kitti {
namespace {

// A far off-axis keypoint (a finite but huge label location) has a long %.2f
// text; the line must keep all 44 columns.
TEST(KeypointFileTest, HugeCoordinatesKeepTheLineWhole) {
  KeypointLabel label;
  label.type = "Car";
  label.template_id = 0;
  label.uv_in_image.fill(Eigen::Vector2d(-7.2e300, 1.5e200));
  label.visible[3] = true;
  const std::vector<KeypointLabel> read =
      ParseKeypointText(FormatKeypointLine(label) + "\n", "kp.txt");
  ASSERT_EQ(read.size(), 1u);
  EXPECT_EQ(read[0].visible, label.visible);
  EXPECT_DOUBLE_EQ(read[0].uv_in_image[13].x(), -7.2e300);
  EXPECT_DOUBLE_EQ(read[0].uv_in_image[13].y(), 1.5e200);
}

TEST(KeypointFileTest, RoundTripAndStrictParsing) {
  // A labelled car with some visible keypoints and an unlabelled pedestrian.
  std::vector<KeypointLabel> labels(2);
  labels[0].type = "Car";
  labels[0].template_id = 3;
  for (int k = 0; k < kNumKeypoints; ++k) {
    labels[0].uv_in_image[k] = Eigen::Vector2d(600.123 + 7.5 * k, 180.456 - 3.25 * k);
    labels[0].visible[k] = k % 3 != 0;
  }
  labels[1].type = "Pedestrian";
  const auto path =
      std::filesystem::temp_directory_path() / "keylift_keypoints_000001.txt";
  WriteKeypointFile(path.string(), labels);
  const auto read = ReadKeypointFile(path.string());
  ASSERT_EQ(read.size(), 2u);
  EXPECT_EQ(read[0].type, "Car");
  EXPECT_EQ(read[0].template_id, labels[0].template_id);
  EXPECT_EQ(read[0].visible, labels[0].visible);
  for (int k = 0; k < kNumKeypoints; ++k) {
    EXPECT_NEAR(read[0].uv_in_image[k].x(), labels[0].uv_in_image[k].x(),
                0.005 + 1e-9);
    EXPECT_NEAR(read[0].uv_in_image[k].y(), labels[0].uv_in_image[k].y(),
                0.005 + 1e-9);
  }
  EXPECT_EQ(FormatKeypointLine(read[1]).substr(0, 22),
            "Pedestrian -1 -1 -1 0 ");
  EXPECT_EQ(read[1].template_id, -1);

  const std::string good = FormatKeypointLine(labels[0]);
  auto expect_error = [](const std::string& text, const std::string& needle) {
    try {
      ParseKeypointText(text, "kp.txt");
      ADD_FAILURE() << "no error for: " << needle;
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos)
          << e.what();
    }
  };
  expect_error(good + "\n" + good.substr(0, good.size() - 2) + "\n",
               "kp.txt:2: expected 44 columns");
  std::string bad_vis = good;
  bad_vis.back() = '2';
  expect_error(bad_vis, "kp.txt:1: vis of headlight_r must be 0 or 1");
  std::string nan_u = good;
  nan_u.replace(nan_u.find(' ', nan_u.find(' ') + 1) + 1, 1, "nan");
  expect_error(nan_u, "kp.txt:1:");
  expect_error("Car -3" + good.substr(good.find(' ', 4)),
               "template_id must be >= -1");
  EXPECT_TRUE(ParseKeypointText("\n\n", "empty.txt").empty());
}

}  // namespace
}  // namespace keylift::kitti
