// Pose errors of the paper's Table 2 (after MonoGRNet): mean absolute error of
// the box size (h, w, l in metres) and of the orientation (rotation_y, rad,
// wrapped to [0, pi]) over detections matched to ground truth.
//
// Matching (per frame, documented in docs/EVALUATION.md): ground truth of the
// class (exact type, case-insensitive; Van/DontCare are not candidates), all
// difficulties; detections of the class in decreasing score order (ties keep
// file order) each take the still unmatched ground truth with the largest 2D
// box IoU, when that IoU >= min_iou. 2D matching does not depend on the 3D
// quality being measured, so poorly sized detections are not filtered out.
// Detections without a 3D box (KITTI's 2D-only rows: a dimension <= 0, e.g.
// the -1 of a failed lift, or a location of -1000) are not candidates: their
// -1 sizes and -10 yaw are markers, not estimates.
#pragma once

#include <vector>

#include "kitti/evaluation.h"

namespace keylift::kitti {

struct PoseErrorOptions {
  EvalClass cls = EvalClass::kCar;
  double min_iou = 0.5;  // 2D IoU, in (0, 1]
  void Check() const;    // throws std::invalid_argument
};

struct PoseErrors {
  int num_detections = 0;    // of the class
  int num_without_3d = 0;    // of those, 2D-only rows (not matched)
  int num_ground_truth = 0;  // of the class
  int num_matched = 0;
  // Means over matched pairs; 0 when nothing matched.
  double mean_abs_h = 0.0;
  double mean_abs_w = 0.0;
  double mean_abs_l = 0.0;
  double mean_abs_orientation = 0.0;  // |wrap(yaw_det - yaw_gt)|, in [0, pi]
  // The same with a half-turn counted as no error (min(e, pi - e)): tells a
  // detector that confuses front and back from one that misjudges the axis.
  double mean_abs_orientation_mod_pi = 0.0;
};

// True for a detection row that carries a 3D box (see above).
bool HasBox3d(const Object& detection);

PoseErrors ComputePoseErrors(const std::vector<EvalFrame>& frames,
                             const PoseErrorOptions& options);

}  // namespace keylift::kitti
