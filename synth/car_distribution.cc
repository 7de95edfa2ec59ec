#include "synth/car_distribution.h"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <sstream>
#include <stdexcept>

#include "kitti/dataset.h"
#include "kitti/image_sets.h"
#include "kitti/label.h"
#include "solver/geometry.h"

namespace keylift::synth {
namespace {

constexpr double kYawBin = 2.0 * kPi / CarDistribution::kNumYaw;

int YawBin(double yaw) {
  const double wrapped = WrapAngle(yaw);  // (-pi, pi]
  int bin = static_cast<int>(std::floor((wrapped + kPi) / kYawBin));
  return std::clamp(bin, 0, CarDistribution::kNumYaw - 1);
}

template <size_t N>
std::vector<double> AsWeights(const std::array<int, N>& counts) {
  return std::vector<double>(counts.begin(), counts.end());
}

template <size_t N>
void PrintArray(std::ostringstream& out, const char* name, const std::array<int, N>& a,
                int per_line) {
  out << "  d." << name << " = {";
  for (size_t i = 0; i < N; ++i) {
    out << (i % per_line == 0 ? "\n      " : " ") << a[i] << (i + 1 < N ? "," : "");
  }
  out << "};\n";
}

double SampleDim(Rng* rng, double mean, double sigma) {
  const double v = mean + sigma * std::clamp(rng->Normal(), -2.0, 2.0);
  return std::max(v, 0.1);
}

}  // namespace

CarDistribution CarDistribution::Fit(const std::vector<std::vector<Box3d>>& cars_per_frame) {
  CarDistribution d;
  double sum[3] = {0, 0, 0};
  double sum_sq[3] = {0, 0, 0};
  long num_cars = 0;
  for (const std::vector<Box3d>& frame : cars_per_frame) {
    d.cars_per_frame[std::min<size_t>(frame.size(), kMaxCarsPerFrame)] += 1;
    for (const Box3d& box : frame) {
      const double dims[3] = {box.dims.h, box.dims.w, box.dims.l};
      for (int k = 0; k < 3; ++k) {
        sum[k] += dims[k];
        sum_sq[k] += dims[k] * dims[k];
      }
      ++num_cars;
      const double x = box.location_in_cam.x();
      const double z = box.location_in_cam.z();
      const int ix = static_cast<int>(std::floor((x - kMinX) / kCellX));
      const int iz = static_cast<int>(std::floor((z - kMinZ) / kCellZ));
      if (ix < 0 || ix >= kNumX || iz < 0 || iz >= kNumZ) continue;
      d.location[iz * kNumX + ix] += 1;
      (x < 0.0 ? d.yaw_left : d.yaw_right)[YawBin(box.yaw)] += 1;
    }
  }
  if (num_cars == 0) {
    throw std::invalid_argument("CarDistribution::Fit: no car boxes to fit");
  }
  double mean[3];
  double stdev[3];
  for (int k = 0; k < 3; ++k) {
    mean[k] = sum[k] / num_cars;
    stdev[k] = std::sqrt(std::max(0.0, sum_sq[k] / num_cars - mean[k] * mean[k]));
  }
  // Rounded to the millimetre, as printed by ToCpp(), so Default() equals a
  // fresh fit exactly.
  auto mm = [](double v) { return std::round(v * 1000.0) / 1000.0; };
  d.dims_mean = Dimensions{mm(mean[0]), mm(mean[1]), mm(mean[2])};
  d.dims_std = Dimensions{mm(stdev[0]), mm(stdev[1]), mm(stdev[2])};
  return d;
}

CarDistribution CarDistribution::FitFromKitti(const std::string& kitti_root) {
  const kitti::Dataset dataset(kitti_root);
  const std::vector<std::string> ids = kitti::ReadImageSet(dataset.ImageSetPath("train"));
  std::vector<std::vector<Box3d>> cars(ids.size());
  for (size_t i = 0; i < ids.size(); ++i) {
    for (const kitti::Object& object : kitti::ReadLabelFile(dataset.LabelPath(ids[i]))) {
      if (object.type == "Car") cars[i].push_back(object.box);
    }
  }
  return Fit(cars);
}

CarSample CarDistribution::Sample(Rng* rng) const {
  const int cell = rng->Categorical(AsWeights(location));
  const int ix = cell % kNumX;
  const int iz = cell / kNumX;
  CarSample s;
  s.x = kMinX + (ix + rng->Uniform()) * kCellX;
  s.z = kMinZ + (iz + rng->Uniform()) * kCellZ;
  const auto& yaw_hist = s.x < 0.0 ? yaw_left : yaw_right;
  const int bin = rng->Categorical(AsWeights(yaw_hist));
  s.yaw = WrapAngle(-kPi + (bin + rng->Uniform()) * kYawBin);
  s.dims.h = SampleDim(rng, dims_mean.h, dims_std.h);
  s.dims.w = SampleDim(rng, dims_mean.w, dims_std.w);
  s.dims.l = SampleDim(rng, dims_mean.l, dims_std.l);
  return s;
}

int CarDistribution::SampleCount(Rng* rng) const {
  return rng->Categorical(AsWeights(cars_per_frame));
}

std::string CarDistribution::ToCpp() const {
  std::ostringstream out;
  PrintArray(out, "location", location, kNumX);
  PrintArray(out, "yaw_left", yaw_left, 12);
  PrintArray(out, "yaw_right", yaw_right, 12);
  PrintArray(out, "cars_per_frame", cars_per_frame, 13);
  out << std::fixed << std::setprecision(3);
  out << "  d.dims_mean = Dimensions{" << dims_mean.h << ", " << dims_mean.w << ", "
      << dims_mean.l << "};\n";
  out << "  d.dims_std = Dimensions{" << dims_std.h << ", " << dims_std.w << ", "
      << dims_std.l << "};\n";
  return out.str();
}

}  // namespace keylift::synth
