// SceneRenderer: realism 0 renders the bytes it always rendered; realism > 0
// adds car details (rims, licence plates, window reflections) and a dark
// tree line across the horizon.
#include "synth/scene_renderer.h"

#include <cmath>
#include <cstdint>
#include <algorithm>
#include <set>
#include <vector>

#include <gtest/gtest.h>

#include "solver/camera.h"
#include "solver/geometry.h"
#include "synth/car_distribution.h"
#include "synth/random.h"
#include "tests/synth/synth_test_util.h"

namespace keylift::synth {
namespace {

using testing::CarAt;
using testing::EmptyScene;
using testing::Templates;

// FNV-1a over the image bytes.
uint64_t ImageHash(const cv::Mat& image) {
  uint64_t h = 1469598103934665603ULL;
  for (int y = 0; y < image.rows; ++y) {
    const uint8_t* row = image.ptr<uint8_t>(y);
    for (size_t i = 0; i < image.cols * image.elemSize(); ++i) {
      h = (h ^ row[i]) * 1099511628211ULL;
    }
  }
  return h;
}

// Realism 0 is the style the shipped model was trained on: these hashes were
// taken from the renderer before the realism details (main at 65f819a), so a
// change that leaks into realism 0 fails here. (Float maths: a different
// compiler or libm may need them re-taken, from that commit.)
TEST(SceneRendererTest, RealismZeroRendersTheBytesItRenderedBefore) {
  const SceneRenderer renderer(Templates());
  uint64_t combined = 0;
  for (int frame = 0; frame < 3; ++frame) {
    const Scene scene = SampleScene(SceneOptions(), CarDistribution::Default(), Templates(),
                                    Camera::KittiDefault(), FrameSeed(11, frame));
    const uint64_t h = ImageHash(renderer.Render(scene).image);
    combined = combined * 31 + h;
  }
  EXPECT_EQ(combined, 13848405256083957923ULL);
}

// A scene with realism 1 but the neutral look (no exposure, contrast, texture
// or tree line), the sun behind the camera, so that the car details show as
// drawn.
Scene DetailScene(const SceneCar& car, double realism) {
  Scene scene = EmptyScene();
  scene.realism = realism;
  scene.lighting.sun_in_cam = Eigen::Vector3d(0.3, -0.8, -0.5).normalized();
  scene.cars.push_back(car);
  return scene;
}

Eigen::Vector2i PixelOf(const SceneCar& car, const Eigen::Vector3d& point_in_obj) {
  const Eigen::Vector3d p = RotationY(car.box.yaw) * point_in_obj + car.box.location_in_cam;
  const Eigen::Vector2d uv = Camera::KittiDefault().Project(p);
  return Eigen::Vector2i(static_cast<int>(std::lround(uv.x())),
                         static_cast<int>(std::lround(uv.y())));
}

double Grey(const cv::Mat& image, const Eigen::Vector2i& uv) {
  const cv::Vec3b& bgr = image.at<cv::Vec3b>(uv.y(), uv.x());
  return (bgr[0] + bgr[1] + bgr[2]) / 3.0;
}

// Plates: at the projected plate centre of a near car seen from the front or
// the rear, a light pixel where realism 0 shows the (black) paint; the pixel
// beside the plate stays paint.
TEST(SceneRendererTest, PlatesAreLightRectanglesOnTheFrontAndRear) {
  const SceneRenderer renderer(Templates());
  const CarMaterialMap map = CarMaterialMap::FromTemplate(Templates()[0].cad);
  for (const bool front : {true, false}) {
    SceneCar car = CarAt(0.5, 9.0, front ? 0.5 * M_PI : -0.5 * M_PI);
    car.albedo = Eigen::Vector3f(0.06f, 0.06f, 0.07f);  // black paint
    const Eigen::Vector3d centre = map.PlateCentre(car.box.dims, front);
    const Eigen::Vector2i uv = PixelOf(car, centre);
    const Eigen::Vector2i beside =
        PixelOf(car, centre + Eigen::Vector3d(0.0, 0.0, 0.45));  // 0.19 m beyond its edge
    const cv::Mat plain = renderer.Render(DetailScene(car, 0.0)).image;
    const cv::Mat detailed = renderer.Render(DetailScene(car, 1.0)).image;
    SCOPED_TRACE(front ? "front" : "rear");
    EXPECT_LT(Grey(plain, uv), 40.0);
    EXPECT_GT(Grey(detailed, uv), 120.0);
    const cv::Vec3b bgr = detailed.at<cv::Vec3b>(uv.y(), uv.x());
    EXPECT_GT(std::min({bgr[0], bgr[1], bgr[2]}), 100);  // white, not a lamp's red
    EXPECT_LT(Grey(detailed, beside), 40.0);
  }
  // The plate sits at bumper height, between the ground and the lamps.
  const Dimensions dims = Templates()[0].cad.mean_dims;
  const Eigen::Vector3d c = map.PlateCentre(dims, true);
  EXPECT_NEAR(c.x(), 0.5 * dims.l, 1e-12);
  EXPECT_NEAR(c.z(), 0.0, 1e-12);
  EXPECT_GT(-c.y(), 0.3);
  EXPECT_LT(-c.y(), -map.headlight[0].y() * dims.h - 0.1);
}

// Rims: seen from the side, the wheel centre is metal, lighter than the tyre
// ring around it; at realism 0 the whole wheel is black tyre.
TEST(SceneRendererTest, RimsAreLighterThanTheTyreRing) {
  const SceneRenderer renderer(Templates());
  const CarMaterialMap map = CarMaterialMap::FromTemplate(Templates()[0].cad);
  for (const float rim : {0.65f, 0.15f}) {  // silver and dark rims
    SceneCar car = CarAt(0.0, 7.0, 0.0);  // side-on, its right side towards the camera
    car.rim_albedo = Eigen::Vector3f::Constant(rim);
    const cv::Mat plain = renderer.Render(DetailScene(car, 0.0)).image;
    const cv::Mat detailed = renderer.Render(DetailScene(car, 1.0)).image;
    for (const int w : {kWheelFr - kWheelFl, kWheelRr - kWheelFl}) {
      const Eigen::Vector3d centre =
          ScaledPointInObject<double>(car.box.dims.AsHwl(), map.wheel[w]);
      const double radius = std::abs(centre.y());
      const Eigen::Vector2i hub = PixelOf(car, centre + Eigen::Vector3d(0.12 * radius, 0.0, 0.0));
      const Eigen::Vector2i ring = PixelOf(car, centre + Eigen::Vector3d(0.0, 0.76 * radius, 0.0));
      SCOPED_TRACE("wheel " + std::to_string(w) + " rim " + std::to_string(rim));
      EXPECT_LT(Grey(plain, hub), 25.0);
      EXPECT_LT(Grey(detailed, ring), 25.0);
      EXPECT_GT(Grey(detailed, hub), Grey(detailed, ring) + (rim > 0.5f ? 80.0 : 10.0));
    }
  }
}

// Window reflections: the side glass is no longer one flat colour per face:
// sky in the upper glass, the darker street in the lower, and a streak that
// moves when the car turns (it follows the view direction round the car).
TEST(SceneRendererTest, WindowReflectionsHaveAGradientThatFollowsTheView) {
  const SceneRenderer renderer(Templates());
  const CarMaterialMap map = CarMaterialMap::FromTemplate(Templates()[0].cad);
  const SceneCar car = CarAt(0.0, 7.0, 0.0);  // side-on
  const Dimensions& dims = car.box.dims;
  const double top = (map.glass_top_y + 0.06) * dims.h;
  const double bottom = (map.glass_bottom_y - 0.04) * dims.h;
  const double z = -0.5 * dims.w;
  std::vector<double> upper_minus_lower;
  std::vector<std::vector<double>> along_glass;  // per view, mid height
  for (int v = -3; v <= 3; ++v) {
    SceneCar turned = car;
    turned.box.yaw = 0.1 * v;
    const cv::Mat image = renderer.Render(DetailScene(turned, 1.0)).image;
    const double x = -0.12 * dims.l;
    upper_minus_lower.push_back(Grey(image, PixelOf(turned, Eigen::Vector3d(x, top, z))) -
                                Grey(image, PixelOf(turned, Eigen::Vector3d(x, bottom, z))));
    along_glass.emplace_back();
    for (int k = 0; k < 8; ++k) {
      const double along = (-0.22 + 0.03 * k) * dims.l;
      along_glass.back().push_back(
          Grey(image, PixelOf(turned, Eigen::Vector3d(along, 0.5 * (top + bottom), z))));
    }
  }
  // The streak lands on the upper or the lower point in some views; the
  // median over the views is the gradient.
  std::nth_element(upper_minus_lower.begin(), upper_minus_lower.begin() + 3,
                   upper_minus_lower.end());
  EXPECT_GT(upper_minus_lower[3], 15.0);
  double spread = 0.0;  // largest spread along the glass within one view
  double moved = 0.0;   // largest change of one point between views
  for (const std::vector<double>& view : along_glass) {
    const auto [lo, hi] = std::minmax_element(view.begin(), view.end());
    spread = std::max(spread, *hi - *lo);
    for (int k = 0; k < 8; ++k) moved = std::max(moved, std::abs(view[k] - along_glass[3][k]));
  }
  EXPECT_GT(spread, 15.0);
  EXPECT_GT(moved, 20.0);
}

// The tree line: dark pixels just above the horizon of the procedural sky,
// sky above it; none without a tree line.
TEST(SceneRendererTest, TreeLineDarkensTheHorizonBand) {
  const SceneRenderer renderer(Templates());
  Scene scene = EmptyScene();
  const cv::Mat plain = renderer.Render(scene).image;
  scene.realism = 1.0;
  scene.tree_line = 0.06f;
  const cv::Mat trees = renderer.Render(scene).image;
  scene.tree_line = 0.0f;
  const cv::Mat none = renderer.Render(scene).image;
  // KITTI's horizon is near row 173 (cy); rows 150-160 are 0.02-0.03 rad
  // above it.
  const cv::Rect band(0, 150, scene.width, 10);
  const cv::Rect high(0, 10, scene.width, 10);
  EXPECT_GT(cv::mean(plain(band))[1], 150.0);  // sky at realism 0
  const double open_sky = cv::mean(none(band))[1];
  EXPECT_GT(open_sky, 150.0);
  EXPECT_LT(cv::mean(trees(band))[1], 0.6 * open_sky);
  EXPECT_NEAR(cv::mean(trees(high))[1], cv::mean(none(high))[1], 0.5);
}

// SampleScene draws the details per car and per frame from the realism
// stream: silver and dark rims both occur, the same seed repeats them, and
// realism 0 leaves them at their defaults.
TEST(SceneRendererTest, DetailsAreDrawnPerCarFromTheSeed) {
  std::set<float> rims;
  int dark = 0, silver = 0;
  for (int frame = 0; frame < 8; ++frame) {
    SceneOptions options;
    options.realism = 1.0;
    const Scene a = SampleScene(options, CarDistribution::Default(), Templates(),
                                Camera::KittiDefault(), FrameSeed(21, frame));
    const Scene b = SampleScene(options, CarDistribution::Default(), Templates(),
                                Camera::KittiDefault(), FrameSeed(21, frame));
    EXPECT_GT(a.tree_line, 0.0f);
    EXPECT_EQ(a.tree_line, b.tree_line);
    ASSERT_EQ(a.cars.size(), b.cars.size());
    for (size_t c = 0; c < a.cars.size(); ++c) {
      EXPECT_EQ(a.cars[c].rim_albedo, b.cars[c].rim_albedo);
      EXPECT_EQ(a.cars[c].rear_plate_albedo, b.cars[c].rear_plate_albedo);
      rims.insert(a.cars[c].rim_albedo.x());
      (a.cars[c].rim_albedo.x() < 0.3f ? dark : silver) += 1;
    }
    const Scene plain = SampleScene(SceneOptions(), CarDistribution::Default(), Templates(),
                                    Camera::KittiDefault(), FrameSeed(21, frame));
    EXPECT_EQ(plain.tree_line, 0.0f);
    for (const SceneCar& car : plain.cars) EXPECT_EQ(car.rim_albedo, SceneCar().rim_albedo);
  }
  EXPECT_GT(dark, 0);
  EXPECT_GT(silver, dark);
  EXPECT_GT(rims.size(), 4u);
}

}  // namespace
}  // namespace keylift::synth
