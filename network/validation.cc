#include "network/validation.h"

#include <vector>

#include <opencv2/imgcodecs.hpp>

#include "kitti/box_overlap.h"
#include "kitti/dataset.h"
#include "kitti/evaluation.h"
#include "kitti/image_sets.h"
#include "kitti/keypoint_label.h"
#include "network/data.h"

namespace keylift::network {

ValidationResult Validate(const std::string& model_path,
                          const std::string& root,
                          const std::string& split,
                          int max_frames,
                          const DetectorOptions& options) {
  // The calibration below measures the orientation heads' own spreads.
  DetectorOptions raw = options;
  raw.orientation_sigma_scale = 1.0;
  const Detector detector(model_path, raw);
  const kitti::Dataset dataset(root);
  std::vector<std::string> ids =
      split.empty() ? dataset.IdsIn("label_2") : kitti::ReadImageSet(dataset.ImageSetPath(split));
  if (max_frames > 0 && static_cast<int>(ids.size()) > max_frames) ids.resize(max_frames);
  std::vector<kitti::EvalFrame> frames;
  CalibrationAccumulator calibration;
  double error_sum = 0.0;
  int64_t error_count = 0;
  for (const std::string& id : ids) {
    const LabelledFrame labelled = ReadLabelledFrame(dataset, id, cv::IMREAD_UNCHANGED, false);
    kitti::EvalFrame frame;
    frame.id = id;
    frame.ground_truth = labelled.labels;
    const std::vector<Detection> detections = detector.Detect(labelled.image, labelled.calib.camera2());
    for (const Detection& d : detections) frame.detections.push_back(d.ToKittiObject());
    if (labelled.has_keypoints) {
      const std::vector<kitti::KeypointLabel>& labels = labelled.keypoints;
      calibration.Add(detections, frame.ground_truth, labels);
      for (size_t g = 0; g < labels.size(); ++g) {
        if (!labels[g].labelled()) continue;
        // The best-overlapping detection, if IoU >= 0.5.
        const Eigen::Vector4d& gt = frame.ground_truth[g].box2d;
        double best = 0.5;
        const Detection* match = nullptr;
        for (const Detection& d : detections) {
          const double iou = kitti::ImageBoxOverlap(gt, d.box2d);
          if (iou >= best) {
            best = iou;
            match = &d;
          }
        }
        if (match == nullptr) continue;
        for (int j = 0; j < kNumKeypoints; ++j) {
          if (!labels[g].visible[j]) continue;
          error_sum += (match->keypoints[j] - labels[g].uv_in_image[j]).norm();
          ++error_count;
        }
      }
    }
    frames.push_back(std::move(frame));
  }
  const std::vector<kitti::EvaluationResult> results = kitti::EvaluateSets(
      frames, {kitti::OverlapThresholds::Strict(), kitti::OverlapThresholds::Loose()}, options.threads);
  ValidationResult v;
  v.frames = static_cast<int>(frames.size());
  const int moderate = static_cast<int>(kitti::Difficulty::kModerate);
  v.ap2d_moderate_r40 = results[0].Get(kitti::EvalClass::kCar, kitti::EvalMetric::kImage).curves[moderate].ApR40();
  v.ap3d_moderate_r40_iou07 = results[0].Get(kitti::EvalClass::kCar, kitti::EvalMetric::k3d).curves[moderate].ApR40();
  v.ap3d_moderate_r40_iou05 = results[1].Get(kitti::EvalClass::kCar, kitti::EvalMetric::k3d).curves[moderate].ApR40();
  v.mean_keypoint_error_px = error_count > 0 ? error_sum / error_count : 0.0;
  try {
    v.calibration = calibration.Finish(root + (split.empty() ? "" : " split " + split) + ", " +
                                       std::to_string(calibration.frames()) + " frames");
  } catch (const std::exception& e) {  // too few cars; never a reason to stop training
    v.calibration_error = e.what();
  }
  return v;
}

}  // namespace keylift::network
