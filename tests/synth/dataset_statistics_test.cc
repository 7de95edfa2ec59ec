#include "synth/dataset_statistics.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>

#include "solver/geometry.h"
#include "synth/car_distribution.h"
#include "synth/random.h"
#include "synth/scene_renderer.h"
#include "tests/synth/synth_test_util.h"

namespace keylift::synth {
namespace {

kitti::Object CarLabel(double y1, double y2, double z, double yaw, double truncation,
                       int occlusion) {
  kitti::Object o;
  o.type = "Car";
  o.box2d = Eigen::Vector4d(100.0, y1, 200.0, y2);
  o.box.location_in_cam = Eigen::Vector3d(0.0, 1.65, z);
  o.box.yaw = yaw;
  o.truncation = truncation;
  o.occlusion = occlusion;
  return o;
}

TEST(DatasetStatisticsTest, ImageFiguresOfAHandBuiltImage) {
  // 6 rows x 4 columns: top two rows white (clipped), middle two grey 100,
  // bottom two black; a blue pixel in the middle.
  cv::Mat image(6, 4, CV_8UC3, cv::Scalar(0, 0, 0));
  image.rowRange(0, 2).setTo(cv::Scalar(255, 255, 255));
  image.rowRange(2, 4).setTo(cv::Scalar(100, 100, 100));
  DatasetStatistics stats;
  AddImage(image, &stats);
  const StatisticsSummary s = Summarise(stats);
  EXPECT_EQ(s.num_images, 1);
  EXPECT_NEAR(s.clipped_share, 8.0 / 24.0, 1e-12);
  EXPECT_NEAR(s.brightness_thirds[0], 255.0, 1e-3);
  EXPECT_NEAR(s.brightness_thirds[1], 100.0, 1e-3);
  EXPECT_NEAR(s.brightness_thirds[2], 0.0, 1e-3);
  // Interior pixels: rows 1..4, columns 1..2 = 8; vertical differences of
  // rows 1 (255 vs 100: 77.5), 2 (255 vs 100), 3 (100 vs 0: 50), 4 (50): all > 8.
  EXPECT_NEAR(s.gradient_share, 1.0, 1e-12);
  // Each channel: 8 x 255, 8 x 100, 8 x 0 -> std of {255, 100, 0} equally often.
  const double mean = (255.0 + 100.0) / 3.0;
  const double var = (255.0 * 255.0 + 100.0 * 100.0) / 3.0 - mean * mean;
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(s.rgb_std[c], std::sqrt(var), 1e-9);

  // A flat image has no gradient and no clipping.
  DatasetStatistics flat;
  AddImage(cv::Mat(10, 10, CV_8UC3, cv::Scalar(30, 60, 90)), &flat);
  const StatisticsSummary f = Summarise(flat);
  EXPECT_EQ(f.gradient_share, 0.0);
  EXPECT_EQ(f.clipped_share, 0.0);
  EXPECT_NEAR(f.rgb_std[0], 0.0, 1e-9);

  EXPECT_THROW(AddImage(cv::Mat(), &stats), std::invalid_argument);
  EXPECT_THROW(AddImage(cv::Mat(3, 3, CV_8UC1), &stats), std::invalid_argument);
}

TEST(DatasetStatisticsTest, LabelFiguresCountCarsOnly) {
  std::vector<kitti::Object> objects;
  // Heights 20, 40, 60, 120, 200 px; depths 5..45 m.
  objects.push_back(CarLabel(100, 120, 5.0, kPi / 2, 0.0, 0));
  objects.push_back(CarLabel(100, 140, 15.0, -kPi / 2 + 0.3, 0.5, 1));   // 17 deg off
  objects.push_back(CarLabel(100, 160, 25.0, 0.0, 0.0, 2));             // across
  objects.push_back(CarLabel(100, 220, 35.0, kPi / 2 + 0.4, 0.2, 3));   // 23 deg off
  objects.push_back(CarLabel(100, 300, 45.0, 3 * kPi / 2, 0.05, 0));    // = -pi/2
  kitti::Object pedestrian = CarLabel(0, 300, 1.0, 0.0, 1.0, 3);
  pedestrian.type = "Pedestrian";
  objects.push_back(pedestrian);
  DatasetStatistics stats;
  AddLabels(objects, &stats);
  const StatisticsSummary s = Summarise(stats);
  EXPECT_EQ(s.num_cars, 5);
  EXPECT_DOUBLE_EQ(s.box_height_median_px, 60.0);
  EXPECT_DOUBLE_EQ(s.box_height_over_100_share, 0.4);
  EXPECT_NEAR(s.nearest_decile_depth_m, 9.0, 1e-12);  // 5 + 0.4 * (15 - 5)
  EXPECT_DOUBLE_EQ(s.truncated_share, 0.4);
  EXPECT_DOUBLE_EQ(s.occlusion_share[0], 0.4);
  EXPECT_DOUBLE_EQ(s.occlusion_share[3], 0.2);
  EXPECT_DOUBLE_EQ(s.road_axis_share, 0.6);
  EXPECT_DOUBLE_EQ(s.grid_axis_share, 0.8);  // yaw 0 is on the cross axis
}

TEST(DatasetStatisticsTest, RealKittiFramesGiveFiguresInTheRangeOfTheIssue) {
  const char* data = std::getenv("KEYLIFT_DATA");
  if (data == nullptr || !std::filesystem::exists(std::string(data) + "/kitti/training/image_2"))
    GTEST_SKIP() << "KEYLIFT_DATA with kitti/training/image_2 not set";
  const StatisticsSummary s =
      Summarise(CollectStatistics(std::string(data) + "/kitti", 5));
  EXPECT_EQ(s.num_images, 5);
  EXPECT_GT(s.num_cars, 20000);  // all 7481 label files
  // Real street images: strong texture (the issue measured 34.5 % on 19 frames).
  EXPECT_GT(s.gradient_share, 0.2);
  // All 28,742 Car labels: 73 % along the road, 88 % along or across it.
  EXPECT_GT(s.road_axis_share, 0.6);
  EXPECT_GT(s.grid_axis_share, 0.8);
  EXPECT_GT(s.grid_axis_share, s.road_axis_share);
}

// --realism: the same geometry, more texture and clipping, deterministic.
TEST(DatasetStatisticsTest, RealismAddsTextureAndClippingButKeepsTheScene) {
  const SceneRenderer renderer(testing::Templates());
  DatasetStatistics plain, real;
  for (int frame = 0; frame < 4; ++frame) {
    SceneOptions options;
    const Scene a = SampleScene(options, CarDistribution::Default(), testing::Templates(),
                                Camera::KittiDefault(), FrameSeed(5, frame));
    options.realism = 1.0;
    const Scene b = SampleScene(options, CarDistribution::Default(), testing::Templates(),
                                Camera::KittiDefault(), FrameSeed(5, frame));
    ASSERT_EQ(a.cars.size(), b.cars.size());
    for (size_t c = 0; c < a.cars.size(); ++c) {
      EXPECT_EQ(a.cars[c].box.location_in_cam, b.cars[c].box.location_in_cam);
      EXPECT_EQ(a.cars[c].box.yaw, b.cars[c].box.yaw);
    }
    EXPECT_EQ(a.distractors.size(), b.distractors.size());
    EXPECT_EQ(a.realism, 0.0);
    EXPECT_GT(b.exposure, 1.0f);
    const RenderedScene ra = renderer.Render(a);
    const RenderedScene rb = renderer.Render(b);
    EXPECT_EQ(ra.buffers.instance_id, rb.buffers.instance_id);  // same geometry
    const RenderedScene again = renderer.Render(b);
    EXPECT_EQ(cv::norm(rb.image, again.image, cv::NORM_INF), 0.0);  // same seed, same bytes
    AddImage(ra.image, &plain);
    AddImage(rb.image, &real);
  }
  const StatisticsSummary p = Summarise(plain), r = Summarise(real);
  EXPECT_GT(r.gradient_share, p.gradient_share + 0.05);
  EXPECT_GT(r.clipped_share, p.clipped_share);
  SceneOptions bad;
  bad.realism = 1.5;
  EXPECT_THROW(bad.Check(), std::invalid_argument);
}

}  // namespace
}  // namespace keylift::synth
