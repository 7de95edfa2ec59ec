// Validate: a model's quick evaluation on a KITTI-layout root (2D and 3D AP,
// keypoint error, the covariance calibration), as the trainer runs it after
// each checkpoint. It runs the Detector and kitti/'s official evaluation;
// the detector itself knows no evaluation.
#pragma once

#include <optional>
#include <string>

#include "network/calibration.h"
#include "network/detector.h"

namespace keylift::network {

// Quick validation on a KITTI-layout root with keypoints_2 (training/).
struct ValidationResult {
  int frames = 0;
  double ap2d_moderate_r40 = 0.0;         // Car, IoU 0.7
  double ap3d_moderate_r40_iou05 = 0.0;   // Car, lifted boxes
  double ap3d_moderate_r40_iou07 = 0.0;
  double mean_keypoint_error_px = 0.0;    // visible keypoints of matched cars (IoU >= 0.5)
  // The covariance calibration measured on the same detections (as keylift
  // calibrate would), or why there is none (too few cars matched).
  std::optional<CovarianceCalibration> calibration;
  std::string calibration_error;
};
ValidationResult Validate(const std::string& model_path,
                          const std::string& root,
                          const std::string& split,
                          int max_frames,
                          const DetectorOptions& options);

}  // namespace keylift::network
