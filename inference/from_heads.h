// FromHeads: the inference stages (inference/stages.h) over one frame's
// detections, in order: select keypoints -> lift -> refine -> frame ground
// -> score. No torch: network/'s Detector decodes its tensors into
// DetectionHeads and calls this; a test calls it with heads made from known
// boxes.
//
//   const Camera camera = calib.camera2().WithImageSize(image.cols, image.rows);
//   for (const DetectedObject& car : FromHeads(heads, templates, camera, InferenceOptions())) {
//     if (car.has_box3d()) use(car.box(), car.score);
//   }
#pragma once

#include <optional>
#include <vector>

#include "inference/detection_heads.h"
#include "inference/inference_options.h"
#include "inference/stages.h"

namespace keylift::inference {

// One detection through every stage: each stage's result as it returned it.
struct DetectedObject {
  DetectionHeads heads;
  SelectedObservation selected;
  LiftedObject lifted;
  std::optional<RefinedObject> refined;    // with options.refine and a lifted box
  std::optional<GroundCorrection> ground;  // the frame ground corrected this car
  double geometric_confidence = 0.0;       // of the reported box (0: none)
  double score = 0.0;                      // options.score_mode

  bool has_box3d() const { return lifted.has_box3d; }
  bool is_refined() const { return refined && refined->refined; }
  // The reported box: the ground-corrected one, else the refined one, else the lift's.
  const Box3d& box() const;
  // The reported box's covariance of [x, y, z, yaw], when it has one: the
  // ground-corrected one, else the refined one (widened), else without
  // refine the fitted lift's (widened).
  std::optional<Eigen::Matrix4d> covariance(const InferenceOptions& options) const;
};

// Wall time of the stages, milliseconds (summed over the detections).
struct InferenceTimings {
  double lift_ms = 0;    // LiftObject (SelectKeypoints, like the decoding, is not timed)
  double refine_ms = 0;  // RefineObject + GroundFrame
};

// heads of one image, camera with that image's size; templates[c] is class
// c's (DetectionHeads::class_probs index). Heads below options.score_threshold
// are dropped; the others come back in their order. Throws
// std::invalid_argument for bad options or a head whose class or bin counts
// do not match the templates.
std::vector<DetectedObject> FromHeads(const std::vector<DetectionHeads>& heads,
                                      const std::vector<CadTemplate>& templates,
                                      const Camera& camera,
                                      const InferenceOptions& options,
                                      InferenceTimings* timings = nullptr);

}  // namespace keylift::inference
