#include "labelling/keypoint_labels.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <map>
#include <cstdlib>
#include <random>
#include <stdexcept>

#include "cad_models/occluder_meshes.h"
#include "kitti/calib.h"
#include "kitti/dataset.h"
#include "kitti/label.h"
#include "solver/geometry.h"

namespace keylift::labelling {
namespace {

using kitti::Calib;
using kitti::Dataset;
using kitti::KeypointLabel;
using kitti::Object;
using kitti::ReadCalibFile;
using kitti::ReadLabelFile;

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
          ComputeKeypointLabels({car}, KittiCamera(), Templates());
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
        ComputeKeypointLabels({car}, KittiCamera(), Templates())[0];
    EXPECT_TRUE(label.visible[kHeadlightL]) << t.cad.name;
    EXPECT_TRUE(label.visible[kHeadlightR]) << t.cad.name;
    // Both windshield tops are visible (through the glass) and at least one
    // whole windshield pair, for the instance depth. (A belt-line bottom can
    // sit on the outline of the glass seen edge-on from straight ahead; the
    // silhouette rule then hides it.)
    EXPECT_TRUE(label.visible[kWindshieldTopL]) << t.cad.name;
    EXPECT_TRUE(label.visible[kWindshieldTopR]) << t.cad.name;
    EXPECT_TRUE((label.visible[kWindshieldTopL] && label.visible[kWindshieldBottomL]) ||
                (label.visible[kWindshieldTopR] && label.visible[kWindshieldBottomR]))
        << t.cad.name;
    for (int k = kRearwindowTopL; k <= kRearwindowBottomR; ++k) {
      EXPECT_FALSE(label.visible[k]) << t.cad.name << " " << kKeypointNames[k];
    }
    // And from behind it is the other way round.
    const Object back =
        Car(Eigen::Vector3d(0.5, ground_y, 12.0), -kPi / 2, dims);
    const KeypointLabel rear =
        ComputeKeypointLabels({back}, KittiCamera(), Templates())[0];
    EXPECT_FALSE(rear.visible[kHeadlightL]) << t.cad.name;
    EXPECT_FALSE(rear.visible[kHeadlightR]) << t.cad.name;
    EXPECT_TRUE(rear.visible[kRearwindowTopL]) << t.cad.name;
    EXPECT_TRUE(rear.visible[kRearwindowTopR]) << t.cad.name;
    EXPECT_TRUE((rear.visible[kRearwindowTopL] && rear.visible[kRearwindowBottomL]) ||
                (rear.visible[kRearwindowTopR] && rear.visible[kRearwindowBottomR]))
        << t.cad.name;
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
                            KittiCamera(), Templates())[0];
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
      ComputeKeypointLabels({behind}, KittiCamera(), Templates());
  EXPECT_GE(alone[0].num_visible(), 5);
  cad::RenderBuffers buffers;
  const auto both =
      ComputeKeypointLabels({front, behind}, KittiCamera(), Templates(), KeypointLabelOptions(), &buffers);
  EXPECT_EQ(both[1].num_visible(), 0);
  // The front car is unaffected by the one behind it.
  const auto front_alone =
      ComputeKeypointLabels({front}, KittiCamera(), Templates());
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
                            Templates());
  EXPECT_FALSE(labels[0].labelled());
  EXPECT_FALSE(labels[1].labelled());
  EXPECT_FALSE(labels[2].labelled());
  EXPECT_EQ(labels[2].type, "DontCare");
  EXPECT_TRUE(labels[3].labelled());
  EXPECT_EQ(labels[3].num_visible(), 0);  // behind the van
  KeypointLabelOptions with_van;
  with_van.with_van = true;
  const auto labels_van = ComputeKeypointLabels({van}, KittiCamera(), Templates(), with_van);
  EXPECT_TRUE(labels_van[0].labelled());
  EXPECT_GT(labels_van[0].num_visible(), 4);
}

TEST(KeypointLabelTest, KeypointsOutsideTheImageAreNotVisible) {
  const Dimensions dims = Templates()[0].cad.mean_dims;
  // Half out of the left border at 6 m.
  const KeypointLabel label =
      ComputeKeypointLabels({Car(Eigen::Vector3d(-6.0, 1.65, 6.0), 0.3, dims)},
                            KittiCamera(), Templates())[0];
  int outside = 0;
  for (int k = 0; k < kNumKeypoints; ++k) {
    if (label.uv_in_image[k].x() < -0.5) {
      ++outside;
      EXPECT_FALSE(label.visible[k]) << kKeypointNames[k];
    }
  }
  EXPECT_GT(outside, 0);
}

// The neighbourhood is the 4 pixel centres floor(u)..floor(u)+1 x
// floor(v)..floor(v)+1 with bilinear weights, clamped to the image; empty
// pixels support nothing, and at least half the weight must support.
TEST(PassesDepthTestTest, BilinearSupportOfSurfacesAtOrBehindTheKeypoint) {
  cad::RenderBuffers render;
  render.width = 4;
  render.height = 3;
  render.depth.assign(12, 10.0f);  // the keypoint's own surface at 10 m...
  render.depth[render.index(2, 1)] = cad::RenderBuffers::kEmptyDepth;  // background
  render.depth[render.index(1, 0)] = 1.0f;  // a nearer occluder
  const KeypointLabelOptions options;
  // On a pixel centre: only that pixel counts.
  EXPECT_TRUE(PassesDepthTest(render, Eigen::Vector2d(1.0, 1.0), 10.0, options));
  EXPECT_FALSE(PassesDepthTest(render, Eigen::Vector2d(2.0, 1.0), 10.0, options));
  EXPECT_FALSE(PassesDepthTest(render, Eigen::Vector2d(1.0, 0.0), 10.0, options));
  // 30 % of the way to the empty pixel: 70 % support, visible; 70 % of the
  // way: 30 % support, hidden (the old rule passed both: one of the centres
  // is empty).
  EXPECT_TRUE(PassesDepthTest(render, Eigen::Vector2d(1.3, 1.0), 10.0, options));
  EXPECT_FALSE(PassesDepthTest(render, Eigen::Vector2d(1.7, 1.0), 10.0, options));
  // Between the occluder (1, 0) and empty (2, 1) diagonally: (1,0) 0.36,
  // (2,0) 0.24, (1,1) 0.24, (2,1) 0.16 at (1.4, 0.4) -> support 0.48 < 0.5.
  EXPECT_FALSE(PassesDepthTest(render, Eigen::Vector2d(1.4, 0.4), 10.0, options));
  EXPECT_TRUE(PassesDepthTest(render, Eigen::Vector2d(1.2, 0.8), 10.0, options));
  // A surface within the tolerance (0.10 m + 1 % of z) supports.
  render.depth[render.index(3, 2)] = 9.85f;
  EXPECT_TRUE(PassesDepthTest(render, Eigen::Vector2d(3.0, 2.0), 10.0, options));
  render.depth[render.index(3, 2)] = 9.75f;
  EXPECT_FALSE(PassesDepthTest(render, Eigen::Vector2d(3.0, 2.0), 10.0, options));
  // Clamped at the border: u in [-0.5, 0) samples column 0 only.
  EXPECT_TRUE(PassesDepthTest(render, Eigen::Vector2d(-0.3, 1.0), 10.0, options));
  // min_support is an option: 0.25 passes the 0.48 case above.
  KeypointLabelOptions lenient;
  lenient.min_support = 0.25;
  EXPECT_TRUE(PassesDepthTest(render, Eigen::Vector2d(1.4, 0.4), 10.0, lenient));
  KeypointLabelOptions bad;
  bad.min_support = 0.0;
  EXPECT_THROW(bad.Check(), std::invalid_argument);
  bad.min_support = 1.5;
  EXPECT_THROW(bad.Check(), std::invalid_argument);
}

// Every labelled class occludes: a car seen from the side with a pedestrian,
// a cyclist or a truck between it and the camera.
TEST(KeypointLabelTest, EveryLabelledClassOccludes) {
  const Dimensions dims = Templates()[0].cad.mean_dims;
  const Object car = Car(Eigen::Vector3d(0.0, 1.65, 15.0), 0.0, dims);
  const KeypointLabel alone =
      ComputeKeypointLabels({car}, KittiCamera(), Templates())[0];
  ASSERT_TRUE(alone.visible[kWheelFr]);
  ASSERT_TRUE(alone.visible[kWheelRr]);
  // A pedestrian standing on the line of sight to the front-right wheel, 5 m
  // in front of the car.
  const Eigen::Vector3d wheel = car.box.PointInCamera(Templates()[0].cad.keypoints[kWheelFr]);
  const double t = 10.0 / wheel.z();
  Object pedestrian =
      Car(Eigen::Vector3d(wheel.x() * t, 1.65, 10.0), 0.3, Dimensions{1.75, 0.6, 0.8});
  pedestrian.type = "Pedestrian";
  const auto with_pedestrian =
      ComputeKeypointLabels({pedestrian, car}, KittiCamera(), Templates());
  const KeypointLabel& behind_pedestrian = with_pedestrian[1];
  EXPECT_FALSE(behind_pedestrian.visible[kWheelFr]) << "a wheel behind a pedestrian is hidden";
  EXPECT_TRUE(behind_pedestrian.visible[kWheelRr]) << "the rest of the car is not";
  EXPECT_FALSE(with_pedestrian[0].labelled());
  // The same spot behind a DontCare region with a (bogus) 3D box: no occluder.
  Object dont_care = pedestrian;
  dont_care.type = "DontCare";
  EXPECT_TRUE(ComputeKeypointLabels({dont_care, car}, KittiCamera(), Templates())[1]
                  .visible[kWheelFr]);
  // A cyclist and a truck.
  for (const char* type : {"Cyclist", "Person_sitting", "Truck", "Tram", "Misc"}) {
    Object other = pedestrian;
    other.type = type;
    other.box.dims = std::string(type) == "Cyclist" ? Dimensions{1.7, 0.6, 1.8}
                     : std::string(type) == "Person_sitting" ? Dimensions{1.2, 0.6, 0.8}
                                                             : Dimensions{3.0, 2.5, 8.0};
    other.box.yaw = 0.0;
    EXPECT_TRUE(IsOccluderType(type)) << type;
    const KeypointLabel hidden =
        ComputeKeypointLabels({other, car}, KittiCamera(), Templates())[1];
    EXPECT_FALSE(hidden.visible[kWheelFr]) << "a wheel behind a " << type << " is hidden";
  }
  EXPECT_FALSE(IsOccluderType("DontCare"));
}

// The occluder meshes are closed, normalised and fill what they claim.
TEST(OccluderMeshTest, MeshesAreNormalisedAndTypesMapToThem) {
  for (const cad::TriangleMesh* mesh :
       {&cad::BoxOccluderMesh(), &cad::PedestrianOccluderMesh(), &cad::CyclistOccluderMesh()}) {
    ASSERT_FALSE(mesh->faces.empty());
    Eigen::Vector3f lo = mesh->vertices[0], hi = mesh->vertices[0];
    for (const Eigen::Vector3f& v : mesh->vertices) {
      lo = lo.cwiseMin(v);
      hi = hi.cwiseMax(v);
    }
    EXPECT_NEAR(lo.x(), -0.5, 1e-6);
    EXPECT_NEAR(hi.x(), 0.5, 1e-6);
    EXPECT_NEAR(lo.y(), -1.0, 1e-6);
    EXPECT_NEAR(hi.y(), 0.0, 1e-6);
    EXPECT_NEAR(hi.z(), 0.5, 1e-6);
    EXPECT_NEAR(lo.z(), -0.5, 1e-6);
    // Closed: every edge is shared by exactly two faces, in opposite directions.
    std::map<std::pair<int, int>, int> edges;
    for (const Eigen::Vector3i& f : mesh->faces) {
      for (int e = 0; e < 3; ++e) ++edges[{f[e], f[(e + 1) % 3]}];
    }
    for (const auto& [edge, count] : edges) {
      EXPECT_EQ(count, 1);
      EXPECT_EQ(edges.count({edge.second, edge.first}), 1u);
    }
  }
  EXPECT_EQ(cad::OccluderMeshForType("Truck"), &cad::BoxOccluderMesh());
  EXPECT_EQ(cad::OccluderMeshForType("Pedestrian"), &cad::PedestrianOccluderMesh());
  EXPECT_EQ(cad::OccluderMeshForType("Cyclist"), &cad::CyclistOccluderMesh());
  EXPECT_EQ(cad::OccluderMeshForType("DontCare"), nullptr);
  EXPECT_EQ(cad::OccluderMeshForType("Car"), nullptr);  // cars use their template
}

// DontCare regions decide nothing: the visibility is the depth test's, and
// the keypoints inside the region are marked in_dont_care.
TEST(KeypointLabelTest, DontCareRegionsDecideNothingButMarkTheirKeypoints) {
  const Dimensions dims = Templates()[0].cad.mean_dims;
  const Object car = Car(Eigen::Vector3d(0.0, 1.65, 12.0), 0.0, dims);
  const KeypointLabel alone =
      ComputeKeypointLabels({car}, KittiCamera(), Templates())[0];
  // A DontCare box over the left half of the car's image.
  Object dont_care;
  dont_care.type = "DontCare";
  dont_care.box.dims = Dimensions{-1, -1, -1};
  const double u_mid = KittiCamera().Project(car.box.CentreInCamera()).x();
  dont_care.box2d = Eigen::Vector4d(0.0, 0.0, u_mid, 374.0);
  const auto labels =
      ComputeKeypointLabels({dont_care, car}, KittiCamera(), Templates());
  EXPECT_FALSE(labels[0].labelled());
  const KeypointLabel& with = labels[1];
  EXPECT_EQ(with.visible, alone.visible);
  int marked = 0;
  for (int k = 0; k < kNumKeypoints; ++k) {
    EXPECT_EQ(with.in_dont_care[k], with.uv_in_image[k].x() <= u_mid) << kKeypointNames[k];
    EXPECT_FALSE(alone.in_dont_care[k]);
    marked += with.in_dont_care[k];
  }
  EXPECT_GT(marked, 0);
  EXPECT_LT(marked, kNumKeypoints);
}

// A rear hub seen from (nearly) straight behind sits on the car's outline:
// some of its pixel centres show the background, the others the nearer rear
// panel. The old rule (one centre of four passing, background included)
// called it visible; the support rule hides it.
TEST(KeypointLabelTest, RearHubOnTheSilhouetteFromBehindIsHidden) {
  int on_silhouette = 0;
  for (const cad::TemplateEntry& t : Templates()) {
    for (double x = -4.0; x <= 4.0; x += 0.05) {
      // yaw = -pi/2: the rear faces the camera.
      const Object car = Car(Eigen::Vector3d(x, 1.65, 10.0), -kPi / 2, t.cad.mean_dims);
      cad::RenderBuffers render;
      const KeypointLabel label = ComputeKeypointLabels({car}, KittiCamera(), Templates(), KeypointLabelOptions(),
                                                        &render)[0];
      for (int k : {kWheelRl, kWheelRr}) {
        const Eigen::Vector2d& uv = label.uv_in_image[k];
        const double z = car.box.PointInCamera(Templates()[label.template_id].cad.keypoints[k]).z();
        bool old_rule = false, background = false;
        double support = 0.0;
        ForEachNeighbourPixel(render, uv, [&](int index, double weight) {
          const float depth = render.depth[index];
          const bool empty = depth == cad::RenderBuffers::kEmptyDepth;
          background |= empty;
          old_rule |= empty || depth >= z - (0.10 + 0.01 * z);
          if (!empty && depth >= z - (0.10 + 0.01 * z)) support += weight;
        });
        EXPECT_EQ(label.visible[k], support >= 0.5) << t.cad.name << " x " << x;
        // On the outline, called visible by the old rule, hidden now.
        if (background && old_rule && support < 0.5) ++on_silhouette;
      }
    }
  }
  EXPECT_GT(on_silhouette, 0) << "no rear hub on the outline in the scan";
}

TEST(KeypointLabelTest, InvalidInputThrows) {
  const Dimensions dims = Templates()[0].cad.mean_dims;
  Object bad = Car(Eigen::Vector3d(0, 1.65, 10), 0.0, dims);
  bad.box.location_in_cam.x() = std::nan("");
  EXPECT_THROW(
      ComputeKeypointLabels({bad}, KittiCamera(), Templates()),
      std::invalid_argument);
  EXPECT_THROW(ComputeKeypointLabels({}, KittiCamera(), {}),
               std::invalid_argument);
  // A camera from a calib file alone has no image size: refused, not guessed.
  const Camera without_size(KittiCamera().projection());
  try {
    ComputeKeypointLabels({}, without_size, Templates());
    ADD_FAILURE() << "a camera without an image size was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("no image size"), std::string::npos) << e.what();
  }
  KeypointLabelOptions options;
  options.depth_tolerance_m = -1;
  EXPECT_THROW(
      ComputeKeypointLabels({}, KittiCamera().WithImageSize(10, 10), Templates(), options),
      std::invalid_argument);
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
        ComputeKeypointLabels(objects, calib.camera2().WithImageSize(1242, 375), Templates());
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
TEST(KeypointLabelTest, ReportsProgressAfterEachStep) {
  Object car;
  car.type = "Car";
  car.box.dims = Dimensions{1.5, 1.6, 4.0};
  car.box.location_in_cam = Eigen::Vector3d(0.0, 1.65, 12.0);
  KeypointLabelOptions options;
  std::vector<std::pair<int, int>> steps;
  options.progress = [&](int step, int total) { steps.emplace_back(step, total); };
  ComputeKeypointLabels({car}, KittiCamera(), Templates(), options);
  EXPECT_EQ(steps, (std::vector<std::pair<int, int>>{{1, 4}, {2, 4}, {3, 4}, {4, 4}}));
}

// The image is the camera's: the same car through a camera 640 px wide keeps
// the visibility of its keypoints left of the new border and loses the rest.
TEST(KeypointLabelTest, TheImageIsTheCamerasImage) {
  const Object car = Car(Eigen::Vector3d(0.6, 1.65, 12.0), 0.0, Templates()[0].cad.mean_dims);
  const KeypointLabel full = ComputeKeypointLabels({car}, KittiCamera(), Templates())[0];
  const KeypointLabel narrow =
      ComputeKeypointLabels({car}, KittiCamera().WithImageSize(640, 375), Templates())[0];
  int cut = 0, kept = 0;
  for (int k = 0; k < kNumKeypoints; ++k) {
    EXPECT_EQ(narrow.uv_in_image[k], full.uv_in_image[k]);
    if (full.uv_in_image[k].x() >= 639.5) {
      EXPECT_FALSE(narrow.visible[k]) << kKeypointNames[k];
      cut += full.visible[k];
    } else {
      EXPECT_EQ(narrow.visible[k], full.visible[k]) << kKeypointNames[k];
      kept += full.visible[k];
    }
  }
  EXPECT_GT(cut, 0);
  EXPECT_GT(kept, 0);
}

}  // namespace
}  // namespace keylift::labelling
