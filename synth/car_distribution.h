// CarDistribution: where cars stand, how they turn and how big they are in
// KITTI, as a compact table the scene generator samples from.
//
// The table is a set of histograms over the Car boxes of KITTI's train split
// (3DOP split, ImageSets/train.txt):
//   - bird's-eye location (x, z) in camera 0: 20 x 20 cells, x in [-25, 25) m
//     by 2.5 m, z in [0, 80) m by 4 m (boxes outside are left out);
//   - yaw (rotation_y): 24 bins of 15 deg over [-pi, pi), one histogram for
//     cars left of the camera (x < 0) and one for the right (x >= 0), because
//     oncoming and parked cars sit on different sides;
//   - dimensions: mean and standard deviation of h, w, l (metres);
//   - cars per frame: counts for 0..12 (12 = twelve or more).
// Sampling picks a cell by its count and a point uniformly inside it.
//
// Default() is the table fitted from the real labels, built in so that CI and
// users without KITTI get the same scenes; FitFromKitti() rebuilds it from a
// KITTI root, and tests/synth/car_distribution_test.cc checks that the two
// agree when KEYLIFT_DATA is set. `keylift synth --print-distribution
// --kitti-root DIR` prints the fitted table in the form used here.
#pragma once

#include <array>
#include <string>
#include <vector>

#include "solver/box3d.h"
#include "synth/random.h"

namespace keylift::synth {

struct CarSample {
  double x = 0.0;    // camera-0 x of the bottom centre, m
  double z = 0.0;    // camera-0 z of the bottom centre, m
  double yaw = 0.0;  // rotation_y, rad
  Dimensions dims;   // (h, w, l), m
};

class CarDistribution {
 public:
  static constexpr int kNumX = 20;
  static constexpr int kNumZ = 20;
  static constexpr double kMinX = -25.0;
  static constexpr double kCellX = 2.5;
  static constexpr double kMinZ = 0.0;
  static constexpr double kCellZ = 4.0;
  static constexpr int kNumYaw = 24;
  static constexpr int kMaxCarsPerFrame = 12;

  // The table fitted from KITTI's train split (see the file comment).
  static CarDistribution Default();

  // Fits the table from the Car boxes of each frame (one vector per frame).
  // Throws std::invalid_argument when there is no car at all.
  static CarDistribution Fit(const std::vector<std::vector<Box3d>>& cars_per_frame);

  // Reads <root>/ImageSets/train.txt and the matching
  // <root>/training/label_2/<id>.txt with the KITTI reader and fits the
  // table. Errors name the file and line.
  static CarDistribution FitFromKitti(const std::string& kitti_root);

  // One car; x, z inside the location grid, dims within 2 sigma of the mean
  // (and positive).
  CarSample Sample(Rng* rng) const;
  // Number of cars in a frame, 0..kMaxCarsPerFrame.
  int SampleCount(Rng* rng) const;

  // The table as C++ initialisers (the body of Default()).
  std::string ToCpp() const;

  // Histograms, row-major location[iz * kNumX + ix].
  std::array<int, kNumX * kNumZ> location{};
  std::array<int, kNumYaw> yaw_left{};   // x < 0
  std::array<int, kNumYaw> yaw_right{};  // x >= 0
  std::array<int, kMaxCarsPerFrame + 1> cars_per_frame{};
  Dimensions dims_mean;
  Dimensions dims_std;
};

}  // namespace keylift::synth
