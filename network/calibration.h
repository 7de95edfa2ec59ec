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
// decreasing class score each take the still unmatched ground-truth Car of highest
// 2D IoU >= 0.5. For each matched car:
// - dims: log(predicted / true) of h, w, l; dims_sigmas is its robust
//   standard deviation (1.4826 MAD) over the cars;
// - shared shift: the detector adds a shift of shift_sigmas * m pixels shared
//   by all of an object's keypoints, m the median predicted sigma of the
//   keypoints its geometry uses (Detection::keypoint_used: visible, and not
//   next to a cut side). So per car, over those of them visible in the label
//   too (at least kMinShiftKeypoints), the inverse-variance weighted mean pixel error,
//   over m, in u and in v; measured_shift is its robust standard deviation
//   over the cars. Independent errors alone give that mean a variance of
//   s^2 / (m^2 sum_j 1/sigma_j^2), s^2 the sigmas' scale measured from the
//   spread about each car's own mean (keypoint_sigma_ratio); its mean over
//   the cars is independent_shift^2, and the keypoint sigmas already put it
//   in the covariance, so the shared part is
//   shift_sigmas = sqrt(max(0, measured_shift^2 - independent_shift^2)).
// - orientation: z = |wrap(alpha_hat - alpha)| / sigma of the orientation
//   head's circular mean and spread (OrientationPrior::FromBins, before any
//   calibration), over the cars whose error is below 90 degrees (front/back
//   flips are a mode of their own); orientation_sigma_scale = the root mean
//   square of z (1 when the spread is a calibrated sigma). The detector
//   multiplies each spread by it.
// Cars whose predicted dims are not finite and positive are skipped.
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
  // The scale of the predicted sigmas: the mean over u and v of
  // sum (error - car's mean)^2 / sigma^2 over (n - 1) per car, 1 when they are
  // calibrated (the shared shift does not enter it; above 1: too narrow).
  double keypoint_sigma_ratio = 0.0;
  // -> DetectorOptions::orientation_sigma_scale (see the file comment); 1
  // for a calibration written before it was measured.
  double orientation_sigma_scale = 1.0;
  void Check() const;  // finite, sigmas >= 0; throws std::invalid_argument
};

// The JSON stored in model files:
// {"dims_sigmas": [h, w, l], "shift_sigmas": [u, v], "source": ..., "frames": ...,
//  "matched_cars": ..., "shift_cars": ..., "dims_log_bias": [...],
//  "measured_shift": [...], "independent_shift": [...], "keypoint_sigma_ratio": ...,
//  "orientation_sigma_scale": ...} (the last optional, 1 when absent).
// FromJson throws std::runtime_error("where: bad covariance calibration: ...").
std::string CalibrationToJson(const CovarianceCalibration& calibration);
CovarianceCalibration CalibrationFromJson(const std::string& text, const std::string& where);

class CalibrationAccumulator {
 public:
  static constexpr int kMinShiftKeypoints = 4;
  // Finish() refuses fewer cars than this (matched, and with a shift): a
  // robust standard deviation of fewer is mostly noise.
  static constexpr int kMinCars = 10;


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
  int frames_ = 0;
  std::vector<double> log_ratio_[3];
  std::vector<double> shift_[2];            // per car: normalised mean error
  std::vector<double> inverse_information_; // per car: 1 / (m^2 sum 1/sigma_j^2)
  std::vector<double> orientation_z_;       // per car: |alpha error| / sigma
  double chi2_[2] = {0.0, 0.0};             // spread about each car's mean
  int dof_ = 0;
  int skipped_ = 0;
};

}  // namespace keylift::network
