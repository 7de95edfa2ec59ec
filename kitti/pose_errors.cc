#include "kitti/pose_errors.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <stdexcept>
#include <strings.h>

#include "kitti/box_overlap.h"
#include "solver/geometry.h"

namespace keylift::kitti {

void PoseErrorOptions::Check() const {
  if (!(min_iou > 0.0 && min_iou <= 1.0)) {
    throw std::invalid_argument("pose-error min_iou must be in (0, 1], got " +
                                std::to_string(min_iou));
  }
}

bool HasBox3d(const Object& d) {
  const Box3d& b = d.box;
  return b.dims.h > 0 && b.dims.w > 0 && b.dims.l > 0 && b.location_in_cam.x() != -1000 &&
         b.location_in_cam.y() != -1000 && b.location_in_cam.z() != -1000;
}

PoseErrors ComputePoseErrors(const std::vector<EvalFrame>& frames,
                             const PoseErrorOptions& options) {
  options.Check();
  const char* name = EvalClassName(options.cls);
  PoseErrors e;
  double sum_h = 0, sum_w = 0, sum_l = 0, sum_o = 0, sum_o_pi = 0;
  std::vector<int> gts, dets;
  std::vector<char> taken;
  for (const EvalFrame& frame : frames) {
    gts.clear();
    dets.clear();
    for (int i = 0; i < static_cast<int>(frame.ground_truth.size()); ++i) {
      if (::strcasecmp(frame.ground_truth[i].type.c_str(), name) == 0) gts.push_back(i);
    }
    for (int j = 0; j < static_cast<int>(frame.detections.size()); ++j) {
      if (::strcasecmp(frame.detections[j].type.c_str(), name) != 0) continue;
      ++e.num_detections;
      if (HasBox3d(frame.detections[j])) {
        dets.push_back(j);
      } else {
        ++e.num_without_3d;
      }
    }
    e.num_ground_truth += static_cast<int>(gts.size());
    std::stable_sort(dets.begin(), dets.end(), [&](int a, int b) {
      return frame.detections[a].score.value_or(0.0) > frame.detections[b].score.value_or(0.0);
    });
    taken.assign(gts.size(), 0);
    for (int j : dets) {
      const Object& d = frame.detections[j];
      int best = -1;
      double best_iou = -1.0;
      for (size_t k = 0; k < gts.size(); ++k) {
        if (taken[k]) continue;
        const double iou = ImageBoxOverlap(d.box2d, frame.ground_truth[gts[k]].box2d);
        if (iou >= options.min_iou && iou > best_iou) {
          best = static_cast<int>(k);
          best_iou = iou;
        }
      }
      if (best < 0) continue;
      taken[best] = 1;
      const Object& g = frame.ground_truth[gts[best]];
      ++e.num_matched;
      sum_h += std::fabs(d.box.dims.h - g.box.dims.h);
      sum_w += std::fabs(d.box.dims.w - g.box.dims.w);
      sum_l += std::fabs(d.box.dims.l - g.box.dims.l);
      const double orientation = std::fabs(WrapAngle(d.box.yaw - g.box.yaw));
      sum_o += orientation;
      sum_o_pi += std::min(orientation, kPi - orientation);
    }
  }
  if (e.num_matched > 0) {
    e.mean_abs_h = sum_h / e.num_matched;
    e.mean_abs_w = sum_w / e.num_matched;
    e.mean_abs_l = sum_l / e.num_matched;
    e.mean_abs_orientation = sum_o / e.num_matched;
    e.mean_abs_orientation_mod_pi = sum_o_pi / e.num_matched;
  }
  return e;
}

}  // namespace keylift::kitti
