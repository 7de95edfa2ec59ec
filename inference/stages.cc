#include "inference/stages.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include <glog/logging.h>

#include "solver/frame_ground.h"
#include "solver/plausibility.h"
#include "solver/residuals.h"

namespace keylift::inference {
namespace {

// A box keylift's own readers accept (solver/plausibility.h): finite, within
// 1e4 m, dims in (0, 100] m. A keypoints-only refinement of a car with few
// visible keypoints can run off along the depth direction; such a result is
// dropped for the lifted box instead of being written.
bool Plausible(const Box3d& b) {
  for (int k = 0; k < 3; ++k) {
    if (!(std::abs(b.location_in_cam[k]) <= limits::kMaxDistanceM)) return false;
  }
  return std::isfinite(b.yaw) && b.dims.h > 0 && b.dims.w > 0 && b.dims.l > 0 &&
         b.dims.h <= limits::kMaxDimensionM && b.dims.w <= limits::kMaxDimensionM &&
         b.dims.l <= limits::kMaxDimensionM;
}

// The solver's sigma of a keypoint: the heads', at most 1000 times the
// smallest in use.
double SolverSigma(double sigma_px, double min_sigma_px) { return std::min(sigma_px, 1e3 * min_sigma_px); }

Dimensions MixtureDims(const DetectionHeads& heads) {
  Eigen::Vector3d log_hwl = Eigen::Vector3d::Zero();
  for (size_t c = 0; c < heads.class_probs.size(); ++c) {
    const Dimensions& d = heads.dims_per_class[c];
    log_hwl += heads.class_probs[c] * Eigen::Vector3d(std::log(d.h), std::log(d.w), std::log(d.l));
  }
  return Dimensions::FromHwl(log_hwl.array().exp().matrix());
}

// The lift fit's options: the refiner's box sigmas, the Huber threshold in sigmas.
LiftOptions FitOptions(const InferenceOptions& options) {
  LiftOptions o = options.refine_options.lift;
  if (options.lift_fit == LiftFit::kPair) return o;
  const RefineOptions::NoiseModel& noise = options.refine_options.noise;
  o.fit_keypoints = true;
  o.fit_huber = options.lift_fit_huber;
  if (options.lift_fit == LiftFit::kKeypointsBox && noise.use_box_fit) {
    o.fit_box_sigma = noise.box_sigma_px;
    o.fit_box_sigma_v = noise.box_sigma_v_px > 0.0 ? noise.box_sigma_v_px : noise.box_sigma_px;
    o.fit_box_border_margin_px = noise.border_margin_px;
  }
  return o;
}

// The pair whose less visible point is the most visible, of those with no
// point next to a cut side; -1 when there is none.
int HiddenPair(const SelectedObservation& selected, const DetectionHeads& heads, const CadTemplate& cad_template) {
  int best = -1;
  double best_visibility = -1.0;
  for (int p = 0; p < kNumVerticalPairs; ++p) {
    const VerticalPair& pair = cad_template.vertical_pairs[p];
    if (selected.near_cut_side[pair.top] || selected.near_cut_side[pair.bottom]) continue;
    const double v = std::min(heads.visibility[pair.top], heads.visibility[pair.bottom]);
    if (v > best_visibility) {
      best_visibility = v;
      best = p;
    }
  }
  return best;
}

// LiftedObject's covariances of a fitted lift (see stages.h).
void FitCovariances(const InferenceOptions& options, LiftedObject* lifted) {
  const double h_sigma = options.covariance_dims_sigmas(0);
  const Eigen::Vector3d& t = lifted->lift.box.location_in_cam;
  Eigen::Matrix4d c = Eigen::Matrix4d::Zero();
  c.topLeftCorner<3, 3>() = lifted->lift.location_covariance + h_sigma * h_sigma * t * t.transpose();
  c(3, 3) = lifted->observation.orientation->sigma * lifted->observation.orientation->sigma;
  lifted->ground_weight = c;
  c.topLeftCorner<3, 3>() += (lifted->residual_scale - 1.0) * lifted->lift.location_covariance;
  lifted->covariance = c;
}

// The refinement's options for one object: the nuisances in its units.
RefineOptions ObjectRefineOptions(const LiftedObject& lifted,
                                  const DetectionHeads& heads,
                                  const InferenceOptions& options) {
  RefineOptions o = options.refine_options;
  // They apply to the TinySolver back end only (held dims), and are zero otherwise.
  const bool nuisances =
      !o.priors.refine_dimensions && o.solver.backend != RefineOptions::Backend::kCeresProblem;
  o.covariance.dims_sigma_fraction = nuisances ? options.covariance_dims_sigmas : Eigen::Vector3d::Zero();
  o.covariance.keypoint_shift_sigma_px.setZero();
  std::vector<double> sigmas;
  for (int j = 0; j < kNumKeypoints; ++j) {
    if (lifted.used[j]) sigmas.push_back(heads.keypoint_sigma_px[j]);
  }
  if (nuisances && !sigmas.empty()) {  // a lifted box has >= 2 used keypoints
    std::nth_element(sigmas.begin(), sigmas.begin() + sigmas.size() / 2, sigmas.end());
    o.covariance.keypoint_shift_sigma_px = options.covariance_shift_sigmas * std::min(sigmas[sigmas.size() / 2], 1e3);
  }
  o.covariance.compute = o.covariance.compute || options.score_mode != ScoreMode::kClass || options.frame_ground;
  return o;
}

}  // namespace

SelectedObservation SelectKeypoints(const DetectionHeads& heads, const Camera& camera, const InferenceOptions& options) {
  CHECK(camera.has_image_size()) << "SelectKeypoints: the camera needs the image size";
  SelectedObservation s;
  s.template_id = static_cast<int>(std::max_element(heads.class_probs.begin(), heads.class_probs.end()) -
                                   heads.class_probs.begin());
  ObjectObservation& observation = s.observation;
  observation.uv_in_image = heads.keypoints;
  observation.dims = options.dims_mode == DimsMode::kArgmax ? heads.dims : MixtureDims(heads);
  OrientationPrior orientation = OrientationPrior::FromBins(heads.orientation_bins);
  orientation.sigma *= options.orientation_sigma_scale;
  observation.orientation = orientation;
  observation.box2d = heads.box2d;
  // The sides of the box that the image border cuts (those the box fit
  // drops), and the keypoints predicted next to them.
  const Eigen::Vector4d& box = heads.box2d;
  const std::array<bool, 4> inside = BoxFitError::SidesInsideImage(
      box, camera.image_width(), camera.image_height(), options.refine_options.noise.border_margin_px);
  const double margin = options.cut_side_margin;
  const double bw = box(2) - box(0), bh = box(3) - box(1);
  for (int j = 0; j < kNumKeypoints; ++j) {
    const Eigen::Vector2d& uv = heads.keypoints[j];
    s.near_cut_side[j] = margin > 0.0 && ((!inside[0] && uv.x() < box(0) + margin * bw) ||
                                          (!inside[1] && uv.y() < box(1) + margin * bh) ||
                                          (!inside[2] && uv.x() > box(2) - margin * bw) ||
                                          (!inside[3] && uv.y() > box(3) - margin * bh));
    if (!(heads.visibility[j] >= options.visibility_threshold)) continue;
    if (s.near_cut_side[j]) {
      ++s.cut_side_keypoints;
    } else {
      s.used[j] = true;
      s.min_sigma_px = std::min(s.min_sigma_px, heads.keypoint_sigma_px[j]);
    }
  }
  for (int j = 0; j < kNumKeypoints; ++j) {
    if (s.used[j]) observation.sigma_px[j] = SolverSigma(heads.keypoint_sigma_px[j], s.min_sigma_px);
  }
  return s;
}

LiftedObject LiftObject(const SelectedObservation& selected,
                        const DetectionHeads& heads,
                        const CadTemplate& cad_template,
                        const Camera& camera,
                        const InferenceOptions& options) {
  LiftedObject r;
  r.observation = selected.observation;
  r.used = selected.used;
  const LiftOptions lift_options = FitOptions(options);
  bool lifted = Lift(r.observation, cad_template, camera, lift_options, &r.lift);
  if (!lifted && r.lift.status == LiftStatus::kNoVisiblePair && options.hidden_pair_fallback) {
    const int best = HiddenPair(selected, heads, cad_template);
    if (best >= 0) {
      // Tried on a copy: the pair counts as used only if it lifts. A pair
      // point surer than every keypoint in use lowers the smallest sigma,
      // and with it the cap of every sigma.
      const VerticalPair& pair = cad_template.vertical_pairs[best];
      const double min_sigma = std::min(
          {selected.min_sigma_px, heads.keypoint_sigma_px[pair.top], heads.keypoint_sigma_px[pair.bottom]});
      ObjectObservation with_pair = r.observation;
      for (int j = 0; j < kNumKeypoints; ++j) {
        if (r.used[j] || j == pair.top || j == pair.bottom) {
          with_pair.sigma_px[j] = SolverSigma(heads.keypoint_sigma_px[j], min_sigma);
        }
      }
      lifted = Lift(with_pair, cad_template, camera, lift_options, &r.lift);
      r.from_hidden_pair = lifted;
      if (lifted) {
        r.observation = with_pair;
        r.used[pair.top] = r.used[pair.bottom] = true;
      }
    }
  }
  if (lifted && r.lift.keypoints_fitted > 0) {
    r.chi2 = r.lift.chi2;
    r.dof = r.lift.dof;
    if (options.residual_scale) r.residual_scale = r.lift.residual_scale;
  }
  if (!lifted || !Plausible(r.lift.box)) return r;
  r.has_box3d = true;
  // The lift's depth Z = f * dk_y * h / h_p - t_z: its relative error is
  // that of the pairs' image heights (their points' sigmas) and of the
  // height h (the calibrated dims sigma, log space).
  const double relative =
      std::hypot(r.lift.relative_depth_sigma * std::sqrt(r.residual_scale), options.covariance_dims_sigmas(0));
  r.depth_sigma_m = std::abs(r.lift.depth_m) * relative;
  if (r.lift.keypoints_fitted > 0) FitCovariances(options, &r);
  return r;
}

RefinedObject RefineObject(const LiftedObject& lifted,
                           const DetectionHeads& heads,
                           const CadTemplate& cad_template,
                           const Camera& camera,
                           const InferenceOptions& options) {
  CHECK(lifted.has_box3d) << "RefineObject: needs a lifted box";
  RefinedObject r;
  const RefineOptions o = ObjectRefineOptions(lifted, heads, options);
  if (!LiftAndRefine(lifted.observation, cad_template, camera, o, &r.refinement) ||
      (r.refinement.quality_flags & kQualityBehindCamera) || !Plausible(r.refinement.box)) {
    return r;
  }
  r.refined = true;
  if (!r.refinement.covariance) return r;
  // The refined fit's chi-square (the used keypoints and the uncut box
  // sides, the priors left out) widens the whole covariance, the nuisances'
  // part too.
  r.chi2 = r.refinement.summary.chi2;
  r.dof = r.refinement.summary.dof;
  if (options.residual_scale) r.residual_scale = r.refinement.summary.residual_scale;
  r.ground_weight = *r.refinement.covariance;
  r.covariance = *r.refinement.covariance * r.residual_scale;
  return r;
}

std::vector<std::optional<GroundCorrection>> GroundFrame(const std::vector<GroundInput>& cars,
                                                        const FrameGroundOptions& options) {
  std::vector<FrameGroundObject> objects;
  for (const GroundInput& car : cars) {
    FrameGroundObject o{car.box, car.covariance, car.fit, {}};
    if (car.weight) {
      o.covariance = *car.weight;
      o.reported_covariance = car.covariance;
    }
    objects.push_back(o);
  }
  const FrameGroundResult ground = ApplyFrameGround(objects, options);
  std::vector<std::optional<GroundCorrection>> corrections(cars.size());
  for (size_t k = 0; k < cars.size(); ++k) {
    if (!ground.applied[k] || !Plausible(ground.boxes[k])) continue;
    corrections[k] = GroundCorrection{ground.boxes[k], ground.covariances[k], ground.scale[k]};
  }
  return corrections;
}

double GeometricConfidence(const Eigen::Matrix2d& cov_xz, const Box3d& box, GeometricConfidenceMode mode) {
  if (!cov_xz.allFinite()) return 0.0;
  if (mode == GeometricConfidenceMode::kDepth) return cov_xz(1, 1) >= 0.0 ? 1.0 / (1.0 + std::sqrt(cov_xz(1, 1))) : 0.0;
  if (!(box.dims.l > 0.0 && box.dims.w > 0.0)) return 0.0;
  // The box's length axis is R_y(yaw) (1, 0, 0) = (cos, -sin) in (x, z), its
  // width axis R_y(yaw) (0, 0, 1) = (sin, cos) (DESIGN §2).
  const Eigen::Vector2d along(std::cos(box.yaw), -std::sin(box.yaw));
  const Eigen::Vector2d across(std::sin(box.yaw), std::cos(box.yaw));
  const double var_along = along.dot(cov_xz * along);
  const double var_across = across.dot(cov_xz * across);
  if (!(var_along >= 0.0 && var_across >= 0.0)) return 0.0;
  const double r = std::sqrt(var_along / (box.dims.l * box.dims.l) + var_across / (box.dims.w * box.dims.w));
  return 1.0 / (1.0 + r);
}

double GeometricConfidence(const Eigen::Matrix4d& cov_xyz_yaw, const Box3d& box, GeometricConfidenceMode mode) {
  Eigen::Matrix2d c;
  c << cov_xyz_yaw(0, 0), cov_xyz_yaw(0, 2), cov_xyz_yaw(2, 0), cov_xyz_yaw(2, 2);
  return GeometricConfidence(c, box, mode);
}

std::vector<double> Scores(const std::vector<double>& class_scores,
                           const std::vector<double>& geometric_confidences,
                           ScoreMode mode) {
  if (class_scores.size() != geometric_confidences.size()) {
    throw std::invalid_argument("Scores: " + std::to_string(class_scores.size()) + " class scores, " +
                                std::to_string(geometric_confidences.size()) + " geometric confidences");
  }
  if (mode == ScoreMode::kClass) return class_scores;
  double lowest = 1.0;
  for (double g : geometric_confidences) {
    if (g > 0) lowest = std::min(lowest, g);
  }
  std::vector<double> scores(class_scores.size());
  for (size_t i = 0; i < scores.size(); ++i) {
    const double own = geometric_confidences[i];
    const double g = own > 0 ? own : lowest;
    scores[i] = mode == ScoreMode::kGeometric ? g * (own > 0 ? 1.0 : class_scores[i]) : g * class_scores[i];
  }
  return scores;
}

}  // namespace keylift::inference
