#include "synth/scene.h"

#include <cmath>

#include <gtest/gtest.h>

#include "synth/random.h"
#include "tests/synth/synth_test_util.h"

namespace keylift::synth {
namespace {

using testing::Templates;

// Corners of a car's footprint in bird's-eye view (x, z).
std::array<Eigen::Vector2d, 4> Footprint(const Box3d& box) {
  std::array<Eigen::Vector2d, 4> out;
  const auto corners = box.CornersInCamera();
  for (int i = 0; i < 4; ++i) out[i] = Eigen::Vector2d(corners[i].x(), corners[i].z());
  return out;
}

// Separating-axis test on two convex quadrilaterals.
bool Overlap(const std::array<Eigen::Vector2d, 4>& a, const std::array<Eigen::Vector2d, 4>& b) {
  for (const auto* poly : {&a, &b}) {
    for (int i = 0; i < 4; ++i) {
      const Eigen::Vector2d edge = (*poly)[(i + 1) % 4] - (*poly)[i];
      const Eigen::Vector2d axis(-edge.y(), edge.x());
      double a_min = 1e300, a_max = -1e300, b_min = 1e300, b_max = -1e300;
      for (const auto& p : a) a_min = std::min(a_min, p.dot(axis)), a_max = std::max(a_max, p.dot(axis));
      for (const auto& p : b) b_min = std::min(b_min, p.dot(axis)), b_max = std::max(b_max, p.dot(axis));
      if (a_max < b_min || b_max < a_min) return false;
    }
  }
  return true;
}

TEST(SampleScene, CarsStandOnTheGroundInFrontOfTheCameraWithoutOverlapping) {
  const CarDistribution distribution = CarDistribution::Default();
  const Camera camera = Camera::KittiDefault();
  SceneOptions options;
  int total_cars = 0;
  for (int frame = 0; frame < 200; ++frame) {
    const Scene scene =
        SampleScene(options, distribution, Templates(), camera, FrameSeed(3, frame));
    ASSERT_LE(static_cast<int>(scene.cars.size()), options.max_cars);
    // Ground plane: camera height, tilt within the jitter.
    EXPECT_DOUBLE_EQ(scene.ground.height, 1.65);
    EXPECT_NEAR(scene.ground.up.norm(), 1.0, 1e-12);
    EXPECT_LT(std::acos(-scene.ground.up.y()), (1.0 + 1.0) * kPi / 180.0 + 1e-9);
    for (size_t i = 0; i < scene.cars.size(); ++i) {
      const Box3d& box = scene.cars[i].box;
      const Eigen::Vector3d& p = box.location_in_cam;
      EXPECT_NEAR(scene.ground.up.dot(p), -scene.ground.height, 1e-9);
      for (const Eigen::Vector3d& corner : box.CornersInCamera()) {
        EXPECT_GE(camera.ProjectiveDepth(corner), 1.0);
      }
      ASSERT_GE(scene.cars[i].template_id, 0);
      ASSERT_LT(scene.cars[i].template_id, static_cast<int>(Templates().size()));
      EXPECT_EQ(scene.cars[i].template_id, cad::AssignTemplate(box.dims, Templates()));
      for (size_t j = 0; j < i; ++j) {
        EXPECT_FALSE(Overlap(Footprint(box), Footprint(scene.cars[j].box)))
            << "frame " << frame << " cars " << i << ", " << j;
      }
      for (const SceneBox& d : scene.distractors) {
        Box3d as_box;
        as_box.location_in_cam = d.bottom_centre_in_cam;
        as_box.yaw = d.yaw;
        as_box.dims = Dimensions{d.size.y(), d.size.z(), d.size.x()};
        EXPECT_FALSE(Overlap(Footprint(box), Footprint(as_box))) << "frame " << frame;
      }
    }
    total_cars += static_cast<int>(scene.cars.size());
  }
  // KITTI train averages ~3.9 cars per frame inside the grid; the sampler
  // must reach a similar density, not lose most cars to rejections.
  EXPECT_GT(total_cars, 200 * 3);
}

TEST(SampleScene, KerbsRunAlongTheRoadEdgesAndTheCameraIsOnTheRoad) {
  const CarDistribution distribution = CarDistribution::Default();
  int kerbs = 0;
  for (int frame = 0; frame < 20; ++frame) {
    const Scene scene = SampleScene({}, distribution, Templates(), Camera::KittiDefault(),
                                    FrameSeed(8, frame));
    const Road& road = scene.road;
    EXPECT_LT(road.left_edge, 0.0);
    EXPECT_GT(road.right_edge, 0.0);
    for (const SceneBox& box : scene.distractors) {
      if (box.size.y() != 0.14) continue;  // the kerb stones
      ++kerbs;
      const Eigen::Vector3d& p = box.bottom_centre_in_cam;
      const double lateral = road.Lateral(p.x(), p.z());
      EXPECT_NEAR(std::min(std::abs(lateral - (road.left_edge - 0.15)),
                           std::abs(lateral - (road.right_edge + 0.15))),
                  0.0, 1e-9);
      // Aligned with the road: its length axis is the road direction.
      EXPECT_NEAR(WrapAngle(box.yaw - (road.heading - 0.5 * kPi)), 0.0, 1e-12);
      EXPECT_NEAR(scene.ground.up.dot(p), -scene.ground.height, 1e-9);
    }
  }
  EXPECT_GT(kerbs, 100);
}

TEST(SampleScene, SameSeedSameSceneOtherSeedOtherScene) {
  const CarDistribution distribution = CarDistribution::Default();
  const Camera camera = Camera::KittiDefault();
  const Scene a = SampleScene({}, distribution, Templates(), camera, 42);
  const Scene b = SampleScene({}, distribution, Templates(), camera, 42);
  const Scene c = SampleScene({}, distribution, Templates(), camera, 43);
  ASSERT_EQ(a.cars.size(), b.cars.size());
  for (size_t i = 0; i < a.cars.size(); ++i) {
    EXPECT_EQ(a.cars[i].box.location_in_cam, b.cars[i].box.location_in_cam);
    EXPECT_EQ(a.cars[i].albedo, b.cars[i].albedo);
  }
  EXPECT_EQ(a.distractors.size(), b.distractors.size());
  EXPECT_EQ(a.lighting.sun_in_cam, b.lighting.sun_in_cam);
  EXPECT_NE(a.lighting.sun_in_cam, c.lighting.sun_in_cam);
}

TEST(SampleScene, RejectsBadOptionsAndAnEmptyLibrary) {
  const CarDistribution distribution = CarDistribution::Default();
  const Camera camera = Camera::KittiDefault();
  SceneOptions bad;
  bad.width = 0;
  EXPECT_THROW(SampleScene(bad, distribution, Templates(), camera, 1), std::invalid_argument);
  bad = SceneOptions();
  bad.blur_probability = std::nan("");
  EXPECT_THROW(SampleScene(bad, distribution, Templates(), camera, 1), std::invalid_argument);
  EXPECT_THROW(SampleScene({}, distribution, {}, camera, 1), std::invalid_argument);
}

}  // namespace
}  // namespace keylift::synth
