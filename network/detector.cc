#include "network/detector.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <stdexcept>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <torch/torch.h>

#include "kitti/box_overlap.h"
#include "kitti/calib.h"
#include "kitti/dataset.h"
#include "kitti/evaluation.h"
#include "kitti/image_sets.h"
#include "kitti/keypoint_label.h"
#include "network/data.h"
#include "network/keylift_net.h"
#include "network/model_file.h"
#include "solver/geometry.h"
#include "solver/residuals.h"
#include "solver/plausibility.h"

namespace keylift::network {
namespace {

// A box keylift's own readers accept (solver/plausibility.h): finite, within
// 1e4 m, dims in (0, 100] m. A keypoints-only refinement of a car with few
// visible keypoints can run off along the depth direction (measured: x =
// -3e6 m on a held-out frame with --box-sigma 0); such a result is dropped for
// the lifted box instead of being written.
bool Plausible(const Box3d& b) {
  for (int k = 0; k < 3; ++k) {
    if (!(std::abs(b.location_in_cam[k]) <= limits::kMaxDistanceM)) return false;
  }
  return std::isfinite(b.yaw) && b.dims.h > 0 && b.dims.w > 0 && b.dims.l > 0 &&
         b.dims.h <= limits::kMaxDimensionM && b.dims.w <= limits::kMaxDimensionM &&
         b.dims.l <= limits::kMaxDimensionM;
}

}  // namespace

void DetectorOptions::Check() const {
  if (threads < 1 || threads > 256) {
    throw std::invalid_argument("detector: threads = " + std::to_string(threads) + " (1..256)");
  }
  if (!(score_threshold >= 0 && score_threshold < 1)) {
    throw std::invalid_argument("detector: score_threshold = " + std::to_string(score_threshold) +
                                " (must be in [0, 1))");
  }
  if (!(visibility_threshold > 0 && visibility_threshold < 1)) {
    throw std::invalid_argument("detector: visibility_threshold = " +
                                std::to_string(visibility_threshold) + " (must be in (0, 1))");
  }
  if (dims_mode != "mixture" && dims_mode != "argmax") {
    throw std::invalid_argument("detector: dims_mode = '" + dims_mode + "' (mixture or argmax)");
  }
  if (!(lift_fit_huber >= 0.0) || !std::isfinite(lift_fit_huber)) {
    throw std::invalid_argument("detector: lift_fit_huber = " + std::to_string(lift_fit_huber) +
                                " (must be finite and >= 0)");
  }
  if (lift_fit != "pair" && lift_fit != "keypoints" && lift_fit != "keypoints_box") {
    throw std::invalid_argument("detector: lift_fit = '" + lift_fit + "' (pair, keypoints or keypoints_box)");
  }
  if (score_mode != "auto" && score_mode != "class" && score_mode != "geometric" &&
      score_mode != "class_geometric") {
    throw std::invalid_argument("detector: score_mode = '" + score_mode +
                                "' (auto, class, geometric or class_geometric)");
  }
  if (geometric_confidence != "extent" && geometric_confidence != "depth") {
    throw std::invalid_argument("detector: geometric_confidence = '" + geometric_confidence + "' (extent or depth)");
  }
  if (orientation_sigma_scale && !(*orientation_sigma_scale > 0.0 && std::isfinite(*orientation_sigma_scale))) {
    throw std::invalid_argument("detector: orientation_sigma_scale = " + std::to_string(*orientation_sigma_scale) +
                                " (must be finite and > 0)");
  }
  if (covariance_dims_sigmas &&
      !(covariance_dims_sigmas->allFinite() && (covariance_dims_sigmas->array() >= 0.0).all())) {
    throw std::invalid_argument("detector: covariance_dims_sigmas = (" +
                                std::to_string((*covariance_dims_sigmas)(0)) + ", " +
                                std::to_string((*covariance_dims_sigmas)(1)) + ", " +
                                std::to_string((*covariance_dims_sigmas)(2)) + ") (must be >= 0)");
  }
  if (covariance_shift_sigmas &&
      !(covariance_shift_sigmas->allFinite() && (covariance_shift_sigmas->array() >= 0.0).all())) {
    throw std::invalid_argument("detector: covariance_shift_sigmas = (" +
                                std::to_string((*covariance_shift_sigmas)(0)) + ", " +
                                std::to_string((*covariance_shift_sigmas)(1)) + ") (must be >= 0)");
  }
  if (!(cut_side_margin >= 0.0 && cut_side_margin <= 0.5)) {
    throw std::invalid_argument("detector: cut_side_margin = " + std::to_string(cut_side_margin) +
                                " (a fraction of the box in [0, 0.5])");
  }
  if (flip_average != "auto" && flip_average != "on" && flip_average != "off") {
    throw std::invalid_argument("detector: flip_average \"" + flip_average + "\" (auto, on or off)");
  }
  refine_options.Check();
  frame_ground_options.Check();
  if (frame_ground && !refine && lift_fit == "pair") {
    throw std::invalid_argument("detector: frame_ground needs refine or a lift fit (lift_fit keypoints or keypoints_box)");
  }
  const bool custom = input_width != 0 || input_height != 0;
  if (custom && (input_width < 32 || input_height < 32 || input_width % 32 != 0 || input_height % 32 != 0)) {
    throw std::invalid_argument("detector: input size " + std::to_string(input_width) + "x" +
                                std::to_string(input_height) + " (multiples of 32, or 0 for the model's)");
  }
}

std::string DetectorOptions::ResolvedScoreMode() const {
  if (score_mode != "auto") return score_mode;
  return "class_geometric";
}

kitti::Object Detection::ToKittiObject() const {
  kitti::Object o;
  o.type = "Car";
  o.truncation = -1;
  o.occlusion = -1;
  o.box2d = box2d;
  o.score = score;
  if (has_box3d) {
    o.box = box;
    o.alpha = AlphaFromYaw(box.yaw, box.location_in_cam.x(), box.location_in_cam.z());
  } else {
    o.alpha = orientation.alpha;
    o.box.dims = Dimensions{-1, -1, -1};
    o.box.location_in_cam = Eigen::Vector3d(-1000, -1000, -1000);
    o.box.yaw = -10;
  }
  return o;
}

cv::Mat ToBgr8(const cv::Mat& image) {
  if (image.empty()) throw std::invalid_argument("empty image");
  cv::Mat eight;
  if (image.depth() == CV_8U) {
    eight = image;
  } else if (image.depth() == CV_16U) {
    image.convertTo(eight, CV_8U, 1.0 / 257.0);
  } else {
    throw std::invalid_argument("unsupported pixel depth (8- or 16-bit images only)");
  }
  cv::Mat bgr;
  switch (eight.channels()) {
    case 1: cv::cvtColor(eight, bgr, cv::COLOR_GRAY2BGR); break;
    case 3: bgr = eight; break;
    case 4: cv::cvtColor(eight, bgr, cv::COLOR_BGRA2BGR); break;
    default: throw std::invalid_argument("unsupported channel count " + std::to_string(eight.channels()));
  }
  return bgr;
}

struct Detector::Impl {
  DetectorOptions options;
  LoadedModel model;
  torch::Device device{torch::kCPU};
  Eigen::Vector3d dims_sigmas = Eigen::Vector3d::Zero();   // resolved nuisances
  Eigen::Vector2d shift_sigmas = Eigen::Vector2d::Zero();
  double orientation_sigma_scale = 1.0;
  bool flip_average = false;  // resolved
};

Detector::Detector(const std::string& model_path, DetectorOptions options) : impl_(new Impl) {
  options.Check();
  impl_->options = options;
  impl_->model = LoadModelFile(model_path);
  const std::optional<CovarianceCalibration>& calibration = impl_->model.calibration;
  impl_->dims_sigmas = options.covariance_dims_sigmas.value_or(
      calibration ? calibration->dims_sigmas : Eigen::Vector3d::Zero());
  impl_->shift_sigmas = options.covariance_shift_sigmas.value_or(
      calibration ? calibration->shift_sigmas : Eigen::Vector2d::Zero());
  impl_->orientation_sigma_scale =
      options.orientation_sigma_scale.value_or(calibration ? calibration->orientation_sigma_scale : 1.0);
  impl_->flip_average = options.flip_average == "on" ||
                        (options.flip_average == "auto" && impl_->model.config.train.flip_probability > 0.0);
  impl_->device = torch::Device(options.device);
  at::globalContext().setFlushDenormal(true);  // see trainer.cc
  impl_->model.net->to(impl_->device);
  impl_->model.net->eval();
}

Detector::~Detector() = default;

const NetworkConfig& Detector::config() const { return impl_->model.config; }
const std::vector<CadTemplate>& Detector::templates() const { return impl_->model.templates; }
const DetectorOptions& Detector::options() const { return impl_->options; }
bool Detector::flip_average() const { return impl_->flip_average; }
const std::optional<CovarianceCalibration>& Detector::calibration() const { return impl_->model.calibration; }
const Eigen::Vector3d& Detector::covariance_dims_sigmas() const { return impl_->dims_sigmas; }
const Eigen::Vector2d& Detector::covariance_shift_sigmas() const { return impl_->shift_sigmas; }
double Detector::orientation_sigma_scale() const { return impl_->orientation_sigma_scale; }

std::vector<Detection> Detector::Detect(const cv::Mat& image,
                                        const Camera& camera,
                                        DetectTimings* timings) const {
  using Clock = std::chrono::steady_clock;
  auto ms = [](Clock::time_point a, Clock::time_point b) {
    return std::chrono::duration<double, std::milli>(b - a).count();
  };
  const auto start = Clock::now();
  const cv::Mat bgr = ToBgr8(image);
  const NetworkConfig& config = impl_->model.config;
  const int w = impl_->options.input_width > 0 ? impl_->options.input_width : config.input_width;
  const int h = impl_->options.input_height > 0 ? impl_->options.input_height : config.input_height;
  cv::Mat resized;
  cv::resize(bgr, resized, cv::Size(w, h), 0, 0, cv::INTER_AREA);
  if (!resized.isContinuous()) resized = resized.clone();
  torch::set_num_threads(impl_->options.threads);
  const torch::Tensor input =
      NormaliseImages(torch::from_blob(resized.data, {1, h, w, 3}, torch::kUInt8).clone().to(impl_->device),
                      config.preprocess);
  const auto network_start = Clock::now();
  double stage_ms[3] = {0, 0, 0};
  const double sx = static_cast<double>(w) / bgr.cols, sy = static_cast<double>(h) / bgr.rows;
  const NetworkDetections raw =
      impl_->model.net->Detect(input, {ScaleProjection(camera.projection(), sx, sy)}, stage_ms,
                               impl_->flip_average)[0];
  if (timings != nullptr) {
    timings->preprocess_ms = ms(start, network_start);
    timings->backbone_ms = stage_ms[0];
    timings->rpn_ms = stage_ms[1];
    timings->heads_ms = stage_ms[2];
    timings->lift_ms = 0;
    timings->refine_ms = 0;
  }
  // Network pixels -> original pixels (inverse of ScalePixel).
  auto back = [&](double u, double v) {
    return Eigen::Vector2d((u + 0.5) / sx - 0.5, (v + 0.5) / sy - 0.5);
  };
  const torch::Tensor boxes = raw.boxes.to(torch::kCPU, torch::kDouble).contiguous();
  const torch::Tensor scores = raw.scores.to(torch::kCPU, torch::kDouble).contiguous();
  const torch::Tensor keypoints = raw.keypoints.to(torch::kCPU, torch::kDouble).contiguous();
  const torch::Tensor visibility = raw.visibility.to(torch::kCPU, torch::kDouble).contiguous();
  const torch::Tensor sigma = raw.keypoint_sigma.to(torch::kCPU, torch::kDouble).contiguous();
  const torch::Tensor orientation = raw.orientation.to(torch::kCPU, torch::kDouble).contiguous();
  const torch::Tensor class_probs = raw.class_probs.to(torch::kCPU, torch::kDouble).contiguous();
  const torch::Tensor dims = raw.dims.to(torch::kCPU, torch::kDouble).contiguous();
  const torch::Tensor dims_per_class = raw.dims_per_class.to(torch::kCPU, torch::kDouble).contiguous();
  const int64_t n = boxes.size(0);
  const int64_t classes = class_probs.size(1);
  const double scale = 0.5 * (1.0 / sx + 1.0 / sy);
  const RefineOptions& refine_options = impl_->options.refine_options;
  // The box fit drops the sides that this image's border cuts.
  const Camera image_camera = camera.WithImageSize(bgr.cols, bgr.rows);
  std::vector<Detection> detections;
  // Per detection: the fitted lift's covariance at the fit's own sigmas,
  // which the frame ground weighs (unset without a fit).
  std::vector<std::optional<Eigen::Matrix4d>> ground_weights;
  for (int64_t i = 0; i < n; ++i) {
    Detection d;
    std::optional<Eigen::Matrix4d> ground_weight;
    d.class_score = d.score = scores.data_ptr<double>()[i];
    if (d.score < impl_->options.score_threshold) continue;
    const double* b = boxes.data_ptr<double>() + 4 * i;
    const Eigen::Vector2d a = back(b[0], b[1]), c = back(b[2], b[3]);
    d.box2d << a.x(), a.y(), c.x(), c.y();
    ObjectObservation observation;
    for (int j = 0; j < kNumKeypoints; ++j) {
      const double* k = keypoints.data_ptr<double>() + (i * kNumKeypoints + j) * 2;
      d.keypoints[j] = back(k[0], k[1]);
      d.visibility[j] = visibility.data_ptr<double>()[i * kNumKeypoints + j];
      d.keypoint_sigma_px[j] = std::max(0.05, sigma.data_ptr<double>()[i * kNumKeypoints + j] * scale);
      observation.uv_in_image[j] = d.keypoints[j];
    }
    // The sides of the box that the image border cuts (those the box fit
    // drops), and the keypoints predicted next to them
    // (DetectorOptions::cut_side_margin).
    const double margin = impl_->options.cut_side_margin;
    const std::array<bool, 4> inside = BoxFitError::SidesInsideImage(
        d.box2d, bgr.cols, bgr.rows, refine_options.noise.border_margin_px);
    const double bw = d.box2d(2) - d.box2d(0), bh = d.box2d(3) - d.box2d(1);
    auto next_to_cut_side = [&](int j) {
      const Eigen::Vector2d& uv = d.keypoints[j];
      return margin > 0.0 && ((!inside[0] && uv.x() < d.box2d(0) + margin * bw) ||
                              (!inside[1] && uv.y() < d.box2d(1) + margin * bh) ||
                              (!inside[2] && uv.x() > d.box2d(2) - margin * bw) ||
                              (!inside[3] && uv.y() > d.box2d(3) - margin * bh));
    };
    // The box's top and bottom sides' sigma (0: the left and right ones').
    const RefineOptions::NoiseModel& noise = refine_options.noise;
    const double box_sigma_v_px = noise.box_sigma_v_px > 0.0 ? noise.box_sigma_v_px : noise.box_sigma_px;
    double min_sigma = 1e30;  // over the keypoints the geometry uses
    for (int j = 0; j < kNumKeypoints; ++j) {
      if (!(d.visibility[j] >= impl_->options.visibility_threshold)) continue;
      if (next_to_cut_side(j)) {
        ++d.cut_side_keypoints;
      } else {
        d.keypoint_used[j] = true;
        min_sigma = std::min(min_sigma, d.keypoint_sigma_px[j]);
      }
    }
    // The solver's sigma of keypoint j: the network's, at most 1000 times the
    // smallest in use (the confidence floor of the earlier observation model,
    // 1e-6, kept so that results do not change).
    auto solver_sigma = [&](int j) { return std::min(d.keypoint_sigma_px[j], 1e3 * min_sigma); };
    for (int j = 0; j < kNumKeypoints; ++j) {
      if (d.keypoint_used[j]) observation.sigma_px[j] = solver_sigma(j);
    }
    d.orientation_bins.assign(orientation.data_ptr<double>() + i * kNumOrientationBins,
                              orientation.data_ptr<double>() + (i + 1) * kNumOrientationBins);
    d.orientation = OrientationPrior::FromBins(d.orientation_bins);
    d.orientation.sigma *= impl_->orientation_sigma_scale;
    d.template_probs.assign(class_probs.data_ptr<double>() + i * classes,
                            class_probs.data_ptr<double>() + (i + 1) * classes);
    d.template_id = static_cast<int>(std::max_element(d.template_probs.begin(), d.template_probs.end()) -
                                     d.template_probs.begin());
    if (impl_->options.dims_mode == "argmax") {
      const double* dm = dims.data_ptr<double>() + 3 * i;
      d.dims = Dimensions{dm[0], dm[1], dm[2]};
    } else {
      Eigen::Vector3d log_hwl = Eigen::Vector3d::Zero();
      for (int64_t c = 0; c < classes; ++c) {
        const double* dm = dims_per_class.data_ptr<double>() + 3 * (i * classes + c);
        log_hwl += d.template_probs[c] * Eigen::Vector3d(std::log(dm[0]), std::log(dm[1]), std::log(dm[2]));
      }
      d.dims = Dimensions::FromHwl(log_hwl.array().exp().matrix());
    }
    observation.dims = d.dims;
    observation.orientation = d.orientation;
    observation.box2d = d.box2d;
    const CadTemplate& cad = impl_->model.templates[d.template_id];
    const auto lift_start = Clock::now();
    // The lift fit's options: the refiner's box sigmas, the Huber threshold
    // in sigmas.
    const LiftOptions lift_options = [&] {
      LiftOptions o = refine_options.lift;
      if (impl_->options.lift_fit == "pair") return o;
      o.fit_keypoints = true;
      o.fit_huber = impl_->options.lift_fit_huber;
      if (impl_->options.lift_fit == "keypoints_box" && noise.use_box_fit) {
        o.fit_box_sigma = noise.box_sigma_px;
        o.fit_box_sigma_v = box_sigma_v_px;
        o.fit_box_border_margin_px = noise.border_margin_px;
      }
      return o;
    }();
    bool lifted = Lift(observation, cad, image_camera, lift_options, &d.lift);
    if (!lifted && d.lift.status == LiftStatus::kNoVisiblePair && impl_->options.hidden_pair_fallback) {
      // The pair whose less visible point is the most visible, of those
      // with no point next to a cut side (those stay out): its points count
      // as visible, weighted by their own sigmas.
      int best = -1;
      double best_visibility = -1.0;
      for (int p = 0; p < kNumVerticalPairs; ++p) {
        const VerticalPair& pair = cad.vertical_pairs[p];
        if (next_to_cut_side(pair.top) || next_to_cut_side(pair.bottom)) continue;
        const double v = std::min(d.visibility[pair.top], d.visibility[pair.bottom]);
        if (v > best_visibility) {
          best_visibility = v;
          best = p;
        }
      }
      if (best >= 0) {
        const VerticalPair& pair = cad.vertical_pairs[best];
        // Tried on a copy: the pair counts as used only if it lifts. A pair
        // point surer than every keypoint in use lowers the smallest sigma,
        // and with it the cap of every sigma.
        const double kept_min_sigma = min_sigma;
        min_sigma = std::min({min_sigma, d.keypoint_sigma_px[pair.top], d.keypoint_sigma_px[pair.bottom]});
        ObjectObservation with_pair = observation;
        for (int j = 0; j < kNumKeypoints; ++j) {
          if (d.keypoint_used[j] || j == pair.top || j == pair.bottom) with_pair.sigma_px[j] = solver_sigma(j);
        }
        lifted = Lift(with_pair, cad, image_camera, lift_options, &d.lift);
        d.lift_from_hidden_pair = lifted;
        if (lifted) {
          observation = with_pair;
          d.keypoint_used[pair.top] = d.keypoint_used[pair.bottom] = true;
        } else {
          min_sigma = kept_min_sigma;
        }
      }
    }
    if (lifted && d.lift.keypoints_fitted > 0) {
      d.lift_chi2 = d.lift.chi2;
      d.lift_dof = d.lift.dof;
      if (impl_->options.residual_scale) d.lift_residual_scale = d.lift.residual_scale;
    }
    if (lifted && Plausible(d.lift.box)) {
      d.has_box3d = true;
      d.box = d.lift.box;
      // The lift's depth Z = f * dk_y * h / h_p - t_z: its relative error is
      // that of the pairs' image heights (their points' sigmas) and of the
      // height h (the calibrated dims sigma, log space).
      const double relative =
          std::hypot(d.lift.relative_depth_sigma * std::sqrt(d.lift_residual_scale), impl_->dims_sigmas(0));
      d.lift_depth_sigma_m = std::abs(d.lift.depth_m) * relative;
      // With refinement only a refined covariance gives a geometric
      // confidence (the lift's sigma is of another scale) and frame_ground
      // weighs the refined cars.
      if (!impl_->options.refine) {
        if (d.lift.keypoints_fitted > 0) {
          const Eigen::Vector3d& t = d.box.location_in_cam;
          Eigen::Matrix4d c = Eigen::Matrix4d::Zero();
          c.topLeftCorner<3, 3>() = d.lift.location_covariance +
                                    impl_->dims_sigmas(0) * impl_->dims_sigmas(0) * t * t.transpose();
          c(3, 3) = d.orientation.sigma * d.orientation.sigma;
          // The frame ground's update weighs the fit at its sigmas
          // (DetectorOptions::residual_scale); the reported covariance
          // is widened by the residuals.
          ground_weight = c;
          c.topLeftCorner<3, 3>() += (d.lift_residual_scale - 1.0) * d.lift.location_covariance;
          d.lift_covariance = c;
        }
        // The fit's covariance; the pair lift has its depth sigma alone, along z.
        const std::string& mode = impl_->options.geometric_confidence;
        d.geometric_confidence =
            d.lift_covariance
                ? GeometricConfidence(*d.lift_covariance, d.box, mode)
                : GeometricConfidence(
                      Eigen::Matrix2d(Eigen::Vector2d(0.0, d.lift_depth_sigma_m * d.lift_depth_sigma_m).asDiagonal()),
                      d.box, mode);
      }
    }
    const auto refine_start = Clock::now();
    if (timings != nullptr) timings->lift_ms += ms(lift_start, refine_start);
    if (impl_->options.refine && d.has_box3d) {
      RefineOptions o = refine_options;
      // The nuisances replace refine_options.covariance's; they apply to the
      // TinySolver back end only (held dims), and are zero otherwise.
      const bool nuisances = !o.priors.refine_dimensions &&
                             o.solver.backend != RefineOptions::Backend::kCeresProblem;
      o.covariance.dims_sigma_fraction =
          nuisances ? impl_->dims_sigmas : Eigen::Vector3d::Zero();
      o.covariance.keypoint_shift_sigma_px.setZero();
      std::vector<double> sigmas;
      for (int j = 0; j < kNumKeypoints; ++j) {
        if (d.keypoint_used[j]) sigmas.push_back(d.keypoint_sigma_px[j]);
      }
      if (nuisances && !sigmas.empty()) {  // a lifted box has >= 2 visible keypoints
        std::nth_element(sigmas.begin(), sigmas.begin() + sigmas.size() / 2, sigmas.end());
        o.covariance.keypoint_shift_sigma_px =
            impl_->shift_sigmas * std::min(sigmas[sigmas.size() / 2], 1e3);
      }
      o.covariance.compute = o.covariance.compute || impl_->options.ResolvedScoreMode() != "class" ||
                             impl_->options.frame_ground;
      if (LiftAndRefine(observation, cad, image_camera, o, &d.refinement) &&
          !(d.refinement.quality_flags & kQualityBehindCamera) && Plausible(d.refinement.box)) {
        d.refined = true;
        d.box = d.refinement.box;
        if (d.refinement.covariance) {
          // The refined fit's chi-square (RefineSummary::chi2: the used
          // keypoints and the uncut box sides, the priors left out) widens
          // the whole covariance, the nuisances' part too.
          d.refine_chi2 = d.refinement.summary.chi2;
          d.refine_dof = d.refinement.summary.dof;
          if (impl_->options.residual_scale) d.refine_residual_scale = d.refinement.summary.residual_scale;
          ground_weight = *d.refinement.covariance;
          *d.refinement.covariance *= d.refine_residual_scale;
        }
        if (d.refinement.covariance) {
          d.geometric_confidence =
              GeometricConfidence(*d.refinement.covariance, d.box, impl_->options.geometric_confidence);
        }
      }
      if (timings != nullptr) timings->refine_ms += ms(refine_start, Clock::now());
    }
    ground_weights.push_back(ground_weight);
    detections.push_back(std::move(d));
  }
  if (impl_->options.frame_ground) {  // timed as part of the refinement
    const auto ground_start = Clock::now();
    std::vector<FrameGroundObject> objects;
    std::vector<Detection*> owners;
    // The refined cars, or without refinement the fitted lifts.
    const bool refined = impl_->options.refine;
    for (Detection& d : detections) {
      const std::optional<Eigen::Matrix4d>& covariance = refined ? d.refinement.covariance : d.lift_covariance;
      if ((refined && !d.refined) || !d.has_box3d || !covariance) continue;
      FrameGroundObject o{d.box, *covariance, d.class_score >= impl_->options.frame_ground_min_class_score, {}};
      if (ground_weights[&d - detections.data()]) {
        o.covariance = *ground_weights[&d - detections.data()];
        o.reported_covariance = *covariance;
      }
      objects.push_back(o);
      owners.push_back(&d);
    }
    const FrameGroundResult ground = ApplyFrameGround(objects, impl_->options.frame_ground_options);
    for (size_t k = 0; k < owners.size(); ++k) {
      if (!ground.applied[k] || !Plausible(ground.boxes[k])) continue;
      Detection& d = *owners[k];
      d.box = ground.boxes[k];
      (refined ? d.refinement.covariance : d.ground_covariance) = ground.covariances[k];
      if (refined) d.refinement.box = ground.boxes[k];
      d.ground_corrected = true;
      d.ground_scale = ground.scale[k];
      d.geometric_confidence = GeometricConfidence(ground.covariances[k], d.box, impl_->options.geometric_confidence);
    }
    if (timings != nullptr) timings->refine_ms += ms(ground_start, Clock::now());
  }
  const std::string score_mode = impl_->options.ResolvedScoreMode();
  if (score_mode != "class") {
    double lowest = 1.0;
    for (const Detection& d : detections) {
      if (d.geometric_confidence > 0) lowest = std::min(lowest, d.geometric_confidence);
    }
    for (Detection& d : detections) {
      const double g = d.geometric_confidence > 0 ? d.geometric_confidence : lowest;
      d.score = score_mode == "geometric" ? g * (d.geometric_confidence > 0 ? 1.0 : d.class_score)
                                                         : g * d.class_score;
    }
  }
  return detections;
}

double GeometricConfidence(const Eigen::Matrix2d& cov_xz, const Box3d& box, const std::string& mode) {
  if (mode != "extent" && mode != "depth") {
    throw std::invalid_argument("GeometricConfidence: mode = '" + mode + "' (extent or depth)");
  }
  if (!cov_xz.allFinite()) return 0.0;
  if (mode == "extent" && !(box.dims.l > 0.0 && box.dims.w > 0.0)) return 0.0;
  if (mode == "depth") return cov_xz(1, 1) >= 0.0 ? 1.0 / (1.0 + std::sqrt(cov_xz(1, 1))) : 0.0;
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

double GeometricConfidence(const Eigen::Matrix4d& cov_xyz_yaw, const Box3d& box, const std::string& mode) {
  Eigen::Matrix2d c;
  c << cov_xyz_yaw(0, 0), cov_xyz_yaw(0, 2), cov_xyz_yaw(2, 0), cov_xyz_yaw(2, 2);
  return GeometricConfidence(c, box, mode);
}

std::string DefaultModelPath() {
  if (const char* env = std::getenv("KEYLIFT_MODEL")) return env;
  const std::string in_source = std::string(KEYLIFT_SOURCE_DIR) + "/models/keylift_small.pt";
  if (std::filesystem::exists(in_source)) return in_source;
  return KEYLIFT_INSTALLED_MODEL;
}

ValidationResult Validate(const std::string& model_path,
                          const std::string& root,
                          const std::string& split,
                          int max_frames,
                          const DetectorOptions& options) {
  // The calibration below measures the orientation heads' own spreads.
  DetectorOptions raw = options;
  raw.orientation_sigma_scale = 1.0;
  const Detector detector(model_path, raw);
  const kitti::Dataset dataset(root);
  std::vector<std::string> ids =
      split.empty() ? dataset.IdsIn("label_2") : kitti::ReadImageSet(dataset.ImageSetPath(split));
  if (max_frames > 0 && static_cast<int>(ids.size()) > max_frames) ids.resize(max_frames);
  std::vector<kitti::EvalFrame> frames;
  CalibrationAccumulator calibration;
  double error_sum = 0.0;
  int64_t error_count = 0;
  for (const std::string& id : ids) {
    const LabelledFrame labelled = ReadLabelledFrame(dataset, id, cv::IMREAD_UNCHANGED, false);
    kitti::EvalFrame frame;
    frame.id = id;
    frame.ground_truth = labelled.labels;
    const std::vector<Detection> detections = detector.Detect(labelled.image, labelled.calib.camera2());
    for (const Detection& d : detections) frame.detections.push_back(d.ToKittiObject());
    if (labelled.has_keypoints) {
      const std::vector<kitti::KeypointLabel>& labels = labelled.keypoints;
      calibration.Add(detections, frame.ground_truth, labels);
      for (size_t g = 0; g < labels.size(); ++g) {
        if (!labels[g].labelled()) continue;
        // The best-overlapping detection, if IoU >= 0.5.
        const Eigen::Vector4d& gt = frame.ground_truth[g].box2d;
        double best = 0.5;
        const Detection* match = nullptr;
        for (const Detection& d : detections) {
          const double iou = kitti::ImageBoxOverlap(gt, d.box2d);
          if (iou >= best) {
            best = iou;
            match = &d;
          }
        }
        if (match == nullptr) continue;
        for (int j = 0; j < kNumKeypoints; ++j) {
          if (!labels[g].visible[j]) continue;
          error_sum += (match->keypoints[j] - labels[g].uv_in_image[j]).norm();
          ++error_count;
        }
      }
    }
    frames.push_back(std::move(frame));
  }
  const std::vector<kitti::EvaluationResult> results = kitti::EvaluateSets(
      frames, {kitti::OverlapThresholds::Strict(), kitti::OverlapThresholds::Loose()}, options.threads);
  ValidationResult v;
  v.frames = static_cast<int>(frames.size());
  const int moderate = static_cast<int>(kitti::Difficulty::kModerate);
  v.ap2d_moderate_r40 = results[0].Get(kitti::EvalClass::kCar, kitti::EvalMetric::kImage).curves[moderate].ApR40();
  v.ap3d_moderate_r40_iou07 = results[0].Get(kitti::EvalClass::kCar, kitti::EvalMetric::k3d).curves[moderate].ApR40();
  v.ap3d_moderate_r40_iou05 = results[1].Get(kitti::EvalClass::kCar, kitti::EvalMetric::k3d).curves[moderate].ApR40();
  v.mean_keypoint_error_px = error_count > 0 ? error_sum / error_count : 0.0;
  try {
    v.calibration = calibration.Finish(root + (split.empty() ? "" : " split " + split) + ", " +
                                       std::to_string(calibration.frames()) + " frames");
  } catch (const std::exception& e) {  // too few cars; never a reason to stop training
    v.calibration_error = e.what();
  }
  return v;
}

}  // namespace keylift::network
