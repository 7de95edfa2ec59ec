#include "cad_models/rasteriser.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <array>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <random>
#include <stdexcept>

#include <sys/resource.h>
#include <unistd.h>

namespace keylift::cad {
namespace {

// f = 100 px, principal point (20, 15), no translation column, unless given.
Camera TestCamera(double tx = 0.0, double tz = 0.0) {
  Eigen::Matrix<double, 3, 4> p;
  p << 100.0, 0.0, 20.0, tx,  //
      0.0, 100.0, 15.0, 0.0,  //
      0.0, 0.0, 1.0, tz;
  return Camera(p);
}

// Axis-aligned quad facing the camera at depth z, [x0, x1] x [y0, y1] in camera
// 0.
TriangleMesh Quad(double x0, double x1, double y0, double y1, double z) {
  TriangleMesh mesh;
  mesh.vertices = {Eigen::Vector3f(x0, y0, z), Eigen::Vector3f(x1, y0, z),
                   Eigen::Vector3f(x1, y1, z), Eigen::Vector3f(x0, y1, z)};
  mesh.faces = {Eigen::Vector3i(0, 1, 2), Eigen::Vector3i(0, 2, 3)};
  return mesh;
}

MeshInstance Instance(const TriangleMesh& mesh, int id) {
  MeshInstance instance;
  instance.mesh = &mesh;
  instance.instance_id = id;
  return instance;
}

int CountCovered(const RenderBuffers& buffers, int id) {
  int n = 0;
  for (int32_t v : buffers.instance_id) n += (v == id);
  return n;
}

// A normalised mesh placed by InstanceInBox lands where the box is: each
// normalised corner, through the rasteriser's vertex transform
// (rotation * diag(scale) * vertex + translation), is the box's corner.
TEST(RasteriserTest, InstanceInBoxPlacesANormalisedMeshOnTheBox) {
  Box3d box;
  box.location_in_cam = Eigen::Vector3d(1.5, 1.65, 14.0);
  box.dims = Dimensions{1.5, 1.7, 4.3};  // h, w, l
  box.yaw = 0.8;
  const TriangleMesh mesh;
  const MeshInstance instance = InstanceInBox(&mesh, box, 7);
  EXPECT_EQ(instance.mesh, &mesh);
  EXPECT_EQ(instance.instance_id, 7);
  const std::array<Eigen::Vector3d, 8> corners = box.CornersInCamera();
  for (int i = 0; i < 8; ++i) {
    const Eigen::Vector3d placed = instance.rotation * instance.scale.asDiagonal() *
                                       kNormalisedBoxCorners[i] +
                                   instance.translation;
    EXPECT_LT((placed - corners[i]).norm(), 1e-12) << "corner " << i;
  }
}

TEST(RasteriserTest, SquareOnPixelCentresCoversExactlyItsPixels) {
  // u in [10, 30], v in [10, 20] at z = 10: the edges pass through pixel
  // centres; the top-left rule takes the left and top ones only: 20 x 10.
  const TriangleMesh quad = Quad(-1.0, 1.0, -0.5, 0.5, 10.0);
  RenderBuffers buffers;
  Rasterise({Instance(quad, 3)}, TestCamera(), 64, 48, &buffers);
  ASSERT_EQ(buffers.width, 64);
  ASSERT_EQ(buffers.height, 48);
  EXPECT_EQ(CountCovered(buffers, 3), 200);
  for (int y = 0; y < 48; ++y) {
    for (int x = 0; x < 64; ++x) {
      const bool inside = x >= 10 && x < 30 && y >= 10 && y < 20;
      const int i = buffers.index(x, y);
      ASSERT_EQ(buffers.instance_id[i], inside ? 3 : -1) << x << "," << y;
      if (inside) {
        EXPECT_FLOAT_EQ(buffers.depth[i], 10.0f);
        EXPECT_TRUE(buffers.face_id[i] == 0 || buffers.face_id[i] == 1);
      } else {
        EXPECT_EQ(buffers.depth[i], RenderBuffers::kEmptyDepth);
        EXPECT_EQ(buffers.face_id[i], -1);
      }
    }
  }
}

TEST(RasteriserTest, SquareOffCentresCoversTheCentresInside) {
  // u in [10.3, 30.7] -> columns 11..30; v in [9.6, 20.4] -> rows 10..20.
  const TriangleMesh quad = Quad(-0.97, 1.07, -0.54, 0.54, 10.0);
  RenderBuffers buffers;
  Rasterise({Instance(quad, 0)}, TestCamera(), 64, 48, &buffers);
  EXPECT_EQ(CountCovered(buffers, 0), 20 * 11);
  EXPECT_EQ(buffers.instance_id[buffers.index(11, 10)], 0);
  EXPECT_EQ(buffers.instance_id[buffers.index(30, 20)], 0);
  EXPECT_EQ(buffers.instance_id[buffers.index(10, 10)], -1);
  EXPECT_EQ(buffers.instance_id[buffers.index(31, 20)], -1);
  EXPECT_EQ(buffers.instance_id[buffers.index(11, 21)], -1);
}

TEST(RasteriserTest, TranslationColumnShiftsThePicture) {
  // P = K [I | t] with t_x = 0.1 m: 100 * 0.1 / 10 = 1 px to the right at z
  // = 10.
  const TriangleMesh quad = Quad(-1.0, 1.0, -0.5, 0.5, 10.0);
  RenderBuffers buffers;
  Rasterise({Instance(quad, 0)}, TestCamera(/*tx=*/100.0 * 0.1), 64, 48,
            &buffers);
  EXPECT_EQ(CountCovered(buffers, 0), 200);
  EXPECT_EQ(buffers.instance_id[buffers.index(10, 10)], -1);
  EXPECT_EQ(buffers.instance_id[buffers.index(11, 10)], 0);
  EXPECT_EQ(buffers.instance_id[buffers.index(30, 10)], 0);
}

TEST(RasteriserTest, DepthIsCameraZWithProjectiveOffset) {
  // t_z != 0: the projection divides by z + t_z but the buffer holds camera z.
  const TriangleMesh quad = Quad(-1.0, 1.0, -0.5, 0.5, 10.0);
  RenderBuffers buffers;
  Rasterise({Instance(quad, 0)}, TestCamera(0.0, 0.5), 64, 48, &buffers);
  const int i = buffers.index(20, 15);
  EXPECT_EQ(buffers.instance_id[i], 0);
  EXPECT_NEAR(buffers.depth[i], 10.0f, 1e-5);
}

TEST(RasteriserTest, NearerSurfaceWinsInEitherOrder) {
  const TriangleMesh far_quad = Quad(-1.0, 1.0, -0.5, 0.5, 10.0);   // u 10..30
  const TriangleMesh near_quad = Quad(0.0, 1.0, -0.25, 0.25, 5.0);  // u 20..40
  for (int order = 0; order < 2; ++order) {
    std::vector<MeshInstance> instances = {Instance(far_quad, 1),
                                           Instance(near_quad, 2)};
    if (order == 1) std::swap(instances[0], instances[1]);
    RenderBuffers buffers;
    Rasterise(instances, TestCamera(), 64, 48, &buffers);
    EXPECT_EQ(buffers.instance_id[buffers.index(25, 15)], 2);
    EXPECT_FLOAT_EQ(buffers.depth[buffers.index(25, 15)], 5.0f);
    EXPECT_EQ(buffers.instance_id[buffers.index(15, 15)], 1);
    EXPECT_EQ(buffers.instance_id[buffers.index(35, 15)], 2);
    EXPECT_EQ(CountCovered(buffers, 2), 20 * 10);  // u 20..40, v 10..20
    EXPECT_EQ(CountCovered(buffers, 1), 10 * 10);  // u 10..20 left uncovered
  }
}

TEST(RasteriserTest, TiltedPlaneDepthIsPerspectiveCorrect) {
  // A quad from z = 4 to z = 20 on the plane y = 1 (a floor): the depth at a
  // pixel is the ray/plane intersection, not a screen-space linear blend.
  TriangleMesh floor;
  floor.vertices = {Eigen::Vector3f(-5, 1, 4), Eigen::Vector3f(5, 1, 4),
                    Eigen::Vector3f(5, 1, 20), Eigen::Vector3f(-5, 1, 20)};
  floor.faces = {Eigen::Vector3i(0, 1, 2), Eigen::Vector3i(0, 2, 3)};
  RenderBuffers buffers;
  Rasterise({Instance(floor, 0)}, TestCamera(), 64, 48, &buffers);
  int checked = 0;
  for (int y = 16; y < 48; ++y) {
    const int i = buffers.index(20, y);
    // v = 15 + 100 * 1 / z  ->  z = 100 / (v - 15).
    const double z = 100.0 / (y - 15.0);
    if (z > 4.2 && z < 19.8) {
      ASSERT_EQ(buffers.instance_id[i], 0) << y;
      EXPECT_NEAR(buffers.depth[i], z, 1e-4 * z) << y;
      ++checked;
    }
  }
  EXPECT_GT(checked, 10);
}

TEST(RasteriserTest, GroundPlaneThroughTheCameraIsClippedAtTheNearPlane) {
  // A floor from 10 m behind the camera to 50 m ahead: without near-plane
  // clipping its projection would wrap around; clipped, rows below the
  // horizon show the floor at z = 100 / (v - 15) and rows above stay empty.
  TriangleMesh floor;
  floor.vertices = {Eigen::Vector3f(-30, 1, -10), Eigen::Vector3f(30, 1, -10),
                    Eigen::Vector3f(30, 1, 50), Eigen::Vector3f(-30, 1, 50)};
  floor.faces = {Eigen::Vector3i(0, 1, 2), Eigen::Vector3i(0, 2, 3)};
  RenderBuffers buffers;
  Rasterise({Instance(floor, 7)}, TestCamera(), 64, 48, &buffers);
  for (int y = 0; y < 48; ++y) {
    for (int x = 0; x < 64; ++x) {
      const int i = buffers.index(x, y);
      if (y <= 16) {  // z > 50 m or above the horizon (v = 15)
        EXPECT_EQ(buffers.instance_id[i], -1) << x << "," << y;
      } else if (y >= 18) {  // row 17 is the far edge itself
        ASSERT_EQ(buffers.instance_id[i], 7) << x << "," << y;
        const double z = 100.0 / (y - 15.0);
        EXPECT_NEAR(buffers.depth[i], z, 1e-4 * z);
      }
    }
  }
}

TEST(RasteriserTest, TriangleBehindTheCameraDrawsNothing) {
  // Its vertices would project into the image (division by negative depth
  // flips them) if it were not clipped.
  TriangleMesh behind;
  behind.vertices = {Eigen::Vector3f(1, 0.5, -10),
                     Eigen::Vector3f(-1, 0.5, -10),
                     Eigen::Vector3f(0, -0.5, -10)};
  behind.faces = {Eigen::Vector3i(0, 1, 2)};
  RenderBuffers buffers;
  Rasterise({Instance(behind, 0)}, TestCamera(), 64, 48, &buffers);
  EXPECT_EQ(CountCovered(buffers, 0), 0);
}

TEST(RasteriserTest, TriangleCrossingTheNearPlaneKeepsItsFrontPart) {
  // One vertex behind the camera, two in front: the visible part is the
  // clipped quadrilateral; its depths stay >= the near plane and finite.
  TriangleMesh mesh;
  mesh.vertices = {Eigen::Vector3f(-1, 0, 5), Eigen::Vector3f(1, 0, 5),
                   Eigen::Vector3f(0, 0.2, -5)};
  mesh.faces = {Eigen::Vector3i(0, 1, 2)};
  RenderBuffers buffers;
  RasteriserOptions options;
  options.near_plane = 0.5;
  Rasterise({Instance(mesh, 0)}, TestCamera(), 64, 48, &buffers, options);
  int covered = 0;
  for (size_t i = 0; i < buffers.depth.size(); ++i) {
    if (buffers.instance_id[i] == 0) {
      ++covered;
      EXPECT_TRUE(std::isfinite(buffers.depth[i]));
      EXPECT_GE(buffers.depth[i], 0.5f - 1e-4f);
      EXPECT_LE(buffers.depth[i], 5.0f + 1e-4f);
    }
  }
  EXPECT_GT(covered, 0);
}

// A fan of thin triangles around an off-grid centre: every pixel centre of
// the union is drawn by exactly one triangle (no cracks, no double cover).
TEST(RasteriserTest, SharedEdgesNeitherCrackNorOverlap) {
  TriangleMesh fan;
  const int n = 37;
  fan.vertices.push_back(Eigen::Vector3f(0.013f, -0.021f, 10.0f));
  for (int k = 0; k < n; ++k) {
    const double a = 2.0 * M_PI * k / n;
    fan.vertices.push_back(
        Eigen::Vector3f(1.4 * std::cos(a), 1.1 * std::sin(a), 10.0f));
  }
  for (int k = 0; k < n; ++k) {
    fan.faces.push_back(Eigen::Vector3i(0, 1 + k, 1 + (k + 1) % n));
  }
  RenderBuffers all;
  Rasterise({Instance(fan, 0)}, TestCamera(), 64, 48, &all);
  int sum_single = 0;
  for (int k = 0; k < n; ++k) {
    TriangleMesh one;
    one.vertices = fan.vertices;
    one.faces = {fan.faces[k]};
    RenderBuffers single;
    Rasterise({Instance(one, 0)}, TestCamera(), 64, 48, &single);
    sum_single += CountCovered(single, 0);
  }
  EXPECT_EQ(sum_single, CountCovered(all, 0));
  // The union is a convex polygon: no empty pixel strictly inside it.
  EXPECT_EQ(all.instance_id[all.index(20, 15)], 0);
  EXPECT_GT(CountCovered(all, 0), 400);  // ellipse of 14 x 11 px radii
}

TEST(RasteriserTest, ThreadCountDoesNotChangeTheBytes) {
  std::mt19937 rng(42);
  std::uniform_real_distribution<float> xy(-6.0f, 6.0f);
  std::uniform_real_distribution<float> z(-2.0f, 30.0f);
  TriangleMesh soup;
  for (int k = 0; k < 3000; ++k) {
    const Eigen::Vector3f c(xy(rng), xy(rng) * 0.4f, z(rng));
    for (int j = 0; j < 3; ++j) {
      soup.vertices.push_back(c + Eigen::Vector3f(xy(rng), xy(rng), xy(rng)) *
                                      0.3f);
    }
    soup.faces.push_back(Eigen::Vector3i(3 * k, 3 * k + 1, 3 * k + 2));
  }
  MeshInstance a = Instance(soup, 0);
  MeshInstance b = Instance(soup, 1);
  b.rotation =
      Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitY()).toRotationMatrix();
  b.translation = Eigen::Vector3d(0.5, 0.0, 1.0);
  b.scale = Eigen::Vector3d(1.0, 1.5, 0.8);
  Eigen::Matrix<double, 3, 4> p2 = Camera::KittiDefault().projection();
  const Camera camera(p2);
  RenderBuffers reference;
  RasteriserOptions options;
  options.num_threads = 1;
  Rasterise({a, b}, camera, 1242, 375, &reference, options);
  EXPECT_GT(CountCovered(reference, 0) + CountCovered(reference, 1), 10000);
  for (int threads : {2, 3, 8, 0}) {
    options.num_threads = threads;
    RenderBuffers buffers;
    Rasterise({a, b}, camera, 1242, 375, &buffers, options);
    ASSERT_EQ(buffers.depth.size(), reference.depth.size());
    EXPECT_EQ(0, std::memcmp(buffers.depth.data(), reference.depth.data(),
                             reference.depth.size() * sizeof(float)))
        << threads;
    EXPECT_EQ(buffers.instance_id, reference.instance_id) << threads;
    EXPECT_EQ(buffers.face_id, reference.face_id) << threads;
  }
}

// Renders with 64 threads under an address space limit just above the
// process's current size, so thread stacks fail to map; 0 when the render
// completes with the bytes of `expected`.
int RenderWithThreadsThatCannotStart(const TriangleMesh& quad,
                                     const RenderBuffers& expected) {
  long pages = 0;
  std::ifstream("/proc/self/statm") >> pages;
  const rlim_t bytes =
      static_cast<rlim_t>(pages) * sysconf(_SC_PAGESIZE) + (48 << 20);
  rlimit limit;
  limit.rlim_cur = limit.rlim_max = bytes;
  setrlimit(RLIMIT_AS, &limit);
  RasteriserOptions options;
  options.num_threads = 64;
  RenderBuffers buffers;
  Rasterise({Instance(quad, 0)}, TestCamera(), 40, 64 * 16, &buffers, options);
  return buffers.depth == expected.depth && buffers.face_id == expected.face_id
             ? 0
             : 1;
}

// The render still completes with the same bytes instead of std::terminate.
TEST(RasteriserDeathTest, ThreadsThatCannotStartDoNotAbort) {
  const TriangleMesh quad = Quad(-1, 1, -1, 1, 2);
  RenderBuffers expected;
  Rasterise({Instance(quad, 0)}, TestCamera(), 40, 64 * 16, &expected);
  EXPECT_EXIT(std::_Exit(RenderWithThreadsThatCannotStart(quad, expected)),
              ::testing::ExitedWithCode(0), "");
}

TEST(RasteriserTest, BackFaceCullingDropsFacesSeenFromBehind) {
  // Quad() is wound clockwise as seen from the camera: its outside faces away.
  const TriangleMesh away = Quad(-1.0, 1.0, -0.5, 0.5, 10.0);
  TriangleMesh towards = away;
  for (Eigen::Vector3i& f : towards.faces) std::swap(f(1), f(2));
  RasteriserOptions cull;
  cull.cull_back_faces = true;
  RenderBuffers buffers;
  Rasterise({Instance(away, 0)}, TestCamera(), 64, 48, &buffers, cull);
  EXPECT_EQ(CountCovered(buffers, 0), 0);
  Rasterise({Instance(towards, 0)}, TestCamera(), 64, 48, &buffers, cull);
  EXPECT_EQ(CountCovered(buffers, 0), 200);
  Rasterise({Instance(away, 0)}, TestCamera(), 64, 48,
            &buffers);  // culling off
  EXPECT_EQ(CountCovered(buffers, 0), 200);
  // A mirroring scale flips the winding in the image but not which side is
  // outside: the mirrored quad still faces away.
  MeshInstance mirrored = Instance(away, 0);
  mirrored.scale = Eigen::Vector3d(-1.0, 1.0, 1.0);
  Rasterise({mirrored}, TestCamera(), 64, 48, &buffers, cull);
  EXPECT_EQ(CountCovered(buffers, 0), 0);
  mirrored.mesh = &towards;
  Rasterise({mirrored}, TestCamera(), 64, 48, &buffers, cull);
  EXPECT_EQ(CountCovered(buffers, 0), 200);
}

TEST(RasteriserTest, CullingAClosedCarChangesNoVisiblePixel) {
  // A closed box from every side: culling only removes hidden faces.
  TriangleMesh box;
  for (int i = 0; i < 8; ++i) {
    box.vertices.emplace_back((i & 1) ? 1.0f : -1.0f, (i & 2) ? 1.0f : -1.0f,
                              (i & 4) ? 1.0f : -1.0f);
  }
  const int quads[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4},
                           {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  for (const auto& q : quads) {
    box.faces.emplace_back(q[0], q[1], q[2]);
    box.faces.emplace_back(q[0], q[2], q[3]);
  }
  for (double yaw : {0.0, 0.7, 2.0, -2.5}) {
    MeshInstance instance = Instance(box, 0);
    instance.rotation =
        Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitY()).toRotationMatrix() *
        Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitX()).toRotationMatrix();
    instance.translation = Eigen::Vector3d(0.3, -0.2, 12.0);
    RenderBuffers plain, culled;
    RasteriserOptions cull;
    cull.cull_back_faces = true;
    Rasterise({instance}, TestCamera(), 64, 48, &plain);
    Rasterise({instance}, TestCamera(), 64, 48, &culled, cull);
    EXPECT_GT(CountCovered(plain, 0), 100);
    EXPECT_EQ(plain.depth, culled.depth) << yaw;
  }
}

TEST(RasteriserTest, AnyImageSize) {
  const TriangleMesh quad =
      Quad(-100, 100, -100, 100, 1.0);  // covers everything
  for (auto [w, h] : {std::pair{1, 1}, std::pair{7, 3}, std::pair{1, 500},
                      std::pair{333, 17}}) {
    RenderBuffers buffers;
    Rasterise({Instance(quad, 0)}, TestCamera(), w, h, &buffers);
    EXPECT_EQ(CountCovered(buffers, 0), w * h) << w << "x" << h;
  }
}

TEST(RasteriserTest, EmptySceneIsEmpty) {
  RenderBuffers buffers;
  Rasterise({}, TestCamera(), 10, 5, &buffers);
  EXPECT_EQ(CountCovered(buffers, -1), 50);
}

// A finite but huge scale makes the transformed vertices overflow to inf;
// that must be an error, not NaN screen coordinates cast to int64 (UB).
TEST(RasteriserTest, PoseThatOverflowsToInfinityThrows) {
  const TriangleMesh quad = Quad(-1, 1, -1, 1, 10);
  MeshInstance huge = Instance(quad, 0);
  huge.scale = Eigen::Vector3d::Constant(1e307);
  RenderBuffers buffers;
  EXPECT_THROW(Rasterise({huge}, TestCamera(), 10, 10, &buffers),
               std::invalid_argument);
}

// Each side is allowed, but 65536 x 32768 = 2^31 pixels overflows the int
// pixel index (y * width + x): refused before anything is allocated.
TEST(RasteriserTest, ImageWithMorePixelsThanAnIntIndexesThrows) {
  RenderBuffers buffers;
  EXPECT_THROW(Rasterise({}, TestCamera(), 65536, 32768, &buffers),
               std::invalid_argument);
  EXPECT_EQ(buffers.depth.size(), 0u);
}

TEST(RasteriserTest, BadInputThrows) {
  const TriangleMesh quad = Quad(-1, 1, -1, 1, 10);
  RenderBuffers buffers;
  EXPECT_THROW(Rasterise({Instance(quad, 0)}, TestCamera(), 0, 10, &buffers),
               std::invalid_argument);
  EXPECT_THROW(Rasterise({Instance(quad, 0)}, TestCamera(), 10, -1, &buffers),
               std::invalid_argument);
  MeshInstance null_mesh;
  EXPECT_THROW(Rasterise({null_mesh}, TestCamera(), 10, 10, &buffers),
               std::invalid_argument);
  EXPECT_THROW(Rasterise({Instance(quad, -2)}, TestCamera(), 10, 10, &buffers),
               std::invalid_argument);
  TriangleMesh bad_face = quad;
  bad_face.faces.push_back(Eigen::Vector3i(0, 1, 4));
  EXPECT_THROW(
      Rasterise({Instance(bad_face, 0)}, TestCamera(), 10, 10, &buffers),
      std::invalid_argument);
  TriangleMesh nan_vertex = quad;
  nan_vertex.vertices[2].x() = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW(
      Rasterise({Instance(nan_vertex, 0)}, TestCamera(), 10, 10, &buffers),
      std::invalid_argument);
  MeshInstance inf_pose = Instance(quad, 0);
  inf_pose.translation.x() = std::numeric_limits<double>::infinity();
  EXPECT_THROW(Rasterise({inf_pose}, TestCamera(), 10, 10, &buffers),
               std::invalid_argument);
  RasteriserOptions options;
  options.near_plane = 0.0;
  EXPECT_THROW(
      Rasterise({Instance(quad, 0)}, TestCamera(), 10, 10, &buffers, options),
      std::invalid_argument);
  options = RasteriserOptions();
  options.num_threads = -1;
  EXPECT_THROW(options.Check(), std::invalid_argument);
  try {
    Rasterise({Instance(bad_face, 5)}, TestCamera(), 10, 10, &buffers);
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("face 2"), std::string::npos)
        << e.what();
  }
}

}  // namespace
}  // namespace keylift::cad
