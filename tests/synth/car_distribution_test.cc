#include "synth/car_distribution.h"

#include <cmath>
#include <cstdlib>
#include <string>

#include <gtest/gtest.h>

#include "solver/geometry.h"
#include "synth/random.h"

namespace keylift::synth {
namespace {

Box3d BoxAt(double x, double z, double yaw, Dimensions dims) {
  Box3d box;
  box.location_in_cam = Eigen::Vector3d(x, 1.65, z);
  box.yaw = yaw;
  box.dims = dims;
  return box;
}

TEST(CarDistribution, FitCountsEachBoxInItsCells) {
  const Dimensions a{1.5, 1.6, 4.0};
  const Dimensions b{1.7, 1.8, 4.4};
  // Frame 0: two cars; frame 1: none; frame 2: one car outside the grid.
  const std::vector<std::vector<Box3d>> frames = {
      {BoxAt(-1.0, 10.0, -0.5 * kPi, a), BoxAt(3.0, 21.0, 0.1, b)},
      {},
      {BoxAt(40.0, 10.0, 0.0, a)}};
  const CarDistribution d = CarDistribution::Fit(frames);
  EXPECT_EQ(d.cars_per_frame[0], 1);
  EXPECT_EQ(d.cars_per_frame[1], 1);
  EXPECT_EQ(d.cars_per_frame[2], 1);
  // x = -1 -> column 9 ((-1 + 25) / 2.5 = 9.6), z = 10 -> row 2.
  EXPECT_EQ(d.location[2 * CarDistribution::kNumX + 9], 1);
  // x = 3 -> column 11, z = 21 -> row 5.
  EXPECT_EQ(d.location[5 * CarDistribution::kNumX + 11], 1);
  int total = 0;
  for (int c : d.location) total += c;
  EXPECT_EQ(total, 2);  // the car at x = 40 is outside the grid
  // yaw -pi/2 -> bin 6 of [-pi, pi) by 15 deg, left side; 0.1 -> bin 12, right.
  EXPECT_EQ(d.yaw_left[6], 1);
  EXPECT_EQ(d.yaw_right[12], 1);
  // Dimension statistics use all three cars.
  EXPECT_NEAR(d.dims_mean.h, (1.5 + 1.7 + 1.5) / 3.0, 1e-3);
  EXPECT_NEAR(d.dims_mean.l, (4.0 + 4.4 + 4.0) / 3.0, 1e-3);
  const double mean_w = (1.6 + 1.8 + 1.6) / 3.0;
  const double var_w =
      (2 * (1.6 - mean_w) * (1.6 - mean_w) + (1.8 - mean_w) * (1.8 - mean_w)) / 3.0;
  EXPECT_NEAR(d.dims_std.w, std::sqrt(var_w), 1e-3);
}

TEST(CarDistribution, FitRejectsFramesWithoutCars) {
  EXPECT_THROW(CarDistribution::Fit({{}, {}}), std::invalid_argument);
}

TEST(CarDistribution, SamplesStayInsideTheTableAndAreDeterministic) {
  const CarDistribution d = CarDistribution::Default();
  Rng rng(5);
  Rng again(5);
  double sum_z = 0.0;
  const int n = 4000;
  for (int i = 0; i < n; ++i) {
    const CarSample s = d.Sample(&rng);
    const CarSample t = d.Sample(&again);
    ASSERT_EQ(s.x, t.x);
    ASSERT_EQ(s.yaw, t.yaw);
    ASSERT_GE(s.x, CarDistribution::kMinX);
    ASSERT_LT(s.x, CarDistribution::kMinX + CarDistribution::kNumX * CarDistribution::kCellX);
    ASSERT_GE(s.z, 0.0);
    ASSERT_LT(s.z, CarDistribution::kNumZ * CarDistribution::kCellZ);
    ASSERT_GT(s.yaw, -kPi - 1e-12);
    ASSERT_LE(s.yaw, kPi);
    ASSERT_TRUE(s.dims.IsValid());
    ASSERT_LE(std::abs(s.dims.l - d.dims_mean.l), 2.0 * d.dims_std.l + 1e-9);
    // No sampled cell is empty in the table.
    const int ix = static_cast<int>((s.x - CarDistribution::kMinX) / CarDistribution::kCellX);
    const int iz = static_cast<int>(s.z / CarDistribution::kCellZ);
    ASSERT_GT(d.location[iz * CarDistribution::kNumX + ix], 0);
    sum_z += s.z;
    const int count = d.SampleCount(&rng);
    ASSERT_EQ(count, d.SampleCount(&again));
    ASSERT_GE(count, 0);
    ASSERT_LE(count, CarDistribution::kMaxCarsPerFrame);
  }
  // The mean depth of the table's cars (histogram mean, cell centres):
  double table_sum = 0.0;
  int table_n = 0;
  for (int iz = 0; iz < CarDistribution::kNumZ; ++iz) {
    for (int ix = 0; ix < CarDistribution::kNumX; ++ix) {
      const int c = d.location[iz * CarDistribution::kNumX + ix];
      table_sum += c * (iz + 0.5) * CarDistribution::kCellZ;
      table_n += c;
    }
  }
  EXPECT_NEAR(sum_z / n, table_sum / table_n, 1.0);
}

TEST(CarDistribution, DefaultEqualsTheFitOfKittiTrain) {
  const char* data = std::getenv("KEYLIFT_DATA");
  if (data == nullptr) GTEST_SKIP() << "KEYLIFT_DATA is not set: no KITTI labels to refit";
  const CarDistribution fitted = CarDistribution::FitFromKitti(std::string(data) + "/kitti");
  const CarDistribution builtin = CarDistribution::Default();
  EXPECT_EQ(fitted.location, builtin.location);
  EXPECT_EQ(fitted.yaw_left, builtin.yaw_left);
  EXPECT_EQ(fitted.yaw_right, builtin.yaw_right);
  EXPECT_EQ(fitted.cars_per_frame, builtin.cars_per_frame);
  EXPECT_EQ(fitted.ToCpp(), builtin.ToCpp());
}

TEST(CarDistribution, FitFromKittiNamesAMissingFolder) {
  try {
    CarDistribution::FitFromKitti("/nonexistent/kitti");
    FAIL() << "expected an exception";
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/kitti"), std::string::npos) << e.what();
  }
}

TEST(Rng, FrameSeedsDifferAndUniformStaysInRange) {
  EXPECT_NE(FrameSeed(1, 0), FrameSeed(1, 1));
  EXPECT_NE(FrameSeed(1, 0), FrameSeed(2, 0));
  EXPECT_EQ(FrameSeed(7, 3), FrameSeed(7, 3));
  Rng rng(3);
  double sum = 0.0, sum_sq = 0.0;
  for (int i = 0; i < 20000; ++i) {
    const double u = rng.Uniform();
    ASSERT_GE(u, 0.0);
    ASSERT_LT(u, 1.0);
    const double g = rng.Normal();
    sum += g;
    sum_sq += g * g;
    const int k = rng.UniformInt(-2, 3);
    ASSERT_GE(k, -2);
    ASSERT_LE(k, 3);
  }
  EXPECT_NEAR(sum / 20000, 0.0, 0.03);
  EXPECT_NEAR(sum_sq / 20000, 1.0, 0.05);
  EXPECT_EQ(rng.Categorical({0.0, 0.0, 2.0}), 2);
}

}  // namespace
}  // namespace keylift::synth
