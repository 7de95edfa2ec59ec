// Builders for hand-made evaluation frames.
#pragma once

#include <string>

#include "kitti/label.h"

namespace keylift::kitti::testing {

// A Car-like object: 2D box at (x1, y1) of width 40 and the given height, a
// 3D box at (x, 1.6, z) of 1.5 x 1.6 x 4 (h, w, l), yaw 0.
inline Object MakeObject(const std::string& type,
                         double x1,
                         double y1,
                         double height_px,
                         double x,
                         double z,
                         double score = -1.0) {
  Object o;
  o.type = type;
  o.truncation = 0.0;
  o.occlusion = 0;
  o.alpha = 0.0;
  o.box2d = Eigen::Vector4d(x1, y1, x1 + 40.0, y1 + height_px);
  o.box.dims = Dimensions{1.5, 1.6, 4.0};
  o.box.location_in_cam = Eigen::Vector3d(x, 1.6, z);
  o.box.yaw = 0.0;
  if (score >= 0.0) o.score = score;
  return o;
}

// A DontCare row as KITTI writes it.
inline Object MakeDontCare(double x1, double y1, double x2, double y2) {
  Object o;
  o.type = "DontCare";
  o.truncation = -1;
  o.occlusion = -1;
  o.alpha = -10;
  o.box2d = Eigen::Vector4d(x1, y1, x2, y2);
  o.box.dims = Dimensions{-1, -1, -1};
  o.box.location_in_cam = Eigen::Vector3d(-1000, -1000, -1000);
  o.box.yaw = -10;
  return o;
}

}  // namespace keylift::kitti::testing
