// Box3d: a KITTI 3D box in camera 0 and its conventions, written once.
//
//   location_in_cam  bottom centre of the box (KITTI label columns 12-14), m.
//   dims             (h, w, l), KITTI label order (columns 9-11). The paper
//                    writes D = (w, h, l); keylift always stores (h, w, l).
//   yaw              rotation about camera y (KITTI rotation_y), rad; the
//                    front of the car (+x in the object frame) points along
//                    (cos yaw, 0, -sin yaw) in camera 0.
//   alpha            observation angle = yaw - atan2(x, z), in (-pi, pi].
//
// Corner order (object frame, x in {+-l/2}, y in {0, -h}, z in {+-w/2}):
//   0 (+l/2, 0, +w/2)  1 (+l/2, 0, -w/2)  2 (-l/2, 0, -w/2)  3 (-l/2, 0, +w/2)
//   4..7: the same with y = -h (the roof), i.e. corner i+4 is above corner i.
#pragma once

#include <array>
#include <optional>
#include <string>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "solver/camera.h"
#include "solver/geometry.h"

namespace keylift {

// Object dimensions in metres, KITTI order (h, w, l).
struct Dimensions {
  double h = 0.0;
  double w = 0.0;
  double l = 0.0;

  Eigen::Vector3d AsHwl() const { return Eigen::Vector3d(h, w, l); }
  static Dimensions FromHwl(const Eigen::Vector3d& hwl) {
    return Dimensions{hwl(0), hwl(1), hwl(2)};
  }
  // True when all three are finite and > 0.
  bool IsValid() const;
};

// The 8 normalised box corners (k_hat convention of DESIGN §2), in the order
// documented above: corner_in_obj = diag(l, h, w) * kNormalisedBoxCorners[i].
extern const std::array<Eigen::Vector3d, 8> kNormalisedBoxCorners;

struct Box3d {
  Eigen::Vector3d location_in_cam = Eigen::Vector3d::Zero();
  Dimensions dims;
  double yaw = 0.0;

  double Alpha() const;
  // Builds a box from its observation angle instead of its yaw.
  static Box3d FromAlpha(const Eigen::Vector3d& location_in_cam,
                         const Dimensions& dims,
                         double alpha);

  // The 8 corners in camera 0, order as documented above.
  std::array<Eigen::Vector3d, 8> CornersInCamera() const;
  // Geometric centre (half a height above the bottom centre).
  Eigen::Vector3d CentreInCamera() const;
  // A normalised object point (k_hat) in camera 0.
  Eigen::Vector3d PointInCamera(const Eigen::Vector3d& normalised_in_obj) const;

  // The pose as a rigid transform: point_in_cam = cam_from_obj * point_in_obj
  // (metres in the object frame of DESIGN §2, not normalised), rotation
  // R_y(yaw), translation location_in_cam.
  Eigen::Isometry3d CamFromObj() const;
  // The inverse of CamFromObj(): throws std::invalid_argument when the
  // rotation is not one about camera y (within 1e-9) — a KITTI box cannot
  // pitch or roll.
  static Box3d FromCamFromObj(const Eigen::Isometry3d& cam_from_obj, const Dimensions& dims);
};

// The rectangle (u_min, v_min, u_max, v_max) around the 8 projected corners,
// in pixels, not clipped to the image. nullopt when a corner's projective
// depth is <= min_projective_depth: it would project mirrored.
std::optional<Eigen::Vector4d> ProjectedRectangle(const Box3d& box,
                                                  const Camera& camera,
                                                  double min_projective_depth = 0.0);

}  // namespace keylift
