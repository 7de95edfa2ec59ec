#include "solver/frame_ground.h"

#include <cmath>
#include <stdexcept>
#include <string>

#include <Eigen/Cholesky>

#include "solver/geometry.h"

namespace keylift {
namespace {

constexpr int kReweightings = 5;
constexpr double kCauchyScale = 2.5;  // residuals, in their sigmas

// The along-ray variance of a box's bottom centre, or a negative value when
// its covariance is unusable (not finite, not positive definite).
double AlongRayVariance(const FrameGroundObject& o) {
  const Eigen::Vector3d& p = o.box.location_in_cam;
  if (!o.covariance.allFinite() || !p.allFinite() || p.norm() < 1e-6) return -1.0;
  Eigen::LLT<Eigen::Matrix4d> llt(o.covariance);
  if (llt.info() != Eigen::Success) return -1.0;
  const Eigen::Vector3d u = p.normalized();
  return u.dot(o.covariance.topLeftCorner<3, 3>() * u);
}

}  // namespace

void FrameGroundOptions::Check() const {
  auto positive = [](double v, const char* name) {
    if (!(v > 0.0 && std::isfinite(v))) {
      throw std::invalid_argument(std::string("frame ground: ") + name + " = " + std::to_string(v) +
                                  " (must be > 0)");
    }
  };
  positive(camera_height_m, "camera_height_m");
  positive(tilt_sigma_rad, "tilt_sigma_rad");
  positive(height_sigma_m, "height_sigma_m");
  positive(max_distance_m, "max_distance_m");
  if (!(covariance_height_sigma_m >= 0.0 && std::isfinite(covariance_height_sigma_m))) {
    throw std::invalid_argument("frame ground: covariance_height_sigma_m = " +
                                std::to_string(covariance_height_sigma_m) + " (must be >= 0; 0: height_sigma_m)");
  }
  if (min_others < 1) {
    throw std::invalid_argument("frame ground: min_others = " + std::to_string(min_others) + " (must be >= 1)");
  }
}

bool FitFrameGround(const std::vector<FrameGroundObject>& objects,
                    const FrameGroundOptions& options,
                    int exclude,
                    Eigen::Vector2d* tilt,
                    Eigen::Matrix2d* tilt_covariance) {
  options.Check();
  const double h = options.camera_height_m;
  struct Point {
    Eigen::Vector2d xz;
    double dy;                  // y - h
    Eigen::Matrix3d location;   // covariance of the bottom centre
  };
  std::vector<Point> points;
  for (int k = 0; k < static_cast<int>(objects.size()); ++k) {
    if (k == exclude || !objects[k].fit) continue;
    const Eigen::Vector3d& p = objects[k].box.location_in_cam;
    if (AlongRayVariance(objects[k]) < 0.0 || p.norm() > options.max_distance_m || p.z() <= 0.0) continue;
    points.push_back({Eigen::Vector2d(p.x(), p.z()), p.y() - h, objects[k].covariance.topLeftCorner<3, 3>()});
  }
  if (static_cast<int>(points.size()) < options.min_others) return false;
  Eigen::Vector2d ab = Eigen::Vector2d::Zero();
  Eigen::Matrix2d a_matrix;
  const double prior = 1.0 / (options.tilt_sigma_rad * options.tilt_sigma_rad);
  for (int iteration = 0; iteration <= kReweightings; ++iteration) {
    a_matrix = prior * Eigen::Matrix2d::Identity();
    Eigen::Vector2d g = Eigen::Vector2d::Zero();
    for (const Point& q : points) {
      // Residual y - h - a x - b z: its variance j' C j with j = (-a, 1, -b)
      // (the along-ray part is h^2 var(s)), plus the ground's roughness.
      const Eigen::Vector3d j(-ab(0), 1.0, -ab(1));
      const double variance = j.dot(q.location * j) + options.height_sigma_m * options.height_sigma_m;
      const double r = q.dy - ab.dot(q.xz);
      const double t = r / (kCauchyScale * std::sqrt(variance));
      const double w = iteration == 0 ? 1.0 : 1.0 / (1.0 + t * t);
      a_matrix += (w / variance) * q.xz * q.xz.transpose();
      g += (w / variance) * q.dy * q.xz;
    }
    ab = a_matrix.ldlt().solve(g);
  }
  *tilt = ab;
  *tilt_covariance = a_matrix.inverse();
  return true;
}

FrameGroundResult ApplyFrameGround(const std::vector<FrameGroundObject>& objects,
                                   const FrameGroundOptions& options) {
  options.Check();
  FrameGroundResult result;
  for (const FrameGroundObject& o : objects) {
    result.boxes.push_back(o.box);
    result.covariances.push_back(o.reported_covariance ? *o.reported_covariance : o.covariance);
  }
  result.applied.assign(objects.size(), false);
  result.scale.assign(objects.size(), 1.0);
  const double h = options.camera_height_m;
  for (int i = 0; i < static_cast<int>(objects.size()); ++i) {
    const FrameGroundObject& o = objects[i];
    const Eigen::Vector3d& p = o.box.location_in_cam;
    if (AlongRayVariance(o) < 0.0 || p.norm() > options.max_distance_m || p.z() <= 0.0) continue;
    Eigen::Vector2d ab;
    Eigen::Matrix2d tilt_covariance;
    if (!FitFrameGround(objects, options, i, &ab, &tilt_covariance)) continue;
    const Eigen::Vector2d xz(p.x(), p.z());
    // The ray s p meets the plane y = h + a x + b z at s* = h / (y - a x - b z).
    const double denominator = p.y() - ab.dot(xz);
    if (!(denominator > 0.1 * h)) continue;  // the ray runs (nearly) parallel to the plane, or above it
    const double s_star = h / denominator;
    // A plane height error delta at the car moves s* by delta / denominator.
    const double tilt_variance = xz.dot(tilt_covariance * xz);
    const double covariance_sigma =
        options.covariance_height_sigma_m > 0.0 ? options.covariance_height_sigma_m : options.height_sigma_m;
    const double distance = p.norm();
    const double measurement = s_star * distance;
    // Height variance at the car -> variance of the distance along the ray.
    const double to_distance = distance * distance / (denominator * denominator);
    const double measurement_variance = to_distance * (tilt_variance + options.height_sigma_m * options.height_sigma_m);
    const double real_measurement_variance = to_distance * (tilt_variance + covariance_sigma * covariance_sigma);
    Eigen::Matrix<double, 1, 4> row = Eigen::Matrix<double, 1, 4>::Zero();
    row.head<3>() = p.normalized().transpose();
    const Eigen::Matrix4d& c = o.covariance;
    const double innovation_variance = (row * c * row.transpose())(0, 0) + measurement_variance;
    const Eigen::Vector4d gain = c * row.transpose() / innovation_variance;
    Eigen::Vector4d state;
    state << p, o.box.yaw;
    state += gain * (measurement - distance);
    // Joseph form: the covariance of this update when the measurement's
    // variance is real_measurement_variance and the car's covariance the
    // reported one (c - K H c when both equal what the gain assumed).
    const Eigen::Matrix4d i_kh = Eigen::Matrix4d::Identity() - gain * row;
    const Eigen::Matrix4d& reported = o.reported_covariance ? *o.reported_covariance : c;
    const Eigen::Matrix4d updated =
        i_kh * reported * i_kh.transpose() + real_measurement_variance * gain * gain.transpose();
    const double scale = row.head<3>().dot(state.head<3>()) / distance;
    if (!(scale > 0.5 && scale < 2.0) || !updated.allFinite()) continue;
    Box3d& box = result.boxes[i];
    box.location_in_cam = state.head<3>();
    box.yaw = WrapAngle(state(3));
    box.dims = Dimensions{o.box.dims.h * scale, o.box.dims.w * scale, o.box.dims.l * scale};
    result.covariances[i] = 0.5 * (updated + updated.transpose());
    result.applied[i] = true;
    result.scale[i] = scale;
  }
  return result;
}

}  // namespace keylift
