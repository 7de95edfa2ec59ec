// The detector's geometric confidence (network/detector.h GeometricConfidence).
#include <cmath>
#include <stdexcept>

#include <Eigen/Core>
#include <gtest/gtest.h>

#include "network/detector.h"
#include "solver/box3d.h"

namespace keylift::network {
namespace {

constexpr double kPi = 3.14159265358979323846;

Box3d Car(double yaw) {
  Box3d b;
  b.location_in_cam = Eigen::Vector3d(2.0, 1.6, 20.0);
  b.dims = Dimensions{1.5, 1.6, 4.0};
  b.yaw = yaw;
  return b;
}

Eigen::Matrix2d DepthOnly(double sigma_z) {
  Eigen::Matrix2d c = Eigen::Matrix2d::Zero();
  c(1, 1) = sigma_z * sigma_z;
  return c;
}

// A depth error moves a car seen end-on (yaw -pi/2: its length along z) along
// its length, a car seen side-on (yaw 0) across its width: the same sigma_z
// leaves the first more likely to overlap its truth, and the extent score says
// so; the depth score cannot tell them apart.
TEST(GeometricConfidence, ExtentNormalisesByTheBoxAlongTheError) {
  const Eigen::Matrix2d c = DepthOnly(1.0);
  const double end_on = GeometricConfidence(c, Car(-kPi / 2), "extent");
  const double side_on = GeometricConfidence(c, Car(0.0), "extent");
  EXPECT_NEAR(end_on, 1.0 / (1.0 + 1.0 / 4.0), 1e-12);
  EXPECT_NEAR(side_on, 1.0 / (1.0 + 1.0 / 1.6), 1e-12);
  EXPECT_NEAR(GeometricConfidence(c, Car(-kPi / 2), "depth"), 0.5, 1e-12);
  EXPECT_NEAR(GeometricConfidence(c, Car(0.0), "depth"), 0.5, 1e-12);
  // A lateral (x) error is the other way round.
  Eigen::Matrix2d cx = Eigen::Matrix2d::Zero();
  cx(0, 0) = 1.0;
  EXPECT_NEAR(GeometricConfidence(cx, Car(0.0), "extent"), 1.0 / (1.0 + 1.0 / 4.0), 1e-12);
  EXPECT_NEAR(GeometricConfidence(cx, Car(-kPi / 2), "extent"), 1.0 / (1.0 + 1.0 / 1.6), 1e-12);
  // The depth score reads sigma_z only.
  EXPECT_DOUBLE_EQ(GeometricConfidence(cx, Car(0.0), "depth"), 1.0);
}

// A diagonal yaw mixes both axes: r^2 = var_along / l^2 + var_across / w^2
// with var_along = var_across = (sigma_x^2 + sigma_z^2) / 2 for an isotropic
// covariance rotated by 45 degrees, and a correlation changes it.
TEST(GeometricConfidence, RotatesTheCovarianceIntoTheBoxFrame) {
  Eigen::Matrix2d iso = Eigen::Matrix2d::Identity() * 0.25;
  const double r = std::sqrt(0.25 / 16.0 + 0.25 / (1.6 * 1.6));
  for (double yaw : {0.0, 0.3, kPi / 4, 2.0, -1.0}) {
    EXPECT_NEAR(GeometricConfidence(iso, Car(yaw), "extent"), 1.0 / (1.0 + r), 1e-12) << yaw;
  }
  // Error along the line x = -z: for yaw = pi/4 the length axis is (cos, -sin) = (1, -1)/sqrt(2).
  Eigen::Matrix2d line;
  line << 0.5, -0.5, -0.5, 0.5;  // unit variance along (1, -1)/sqrt(2), none across
  EXPECT_NEAR(GeometricConfidence(line, Car(kPi / 4), "extent"), 1.0 / (1.0 + 1.0 / 4.0), 1e-12);
  EXPECT_NEAR(GeometricConfidence(line, Car(-kPi / 4), "extent"), 1.0 / (1.0 + 1.0 / 1.6), 1e-12);
  // The 4x4 overload reads the (x, z) block of [x, y, z, yaw].
  Eigen::Matrix4d c4 = Eigen::Matrix4d::Identity() * 100.0;  // y and yaw variances are not read
  c4(0, 0) = 0.5, c4(0, 2) = c4(2, 0) = -0.5, c4(2, 2) = 0.5;
  c4(0, 1) = c4(1, 0) = 7.0;
  EXPECT_NEAR(GeometricConfidence(c4, Car(kPi / 4), "extent"), 1.0 / (1.0 + 1.0 / 4.0), 1e-12);
}

TEST(GeometricConfidence, BadCovariancesGiveZeroAndBadModesThrow) {
  Eigen::Matrix2d nan = Eigen::Matrix2d::Identity();
  nan(1, 1) = std::nan("");
  EXPECT_EQ(GeometricConfidence(nan, Car(0.0), "extent"), 0.0);
  EXPECT_EQ(GeometricConfidence(nan, Car(0.0), "depth"), 0.0);
  EXPECT_EQ(GeometricConfidence(Eigen::Matrix2d(-DepthOnly(1.0)), Car(0.0), "extent"), 0.0);
  EXPECT_EQ(GeometricConfidence(Eigen::Matrix2d(-DepthOnly(1.0)), Car(0.0), "depth"), 0.0);
  Box3d flat = Car(0.0);
  flat.dims.l = 0.0;
  EXPECT_EQ(GeometricConfidence(Eigen::Matrix2d(Eigen::Matrix2d::Zero()), flat, "extent"), 0.0);  // not 0/0
  flat = Car(0.0);
  flat.dims.w = std::nan("");
  EXPECT_EQ(GeometricConfidence(DepthOnly(1.0), flat, "extent"), 0.0);
  EXPECT_THROW(GeometricConfidence(DepthOnly(1.0), Car(0.0), "sigma"), std::invalid_argument);
  DetectorOptions o;
  EXPECT_EQ(o.geometric_confidence, "extent");
  EXPECT_NO_THROW(o.Check());
  o.geometric_confidence = "depth";
  EXPECT_NO_THROW(o.Check());
  o.geometric_confidence = "volume";
  EXPECT_THROW(o.Check(), std::invalid_argument);
}

}  // namespace
}  // namespace keylift::network
