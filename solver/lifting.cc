#include "solver/lifting.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <sstream>
#include <stdexcept>
#include <vector>

#include "solver/box3d.h"
#include "solver/geometry.h"
#include "solver/residuals.h"
#include "solver/internal/lifting_steps.h"

namespace keylift {
namespace {

LiftStatus Fail(LiftResult* result, LiftStatus status, const std::string& message) {
  result->status = status;
  result->message = message;
  return status;
}

// LiftOptions::fit_keypoints: from the pair lift's pose, the location that
// minimises the visible keypoints' reprojection error (and with
// fit_box_sigma(_v) the 2D box sides') at the yaw of its own ray, by
// iterated weighted linear least squares. A keypoint j at X_j = t + R k_j
// projects to u_j when (P_0 - u_j P_2) [X_j; 1] = 0 (and the same with P_1,
// v_j): two equations linear in t. Dividing each by the point's projective
// depth w_j = P_2 [X_j; 1] (at the previous location) and by sigma_j (the
// observation's sigma_px) makes it the whitened image residual; a box side is
// one such equation for the box corner extreme on that side, and fit_huber
// reweights each point (each side) by Huber's weight at its residual. Leaves
// the pair lift as it is (keypoints_fitted = 0) when a normal matrix is
// singular or the fit leaves the front of the camera (the pair lift's
// visible pair gives at least two points).
void FitKeypoints(const ObjectObservation& observation,
                  const CadTemplate& cad_template,
                  const Camera& camera,
                  double alpha,
                  const LiftOptions& options,
                  Eigen::Vector3d* location_in_cam,
                  double* yaw,
                  LiftResult* result) {
  struct Point {
    Eigen::Vector3d in_obj;
    Eigen::Vector2d uv;
    double sigma;
  };
  std::vector<Point> points;
  for (int j = 0; j < static_cast<int>(cad_template.keypoints.size()); ++j) {
    if (!observation.IsVisible(j)) continue;
    points.push_back({ScaledPointInObject<double>(observation.dims.AsHwl(), cad_template.keypoints[j]),
                      observation.uv_in_image[j],
                      observation.sigma_px[j]});
  }
  const bool use_box = options.fit_box_sigma > 0.0 && options.fit_box_sigma_v > 0.0 &&
                       observation.box2d.has_value() && camera.has_image_size();
  const Eigen::Matrix<double, 3, 4>& projection = camera.projection();
  Eigen::Vector3d location = *location_in_cam;
  double fitted_yaw = *yaw;
  // The box sides the image border does not cut (fixed), and for each the
  // box corner extreme on that side at a pose: side(axis, the corner's offset
  // from the location, its projective depth, its image coordinate on that
  // axis, the box's side, the side's sigma). False, visiting nothing, when a
  // corner is behind the camera.
  std::array<bool, 4> inside{};
  if (use_box) {
    inside = BoxFitError::SidesInsideImage(*observation.box2d, camera.image_width(), camera.image_height(),
                                           options.fit_box_border_margin_px);
  }
  auto box_sides = [&](const Eigen::Vector3d& at, const Eigen::Matrix3d& rotation, const auto& side) {
    std::array<Eigen::Vector3d, 8> offsets;
    std::array<Eigen::Vector2d, 8> uv;
    std::array<double, 8> depth;  // projective
    for (int c = 0; c < 8; ++c) {
      offsets[c] = rotation * ScaledPointInObject<double>(observation.dims.AsHwl(), kNormalisedBoxCorners[c]);
      const Eigen::Vector3d x = projection * (at + offsets[c]).homogeneous();
      if (!(x.z() > 0.0)) return false;
      depth[c] = x.z();
      uv[c] = x.head<2>() / x.z();
    }
    for (int s = 0; s < 4; ++s) {
      if (!inside[s]) continue;
      const int axis = s % 2;
      int extreme = 0;
      for (int c = 1; c < 8; ++c) {
        if (s < 2 ? uv[c](axis) < uv[extreme](axis) : uv[c](axis) > uv[extreme](axis)) extreme = c;
      }
      side(axis, offsets[extreme], depth[extreme], uv[extreme](axis), (*observation.box2d)(s),
           axis == 0 ? options.fit_box_sigma : options.fit_box_sigma_v);
    }
    return true;
  };
  Eigen::Matrix3d normal, keypoint_normal;  // the second without the box sides
  for (int iteration = 0; iteration < 20; ++iteration) {
    const Eigen::Matrix3d rotation = RotationY(fitted_yaw);
    normal.setZero();
    Eigen::Vector3d rhs = Eigen::Vector3d::Zero();
    // One equation: image coordinate `axis` of the point at `offset` from
    // the location, at projective depth w there, is `target`, at `sigma`;
    // `robust` is the weight of the point's robust loss at the location.
    auto add = [&](const Eigen::Vector3d& offset, double w, int axis, double target, double sigma, double robust) {
      const double weight = robust / (sigma * sigma * w * w);
      const Eigen::Vector4d row = projection.row(axis).transpose() - target * projection.row(2).transpose();
      const Eigen::Vector3d a = row.head<3>();
      normal += weight * a * a.transpose();
      rhs -= weight * a * (a.dot(offset) + row(3));
    };
    // Huber's weight (iteratively reweighted least squares) at a whitened
    // residual norm; none in the first iteration, which starts from the pair lift.
    auto huber = [&](double residual) {
      return options.fit_huber > 0.0 && iteration > 0 && residual > options.fit_huber ? options.fit_huber / residual
                                                                                        : 1.0;
    };
    for (const Point& point : points) {
      const Eigen::Vector3d offset = rotation * point.in_obj;
      const Eigen::Vector3d x = projection * (location + offset).homogeneous();
      if (!(x.z() > 0.0)) return;
      const double robust = huber((x.head<2>() / x.z() - point.uv).norm() / point.sigma);
      add(offset, x.z(), 0, point.uv.x(), point.sigma, robust);
      add(offset, x.z(), 1, point.uv.y(), point.sigma, robust);
    }
    keypoint_normal = normal;
    if (use_box) {
      // Each side of the 2D box the image border does not cut against the
      // corner that is extreme on that side at the current pose.
      box_sides(location, rotation, [&](int axis, const Eigen::Vector3d& offset, double depth, double uv,
                                        double target, double sigma) {
        add(offset, depth, axis, target, sigma, huber(std::abs(uv - target) / sigma));
      });
    }
    const Eigen::LDLT<Eigen::Matrix3d> solver(normal);
    if (solver.info() != Eigen::Success || !(solver.vectorD().minCoeff() > 1e-12 * solver.vectorD().maxCoeff())) {
      return;
    }
    const Eigen::Vector3d next = solver.solve(rhs);
    if (!next.allFinite() || !(next.z() > options.min_depth_m)) return;
    const double next_yaw = YawFromAlpha(alpha, next.x(), next.z());
    const double change = std::abs(WrapAngle(next_yaw - fitted_yaw)) + (next - location).norm() / next.norm();
    location = next;
    fitted_yaw = next_yaw;
    if (change < 1e-10) break;
  }
  // The depth sigma from the keypoints alone, as the refiner's covariance
  // leaves its box term out (network/detector.h): the box corners' min/max
  // make it overconfident.
  const Eigen::LDLT<Eigen::Matrix3d> keypoint_solver(keypoint_normal);
  if (keypoint_solver.info() != Eigen::Success ||
      !(keypoint_solver.vectorD().minCoeff() > 1e-12 * keypoint_solver.vectorD().maxCoeff())) {
    return;
  }
  const Eigen::Matrix3d covariance = keypoint_solver.solve(Eigen::Matrix3d::Identity());
  if (!covariance.allFinite() || !(covariance(2, 2) > 0.0)) return;
  // The whitened squared residuals at the fixed point, keypoints and box
  // sides apart (no Huber weights): how well the template at this pose
  // explains the measurements. A keypoint behind the camera there rejects
  // the fit, as it does at every iterate; the box sides count only with
  // every corner in front, as in the iterations.
  const Eigen::Matrix3d rotation = RotationY(fitted_yaw);
  double keypoint_chi2 = 0.0;
  for (const Point& point : points) {
    const Eigen::Vector3d x = projection * (location + rotation * point.in_obj).homogeneous();
    if (!(x.z() > 0.0)) return;
    keypoint_chi2 += ((x.head<2>() / x.z() - point.uv) / point.sigma).squaredNorm();
  }
  double box_chi2 = 0.0;
  int sides_used = 0;
  if (use_box) {
    box_sides(location, rotation, [&](int, const Eigen::Vector3d&, double, double uv, double target, double sigma) {
      box_chi2 += std::pow((uv - target) / sigma, 2);
      ++sides_used;
    });
  }
  *location_in_cam = location;
  *yaw = fitted_yaw;
  result->fit_box_sides = sides_used;
  result->keypoints_fitted = static_cast<int>(points.size());
  result->chi2 = keypoint_chi2 + box_chi2;
  result->dof = 2 * result->keypoints_fitted + sides_used - 3;
  result->residual_scale = ResidualScale(result->chi2, result->dof);
  result->depth_m = location.z();
  result->relative_depth_sigma = std::sqrt(covariance(2, 2)) / location.z();
  result->location_covariance = covariance;
}

// LiftOptions::box_fallback (see lifting.h): the box of the observation's
// dims at alpha whose projected rectangle has the 2D box's centre and height
// (or width) and, per image axis, its centre there (or its one uncut side),
// by a fixed point in the 3D box centre's image position and depth.
LiftStatus LiftFromBox(const ObjectObservation& observation,
                       const Camera& camera,
                       double alpha,
                       const LiftOptions& options,
                       LiftResult* result) {
  const Eigen::Vector4d& box2d = *observation.box2d;
  std::array<bool, 4> inside = {true, true, true, true};
  if (camera.has_image_size()) {
    inside = BoxFitError::SidesInsideImage(box2d, camera.image_width(), camera.image_height(),
                                           options.fit_box_border_margin_px);
  }
  const bool use_height = inside[1] && inside[3];
  if (!use_height && !(inside[0] && inside[2])) {
    return Fail(result, LiftStatus::kNoVisiblePair,
                "no vertical pair has both keypoints visible, and the image border cuts the 2D box on both axes");
  }
  const int axis = use_height ? 1 : 0;
  const Dimensions& dims = observation.dims;
  const double t_z = camera.translation().z();
  // Start: the car's height (length) over the box's at the focal length.
  const double extent = box2d(axis + 2) - box2d(axis);
  double projective_depth = std::abs(use_height ? camera.fy() : camera.fx()) *
                            (use_height ? dims.h : std::max(dims.l, dims.w)) / extent;
  Eigen::Vector2d centre_uv = 0.5 * (box2d.head<2>() + box2d.tail<2>());
  Box3d box;
  box.dims = dims;
  for (int iteration = 0; iteration < 50; ++iteration) {
    // The 3D box's centre at this depth and pixel; location = its bottom centre (y down).
    const Eigen::Vector3d centre_in_cam = camera.BackProject(centre_uv, projective_depth - t_z);
    box.yaw = YawFromAlpha(alpha, centre_in_cam.x(), centre_in_cam.z());
    box.location_in_cam = centre_in_cam + Eigen::Vector3d(0.0, 0.5 * dims.h, 0.0);
    const std::optional<Eigen::Vector4d> rect = ProjectedRectangle(box, camera, options.min_depth_m);
    if (!rect || !box.location_in_cam.allFinite()) {
      return Fail(result, LiftStatus::kBehindCamera, "the box fallback's box is not in front of the camera");
    }
    const double ratio = ((*rect)(axis + 2) - (*rect)(axis)) / extent;
    // Per axis: the centres aligned when both sides are uncut, else the uncut side.
    Eigen::Vector2d shift = Eigen::Vector2d::Zero();
    for (int a = 0; a < 2; ++a) {
      if (inside[a] && inside[a + 2]) {
        shift(a) = 0.5 * (box2d(a) + box2d(a + 2) - (*rect)(a) - (*rect)(a + 2));
      } else if (inside[a] || inside[a + 2]) {
        const int side = inside[a] ? a : a + 2;
        shift(a) = box2d(side) - (*rect)(side);
      }
    }
    projective_depth *= ratio;
    centre_uv += shift;
    if (std::abs(ratio - 1.0) < 1e-12 && shift.norm() < 1e-9) break;
  }
  if (!box.location_in_cam.allFinite() || !(box.location_in_cam.z() > options.min_depth_m)) {
    return Fail(result, LiftStatus::kBehindCamera, "the box fallback's box is not in front of the camera");
  }
  result->from_box2d = true;
  result->depth_m = box.location_in_cam.z();
  result->box = box;
  result->status = LiftStatus::kOk;
  return LiftStatus::kOk;
}

}  // namespace

const char* LiftStatusName(LiftStatus status) {
  switch (status) {
    case LiftStatus::kOk: return "ok";
    case LiftStatus::kInvalidInput: return "invalid_input";
    case LiftStatus::kNoVisiblePair: return "no_visible_vertical_pair";
    case LiftStatus::kDegeneratePair: return "degenerate_vertical_pair";
    case LiftStatus::kBehindCamera: return "behind_camera";
  }
  return "unknown";
}

void LiftOptions::Check() const {
  if (!(min_pair_height_px > 0.0) || !std::isfinite(min_pair_height_px)) {
    throw std::invalid_argument("LiftOptions.min_pair_height_px must be > 0");
  }
  if (!(min_depth_m > 0.0) || !std::isfinite(min_depth_m)) {
    throw std::invalid_argument("LiftOptions.min_depth_m must be > 0");
  }
  if (!(fit_box_sigma >= 0.0) || !(fit_box_sigma_v >= 0.0) || !std::isfinite(fit_box_sigma) ||
      !std::isfinite(fit_box_sigma_v) || !(fit_box_border_margin_px >= 0.0) ||
      !std::isfinite(fit_box_border_margin_px) || !(fit_huber >= 0.0) || !std::isfinite(fit_huber)) {
    throw std::invalid_argument("LiftOptions.fit_box_sigma, fit_box_sigma_v, fit_box_border_margin_px and fit_huber "
                                "must be finite and >= 0");
  }
}

bool Lift(const ObjectObservation& observation,
          const CadTemplate& cad_template,
          const Camera& camera,
          const LiftOptions& options,
          LiftResult* result) {
  options.Check();
  *result = LiftResult();
  const std::string problem = ValidateObservation(observation, cad_template);
  if (!problem.empty()) {
    Fail(result, LiftStatus::kInvalidInput, problem);
    return false;
  }
  const double alpha = observation.orientation ? observation.orientation->alpha : 0.0;
  return internal::LiftValidated(observation, cad_template, camera, alpha,
                                 !observation.orientation, options, result) == LiftStatus::kOk;
}

namespace internal {

LiftStatus LiftValidated(const ObjectObservation& observation,
                         const CadTemplate& cad_template,
                         const Camera& camera,
                         double alpha,
                         bool alpha_guessed,
                         const LiftOptions& options,
                         LiftResult* result) {
  *result = LiftResult();
  result->alpha_guessed = alpha_guessed;
  const Dimensions& dims = observation.dims;

  // Step 2: the visible vertical pair with the largest image height (the
  // visible pairs and their heights are kept for combine_pairs).
  std::vector<std::pair<int, double>> visible_pairs;  // (pair, h_p)
  int best = -1;
  double best_height = 0.0;
  for (int p = 0; p < static_cast<int>(cad_template.vertical_pairs.size()); ++p) {
    const VerticalPair& pair = cad_template.vertical_pairs[p];
    if (!observation.IsVisible(pair.top) || !observation.IsVisible(pair.bottom)) continue;
    const double height = std::abs(observation.uv_in_image[pair.top].y() -
                                   observation.uv_in_image[pair.bottom].y());
    visible_pairs.emplace_back(p, height);
    if (height > best_height) {
      best_height = height;
      best = p;
    }
  }
  if (visible_pairs.empty() && options.box_fallback && observation.box2d && observation.NumVisible() > 0) {
    return LiftFromBox(observation, camera, alpha, options, result);
  }
  if (visible_pairs.empty()) {
    return Fail(result, LiftStatus::kNoVisiblePair,
                "needs >= 1 vertical pair (windshield or rear-window side) with both "
                "keypoints visible");
  }
  if (best < 0 || best_height < options.min_pair_height_px) {
    std::ostringstream msg;
    msg << "every visible vertical pair is shorter than "
        << options.min_pair_height_px << " px in the image (longest "
        << best_height << " px)";
    return Fail(result, LiftStatus::kDegeneratePair, msg.str());
  }

  // One pair's line: its depth from the pinhole model (step 2), its image
  // midpoint back-projected at that depth (step 3), and its relative depth
  // error from its points' sigma_px.
  struct PairLine {
    double depth = 0.0;
    Eigen::Vector3d mid_in_cam, mid_in_obj;
    double relative_sigma = 0.0;
    // The weight of the line in a combination: the inverse variance of its
    // inverse projective depth, h_p / A_p with A_p = |K11| dY / K22 (a
    // constant of the template), 1 / px^2.
    double weight = 0.0;
  };
  auto line_of = [&](int p, double height, PairLine* line) -> bool {
    const VerticalPair& pair = cad_template.vertical_pairs[p];
    const Eigen::Vector3d& k_top = cad_template.keypoints[pair.top];
    const Eigen::Vector3d& k_bottom = cad_template.keypoints[pair.bottom];
    const double metric_height = (k_bottom.y() - k_top.y()) * dims.h;
    if (!(metric_height > 0.0)) return false;
    // |Δv| = |K11| ΔY / (K22 (z + t_z)) for a segment parallel to camera y
    // (|K11|: a camera whose image v axis points up has K11 < 0).
    const double projective_depth = std::abs(camera.fy()) * metric_height /
                                    (camera.intrinsics()(2, 2) * height);
    line->depth = projective_depth - camera.translation().z();
    const Eigen::Vector2d uv_mid =
        0.5 * (observation.uv_in_image[pair.top] + observation.uv_in_image[pair.bottom]);
    line->mid_in_cam = camera.BackProject(uv_mid, line->depth);
    line->mid_in_obj = ScaledPointInObject<double>(dims.AsHwl(), 0.5 * (k_top + k_bottom));
    // px^2; finite, as ValidateObservation bounds each sigma_px.
    const double variance = observation.sigma_px[pair.top] * observation.sigma_px[pair.top] +
                            observation.sigma_px[pair.bottom] * observation.sigma_px[pair.bottom];
    line->relative_sigma = std::sqrt(variance) / height;
    const double a = projective_depth * height;
    line->weight = a * a / variance;
    return true;
  };
  PairLine tallest;
  if (!line_of(best, best_height, &tallest)) {
    return Fail(result, LiftStatus::kInvalidInput,
                "template '" + cad_template.name + "' vertical pair has no height");
  }
  result->vertical_pair = best;
  result->pair_height_px = best_height;
  result->pair_depth_m = tallest.depth;
  if (!(tallest.depth > options.min_depth_m)) {
    std::ostringstream msg;
    msg << "lifted depth " << tallest.depth << " m is not in front of the camera";
    return Fail(result, LiftStatus::kBehindCamera, msg.str());
  }
  // LiftOptions::combine_pairs: every visible pair at least
  // min_pair_height_px tall, with a finite line in front of the camera,
  // weighted by PairLine::weight. The weights do not depend on the measured
  // heights (1 / (Z_p * sigma_rel_p)^2 would: it favours the pairs measured
  // too tall, and so too near), only on the template and the sigmas.
  std::vector<PairLine> lines = {tallest};
  if (options.combine_pairs && std::isfinite(tallest.weight) && tallest.weight > 0.0) {
    for (const auto& [p, height] : visible_pairs) {
      if (p == best) continue;
      PairLine line;
      if (height >= options.min_pair_height_px && line_of(p, height, &line) &&
          line.depth > options.min_depth_m && std::isfinite(line.depth) && line.mid_in_cam.allFinite() &&
          std::isfinite(line.weight) && line.weight > 0.0) {
        lines.push_back(line);
      }
    }
  }
  // The weighted mean of a quantity of the lines; one line's own value, bit
  // for bit, when it is alone (the paper's lift).
  double weight_sum = 0.0;
  for (const PairLine& line : lines) weight_sum += line.weight;
  auto mean_of = [&](auto value_of) {
    if (lines.size() == 1) return value_of(lines[0]);
    decltype(value_of(lines[0])) sum = lines[0].weight * value_of(lines[0]);
    for (size_t k = 1; k < lines.size(); ++k) sum = sum + lines[k].weight * value_of(lines[k]);
    return decltype(value_of(lines[0]))(sum / weight_sum);
  };
  const double depth = mean_of([](const PairLine& line) { return line.depth; });
  result->pairs_combined = static_cast<int>(lines.size());
  result->depth_m = depth;
  // sigma(D) / D = D * sigma(1 / D) = D / sqrt(sum of weights), D the
  // projective depth (s_p / h_p for one line).
  result->relative_depth_sigma =
      lines.size() == 1 ? tallest.relative_sigma
                        : (depth + camera.translation().z()) / std::sqrt(weight_sum);
  // Steps 4-5 for the weighted mean of the lines' locations: yaw from the
  // ray of the (mean) keypoint midpoint first, then of the centre.
  auto location_at = [&](double yaw) {
    const Eigen::Matrix3d rotation = RotationY(yaw);
    return mean_of([&](const PairLine& line) -> Eigen::Vector3d {
      return line.mid_in_cam - rotation * line.mid_in_obj;
    });
  };
  const Eigen::Vector3d mid_in_cam = mean_of([](const PairLine& line) { return line.mid_in_cam; });
  double yaw = YawFromAlpha(alpha, mid_in_cam.x(), mid_in_cam.z());
  Eigen::Vector3d location_in_cam = location_at(yaw);
  for (int iteration = 0; iteration < 20; ++iteration) {
    const double next_yaw = YawFromAlpha(alpha, location_in_cam.x(), location_in_cam.z());
    const double change = std::abs(WrapAngle(next_yaw - yaw));
    yaw = next_yaw;
    location_in_cam = location_at(yaw);
    if (change < 1e-10) break;
  }
  if (!location_in_cam.allFinite() || !std::isfinite(yaw)) {
    return Fail(result, LiftStatus::kInvalidInput, "lifted pose is not finite");
  }
  if (!(location_in_cam.z() > options.min_depth_m)) {
    std::ostringstream msg;
    msg << "lifted box centre depth " << location_in_cam.z()
        << " m is not in front of the camera";
    return Fail(result, LiftStatus::kBehindCamera, msg.str());
  }
  if (options.fit_keypoints) {
    FitKeypoints(observation, cad_template, camera, alpha, options, &location_in_cam, &yaw, result);
  }
  result->box.location_in_cam = location_in_cam;
  result->box.dims = dims;
  result->box.yaw = yaw;
  result->status = LiftStatus::kOk;
  return LiftStatus::kOk;
}

}  // namespace internal
}  // namespace keylift
