// Labels of rendered scenes agree with the rendered pixels.
#include "synth/scene_labels.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <gtest/gtest.h>

#include "solver/geometry.h"
#include "synth/random.h"
#include "synth/scene_renderer.h"
#include "tests/synth/synth_test_util.h"

namespace keylift::synth {
namespace {

using testing::CarAt;
using testing::EmptyScene;
using testing::Templates;

struct Extent {
  int count = 0;
  int min_x = std::numeric_limits<int>::max(), min_y = std::numeric_limits<int>::max();
  int max_x = -1, max_y = -1;
};

Extent MaskExtent(const cad::RenderBuffers& buffers, int id) {
  Extent e;
  for (int y = 0; y < buffers.height; ++y) {
    for (int x = 0; x < buffers.width; ++x) {
      if (buffers.instance_id[buffers.index(x, y)] != id) continue;
      ++e.count;
      e.min_x = std::min(e.min_x, x);
      e.max_x = std::max(e.max_x, x);
      e.min_y = std::min(e.min_y, y);
      e.max_y = std::max(e.max_y, y);
    }
  }
  return e;
}

// The rectangle of the 8 projected corners, clipped to the pixel-centre
// range of the image, computed here from the corners themselves.
Eigen::Vector4d ClippedProjectedBox(const Box3d& box, const Camera& camera, int width,
                                    int height) {
  double x0 = std::numeric_limits<double>::max(), y0 = x0, x1 = -x0, y1 = -x0;
  for (const Eigen::Vector3d& corner : box.CornersInCamera()) {
    const Eigen::Vector2d uv = camera.Project(corner);
    x0 = std::min(x0, uv.x());
    x1 = std::max(x1, uv.x());
    y0 = std::min(y0, uv.y());
    y1 = std::max(y1, uv.y());
  }
  auto clip = [](double v, int size) { return std::clamp(v, 0.0, size - 1.0); };
  return Eigen::Vector4d(clip(x0, width), clip(y0, height), clip(x1, width), clip(y1, height));
}

TEST(SceneLabels, BoxConventionsInSampledScenes) {
  const SceneRenderer renderer(Templates());
  const CarDistribution distribution = CarDistribution::Default();
  SceneOptions options;
  LabelOptions visible;
  visible.box2d = Box2dConvention::kVisiblePixels;
  int num_labels = 0;
  int num_occluded = 0;
  int num_occluded_taller = 0;  // amodal box taller than the visible extent
  for (int frame = 0; frame < 8; ++frame) {
    const Scene scene = SampleScene(options, distribution, Templates(), Camera::KittiDefault(),
                                    FrameSeed(11, frame));
    const Camera camera(scene.projection);
    const RenderedScene render = renderer.Render(scene);
    const std::vector<CarLabel> labels = ComputeCarLabels(scene, renderer, render.buffers);
    const std::vector<CarLabel> visible_labels =
        ComputeCarLabels(scene, renderer, render.buffers, visible);
    ASSERT_EQ(labels.size(), visible_labels.size());
    std::vector<bool> labelled(scene.cars.size(), false);
    for (size_t j = 0; j < labels.size(); ++j) {
      const CarLabel& label = labels[j];
      labelled[label.car_index] = true;
      const Extent e = MaskExtent(render.buffers, label.car_index);
      ASSERT_GT(e.count, 0);
      EXPECT_EQ(label.visible_pixels, e.count);
      // Default: KITTI's amodal box; every visible pixel lies inside it.
      const Eigen::Vector4d projected = ClippedProjectedBox(
          scene.cars[label.car_index].box, camera, scene.width, scene.height);
      EXPECT_TRUE(label.object.box2d.isApprox(projected, 1e-9))
          << label.object.box2d.transpose() << " vs " << projected.transpose();
      EXPECT_LE(label.object.box2d[0], e.min_x + 0.5);
      EXPECT_LE(label.object.box2d[1], e.min_y + 0.5);
      EXPECT_GE(label.object.box2d[2], e.max_x - 0.5);
      EXPECT_GE(label.object.box2d[3], e.max_y - 0.5);
      // kVisiblePixels: the tight box of the mask; all else unchanged.
      EXPECT_EQ(visible_labels[j].object.box2d, Eigen::Vector4d(e.min_x, e.min_y, e.max_x, e.max_y));
      EXPECT_EQ(visible_labels[j].object.occlusion, label.object.occlusion);
      EXPECT_EQ(visible_labels[j].object.truncation, label.object.truncation);
      if (label.object.occlusion > 0 &&
          label.object.box2d[3] - label.object.box2d[1] > e.max_y - e.min_y + 2.0) {
        ++num_occluded_taller;
      }
      EXPECT_LE(label.visible_pixels, label.unoccluded_pixels);
      EXPECT_EQ(label.object.type, "Car");
      const Box3d& truth = scene.cars[label.car_index].box;
      EXPECT_NEAR(label.object.alpha,
                  AlphaFromYaw(truth.yaw, truth.location_in_cam.x(), truth.location_in_cam.z()),
                  1e-12);
      EXPECT_EQ(label.object.box.location_in_cam, truth.location_in_cam);
      // Occlusion levels follow the documented thresholds.
      const LabelOptions thresholds;
      const int expected = label.visible_pixels < thresholds.min_visible_pixels ? 3
                           : label.visible_fraction >= 0.98                       ? 0
                           : label.visible_fraction >= 0.4                        ? 1
                           : label.object.truncation >= 0.01                      ? 3
                                                                                  : 2;
      EXPECT_EQ(label.object.occlusion, expected);
      num_occluded += label.object.occlusion > 0;
      ++num_labels;
    }
    // Cars without a label have no pixel at all.
    for (size_t i = 0; i < scene.cars.size(); ++i) {
      if (!labelled[i]) {
        EXPECT_EQ(MaskExtent(render.buffers, static_cast<int>(i)).count, 0);
      }
    }
  }
  EXPECT_GT(num_labels, 10);
  EXPECT_GT(num_occluded, 0);
  EXPECT_GT(num_occluded_taller, 0);
}

TEST(SceneLabels, Box2dConventionNames) {
  EXPECT_EQ(ParseBox2dConvention("projected"), Box2dConvention::kProjected3dBox);
  EXPECT_EQ(ParseBox2dConvention("visible"), Box2dConvention::kVisiblePixels);
  EXPECT_STREQ(Box2dConventionName(Box2dConvention::kVisiblePixels), "visible");
  try {
    ParseBox2dConvention("tight");
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("'tight'"), std::string::npos) << e.what();
  }
}

TEST(SceneLabels, FullyHiddenCarIsDroppedAndHalfHiddenCarIsOccluded) {
  const SceneRenderer renderer(Templates());
  Scene scene = EmptyScene();
  scene.cars.push_back(CarAt(0.0, 20.0, -0.5 * kPi));  // behind the wall
  scene.cars.push_back(CarAt(2.6, 14.0, 0.0));         // half behind the wall's end
  SceneBox wall;
  wall.bottom_centre_in_cam = Eigen::Vector3d(0.0, 1.65, 12.0);
  wall.yaw = 0.0;
  wall.size = Eigen::Vector3d(6.0, 3.0, 0.3);  // 6 m wide across x, 3 m tall
  scene.distractors.push_back(wall);
  const RenderedScene render = renderer.Render(scene);
  ASSERT_EQ(MaskExtent(render.buffers, 0).count, 0) << "car 0 should be hidden";
  const std::vector<CarLabel> labels = ComputeCarLabels(scene, renderer, render.buffers);
  ASSERT_EQ(labels.size(), 1u);
  EXPECT_EQ(labels[0].car_index, 1);
  EXPECT_LT(labels[0].visible_fraction, 0.8);
  EXPECT_GT(labels[0].visible_fraction, 0.0);
  EXPECT_GE(labels[0].object.occlusion, 1);
  EXPECT_NEAR(labels[0].object.truncation, 0.0, 1e-12);
}

TEST(SceneLabels, CarAtTheBorderIsTruncatedAndItsBoxIsClipped) {
  const SceneRenderer renderer(Templates());
  Scene scene = EmptyScene();
  scene.cars.push_back(CarAt(-7.0, 8.0, 0.0));  // crosses the left border
  const RenderedScene render = renderer.Render(scene);
  const std::vector<CarLabel> labels = ComputeCarLabels(scene, renderer, render.buffers);
  ASSERT_EQ(labels.size(), 1u);
  EXPECT_EQ(labels[0].object.box2d[0], 0.0);
  EXPECT_GT(labels[0].object.truncation, 0.05);
  EXPECT_LT(labels[0].object.truncation, 0.95);
  // Truncation is not occlusion: nothing stands in front of it.
  EXPECT_EQ(labels[0].object.occlusion, 0);
  EXPECT_NEAR(labels[0].visible_fraction, 1.0, 0.01);
}

// KITTI's annotators gave a largely occluded car that is also truncated
// level 3 ("unknown"), never 2; it keeps its label. Untruncated, the same
// visible fraction is level 2; unknown_min_truncation = 1 restores level 2.
TEST(SceneLabels, TruncatedLargelyOccludedCarIsUnknownAndKeepsItsLabel) {
  const SceneRenderer renderer(Templates());
  Scene scene = EmptyScene();
  scene.cars.push_back(CarAt(-7.0, 8.0, 0.0));  // crosses the left border
  scene.cars.push_back(CarAt(2.6, 14.0, 0.0));   // mostly behind the second wall
  SceneBox wall;  // hides most of what the image shows of car 0
  wall.bottom_centre_in_cam = Eigen::Vector3d(-4.1, 1.65, 6.0);
  wall.yaw = 0.0;
  wall.size = Eigen::Vector3d(1.5, 3.0, 0.3);
  scene.distractors.push_back(wall);
  wall.bottom_centre_in_cam = Eigen::Vector3d(0.0, 1.65, 12.0);
  wall.size = Eigen::Vector3d(6.0, 3.0, 0.3);
  scene.distractors.push_back(wall);
  const RenderedScene render = renderer.Render(scene);
  const std::vector<CarLabel> labels = ComputeCarLabels(scene, renderer, render.buffers);
  ASSERT_EQ(labels.size(), 2u);
  const CarLabel& truncated = labels[0];
  const CarLabel& untruncated = labels[1];
  EXPECT_GT(truncated.object.truncation, 0.05);
  EXPECT_GT(truncated.visible_pixels, LabelOptions().min_visible_pixels);
  EXPECT_GT(truncated.visible_fraction, 0.05);
  EXPECT_LT(truncated.visible_fraction, 0.4);
  EXPECT_EQ(truncated.object.occlusion, 3);
  EXPECT_NEAR(untruncated.object.truncation, 0.0, 1e-12);
  EXPECT_GT(untruncated.visible_fraction, 0.05);
  EXPECT_LT(untruncated.visible_fraction, 0.4);
  EXPECT_EQ(untruncated.object.occlusion, 2);
  LabelOptions before;
  before.unknown_min_truncation = 1.0;
  const std::vector<CarLabel> old_labels =
      ComputeCarLabels(scene, renderer, render.buffers, before);
  ASSERT_EQ(old_labels.size(), 2u);
  EXPECT_EQ(old_labels[0].object.occlusion, 2);
  EXPECT_EQ(old_labels[1].object.occlusion, 2);
  for (double bad : {0.0, -0.1, 1.5}) {
    LabelOptions options;
    options.unknown_min_truncation = bad;
    EXPECT_THROW(options.Check(), std::invalid_argument) << bad;
  }
}

// A car whose near corners sit just in front of the camera projects them
// ~1e10 px away; the window of its unoccluded render must still cover the
// image part it covers (not a cast of the huge coordinates to int).
TEST(SceneLabels, CarStraddlingTheCameraPlaneCountsItsUnoccludedPixels) {
  const SceneRenderer renderer(Templates());
  Scene scene = EmptyScene();
  SceneCar car = CarAt(0.0, 0.0, 0.0);  // yaw 0: width along camera z
  const double t = scene.projection(2, 3);  // projective depth = z + t
  car.box.location_in_cam.z() = 0.5 * car.box.dims.w - t + 1e-7;
  scene.cars.push_back(car);
  SceneBox wall;  // hides the left part of what the image shows of the car
  wall.bottom_centre_in_cam = Eigen::Vector3d(-0.5, 1.65, 1.0);
  wall.yaw = 0.0;
  wall.size = Eigen::Vector3d(1.0, 3.0, 0.1);
  scene.distractors.push_back(wall);
  const RenderedScene render = renderer.Render(scene);
  const std::vector<CarLabel> labels = ComputeCarLabels(scene, renderer, render.buffers);
  ASSERT_EQ(labels.size(), 1u);
  cad::RenderBuffers alone;
  cad::Rasterise({renderer.Instances(scene)[0]}, Camera(scene.projection), scene.width,
                 scene.height, &alone);
  const int alone_pixels = MaskExtent(alone, 0).count;
  EXPECT_GT(alone_pixels, labels[0].visible_pixels) << "the wall should hide part of the car";
  EXPECT_NEAR(labels[0].unoccluded_pixels, alone_pixels, 0.01 * alone_pixels);
  EXPECT_LT(labels[0].visible_fraction, 0.99)
      << labels[0].visible_pixels << " visible, " << labels[0].unoccluded_pixels
      << " unoccluded, " << alone_pixels << " alone";
}

TEST(SceneLabels, RejectsBadOptionsAndMismatchedBuffers) {
  const SceneRenderer renderer(Templates());
  Scene scene = EmptyScene();
  const RenderedScene render = renderer.Render(scene);
  LabelOptions bad;
  bad.partly_visible_fraction = 0.99;  // above fully_visible_fraction (0.98)
  EXPECT_THROW(ComputeCarLabels(scene, renderer, render.buffers, bad), std::invalid_argument);
  Scene smaller = EmptyScene(620, 188);
  EXPECT_THROW(ComputeCarLabels(smaller, renderer, render.buffers), std::invalid_argument);
}

// The four pixel centres labelling/keypoint_labels.h samples around a keypoint.
std::vector<int> NeighbourPixels(const cad::RenderBuffers& buffers, const Eigen::Vector2d& uv) {
  const int x0 = std::clamp(static_cast<int>(std::floor(uv.x())), 0, buffers.width - 1);
  const int y0 = std::clamp(static_cast<int>(std::floor(uv.y())), 0, buffers.height - 1);
  const int x1 = std::min(x0 + 1, buffers.width - 1);
  const int y1 = std::min(y0 + 1, buffers.height - 1);
  return {buffers.index(x0, y0), buffers.index(x1, y0), buffers.index(x0, y1),
          buffers.index(x1, y1)};
}

// Where keypoint k_hat of a box lands, from first principles (DESIGN §2):
// keypoint_in_obj = diag(l, h, w) k_hat, point_in_cam = R_y(yaw)
// keypoint_in_obj + location, uv = the dehomogenised P2 [point_in_cam; 1].
Eigen::Vector2d ExpectedUv(const Box3d& box,
                           const Eigen::Vector3d& k_hat,
                           const Eigen::Matrix<double, 3, 4>& projection) {
  const double x = box.dims.l * k_hat.x(), y = box.dims.h * k_hat.y(), z = box.dims.w * k_hat.z();
  const double c = std::cos(box.yaw), s = std::sin(box.yaw);
  const Eigen::Vector4d point_in_cam(c * x + s * z + box.location_in_cam.x(),
                                     y + box.location_in_cam.y(),
                                     -s * x + c * z + box.location_in_cam.z(), 1.0);
  const Eigen::Vector3d h = projection * point_in_cam;
  return Eigen::Vector2d(h.x() / h.z(), h.y() / h.z());
}

// The labels of a hand-built scene, one per car with pixels.
std::vector<kitti::KeypointLabel> KeypointsOf(const Scene& scene, std::vector<CarLabel>* cars) {
  const SceneRenderer renderer(Templates());
  const RenderedScene render = renderer.Render(scene);
  *cars = ComputeCarLabels(scene, renderer, render.buffers);
  return ComputeCarKeypoints(scene, *cars, Templates(), render.buffers);
}

TEST(SceneKeypoints, ProjectionsFollowFromThePoseAndTheTemplate) {
  for (int t = 0; t < static_cast<int>(Templates().size()); ++t) {
    Scene scene = EmptyScene();
    SceneCar car = CarAt(1.3 - 0.4 * t, 11.0 + t, 0.4 + 0.7 * t);
    car.template_id = t;
    car.box.dims = Templates()[t].cad.mean_dims;
    ASSERT_EQ(cad::AssignTemplate(car.box.dims, Templates()), t);
    scene.cars.push_back(car);
    std::vector<CarLabel> cars;
    const std::vector<kitti::KeypointLabel> labels = KeypointsOf(scene, &cars);
    ASSERT_EQ(labels.size(), 1u);
    EXPECT_EQ(labels[0].template_id, t);
    int visible = 0;
    for (int k = 0; k < kNumKeypoints; ++k) {
      const Eigen::Vector2d expected =
          ExpectedUv(car.box, Templates()[t].cad.keypoints[k], scene.projection);
      EXPECT_NEAR(labels[0].uv_in_image[k].x(), expected.x(), 1e-9) << t << " " << k;
      EXPECT_NEAR(labels[0].uv_in_image[k].y(), expected.y(), 1e-9) << t << " " << k;
      visible += labels[0].visible[k];
    }
    // A car alone in the middle of the image shows some of its keypoints and
    // hides others behind its own body.
    EXPECT_GT(visible, 3) << t;
    EXPECT_LT(visible, kNumKeypoints) << t;
  }
}

// Seen from the side (yaw 0: the car's left, +z, faces away), the far-side
// wheel hubs and belt-line corners lie behind the car's own body.
TEST(SceneKeypoints, FarSideKeypointsAreHiddenByTheCarsOwnBody) {
  Scene scene = EmptyScene();
  scene.cars.push_back(CarAt(0.0, 10.0, 0.0));
  std::vector<CarLabel> cars;
  const kitti::KeypointLabel label = KeypointsOf(scene, &cars).at(0);
  for (int k : {kWheelFr, kWheelRr, kWindshieldBottomR, kRearwindowBottomR}) {
    EXPECT_TRUE(label.visible[k]) << kKeypointNames[k] << " faces the camera";
  }
  for (int k : {kWheelFl, kWheelRl, kWindshieldBottomL, kRearwindowBottomL}) {
    EXPECT_FALSE(label.visible[k]) << kKeypointNames[k] << " is behind the body";
  }
  // The same car turned round (yaw pi): the sides swap.
  scene.cars[0].box.yaw = kPi;
  const kitti::KeypointLabel turned = KeypointsOf(scene, &cars).at(0);
  EXPECT_TRUE(turned.visible[kWheelFl]);
  EXPECT_TRUE(turned.visible[kWheelRl]);
  EXPECT_FALSE(turned.visible[kWheelFr]);
  EXPECT_FALSE(turned.visible[kWheelRr]);
}

// A car 6 m away whose front ends on the line of sight to the centre of a car
// 24 m away, both side-on (yaw 0: front = +x = image right), with the camera
// 0.6 m above the ground: every ray to the far car's image-left half (its
// rear, k_hat x < 0) meets the near car's body 0.5-0.8 m above the ground,
// where it is solid from bumper to bumper; rays to its right half pass in
// front of the near car's nose.
TEST(SceneKeypoints, NearCarHidesTheLeftHalfOfAFarCar) {
  constexpr double kGround = 0.6;  // camera height above the ground, m
  Scene scene = EmptyScene();
  SceneCar far_car = CarAt(0.0, 24.0, 0.0);
  far_car.box.location_in_cam.y() = kGround;
  scene.cars.push_back(far_car);
  std::vector<CarLabel> cars;
  const kitti::KeypointLabel alone = KeypointsOf(scene, &cars).at(0);
  SceneCar near_car = CarAt(0.0, 6.0, 0.0);
  near_car.box.location_in_cam.x() = -0.5 * near_car.box.dims.l;  // its nose at x = 0
  near_car.box.location_in_cam.y() = kGround;
  scene.cars.push_back(near_car);
  const std::vector<kitti::KeypointLabel> both = KeypointsOf(scene, &cars);
  ASSERT_EQ(cars.size(), 2u);
  ASSERT_EQ(cars[0].car_index, 0);
  const kitti::KeypointLabel& far_label = both[0];
  const CadTemplate& cad = Templates()[far_car.template_id].cad;
  int left = 0, right = 0;
  for (int k = 0; k < kNumKeypoints; ++k) {
    const double x_hat = cad.keypoints[k].x();
    if (x_hat < -0.1) {
      EXPECT_FALSE(far_label.visible[k]) << kKeypointNames[k] << " is behind the near car";
      left += alone.visible[k];
    } else if (x_hat > 0.1) {
      EXPECT_EQ(far_label.visible[k], alone.visible[k]) << kKeypointNames[k];
      right += far_label.visible[k];
    }
  }
  // The near-side rear wheel and rear-window corners show when the far car
  // is alone; the near-side front wheel shows either way.
  EXPECT_TRUE(alone.visible[kWheelRr]);
  EXPECT_TRUE(alone.visible[kRearwindowBottomR]);
  EXPECT_TRUE(far_label.visible[kWheelFr]);
  EXPECT_GE(left, 2);
  EXPECT_GE(right, 1);
}

// Sampled scenes: every keypoint lands where its pose puts it, one outside
// the image is hidden, one that shows lies on its own car's pixels, and one
// whose whole pixel neighbourhood is a distractor a metre or more nearer is
// hidden.
TEST(SceneKeypoints, SampledScenesAgreeWithThePosesAndTheSceneBuffers) {
  const SceneRenderer renderer(Templates());
  const CarDistribution distribution = CarDistribution::Default();
  int visible = 0;
  int visible_on_own_pixels = 0;
  int outside = 0;
  int behind_distractor = 0;
  for (int frame = 0; frame < 10; ++frame) {
    const Scene scene = SampleScene({}, distribution, Templates(), Camera::KittiDefault(),
                                    FrameSeed(12, frame));
    const RenderedScene render = renderer.Render(scene);
    const std::vector<CarLabel> cars = ComputeCarLabels(scene, renderer, render.buffers);
    const std::vector<kitti::KeypointLabel> keypoints =
        ComputeCarKeypoints(scene, cars, Templates(), render.buffers);
    ASSERT_EQ(keypoints.size(), cars.size());
    for (size_t c = 0; c < cars.size(); ++c) {
      const SceneCar& car = scene.cars[cars[c].car_index];
      const kitti::KeypointLabel& label = keypoints[c];
      ASSERT_EQ(label.type, "Car");
      ASSERT_EQ(label.template_id, car.template_id);
      const CadTemplate& cad = Templates()[car.template_id].cad;
      for (int k = 0; k < kNumKeypoints; ++k) {
        const Eigen::Vector2d& uv = label.uv_in_image[k];
        const Eigen::Vector2d expected = ExpectedUv(car.box, cad.keypoints[k], scene.projection);
        EXPECT_NEAR((uv - expected).norm(), 0.0, 1e-6) << "frame " << frame << " kp " << k;
        const bool in_image = uv.x() >= -0.5 && uv.x() < scene.width - 0.5 && uv.y() >= -0.5 &&
                              uv.y() < scene.height - 0.5;
        if (!in_image) {
          EXPECT_FALSE(label.visible[k]);
          ++outside;
          continue;
        }
        const double z = car.box.PointInCamera(cad.keypoints[k]).z();
        bool own = false;           // some neighbour pixel is this car
        bool all_distractor = true;  // every neighbour is a distractor >= 1 m nearer
        for (int index : NeighbourPixels(render.buffers, uv)) {
          own |= render.buffers.instance_id[index] == cars[c].car_index;
          all_distractor &= render.buffers.instance_id[index] >= kFirstDistractorId &&
                            render.buffers.depth[index] < z - 1.0;
        }
        if (all_distractor) {
          EXPECT_FALSE(label.visible[k]) << "frame " << frame << " car " << c << " kp " << k;
          ++behind_distractor;
        }
        if (label.visible[k]) {
          ++visible;
          visible_on_own_pixels += own;
        }
      }
    }
  }
  EXPECT_GT(visible, 50);
  EXPECT_GT(outside, 0);
  EXPECT_GT(behind_distractor, 0) << "no keypoint behind a distractor in 10 frames";
  // A visible keypoint lies on its car's visible surface: its pixels are the
  // car's own, except at the silhouette (a wheel hub seen edge-on).
  EXPECT_GT(visible_on_own_pixels, 0.95 * visible);
}

TEST(SceneKeypoints, DistractorsHideKeypointsThatOnlyCarsWouldNot) {
  const SceneRenderer renderer(Templates());
  Scene scene = EmptyScene();
  scene.cars.push_back(CarAt(2.6, 14.0, 0.0));  // half behind the wall's end
  SceneBox wall;
  wall.bottom_centre_in_cam = Eigen::Vector3d(0.0, 1.65, 12.0);
  wall.size = Eigen::Vector3d(6.0, 3.0, 0.3);
  scene.distractors.push_back(wall);
  const RenderedScene render = renderer.Render(scene);
  const std::vector<CarLabel> cars = ComputeCarLabels(scene, renderer, render.buffers);
  ASSERT_EQ(cars.size(), 1u);
  const kitti::KeypointLabel in_scene =
      ComputeCarKeypoints(scene, cars, Templates(), render.buffers)[0];
  Scene without_wall = scene;
  without_wall.distractors.clear();
  std::vector<CarLabel> cars_without_wall;
  const kitti::KeypointLabel cars_only = KeypointsOf(without_wall, &cars_without_wall).at(0);
  int hidden_by_wall = 0;
  for (int k = 0; k < kNumKeypoints; ++k) {
    EXPECT_EQ(in_scene.uv_in_image[k], cars_only.uv_in_image[k]);
    EXPECT_LE(in_scene.visible[k], cars_only.visible[k]);
    bool all_wall = true;
    for (int index : NeighbourPixels(render.buffers, in_scene.uv_in_image[k])) {
      all_wall &= render.buffers.instance_id[index] == kFirstDistractorId;
    }
    if (all_wall) {
      EXPECT_FALSE(in_scene.visible[k]) << "keypoint " << k << " is behind the wall";
      hidden_by_wall += cars_only.visible[k];
    }
  }
  EXPECT_GT(hidden_by_wall, 0) << "the wall should hide a keypoint the cars alone show";
  EXPECT_GT(in_scene.num_visible(), 0);
}

}  // namespace
}  // namespace keylift::synth
