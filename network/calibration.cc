#include "network/calibration.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <stdexcept>

#include <nlohmann/json.hpp>

#include "kitti/box_overlap.h"
#include "network/detector.h"
#include "solver/geometry.h"
#include "util/json_file.h"
#include "util/statistics.h"

namespace keylift::network {
namespace {

using keylift::util::Median;
using keylift::util::RobustStd;

double Mean(const std::vector<double>& values) {
  return std::accumulate(values.begin(), values.end(), 0.0) / static_cast<double>(values.size());
}

bool IsCar(const kitti::Object& o) {
  std::string type = o.type;
  std::transform(type.begin(), type.end(), type.begin(), [](unsigned char c) { return std::tolower(c); });
  return type == "car";
}

template <int N>
nlohmann::json Array(const Eigen::Matrix<double, N, 1>& v) {
  nlohmann::json a = nlohmann::json::array();
  for (int i = 0; i < N; ++i) a.push_back(v(i));
  return a;
}

template <int N>
Eigen::Matrix<double, N, 1> FromArray(const nlohmann::json& root, const char* key) {
  const nlohmann::json& a = root.at(key);
  if (!a.is_array() || a.size() != N) {
    throw std::runtime_error(std::string(key) + " must be an array of " + std::to_string(N) + " numbers, got " +
                             util::JsonExcerpt(a));
  }
  Eigen::Matrix<double, N, 1> v;
  for (int i = 0; i < N; ++i) v(i) = a[i].get<double>();
  return v;
}

}  // namespace

void CovarianceCalibration::Check() const {
  auto fail = [](const std::string& what) { throw std::invalid_argument("covariance calibration: " + what); };
  if (!(dims_sigmas.allFinite() && (dims_sigmas.array() >= 0.0).all())) {
    fail("dims_sigmas must be finite and >= 0");
  }
  if (!(shift_sigmas.allFinite() && (shift_sigmas.array() >= 0.0).all())) {
    fail("shift_sigmas must be finite and >= 0");
  }
  if (!dims_log_bias.allFinite() || !measured_shift.allFinite() || !independent_shift.allFinite() || !std::isfinite(keypoint_sigma_ratio)) {
    fail("dims_log_bias, independent_shift and keypoint_sigma_ratio must be finite");
  }
  if (!(orientation_sigma_scale > 0.0) || !std::isfinite(orientation_sigma_scale)) {
    fail("orientation_sigma_scale must be finite and > 0");
  }
  if (frames < 0 || matched_cars < 0 || shift_cars < 0 || shift_cars > matched_cars) {
    fail("counts must be >= 0, with shift_cars <= matched_cars");
  }
}

std::string CalibrationToJson(const CovarianceCalibration& c) {
  return nlohmann::json({{"dims_sigmas", Array<3>(c.dims_sigmas)},
                         {"shift_sigmas", Array<2>(c.shift_sigmas)},
                         {"source", c.source},
                         {"frames", c.frames},
                         {"matched_cars", c.matched_cars},
                         {"shift_cars", c.shift_cars},
                         {"dims_log_bias", Array<3>(c.dims_log_bias)},
                         {"measured_shift", Array<2>(c.measured_shift)},
                         {"independent_shift", Array<2>(c.independent_shift)},
                         {"keypoint_sigma_ratio", c.keypoint_sigma_ratio},
                         {"orientation_sigma_scale", c.orientation_sigma_scale}})
      .dump();
}

CovarianceCalibration CalibrationFromJson(const std::string& text, const std::string& where) {
  CovarianceCalibration c;
  try {
    const nlohmann::json root = util::ParseJsonText(text, where);
    if (!root.is_object()) throw std::runtime_error("not a JSON object");
    c.dims_sigmas = FromArray<3>(root, "dims_sigmas");
    c.shift_sigmas = FromArray<2>(root, "shift_sigmas");
    c.source = root.at("source").get<std::string>();
    c.frames = root.at("frames").get<int>();
    c.matched_cars = root.at("matched_cars").get<int>();
    c.shift_cars = root.at("shift_cars").get<int>();
    c.dims_log_bias = FromArray<3>(root, "dims_log_bias");
    c.measured_shift = FromArray<2>(root, "measured_shift");
    c.independent_shift = FromArray<2>(root, "independent_shift");
    c.keypoint_sigma_ratio = root.at("keypoint_sigma_ratio").get<double>();
    if (root.contains("orientation_sigma_scale")) {
      c.orientation_sigma_scale = root.at("orientation_sigma_scale").get<double>();
    }
    c.Check();
  } catch (const std::exception& e) {
    throw std::runtime_error(where + ": bad covariance calibration: " + e.what());
  }
  return c;
}


void CalibrationAccumulator::Add(const std::vector<Detection>& detections,
                                 const std::vector<kitti::Object>& ground_truth,
                                 const std::vector<kitti::KeypointLabel>& keypoints) {
  if (keypoints.size() != ground_truth.size()) {
    throw std::invalid_argument("calibration: " + std::to_string(keypoints.size()) + " keypoint labels for " +
                                std::to_string(ground_truth.size()) + " objects");
  }
  ++frames_;
  std::vector<size_t> order(detections.size());
  std::iota(order.begin(), order.end(), 0);
  // By class score: the ranking score reads the dims sigma that this
  // calibration estimates, and the matching must not depend on it.
  std::stable_sort(order.begin(), order.end(),
                   [&](size_t a, size_t b) { return detections[a].class_score > detections[b].class_score; });
  std::vector<bool> used(ground_truth.size(), false);
  for (size_t i : order) {
    const Detection& d = detections[i];
    int best = -1;
    double best_iou = 0.5;
    for (size_t g = 0; g < ground_truth.size(); ++g) {
      const Dimensions& dims = ground_truth[g].box.dims;
      if (used[g] || !IsCar(ground_truth[g]) || !(dims.h > 0 && dims.w > 0 && dims.l > 0)) continue;
      const double iou = kitti::ImageBoxOverlap(d.box2d, ground_truth[g].box2d);
      if (iou >= best_iou) {
        best = static_cast<int>(g);
        best_iou = iou;
      }
    }
    if (best < 0) continue;
    used[best] = true;
    const Dimensions& truth = ground_truth[best].box.dims;
    const Eigen::Vector3d log_ratio(std::log(d.dims.h / truth.h), std::log(d.dims.w / truth.w),
                                    std::log(d.dims.l / truth.l));
    if (!log_ratio.allFinite()) {  // a detection with non-finite or non-positive dims
      ++skipped_;
      continue;
    }
    for (int k = 0; k < 3; ++k) log_ratio_[k].push_back(log_ratio(k));
    // Front/back flips (errors beyond 90 degrees) are a mode of their own that
    // a Gaussian spread does not describe; they are left out.
    const double alpha_error = std::abs(WrapAngle(d.orientation.alpha - ground_truth[best].alpha));
    if (d.orientation.sigma > 0.0 && alpha_error < 0.5 * kPi) {
      orientation_z_.push_back(alpha_error / d.orientation.sigma);
    }
    const kitti::KeypointLabel& label = keypoints[best];
    if (!label.labelled()) continue;
    // The detector's shift is keypoint_shift_sigma_px = shift_sigmas * the
    // median predicted sigma of the object's visible keypoints, the same
    // pixels for all of them; estimate it as such: the inverse-variance
    // weighted mean pixel error over the keypoints visible in both, over
    // that median.
    std::vector<double> visible_sigmas;
    std::vector<std::pair<Eigen::Vector2d, double>> errors;  // (pixels, sigma)
    for (int j = 0; j < kNumKeypoints; ++j) {
      const double sigma = d.keypoint_sigma_px[j];
      if (!d.keypoint_used[j] || !(sigma > 0.0 && std::isfinite(sigma))) continue;
      visible_sigmas.push_back(sigma);
      const Eigen::Vector2d e = d.keypoints[j] - label.uv_in_image[j];
      if (label.visible[j] && e.allFinite()) errors.push_back({e, sigma});
    }
    if (static_cast<int>(errors.size()) < kMinShiftKeypoints) continue;
    const double median_sigma = Median(visible_sigmas);
    double information = 0.0;  // sum of 1 / sigma_j^2
    Eigen::Vector2d mean = Eigen::Vector2d::Zero();
    for (const auto& [e, sigma] : errors) {
      information += 1.0 / (sigma * sigma);
      mean += e / (sigma * sigma);
    }
    mean /= information;
    for (int k = 0; k < 2; ++k) shift_[k].push_back(mean(k) / median_sigma);
    for (const auto& [e, sigma] : errors) {
      for (int k = 0; k < 2; ++k) chi2_[k] += std::pow((e(k) - mean(k)) / sigma, 2);
    }
    dof_ += static_cast<int>(errors.size()) - 1;
    // Independent errors of unit scale give the normalised mean a variance
    // of 1 / (information * median_sigma^2).
    inverse_information_.push_back(1.0 / (information * median_sigma * median_sigma));
  }
}

CovarianceCalibration CalibrationAccumulator::Finish(const std::string& source) const {
  const int matched = matched_cars(), shifted = static_cast<int>(inverse_information_.size());
  if (matched < kMinCars || shifted < kMinCars) {
    throw std::runtime_error("calibration needs >= " + std::to_string(kMinCars) + " detections matched to a " +
                             "labelled Car (2D IoU >= 0.5) with >= " + std::to_string(kMinShiftKeypoints) +
                             " shared visible keypoints; " + std::to_string(frames_) + " frames gave " +
                             std::to_string(matched) + " matched, " + std::to_string(shifted) + " with keypoints" +
                             (skipped_ > 0 ? ", " + std::to_string(skipped_) + " skipped (non-finite dims)" : ""));
  }
  CovarianceCalibration c;
  c.source = source;
  c.frames = frames_;
  c.matched_cars = matched;
  c.shift_cars = shifted;
  for (int k = 0; k < 3; ++k) {
    c.dims_sigmas(k) = RobustStd(log_ratio_[k]);
    c.dims_log_bias(k) = Mean(log_ratio_[k]);
  }
  // The predicted sigmas' scale, from the spread about each car's own mean
  // (chi-square with n - 1 degrees of freedom per car and axis): the shared
  // shift does not enter it.
  const Eigen::Vector2d scale2(chi2_[0] / dof_, chi2_[1] / dof_);
  const double mean_inverse_information = Mean(inverse_information_);
  for (int k = 0; k < 2; ++k) {
    // The per-car means also carry the independent errors' share, which the
    // keypoint sigmas already put in the covariance: only the rest is shared.
    const double measured = RobustStd(shift_[k]);
    c.independent_shift(k) = std::sqrt(scale2(k) * mean_inverse_information);
    c.measured_shift(k) = measured;
    c.shift_sigmas(k) = std::sqrt(std::max(0.0, measured * measured - c.independent_shift(k) * c.independent_shift(k)));
  }
  c.keypoint_sigma_ratio = 0.5 * (scale2(0) + scale2(1));
  // The root mean square of z: the spread a Gaussian needs for the errors'
  // second moment, which the covariance reports. A scale of 0 (every alpha
  // exact) is floored so that the detector's sigmas stay positive.
  if (static_cast<int>(orientation_z_.size()) >= kMinCars) {
    double sum = 0.0;
    for (double z : orientation_z_) sum += z * z;
    c.orientation_sigma_scale = std::max(std::sqrt(sum / orientation_z_.size()), 1e-3);
  }
  c.Check();
  return c;
}

}  // namespace keylift::network
