#include "solver/pose_cost.h"

#include <algorithm>
#include <cmath>

#include "solver/pose_refiner.h"

namespace keylift::internal {
namespace {

using Row = Eigen::Matrix<double, 1, 4>;

// A point of the object given in metres in the object frame: its pixel and
// the pixel's derivative with respect to [x, y, z, yaw]. The depth clamp of
// ProjectClamped is reproduced: a clamped depth has zero derivative.
struct ProjectedPoint {
  Eigen::Vector2d uv;
  Row du;
  Row dv;
};

ProjectedPoint ProjectWithDerivative(const Eigen::Matrix<double, 3, 4>& projection,
                                     const Eigen::Vector3d& location_in_cam,
                                     double cos_yaw,
                                     double sin_yaw,
                                     const Eigen::Vector3d& point_in_obj) {
  const Eigen::Vector3d rotated(cos_yaw * point_in_obj.x() + sin_yaw * point_in_obj.z(),
                                point_in_obj.y(),
                                -sin_yaw * point_in_obj.x() + cos_yaw * point_in_obj.z());
  const Eigen::Vector3d d_rotated_d_yaw(rotated.z(), 0.0, -rotated.x());
  const Eigen::Matrix3d m = projection.leftCols<3>();
  const Eigen::Vector3d h = m * (rotated + location_in_cam) + projection.col(3);
  // dh / d[x, y, z, yaw] = [M | M * d_rotated_d_yaw].
  Eigen::Matrix<double, 3, 4> dh;
  dh.leftCols<3>() = m;
  dh.col(3) = m * d_rotated_d_yaw;
  double depth = h.z();
  Row d_depth = dh.row(2);
  if (depth < kMinProjectiveDepth) {
    depth = kMinProjectiveDepth;
    d_depth.setZero();
  }
  ProjectedPoint p;
  p.uv = Eigen::Vector2d(h.x() / depth, h.y() / depth);
  p.du = (dh.row(0) - p.uv.x() * d_depth) / depth;
  p.dv = (dh.row(1) - p.uv.y() * d_depth) / depth;
  return p;
}

Eigen::Vector2d ProjectValue(const Eigen::Matrix<double, 3, 4>& projection,
                             const Eigen::Vector3d& location_in_cam,
                             double cos_yaw,
                             double sin_yaw,
                             const Eigen::Vector3d& point_in_obj) {
  const Eigen::Vector3d point_in_cam(
      cos_yaw * point_in_obj.x() + sin_yaw * point_in_obj.z() + location_in_cam.x(),
      point_in_obj.y() + location_in_cam.y(),
      -sin_yaw * point_in_obj.x() + cos_yaw * point_in_obj.z() + location_in_cam.z());
  return ProjectClamped(projection, point_in_cam);
}

// ApplyHuberInPlace with its Jacobian: r' = s(|r|) r, for n residual rows.
void HuberWithJacobian(double delta, int n, double* r, Row* dr) {
  double q = 0.0;
  for (int i = 0; i < n; ++i) q += r[i] * r[i];
  if (q <= delta * delta) return;
  const double norm = std::sqrt(q);
  const double g = std::sqrt(2.0 * delta * norm - delta * delta);
  const double scale = g / norm;
  // d scale / d norm = delta (delta - norm) / (g norm^2); d norm = r.dr / norm.
  Row r_dot_dr = Row::Zero();
  for (int i = 0; i < n; ++i) r_dot_dr += r[i] * dr[i];
  const Row d_scale = (delta * (delta - norm) / (g * norm * norm * norm)) * r_dot_dr;
  for (int i = 0; i < n; ++i) {
    dr[i] = scale * dr[i] + r[i] * d_scale;
    r[i] *= scale;
  }
}

}  // namespace

Terms BuildTerms(const ObjectObservation& observation,
                 const CadTemplate& cad_template,
                 const Camera& camera,
                 const RefineOptions& options) {
  Terms terms;
  terms.keypoints.reserve(kNumKeypoints);
  terms.keypoint_huber = options.keypoint_huber;
  terms.box_huber = options.box_huber;
  for (int i = 0; i < kNumKeypoints; ++i) {
    if (!observation.IsVisible(i)) continue;
    const double sigma =
        options.keypoint_sigma_px / std::sqrt(std::min(1.0, observation.confidence[i]));
    terms.keypoints.push_back(
        {i, KeypointReprojectionError(camera.projection(), cad_template.keypoints[i],
                                      observation.uv_in_image[i], sigma)});
  }
  if (options.use_box_fit && observation.box2d) {
    const std::array<bool, 4> sides = BoxFitError::SidesInsideImage(
        *observation.box2d, options.image_width, options.image_height,
        options.border_margin_px);
    if (std::any_of(sides.begin(), sides.end(), [](bool b) { return b; })) {
      terms.box.emplace(camera.projection(), *observation.box2d, sides,
                        options.box_sigma_px);
    }
  }
  if (options.use_orientation_prior && observation.orientation) {
    terms.orientation.emplace(observation.orientation->alpha,
                              observation.orientation->sigma);
  }
  if (options.use_ground_prior) {
    terms.ground.emplace(options.ground_normal, options.ground_offset_m,
                         options.ground_sigma_m);
  }
  return terms;
}

namespace {

template <bool kWithJacobian>
void EvaluatePoseCost(const Terms& terms,
                      const Eigen::Vector3d& dims_hwl,
                      const double* pose,
                      double* residuals,
                      double* jacobian) {
  const Eigen::Vector3d location_in_cam(pose[0], pose[1], pose[2]);
  const double cos_yaw = std::cos(pose[3]);
  const double sin_yaw = std::sin(pose[3]);
  std::array<Row, kMaxResiduals> rows;
  const auto in_obj = [&](const Eigen::Vector3d& k_hat) {
    return Eigen::Vector3d(dims_hwl(2) * k_hat.x(), dims_hwl(0) * k_hat.y(),
                           dims_hwl(1) * k_hat.z());
  };
  int k = 0;
  for (const Terms::Keypoint& keypoint : terms.keypoints) {
    const KeypointReprojectionError& e = keypoint.error;
    const Eigen::Vector3d point_in_obj = in_obj(e.normalised_keypoint_in_obj);
    if constexpr (kWithJacobian) {
      const ProjectedPoint p = ProjectWithDerivative(e.projection, location_in_cam, cos_yaw,
                                                     sin_yaw, point_in_obj);
      residuals[k] = (p.uv.x() - e.uv_in_image.x()) * e.inverse_sigma;
      residuals[k + 1] = (p.uv.y() - e.uv_in_image.y()) * e.inverse_sigma;
      rows[k] = p.du * e.inverse_sigma;
      rows[k + 1] = p.dv * e.inverse_sigma;
      HuberWithJacobian(terms.keypoint_huber, 2, residuals + k, rows.data() + k);
    } else {
      const Eigen::Vector2d uv =
          ProjectValue(e.projection, location_in_cam, cos_yaw, sin_yaw, point_in_obj);
      residuals[k] = (uv.x() - e.uv_in_image.x()) * e.inverse_sigma;
      residuals[k + 1] = (uv.y() - e.uv_in_image.y()) * e.inverse_sigma;
      ApplyHuberInPlace(terms.keypoint_huber, 2, residuals + k);
    }
    k += 2;
  }
  if (terms.box) {
    const BoxFitError& e = *terms.box;
    std::array<Eigen::Vector2d, 8> corners;
    std::array<int, 4> extreme = {0, 0, 0, 0};
    for (int i = 0; i < 8; ++i) {
      corners[i] = ProjectValue(e.projection, location_in_cam, cos_yaw, sin_yaw,
                                in_obj(kNormalisedBoxCorners[i]));
      for (int axis = 0; axis < 2; ++axis) {
        if (corners[i](axis) < corners[extreme[axis]](axis)) extreme[axis] = i;
        if (corners[i](axis) > corners[extreme[axis + 2]](axis)) extreme[axis + 2] = i;
      }
    }
    for (int side = 0; side < 4; ++side) {
      if (!e.use_side[side]) {
        residuals[k + side] = 0.0;
        if constexpr (kWithJacobian) rows[k + side].setZero();
        continue;
      }
      const int axis = side % 2;
      residuals[k + side] = (corners[extreme[side]](axis) - e.box2d(side)) * e.inverse_sigma;
      if constexpr (kWithJacobian) {
        const ProjectedPoint c =
            ProjectWithDerivative(e.projection, location_in_cam, cos_yaw, sin_yaw,
                                  in_obj(kNormalisedBoxCorners[extreme[side]]));
        rows[k + side] = (axis == 0 ? c.du : c.dv) * e.inverse_sigma;
      }
    }
    if constexpr (kWithJacobian) {
      HuberWithJacobian(terms.box_huber, 4, residuals + k, rows.data() + k);
    } else {
      ApplyHuberInPlace(terms.box_huber, 4, residuals + k);
    }
    k += 4;
  }
  if (terms.orientation) {
    const OrientationPriorError& e = *terms.orientation;
    const double x = pose[0], z = pose[2];
    const double difference = pose[3] - std::atan2(x, z) - e.alpha;
    const double turns = std::round(difference / (2.0 * kPi));
    residuals[k] = (difference - 2.0 * kPi * turns) * e.inverse_sigma;
    if constexpr (kWithJacobian) {
      // d atan2(x, z) = (z dx - x dz) / (x^2 + z^2).
      const double rho2 = x * x + z * z;
      rows[k] = Row(-z / rho2, 0.0, x / rho2, 1.0) * e.inverse_sigma;
    }
    ++k;
  }
  if (terms.ground) {
    const GroundPlaneError& e = *terms.ground;
    residuals[k] = (e.normal.dot(location_in_cam) - e.offset_m) * e.inverse_sigma;
    if constexpr (kWithJacobian) {
      rows[k] = Row(e.normal.x(), e.normal.y(), e.normal.z(), 0.0) * e.inverse_sigma;
    }
    ++k;
  }
  const int used = k;
  for (; k < kMaxResiduals; ++k) residuals[k] = 0.0;
  if constexpr (kWithJacobian) {
    Eigen::Map<Eigen::Matrix<double, kMaxResiduals, 4>> j(jacobian);
    for (int r = 0; r < used; ++r) j.row(r) = rows[r];
    j.bottomRows(kMaxResiduals - used).setZero();
  }
}

}  // namespace

bool AnalyticPoseCost::operator()(const double* pose,
                                  double* residuals,
                                  double* jacobian) const {
  if (jacobian != nullptr) {
    EvaluatePoseCost<true>(*terms, dims_hwl, pose, residuals, jacobian);
  } else {
    EvaluatePoseCost<false>(*terms, dims_hwl, pose, residuals, nullptr);
  }
  return true;
}

}  // namespace keylift::internal
