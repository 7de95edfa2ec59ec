#include "kitti/keypoint_label.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <stdexcept>

#include "kitti/calib.h"
#include "kitti/dataset.h"
#include "kitti/label.h"
#include "solver/geometry.h"

namespace keylift::kitti {
namespace {

const std::vector<cad::TemplateEntry>& Templates() {
  static const auto* library = new std::vector<cad::TemplateEntry>(
      cad::LoadTemplates(cad::DefaultTemplatesPath()));
  return *library;
}

Object Car(const Eigen::Vector3d& location,
           double yaw,
           const Dimensions& dims) {
  Object o;
  o.type = "Car";
  o.box.location_in_cam = location;
  o.box.dims = dims;
  o.box.yaw = yaw;
  o.alpha = o.box.Alpha();
  return o;
}

const Camera& KittiCamera() {
  static const Camera camera = Camera::KittiDefault();
  return camera;
}

TEST(KeypointLabelTest, ProjectedKeypointsLieInsideTheProjected3dBox) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> x(-10, 10), z(5, 50), yaw(-kPi, kPi);
  for (const cad::TemplateEntry& t : Templates()) {
    for (int trial = 0; trial < 40; ++trial) {
      const Object car =
          Car(Eigen::Vector3d(x(rng), 1.65, z(rng)), yaw(rng), t.cad.mean_dims);
      const auto labels =
          ComputeKeypointLabels({car}, KittiCamera(), 1242, 375, Templates());
      ASSERT_EQ(labels.size(), 1u);
      ASSERT_TRUE(labels[0].labelled());
      Eigen::Vector2d lo(1e9, 1e9), hi(-1e9, -1e9);
      for (const Eigen::Vector3d& corner : car.box.CornersInCamera()) {
        const Eigen::Vector2d uv = KittiCamera().Project(corner);
        lo = lo.cwiseMin(uv);
        hi = hi.cwiseMax(uv);
      }
      for (int k = 0; k < kNumKeypoints; ++k) {
        const Eigen::Vector2d& uv = labels[0].uv_in_image[k];
        EXPECT_GE(uv.x(), lo.x() - 1e-6);
        EXPECT_LE(uv.x(), hi.x() + 1e-6);
        EXPECT_GE(uv.y(), lo.y() - 1e-6);
        EXPECT_LE(uv.y(), hi.y() + 1e-6);
      }
    }
  }
}

TEST(KeypointLabelTest, CarSeenFromTheFrontShowsHeadlightsNotTheRearWindow) {
  for (const cad::TemplateEntry& t : Templates()) {
    const Dimensions dims = t.cad.mean_dims;
    // Ground low enough that the roof is above the camera: the cabin then
    // hides the rear window from the front.
    const double ground_y = std::min(1.65, dims.h - 0.3);
    // yaw = pi/2: the front (+x in the object) points at the camera.
    const Object car = Car(Eigen::Vector3d(0.5, ground_y, 12.0), kPi / 2, dims);
    const KeypointLabel label =
        ComputeKeypointLabels({car}, KittiCamera(), 1242, 375, Templates())[0];
    EXPECT_TRUE(label.visible[kHeadlightL]) << t.cad.name;
    EXPECT_TRUE(label.visible[kHeadlightR]) << t.cad.name;
    // Every windshield keypoint is visible (the bottoms through the glass),
    // so a vertical pair is available for the instance depth.
    for (int k = kWindshieldTopL; k <= kWindshieldBottomR; ++k) {
      EXPECT_TRUE(label.visible[k]) << t.cad.name << " " << kKeypointNames[k];
    }
    for (int k = kRearwindowTopL; k <= kRearwindowBottomR; ++k) {
      EXPECT_FALSE(label.visible[k]) << t.cad.name << " " << kKeypointNames[k];
    }
    // And from behind it is the other way round.
    const Object back =
        Car(Eigen::Vector3d(0.5, ground_y, 12.0), -kPi / 2, dims);
    const KeypointLabel rear =
        ComputeKeypointLabels({back}, KittiCamera(), 1242, 375, Templates())[0];
    EXPECT_FALSE(rear.visible[kHeadlightL]) << t.cad.name;
    EXPECT_FALSE(rear.visible[kHeadlightR]) << t.cad.name;
    for (int k = kRearwindowTopL; k <= kRearwindowBottomR; ++k) {
      EXPECT_TRUE(rear.visible[k]) << t.cad.name << " " << kKeypointNames[k];
    }
    for (int k = kWindshieldTopL; k <= kWindshieldBottomR; ++k) {
      EXPECT_FALSE(rear.visible[k]) << t.cad.name << " " << kKeypointNames[k];
    }
  }
}

TEST(KeypointLabelTest, SideViewHidesTheFarSide) {
  // yaw = 0: the car's left (+z) points away from the camera.
  const Dimensions dims = Templates()[0].cad.mean_dims;
  const KeypointLabel label =
      ComputeKeypointLabels({Car(Eigen::Vector3d(0.0, 1.65, 10.0), 0.0, dims)},
                            KittiCamera(), 1242, 375, Templates())[0];
  EXPECT_TRUE(label.visible[kWheelFr]);
  EXPECT_TRUE(label.visible[kWheelRr]);
  EXPECT_FALSE(label.visible[kWheelFl]);
  EXPECT_FALSE(label.visible[kWheelRl]);
  EXPECT_TRUE(label.visible[kWindshieldBottomR]);
  EXPECT_FALSE(label.visible[kWindshieldBottomL]);
}

TEST(KeypointLabelTest, CarBehindAnotherHasItsCoveredKeypointsHidden) {
  const Dimensions dims = Templates()[0].cad.mean_dims;
  const Object front = Car(Eigen::Vector3d(0.0, 1.2, 10.0), 0.0, dims);
  const Object behind = Car(Eigen::Vector3d(0.0, 1.2, 16.0), 0.0, dims);
  const auto alone =
      ComputeKeypointLabels({behind}, KittiCamera(), 1242, 375, Templates());
  EXPECT_GE(alone[0].num_visible(), 5);
  cad::RenderBuffers buffers;
  const auto both =
      ComputeKeypointLabels({front, behind}, KittiCamera(), 1242, 375,
                            Templates(), KeypointLabelOptions(), &buffers);
  EXPECT_EQ(both[1].num_visible(), 0);
  // The front car is unaffected by the one behind it.
  const auto front_alone =
      ComputeKeypointLabels({front}, KittiCamera(), 1242, 375, Templates());
  EXPECT_EQ(both[0].visible, front_alone[0].visible);
  // Instance ids in the render are object indices.
  const Eigen::Vector2d centre =
      KittiCamera().Project(front.box.CentreInCamera());
  EXPECT_EQ(buffers.instance_id[buffers.index(static_cast<int>(centre.x()),
                                              static_cast<int>(centre.y()))],
            0);
}

TEST(KeypointLabelTest, NonCarsAreUnlabelledButVansOccludeAndCanBeLabelled) {
  const Dimensions dims = Templates()[4].cad.mean_dims;
  Object van = Car(Eigen::Vector3d(0.0, 1.2, 10.0), 0.0, dims);
  van.type = "Van";
  Object pedestrian =
      Car(Eigen::Vector3d(3.0, 1.65, 8.0), 0.0, Dimensions{1.7, 0.6, 0.8});
  pedestrian.type = "Pedestrian";
  Object dont_care;
  dont_care.type = "DontCare";
  dont_care.box.dims = Dimensions{-1, -1, -1};  // KITTI writes -1 for DontCare
  const Object behind =
      Car(Eigen::Vector3d(0.0, 1.2, 16.0), 0.0, Templates()[0].cad.mean_dims);
  const auto labels =
      ComputeKeypointLabels({van, pedestrian, dont_care, behind}, KittiCamera(),
                            1242, 375, Templates());
  EXPECT_FALSE(labels[0].labelled());
  EXPECT_FALSE(labels[1].labelled());
  EXPECT_FALSE(labels[2].labelled());
  EXPECT_EQ(labels[2].type, "DontCare");
  EXPECT_TRUE(labels[3].labelled());
  EXPECT_EQ(labels[3].num_visible(), 0);  // behind the van
  KeypointLabelOptions with_van;
  with_van.with_van = true;
  const auto labels_van = ComputeKeypointLabels({van}, KittiCamera(), 1242, 375,
                                                Templates(), with_van);
  EXPECT_TRUE(labels_van[0].labelled());
  EXPECT_GT(labels_van[0].num_visible(), 4);
}

TEST(KeypointLabelTest, KeypointsOutsideTheImageAreNotVisible) {
  const Dimensions dims = Templates()[0].cad.mean_dims;
  // Half out of the left border at 6 m.
  const KeypointLabel label =
      ComputeKeypointLabels({Car(Eigen::Vector3d(-6.0, 1.65, 6.0), 0.3, dims)},
                            KittiCamera(), 1242, 375, Templates())[0];
  int outside = 0;
  for (int k = 0; k < kNumKeypoints; ++k) {
    if (label.uv_in_image[k].x() < -0.5) {
      ++outside;
      EXPECT_FALSE(label.visible[k]) << kKeypointNames[k];
    }
  }
  EXPECT_GT(outside, 0);
}

// The documented neighbourhood is floor/ceil of u and v, clamped: a keypoint
// on a pixel centre samples that pixel only, and one left of the first
// column's centre samples column 0, never the column beyond.
TEST(PassesDepthTestTest, SamplesTheFloorAndCeilPixelCentresOnly) {
  cad::RenderBuffers render;
  render.width = 4;
  render.height = 3;
  render.depth.assign(12, 1.0f);  // an occluder at 1 m everywhere...
  render.depth[render.index(2, 1)] = cad::RenderBuffers::kEmptyDepth;  // ...
  render.depth[render.index(1, 0)] = cad::RenderBuffers::kEmptyDepth;  // but here
  const KeypointLabelOptions options;
  auto all = [](int) { return true; };
  // (1, 1) is a pixel centre: only pixel (1, 1) counts, (2, 1) is a pixel away.
  EXPECT_FALSE(PassesDepthTest(render, Eigen::Vector2d(1.0, 1.0), 10.0, options, all));
  // Between (1, 1) and (2, 1): the empty pixel (2, 1) is one of the centres.
  EXPECT_TRUE(PassesDepthTest(render, Eigen::Vector2d(1.5, 1.0), 10.0, options, all));
  // u in [-0.5, 0): floor -1 and ceil 0 clamp to column 0; column 1 is not
  // a neighbour.
  EXPECT_FALSE(PassesDepthTest(render, Eigen::Vector2d(-0.3, 0.0), 10.0, options, all));
  EXPECT_TRUE(PassesDepthTest(render, Eigen::Vector2d(0.7, 0.0), 10.0, options, all));
}

TEST(KeypointLabelTest, InvalidInputThrows) {
  const Dimensions dims = Templates()[0].cad.mean_dims;
  Object bad = Car(Eigen::Vector3d(0, 1.65, 10), 0.0, dims);
  bad.box.location_in_cam.x() = std::nan("");
  EXPECT_THROW(
      ComputeKeypointLabels({bad}, KittiCamera(), 1242, 375, Templates()),
      std::invalid_argument);
  EXPECT_THROW(ComputeKeypointLabels({}, KittiCamera(), 1242, 375, {}),
               std::invalid_argument);
  EXPECT_THROW(ComputeKeypointLabels({}, KittiCamera(), 0, 375, Templates()),
               std::invalid_argument);
  KeypointLabelOptions options;
  options.depth_tolerance_m = -1;
  EXPECT_THROW(
      ComputeKeypointLabels({}, KittiCamera(), 10, 10, Templates(), options),
      std::invalid_argument);
}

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
  const Dimensions dims = Templates()[1].cad.mean_dims;
  Object pedestrian;
  pedestrian.type = "Pedestrian";
  pedestrian.box.dims = Dimensions{1.7, 0.6, 0.8};
  pedestrian.box.location_in_cam = Eigen::Vector3d(2, 1.65, 9);
  const auto labels = ComputeKeypointLabels(
      {Car(Eigen::Vector3d(1.0, 1.65, 12.0), 0.4, dims), pedestrian},
      KittiCamera(), 1242, 375, Templates());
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

TEST(KeypointLabelTest, RealFramesGiveVisibleKeypointsOnEveryCar) {
  const char* data = std::getenv("KEYLIFT_DATA");
  if (data == nullptr)
    GTEST_SKIP()
        << "KEYLIFT_DATA is not set (e.g. KEYLIFT_DATA=/work/shared/data)";
  const Dataset kitti(std::string(data) + "/kitti");
  for (const std::string id : {"000001", "000003"}) {
    const auto objects = ReadLabelFile(kitti.LabelPath(id));
    const Calib calib = ReadCalibFile(kitti.CalibPath(id));
    const auto labels =
        ComputeKeypointLabels(objects, calib.camera2(), 1242, 375, Templates());
    int cars = 0;
    for (size_t i = 0; i < labels.size(); ++i) {
      if (objects[i].type != "Car") continue;
      ++cars;
      // Unoccluded, untruncated cars show at least a third of their keypoints.
      if (objects[i].occlusion == 0 && objects[i].truncation < 0.1) {
        EXPECT_GE(labels[i].num_visible(), 5) << id << " object " << i;
      }
    }
    EXPECT_GT(cars, 0) << id;
  }
}

// Frames with thousands of cars take seconds: the caller hears after each
// render and the depth tests.
TEST(KeypointLabelTest, ReportsProgressAndRefusesAbsurdImageSizes) {
  Object car;
  car.type = "Car";
  car.box.dims = Dimensions{1.5, 1.6, 4.0};
  car.box.location_in_cam = Eigen::Vector3d(0.0, 1.65, 12.0);
  KeypointLabelOptions options;
  std::vector<std::pair<int, int>> steps;
  options.progress = [&](int step, int total) { steps.emplace_back(step, total); };
  ComputeKeypointLabels({car}, KittiCamera(), 1242, 375, Templates(), options);
  EXPECT_EQ(steps, (std::vector<std::pair<int, int>>{{1, 4}, {2, 4}, {3, 4}, {4, 4}}));
  EXPECT_THROW(ComputeKeypointLabels({car}, KittiCamera(), 16384, 16384, Templates()),
               std::invalid_argument);
}

}  // namespace
}  // namespace keylift::kitti
