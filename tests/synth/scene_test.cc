#include "synth/scene.h"

#include <algorithm>
#include <cmath>

#include <gtest/gtest.h>

#include "solver/geometry.h"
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

// The angle between a car's length axis and the road, in [0, 90] deg.
double AngleToRoadDeg(const Scene& scene, const Box3d& box) {
  const Eigen::Vector3d length_axis = box.CamFromObj().linear() * Eigen::Vector3d::UnitX();
  const Eigen::Vector3d road_axis(std::sin(scene.road.heading), 0.0, std::cos(scene.road.heading));
  return std::acos(std::min(1.0, std::abs(length_axis.dot(road_axis)))) * 180.0 / kPi;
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

// SceneOptions::parked_row_probability = 1: every frame with >= 2 cars
// starts with a row inside one kerb line, along the road, nose to tail with
// gaps of at least 0.5 m; the cars per frame stay about those of rows off,
// and no car overlaps another (the test above checks the general rules).
TEST(SampleScene, ParkedRowsStandNoseToTailInsideAKerb) {
  const CarDistribution distribution = CarDistribution::Default();
  const Camera camera = Camera::KittiDefault();
  SceneOptions rows;
  rows.parked_row_probability = 1.0;
  int frames_with_row = 0, frames_eligible = 0, cars_with = 0, cars_without = 0;
  for (int frame = 0; frame < 200; ++frame) {
    const uint64_t seed = FrameSeed(5, frame);
    const Scene plain = SampleScene({}, distribution, Templates(), camera, seed);
    const Scene scene = SampleScene(rows, distribution, Templates(), camera, seed);
    cars_without += static_cast<int>(plain.cars.size());
    cars_with += static_cast<int>(scene.cars.size());
    const Road& road = scene.road;
    // The leading cars that sit inside a kerb line, along the road.
    auto parked_at = [&](const Box3d& box) {
      const double lateral = road.Lateral(box.location_in_cam.x(), box.location_in_cam.z());
      const double inset = std::min(std::abs(road.right_edge - lateral), std::abs(lateral - road.left_edge));
      // The car's length axis (its object x, through the box's own rotation)
      // against the road direction (sin h, 0, cos h) in camera 0.
      const Eigen::Vector3d length_axis = box.CamFromObj().linear() * Eigen::Vector3d::UnitX();
      const Eigen::Vector3d road_axis(std::sin(road.heading), 0.0, std::cos(road.heading));
      const double aligned = std::acos(std::min(1.0, std::abs(length_axis.dot(road_axis))));
      return aligned <= 3.0 * kPi / 180.0 + 1e-9 && inset >= 0.5 * box.dims.w + 0.15 - 1e-9 &&
             inset <= 0.5 * box.dims.w + 0.5 + 1e-9;
    };
    auto along = [&](const Box3d& box) {
      return road.Along(box.location_in_cam.x(), box.location_in_cam.z());
    };
    auto right_side = [&](const Box3d& box) {
      return road.Lateral(box.location_in_cam.x(), box.location_in_cam.z()) > 0.0;
    };
    // The run ends at a car that is not parked, on the other side, or behind
    // the previous one (a sampled car that happens to stand like a parked one).
    size_t row = 0;
    while (row < scene.cars.size() && parked_at(scene.cars[row].box) &&
           (row == 0 || (right_side(scene.cars[row].box) == right_side(scene.cars[0].box) &&
                         along(scene.cars[row].box) > along(scene.cars[row - 1].box)))) {
      ++row;
    }
    if (plain.cars.size() >= 3) ++frames_eligible;
    if (row >= 2) {
      if (plain.cars.size() >= 3) ++frames_with_row;
      for (size_t i = 1; i < row; ++i) {
        const Box3d& a = scene.cars[i - 1].box;
        const Box3d& b = scene.cars[i].box;
        const double step = along(b) - along(a);
        EXPECT_GE(step - 0.5 * (a.dims.l + b.dims.l), 0.5 - 1e-6) << "frame " << frame << " car " << i;
      }
    }
    for (size_t i = 0; i < scene.cars.size(); ++i) {
      for (size_t j = 0; j < i; ++j) {
        EXPECT_FALSE(Overlap(Footprint(scene.cars[i].box), Footprint(scene.cars[j].box)))
            << "frame " << frame << " cars " << i << ", " << j;
      }
    }
  }
  // A row may lose cars to the image's field of view or the ego car.
  EXPECT_GT(frames_with_row, frames_eligible / 2) << frames_with_row << " of " << frames_eligible;
  EXPECT_NEAR(cars_with, cars_without, 0.15 * cars_without);
  SceneOptions bad;
  bad.parked_row_probability = 1.5;
  EXPECT_THROW(SampleScene(bad, distribution, Templates(), camera, 1), std::invalid_argument);
}

// A row is made of the frame's own samples that move along the road, so rows
// leave the share of cars within 20 deg of the road axis where the car
// distribution puts it (71 % here, against the road axis). Measured: 71.5 %
// with rows in every frame against 70.6 % without; rows that took their cars
// at random out of the sampled ones (every row car aligned) gave 87.7 %
// against 68.9 % on the first 400 of these frames.
TEST(SampleScene, ParkedRowsKeepTheShareOfCarsAlongTheRoad) {
  const CarDistribution distribution = CarDistribution::Default();
  const Camera camera = Camera::KittiDefault();
  SceneOptions rows;
  rows.parked_row_probability = 1.0;
  int cars[2] = {0, 0}, aligned[2] = {0, 0};
  for (int frame = 0; frame < 2000; ++frame) {
    const uint64_t seed = FrameSeed(9, frame);
    for (int with_rows = 0; with_rows < 2; ++with_rows) {
      const Scene scene =
          SampleScene(with_rows ? rows : SceneOptions(), distribution, Templates(), camera, seed);
      for (const SceneCar& car : scene.cars) {
        ++cars[with_rows];
        aligned[with_rows] += AngleToRoadDeg(scene, car.box) <= 20.0;
      }
    }
  }
  ASSERT_GT(cars[0], 1000);
  const double plain_share = static_cast<double>(aligned[0]) / cars[0];
  const double rows_share = static_cast<double>(aligned[1]) / cars[1];
  EXPECT_NEAR(plain_share, 0.72, 0.06);
  EXPECT_NEAR(rows_share, plain_share, 0.025) << aligned[1] << " of " << cars[1] << " with rows, "
                                             << aligned[0] << " of " << cars[0] << " without";
}

// SceneOptions::roadside_screen_probability: the screens are appended to the
// distractors of the same scene without them (cars, the other distractors and
// the look unchanged); each stands behind a kerb stone, along the road, clear
// of every car, 0.8-1.9 m high; at 1, most cars off the road have one on the
// sight line from the camera to their centre, at 0.5 about half as many, and
// no car on the road has one in front (a screen placed behind its car, on the
// road or at random along the kerb fails these; only a car straddling a kerb
// line can have one in front). Measured on these 300
// frames: 341 of the 417 off-road cars screened at 1 (0.82), 199 at 0.5
// (0.48; a car may also stand behind another's screen); 1 of 768 on the road.
TEST(SampleScene, RoadsideScreensStandBetweenOffRoadCarsAndTheRoad) {
  const CarDistribution distribution = CarDistribution::Default();
  const Camera camera = Camera::KittiDefault();
  SceneOptions plain_options;
  plain_options.parked_row_probability = 0.5;
  auto off_road = [](const Scene& scene, const Box3d& box) {
    double lo = 1e300, hi = -1e300;
    for (const Eigen::Vector2d& c : Footprint(box)) {
      lo = std::min(lo, scene.road.Lateral(c.x(), c.y()));
      hi = std::max(hi, scene.road.Lateral(c.x(), c.y()));
    }
    return lo > scene.road.right_edge + 0.5 || hi < scene.road.left_edge - 0.5;
  };
  // Whether the bird's-eye segment from the camera to the car's centre
  // crosses one of `screens`.
  auto screened = [](const Box3d& car, const std::vector<SceneBox>& screens) {
    const Eigen::Vector2d target(car.location_in_cam.x(), car.location_in_cam.z());
    for (const SceneBox& s : screens) {
      const Eigen::Vector2d centre(s.bottom_centre_in_cam.x(), s.bottom_centre_in_cam.z());
      const Eigen::Vector2d axis_l(std::cos(s.yaw), -std::sin(s.yaw));
      const Eigen::Vector2d axis_w(std::sin(s.yaw), std::cos(s.yaw));
      for (double t = 0.0; t <= 1.0; t += 1e-3) {
        const Eigen::Vector2d d = t * target - centre;
        if (std::abs(d.dot(axis_l)) <= 0.5 * s.size.x() &&
            std::abs(d.dot(axis_w)) <= 0.5 * s.size.z()) {
          return true;
        }
      }
    }
    return false;
  };
  int off_road_cars = 0, on_road_cars = 0, on_road_screened = 0, total_screens = 0;
  int screened_cars[2] = {0, 0};  // probability 0.5, 1
  for (int frame = 0; frame < 300; ++frame) {
    const uint64_t seed = FrameSeed(11, frame);
    const Scene plain = SampleScene(plain_options, distribution, Templates(), camera, seed);
    for (int k = 0; k < 2; ++k) {
      SceneOptions options = plain_options;
      options.roadside_screen_probability = k == 0 ? 0.5 : 1.0;
      const Scene scene = SampleScene(options, distribution, Templates(), camera, seed);
      ASSERT_EQ(scene.cars.size(), plain.cars.size());
      for (size_t i = 0; i < plain.cars.size(); ++i) {
        EXPECT_EQ(scene.cars[i].box.location_in_cam, plain.cars[i].box.location_in_cam);
        EXPECT_EQ(scene.cars[i].box.yaw, plain.cars[i].box.yaw);
        EXPECT_EQ(scene.cars[i].albedo, plain.cars[i].albedo);
      }
      ASSERT_GE(scene.distractors.size(), plain.distractors.size());
      for (size_t j = 0; j < plain.distractors.size(); ++j) {
        EXPECT_EQ(scene.distractors[j].bottom_centre_in_cam,
                  plain.distractors[j].bottom_centre_in_cam);
        EXPECT_EQ(scene.distractors[j].size, plain.distractors[j].size);
      }
      EXPECT_EQ(scene.noise_sigma, plain.noise_sigma);
      EXPECT_EQ(scene.lighting.sun_in_cam, plain.lighting.sun_in_cam);
      const std::vector<SceneBox> screens(scene.distractors.begin() + plain.distractors.size(),
                                          scene.distractors.end());
      total_screens += static_cast<int>(screens.size());
      const Road& road = scene.road;
      for (const SceneBox& s : screens) {
        const Eigen::Vector3d& p = s.bottom_centre_in_cam;
        const double lateral = road.Lateral(p.x(), p.z());
        const double near_face = std::abs(lateral) - 0.5 * s.size.z();
        EXPECT_GE(near_face, (lateral > 0 ? road.right_edge : -road.left_edge) + 0.35 - 1e-9);
        EXPECT_NEAR(WrapAngle(s.yaw - (road.heading - 0.5 * kPi)), 0.0, 1e-12);
        EXPECT_NEAR(scene.ground.up.dot(p), -scene.ground.height, 1e-9);
        EXPECT_GE(s.size.y(), 0.8);
        EXPECT_LE(s.size.y(), 1.9);
        Box3d as_box;
        as_box.location_in_cam = p;
        as_box.yaw = s.yaw;
        as_box.dims = Dimensions{s.size.y(), s.size.z(), s.size.x()};
        for (const SceneCar& car : scene.cars) {
          EXPECT_FALSE(Overlap(Footprint(car.box), Footprint(as_box))) << "frame " << frame;
        }
      }
      for (const SceneCar& car : scene.cars) {
        if (off_road(scene, car.box)) {
          off_road_cars += k;
          screened_cars[k] += screened(car.box, screens);
        } else if (k == 1) {
          ++on_road_cars;
          on_road_screened += screened(car.box, screens);
        }
      }
    }
  }
  ASSERT_GT(off_road_cars, 100);
  EXPECT_GT(total_screens, off_road_cars);
  const double share_half = static_cast<double>(screened_cars[0]) / off_road_cars;
  const double share_all = static_cast<double>(screened_cars[1]) / off_road_cars;
  EXPECT_GT(share_all, 0.6) << screened_cars[1] << " of " << off_road_cars;
  EXPECT_NEAR(share_half, 0.5 * share_all, 0.12) << share_half << " vs " << share_all;
  // Only cars that straddle a kerb line can have one in front.
  EXPECT_LT(on_road_screened, 0.02 * on_road_cars) << on_road_screened << " of " << on_road_cars;
  SceneOptions bad;
  bad.roadside_screen_probability = -0.1;
  EXPECT_THROW(SampleScene(bad, distribution, Templates(), camera, 1), std::invalid_argument);
}

// SceneOptions::angled_parking_probability = 1 (with the recommended rows and
// screens): cars in bays beyond a kerb, at right angles or 45-60 deg to the
// road, mostly on the left, side by side about a bay apart, some of them
// running out of the image; no car overlaps another car or a distractor
// (buildings, kerbs, screens); and the share of cars along the road, and of
// cars along or across it, stays that of the same frames without the strip
// (the strip takes the frame's own cars that do not move along the road). A
// strip on the road, strips of added cars, bays closer than a car's width or
// every car at one yaw fail these. Measured on these 300 frames: 269 cars in
// bay poses beyond a kerb with the strip (204 left, 201 running out of the
// image) against 54 (41, 7) without; 175 have a parallel neighbour a bay
// away, none with less than 0.3 m between the flanks; 68.0 % of the cars
// within 20 deg of the road against 70.1 % (the strip's cars are the ones
// that would more often have failed to fit where they were drawn), 81.2 %
// along or across it against 83.2 %; 1,098 cars both ways.
TEST(SampleScene, AngledParkingStandsInBaysBeyondTheKerb) {
  const CarDistribution distribution = CarDistribution::Default();
  const Camera camera = Camera::KittiDefault();
  SceneOptions plain_options;
  plain_options.parked_row_probability = 0.5;
  plain_options.roadside_screen_probability = 0.5;
  SceneOptions lot_options = plain_options;
  lot_options.angled_parking_probability = 1.0;
  // -1: the car's footprint lies 0.75 m or more beyond the left kerb line,
  // +1: beyond the right one, 0: otherwise.
  auto side = [](const Scene& scene, const Box3d& box) {
    double lo = 1e300, hi = -1e300;
    for (const Eigen::Vector2d& c : Footprint(box)) {
      lo = std::min(lo, scene.road.Lateral(c.x(), c.y()));
      hi = std::max(hi, scene.road.Lateral(c.x(), c.y()));
    }
    return lo > scene.road.right_edge + 0.75 ? 1 : hi < scene.road.left_edge - 0.75 ? -1 : 0;
  };
  auto in_bay = [&](const Scene& scene, const Box3d& box) {
    const double a = AngleToRoadDeg(scene, box);
    return side(scene, box) != 0 && (a >= 87.0 - 1e-9 || (a >= 42.0 && a <= 63.0));
  };
  int cars[2] = {0, 0}, aligned[2] = {0, 0}, road_or_cross[2] = {0, 0};
  int bay_cars[2] = {0, 0}, left_bay_cars[2] = {0, 0}, truncated_bay_cars[2] = {0, 0};
  int neighbours = 0, too_close = 0;
  for (int frame = 0; frame < 300; ++frame) {
    const uint64_t seed = FrameSeed(13, frame);
    for (int k = 0; k < 2; ++k) {
      const Scene scene =
          SampleScene(k ? lot_options : plain_options, distribution, Templates(), camera, seed);
      for (size_t i = 0; i < scene.cars.size(); ++i) {
        const Box3d& box = scene.cars[i].box;
        const double a = AngleToRoadDeg(scene, box);
        ++cars[k];
        aligned[k] += a <= 20.0;
        road_or_cross[k] += a <= 20.0 || a >= 70.0;
        for (const Eigen::Vector3d& corner : box.CornersInCamera()) {
          ASSERT_GE(camera.ProjectiveDepth(corner), 1.0) << "frame " << frame;
        }
        for (size_t j = 0; j < i; ++j) {
          ASSERT_FALSE(Overlap(Footprint(box), Footprint(scene.cars[j].box)))
              << "frame " << frame << " cars " << i << ", " << j;
        }
        for (const SceneBox& d : scene.distractors) {
          Box3d as_box;
          as_box.location_in_cam = d.bottom_centre_in_cam;
          as_box.yaw = d.yaw;
          as_box.dims = Dimensions{d.size.y(), d.size.z(), d.size.x()};
          ASSERT_FALSE(Overlap(Footprint(box), Footprint(as_box))) << "frame " << frame;
        }
        if (!in_bay(scene, box)) continue;
        ++bay_cars[k];
        left_bay_cars[k] += side(scene, box) < 0;
        for (const Eigen::Vector3d& corner : box.CornersInCamera()) {
          const double u = camera.Project(corner).x();
          if (u < 0.0 || u > scene.width) {
            ++truncated_bay_cars[k];
            break;
          }
        }
        if (k == 0) continue;
        // The nearest parallel bay car on the same side, beside this one (its
        // centre within half a length along this car's axis): the gap between
        // their flanks is a bay less the cars' widths, 0.5 m or more, and a
        // bay is at most 2.8 m (with the +-3 deg yaw jitter a little less
        // and more).
        const Eigen::Vector3d length_axis = box.CamFromObj().linear() * Eigen::Vector3d::UnitX();
        const Eigen::Vector3d across = box.CamFromObj().linear() * Eigen::Vector3d::UnitZ();
        double nearest = 1e300, nearest_gap = 1e300;
        for (size_t j = 0; j < scene.cars.size(); ++j) {
          const Box3d& other = scene.cars[j].box;
          const Eigen::Vector3d d = other.location_in_cam - box.location_in_cam;
          if (j == i || !in_bay(scene, other) || side(scene, other) != side(scene, box) ||
              std::abs(AngleToRoadDeg(scene, other) - a) > 6.5 ||
              std::abs(d.dot(length_axis)) > 0.5 * box.dims.l) {
            continue;
          }
          if (std::abs(d.dot(across)) < nearest) {
            nearest = std::abs(d.dot(across));
            nearest_gap = nearest - 0.5 * (box.dims.w + other.dims.w);
          }
        }
        if (nearest > 3.3) continue;
        ++neighbours;
        too_close += nearest_gap < 0.3;
      }
    }
  }
  ASSERT_GT(cars[0], 600);
  EXPECT_GT(bay_cars[1], 3 * bay_cars[0] + 100) << bay_cars[1] << " vs " << bay_cars[0];
  const double added = bay_cars[1] - bay_cars[0];
  EXPECT_GT((left_bay_cars[1] - left_bay_cars[0]) / added, 0.6);
  EXPECT_GT(truncated_bay_cars[1] - truncated_bay_cars[0], 0.2 * added);
  EXPECT_GT(neighbours, 0.5 * bay_cars[1]);
  EXPECT_LT(too_close, 0.02 * neighbours) << too_close << " of " << neighbours;
  const double aligned_share[2] = {static_cast<double>(aligned[0]) / cars[0],
                                   static_cast<double>(aligned[1]) / cars[1]};
  EXPECT_NEAR(aligned_share[1], aligned_share[0], 0.03) << aligned[1] << " of " << cars[1];
  EXPECT_NEAR(static_cast<double>(road_or_cross[1]) / cars[1],
              static_cast<double>(road_or_cross[0]) / cars[0], 0.04);
  SceneOptions bad;
  bad.angled_parking_probability = 1.5;
  EXPECT_THROW(SampleScene(bad, distribution, Templates(), camera, 1), std::invalid_argument);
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
