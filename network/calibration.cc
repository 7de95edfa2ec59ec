#include "network/calibration.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <stdexcept>

#include <nlohmann/json.hpp>

#include "kitti/box_overlap.h"
#include "network/detector.h"
#include "util/json_file.h"

namespace keylift::network {
namespace {

// The median; the mean of the two middle values for an even count.
double Median(std::vector<double> values) {
  const size_t n = values.size();
  std::nth_element(values.begin(), values.begin() + n / 2, values.end());
  const double upper = values[n / 2];
  if (n % 2 == 1) return upper;
  return 0.5 * (upper + *std::max_element(values.begin(), values.begin() + n / 2));
}

// 1.4826 times the median absolute deviation: the standard deviation of a
// Gaussian, unmoved by a tail of gross errors (flipped or mismatched cars).
double RobustStd(const std::vector<double>& values) {
  const double m = Median(values);
  std::vector<double> deviations;
  deviations.reserve(values.size());
  for (double v : values) deviations.push_back(std::abs(v - m));
  return 1.4826 * Median(deviations);
}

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
                         {"keypoint_sigma_ratio", c.keypoint_sigma_ratio}})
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
    c.Check();
  } catch (const std::exception& e) {
    throw std::runtime_error(where + ": bad covariance calibration: " + e.what());
  }
  return c;
}

CalibrationAccumulator::CalibrationAccumulator(double visibility_threshold)
    : visibility_threshold_(visibility_threshold) {
  if (!(visibility_threshold > 0.0 && visibility_threshold < 1.0)) {
    throw std::invalid_argument("calibration: visibility_threshold = " + std::to_string(visibility_threshold) +
                                " (must be in (0, 1))");
  }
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
  std::stable_sort(order.begin(), order.end(),
                   [&](size_t a, size_t b) { return detections[a].score > detections[b].score; });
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
    log_ratio_[0].push_back(std::log(d.dims.h / truth.h));
    log_ratio_[1].push_back(std::log(d.dims.w / truth.w));
    log_ratio_[2].push_back(std::log(d.dims.l / truth.l));
    const kitti::KeypointLabel& label = keypoints[best];
    if (!label.labelled()) continue;
    std::vector<Eigen::Vector2d> errors;
    for (int j = 0; j < kNumKeypoints; ++j) {
      if (d.visibility[j] >= visibility_threshold_ && label.visible[j] && d.keypoint_sigma_px[j] > 0.0) {
        errors.push_back((d.keypoints[j] - label.uv_in_image[j]) / d.keypoint_sigma_px[j]);
      }
    }
    if (static_cast<int>(errors.size()) < kMinShiftKeypoints) continue;
    Eigen::Vector2d mean = Eigen::Vector2d::Zero();
    for (const Eigen::Vector2d& e : errors) mean += e;
    mean /= static_cast<double>(errors.size());
    for (int k = 0; k < 2; ++k) shift_[k].push_back(mean(k));
    for (const Eigen::Vector2d& e : errors) {
      for (int k = 0; k < 2; ++k) within_[k].push_back(e(k) - mean(k));
      squared_sum_ += 0.5 * e.squaredNorm();
      ++squared_count_;
    }
    counts_.push_back(static_cast<int>(errors.size()));
  }
}

CovarianceCalibration CalibrationAccumulator::Finish(const std::string& source) const {
  const int matched = matched_cars(), shifted = static_cast<int>(counts_.size());
  if (matched < kMinCars || shifted < kMinCars) {
    throw std::runtime_error("calibration needs >= " + std::to_string(kMinCars) + " detections matched to a " +
                             "labelled Car (2D IoU >= 0.5) with >= " + std::to_string(kMinShiftKeypoints) +
                             " shared visible keypoints; " + std::to_string(frames_) + " frames gave " +
                             std::to_string(matched) + " matched, " + std::to_string(shifted) + " with keypoints");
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
  std::vector<double> counts(counts_.begin(), counts_.end());
  // A deviation from the car's own mean has variance (n - 1) / n of the
  // error's, so the error's std over sqrt(n) is the deviations' over sqrt(n - 1).
  const double root_n = std::sqrt(Median(counts) - 1.0);
  for (int k = 0; k < 2; ++k) {
    // The per-car means also carry the independent errors' 1/sqrt(n) share,
    // which the keypoint sigmas already put in the covariance: only the rest
    // is shared.
    const double measured = RobustStd(shift_[k]);
    c.independent_shift(k) = RobustStd(within_[k]) / root_n;
    c.measured_shift(k) = measured;
    c.shift_sigmas(k) = std::sqrt(std::max(0.0, measured * measured - c.independent_shift(k) * c.independent_shift(k)));
  }
  c.keypoint_sigma_ratio = squared_sum_ / squared_count_;
  c.Check();
  return c;
}

}  // namespace keylift::network
