#include "kitti/box_overlap.h"

#include <cmath>

#include <gtest/gtest.h>

namespace keylift::kitti {
namespace {

Box3d MakeBox(double x, double y, double z, double h, double w, double l, double yaw) {
  Box3d b;
  b.location_in_cam = Eigen::Vector3d(x, y, z);
  b.dims = Dimensions{h, w, l};
  b.yaw = yaw;
  return b;
}

TEST(BoxOverlapTest, ImageBoxes) {
  const Eigen::Vector4d a(0, 0, 10, 10);
  EXPECT_DOUBLE_EQ(ImageBoxOverlap(a, a), 1.0);
  // Half overlap: intersection 50, union 150.
  EXPECT_DOUBLE_EQ(ImageBoxOverlap(a, Eigen::Vector4d(5, 0, 15, 10)), 50.0 / 150.0);
  // Touching edges and disjoint boxes do not overlap.
  EXPECT_EQ(ImageBoxOverlap(a, Eigen::Vector4d(10, 0, 20, 10)), 0.0);
  EXPECT_EQ(ImageBoxOverlap(a, Eigen::Vector4d(30, 30, 40, 40)), 0.0);
  // Criterion: over the first box (DontCare handling) and over the second.
  const Eigen::Vector4d inner(2, 2, 4, 4);
  EXPECT_DOUBLE_EQ(ImageBoxOverlap(inner, a, OverlapCriterion::kFirst), 1.0);
  EXPECT_DOUBLE_EQ(ImageBoxOverlap(inner, a, OverlapCriterion::kSecond), 0.04);
  EXPECT_DOUBLE_EQ(ImageBoxOverlap(inner, a), 0.04);
}

TEST(BoxOverlapTest, BevCornersAreTheBoxBottomCornersInXz) {
  const Box3d b = MakeBox(1.5, 1.6, 20.0, 1.5, 1.8, 4.2, 0.7);
  const auto bev = BevCorners(b);
  const auto corners = b.CornersInCamera();
  for (int i = 0; i < 4; ++i) {
    EXPECT_NEAR(bev[i].x(), corners[i].x(), 1e-12) << i;
    EXPECT_NEAR(bev[i].y(), corners[i].z(), 1e-12) << i;
  }
}

TEST(BoxOverlapTest, IdenticalDisjointContained) {
  const Box3d a = MakeBox(0, 1, 10, 1.5, 1.6, 4.0, 0.3);
  EXPECT_NEAR(BevOverlap(a, a), 1.0, 1e-12);
  EXPECT_NEAR(Box3dOverlap(a, a), 1.0, 1e-12);
  EXPECT_EQ(BevOverlap(a, MakeBox(10, 1, 10, 1.5, 1.6, 4.0, 0.3)), 0.0);
  EXPECT_EQ(Box3dOverlap(a, MakeBox(10, 1, 10, 1.5, 1.6, 4.0, 0.3)), 0.0);
  // 2 x 4 footprint inside a 4 x 8 one, same centre, rotated together.
  const Box3d big = MakeBox(3, 1, 15, 2, 4, 8, 1.1);
  const Box3d small = MakeBox(3, 1, 15, 2, 2, 4, 1.1);
  EXPECT_NEAR(BevOverlap(small, big), 8.0 / 32.0, 1e-12);
  EXPECT_NEAR(BevOverlap(small, big, OverlapCriterion::kFirst), 1.0, 1e-12);
  EXPECT_NEAR(Box3dOverlap(small, big), 16.0 / 64.0, 1e-12);
}

TEST(BoxOverlapTest, FortyFiveDegrees) {
  // Two unit squares with the same centre, one turned 45 degrees: the
  // intersection is a regular octagon of area 2 (sqrt 2 - 1).
  const Box3d a = MakeBox(0, 0, 5, 1, 1, 1, 0.0);
  const Box3d b = MakeBox(0, 0, 5, 1, 1, 1, kPi / 4);
  const double octagon = 2.0 * (std::sqrt(2.0) - 1.0);
  EXPECT_NEAR(BevOverlap(a, b), octagon / (2.0 - octagon), 1e-12);
  EXPECT_NEAR(BevOverlap(a, b), std::sqrt(0.5), 1e-12);  // the same number
  // A 2 x 1 rectangle against itself turned 90 degrees: a 1 x 1 square in a
  // union of 3.
  const Box3d r = MakeBox(0, 0, 5, 1, 1, 2, 0.0);
  const Box3d r90 = MakeBox(0, 0, 5, 1, 1, 2, kPi / 2);
  EXPECT_NEAR(BevOverlap(r, r90), 1.0 / 3.0, 1e-12);
  // Corner overlap at 45 degrees: a unit square turned 45 degrees whose
  // lowest vertex pokes 0.5 m into a 2 x 2 square: a triangle of area 0.25.
  const Box3d base = MakeBox(0, 0, 0, 1, 2, 2, 0.0);  // x, z in [-1, 1]
  const double half_diag = std::sqrt(0.5);
  const Box3d diamond = MakeBox(0, 0, 1 - 0.5 + half_diag, 1, 1, 1, kPi / 4);
  EXPECT_NEAR(BevOverlap(diamond, base), 0.25 / (1.0 + 4.0 - 0.25), 1e-12);
  // The 180-degree turn of a box is the same footprint.
  EXPECT_NEAR(BevOverlap(a, MakeBox(0, 0, 5, 1, 1, 1, kPi)), 1.0, 1e-12);
}

TEST(BoxOverlapTest, ThreeDimensionalPartialHeight) {
  // Same footprint; heights 2 m. Bottoms at y = 1 and y = 2 (y down): the
  // boxes span [-1, 1] and [0, 2], overlap 1 m of 2 m: IoU = 1 / 3.
  const Box3d a = MakeBox(0, 1, 10, 2, 1.5, 4, 0.2);
  const Box3d b = MakeBox(0, 2, 10, 2, 1.5, 4, 0.2);
  EXPECT_NEAR(Box3dOverlap(a, b), 1.0 / 3.0, 1e-12);
  EXPECT_NEAR(BevOverlap(a, b), 1.0, 1e-12);
  // Stacked exactly on top of each other: no volume in common.
  EXPECT_EQ(Box3dOverlap(a, MakeBox(0, 3, 10, 2, 1.5, 4, 0.2)), 0.0);
  // Half the footprint and half the height: 1/4 of a volume, IoU 1/7.
  const Box3d c = MakeBox(2, 2, 10, 2, 1.5, 4, 0.0);
  const Box3d d = MakeBox(0, 1, 10, 2, 1.5, 4, 0.0);
  EXPECT_NEAR(Box3dOverlap(c, d), 0.25 / (2.0 - 0.25), 1e-12);
}

TEST(BoxOverlapTest, DegenerateAndDontCareRows) {
  // A DontCare row: dims -1, location -1000.
  const Box3d dont_care = MakeBox(-1000, -1000, -1000, -1, -1, -1, -10);
  const Box3d car = MakeBox(0, 1.6, 20, 1.5, 1.6, 4, 0);
  EXPECT_EQ(BevOverlap(car, dont_care, OverlapCriterion::kFirst), 0.0);
  EXPECT_EQ(Box3dOverlap(car, dont_care, OverlapCriterion::kFirst), 0.0);
  const Box3d flat = MakeBox(0, 1.6, 20, 1.5, 0.0, 4, 0);
  EXPECT_EQ(BevOverlap(flat, flat), 0.0);
  EXPECT_EQ(Box3dOverlap(flat, car), 0.0);
}

TEST(BoxOverlapTest, ConvexIntersectionEitherWinding) {
  const Eigen::Vector2d ccw[4] = {{0, 0}, {2, 0}, {2, 2}, {0, 2}};
  const Eigen::Vector2d cw[4] = {{1, 1}, {1, 3}, {3, 3}, {3, 1}};
  EXPECT_NEAR(ConvexIntersectionArea(ccw, 4, cw, 4), 1.0, 1e-12);
  EXPECT_NEAR(ConvexIntersectionArea(cw, 4, ccw, 4), 1.0, 1e-12);
  const Eigen::Vector2d tri[3] = {{0, 0}, {4, 0}, {0, 4}};
  EXPECT_NEAR(ConvexIntersectionArea(ccw, 4, tri, 3), 4.0, 1e-12);
}

}  // namespace
}  // namespace keylift::kitti
