// keylift::network::CovarianceCalibration: the errors of a trained network
// that its per-keypoint sigmas do not describe, measured on labelled frames
// and stored in the model file (network/model_file.h), so that the detector's
// covariance (RefineOptions::Covariance's nuisances) is that model's own.
//
//   keylift calibrate --model m.pt --kitti-root data/val --out m_calibrated.pt
//
// or in code:
//
//   CalibrationAccumulator acc;
//   for (each labelled frame) acc.Add(detector.Detect(image, camera), labels, keypoint_labels);
//   CovarianceCalibration c = acc.Finish("data/val");   // throws when too few cars matched
//
// Matching (as scripts' and keylift eval's pose errors): detections in
// decreasing score each take the still unmatched ground-truth Car of highest
// 2D IoU >= 0.5. For each matched car:
// - dims: log(predicted / true) of h, w, l; dims_sigmas is its robust
//   standard deviation (1.4826 MAD) over the cars;
// - shared shift: over the keypoints visible in both the prediction
//   (visibility >= visibility_threshold) and the label (at least
//   kMinShiftKeypoints of them), the mean of (predicted - true) / predicted
//   sigma in u and in v; shift_sigmas is the robust standard deviation of
//   those means over the cars (measured_shift). Independent keypoint errors
//   alone would give about 1/sqrt(n - 1) of the spread about each car's
//   mean (independent_shift, n the median count), and the keypoint sigmas already
//   put those in the covariance, so the shared part is
//   shift_sigmas = sqrt(max(0, measured_shift^2 - independent_shift^2)).
// Use frames the model was not trained on, and not the frames you report on.
// No torch in this header.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "kitti/keypoint_label.h"
#include "kitti/label.h"

namespace keylift::network {

struct Detection;

struct CovarianceCalibration {
  // -> DetectorOptions::covariance_dims_sigmas (relative, h, w, l).
  Eigen::Vector3d dims_sigmas = Eigen::Vector3d::Zero();
  // -> DetectorOptions::covariance_shift_sigmas (u, v, in units of an
  // object's median predicted keypoint sigma).
  Eigen::Vector2d shift_sigmas = Eigen::Vector2d::Zero();
  // What it was measured on, for the reader.
  std::string source;        // free text: the frames (root, split)
  int frames = 0;
  int matched_cars = 0;      // detections matched to a labelled Car
  int shift_cars = 0;        // of those, with >= kMinShiftKeypoints shared visible keypoints
  Eigen::Vector3d dims_log_bias = Eigen::Vector3d::Zero();      // mean log(predicted / true)
  Eigen::Vector2d measured_shift = Eigen::Vector2d::Zero();     // see the file comment
  Eigen::Vector2d independent_shift = Eigen::Vector2d::Zero();
  // Mean of |error|^2 / (2 sigma^2) over the shared visible keypoints: 1 when
  // the predicted sigmas are calibrated (a 2D Gaussian's expectation).
  double keypoint_sigma_ratio = 0.0;
  void Check() const;  // finite, sigmas >= 0; throws std::invalid_argument
};

// The JSON stored in model files:
// {"dims_sigmas": [h, w, l], "shift_sigmas": [u, v], "source": ..., "frames": ...,
//  "matched_cars": ..., "shift_cars": ..., "dims_log_bias": [...],
//  "measured_shift": [...], "independent_shift": [...], "keypoint_sigma_ratio": ...}.
// FromJson throws std::runtime_error("where: bad covariance calibration: ...").
std::string CalibrationToJson(const CovarianceCalibration& calibration);
CovarianceCalibration CalibrationFromJson(const std::string& text, const std::string& where);

class CalibrationAccumulator {
 public:
  static constexpr int kMinShiftKeypoints = 4;
  // Finish() refuses fewer cars than this (matched, and with a shift): a
  // robust standard deviation of fewer is mostly noise.
  static constexpr int kMinCars = 10;

  explicit CalibrationAccumulator(double visibility_threshold = 0.5);

  // One frame: the detector's output and the frame's label_2 objects with
  // their keypoints_2 labels (one per object, same order; throws
  // std::invalid_argument when the counts differ).
  void Add(const std::vector<Detection>& detections,
           const std::vector<kitti::Object>& ground_truth,
           const std::vector<kitti::KeypointLabel>& keypoints);

  int frames() const { return frames_; }
  int matched_cars() const { return static_cast<int>(log_ratio_[0].size()); }

  // Throws std::runtime_error naming the counts when fewer than kMinCars
  // matched (or had a shift).
  CovarianceCalibration Finish(const std::string& source) const;

 private:
  double visibility_threshold_;
  int frames_ = 0;
  std::vector<double> log_ratio_[3];
  std::vector<double> shift_[2];
  std::vector<double> within_[2];
  std::vector<int> counts_;
  double squared_sum_ = 0.0;
  int squared_count_ = 0;
};

}  // namespace keylift::network
