#include "solver/box3d.h"

#include <cmath>
#include <sstream>
#include <stdexcept>

namespace keylift {

bool Dimensions::IsValid() const {
  return std::isfinite(h) && std::isfinite(w) && std::isfinite(l) && h > 0.0 &&
         w > 0.0 && l > 0.0;
}

const std::array<Eigen::Vector3d, 8> kNormalisedBoxCorners = {
    Eigen::Vector3d(0.5, 0.0, 0.5),   Eigen::Vector3d(0.5, 0.0, -0.5),
    Eigen::Vector3d(-0.5, 0.0, -0.5), Eigen::Vector3d(-0.5, 0.0, 0.5),
    Eigen::Vector3d(0.5, -1.0, 0.5),  Eigen::Vector3d(0.5, -1.0, -0.5),
    Eigen::Vector3d(-0.5, -1.0, -0.5), Eigen::Vector3d(-0.5, -1.0, 0.5)};

Eigen::Isometry3d Box3d::CamFromObj() const {
  Eigen::Isometry3d cam_from_obj = Eigen::Isometry3d::Identity();
  cam_from_obj.linear() = RotationY(yaw);
  cam_from_obj.translation() = location_in_cam;
  return cam_from_obj;
}

Box3d Box3d::FromCamFromObj(const Eigen::Isometry3d& cam_from_obj, const Dimensions& dims) {
  const Eigen::Matrix3d& r = cam_from_obj.linear();
  Box3d box;
  box.location_in_cam = cam_from_obj.translation();
  box.dims = dims;
  box.yaw = std::atan2(r(0, 2), r(0, 0));
  const double off_axis = (r - RotationY(box.yaw)).cwiseAbs().maxCoeff();
  if (!(off_axis <= 1e-9) || !box.location_in_cam.allFinite()) {
    std::ostringstream msg;
    msg << "Box3d::FromCamFromObj: the rotation is not about camera y (largest entry off R_y("
        << box.yaw << ") by " << off_axis << ")";
    throw std::invalid_argument(msg.str());
  }
  return box;
}

double Box3d::Alpha() const {
  return AlphaFromYaw(yaw, location_in_cam.x(), location_in_cam.z());
}

Box3d Box3d::FromAlpha(const Eigen::Vector3d& location_in_cam,
                       const Dimensions& dims,
                       double alpha) {
  Box3d box;
  box.location_in_cam = location_in_cam;
  box.dims = dims;
  box.yaw = YawFromAlpha(alpha, location_in_cam.x(), location_in_cam.z());
  return box;
}

std::array<Eigen::Vector3d, 8> Box3d::CornersInCamera() const {
  std::array<Eigen::Vector3d, 8> corners;
  for (int i = 0; i < 8; ++i) corners[i] = PointInCamera(kNormalisedBoxCorners[i]);
  return corners;
}

Eigen::Vector3d Box3d::CentreInCamera() const {
  return PointInCamera(Eigen::Vector3d(0.0, -0.5, 0.0));
}

Eigen::Vector3d Box3d::PointInCamera(
    const Eigen::Vector3d& normalised_in_obj) const {
  return ObjectPointInCamera<double>(location_in_cam, yaw, dims.AsHwl(),
                                     normalised_in_obj);
}

std::optional<Eigen::Vector4d> ProjectedRectangle(const Box3d& box,
                                                  const Camera& camera,
                                                  double min_projective_depth) {
  Eigen::Vector4d rect;
  bool first = true;
  for (const Eigen::Vector3d& corner : box.CornersInCamera()) {
    if (!(camera.ProjectiveDepth(corner) > min_projective_depth)) return std::nullopt;
    const Eigen::Vector2d uv = camera.Project(corner);
    if (first) {
      rect << uv, uv;
      first = false;
    } else {
      rect.head<2>() = rect.head<2>().cwiseMin(uv);
      rect.tail<2>() = rect.tail<2>().cwiseMax(uv);
    }
  }
  return rect;
}

}  // namespace keylift
