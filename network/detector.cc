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

#include "kitti/calib.h"
#include "network/data.h"
#include "inference/from_heads.h"
#include "network/keylift_net.h"
#include "network/model_file.h"
#include "solver/geometry.h"

namespace keylift::network {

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
namespace {

// DetectorOptions::geometric_confidence's enum; throws std::invalid_argument
// for an unknown name.
inference::GeometricConfidenceMode GeometricMode(const std::string& name) {
  inference::GeometricConfidenceMode mode;
  if (!inference::StringToGeometricConfidenceMode(name, &mode)) {
    throw std::invalid_argument("GeometricConfidence: mode = '" + name + "' (extent or depth)");
  }
  return mode;
}

void Require(bool known, const char* field) {
  if (!known) throw std::invalid_argument(std::string("detector: unknown ") + field);
}

// The inference stages' options of the detector's (names checked by
// DetectorOptions::Check) with the model's resolved nuisances.
inference::InferenceOptions ToInferenceOptions(const DetectorOptions& options,
                                               const Eigen::Vector3d& dims_sigmas,
                                               const Eigen::Vector2d& shift_sigmas,
                                               double orientation_sigma_scale) {
  inference::InferenceOptions o;
  o.score_threshold = options.score_threshold;
  o.visibility_threshold = options.visibility_threshold;
  o.hidden_pair_fallback = options.hidden_pair_fallback;
  o.cut_side_margin = options.cut_side_margin;
  Require(inference::StringToDimsMode(options.dims_mode, &o.dims_mode), "dims_mode");
  o.orientation_sigma_scale = orientation_sigma_scale;
  Require(inference::StringToLiftFit(options.lift_fit, &o.lift_fit), "lift_fit");
  o.lift_fit_huber = options.lift_fit_huber;
  o.refine = options.refine;
  o.refine_options = options.refine_options;
  o.residual_scale = options.residual_scale;
  o.covariance_dims_sigmas = dims_sigmas;
  o.covariance_shift_sigmas = shift_sigmas;
  o.frame_ground = options.frame_ground;
  o.frame_ground_options = options.frame_ground_options;
  o.frame_ground_min_class_score = options.frame_ground_min_class_score;
  Require(inference::StringToScoreMode(options.ResolvedScoreMode(), &o.score_mode), "score_mode");
  o.geometric_confidence = GeometricMode(options.geometric_confidence);
  return o;
}

// The network's detections, decoded into the original image's pixels: the
// inference stages' input. raw: boxes [D, 4], keypoints [D, 14, 2] and
// keypoint_sigma [D, 14] in network pixels; sx, sy the network's size over
// the image's.
std::vector<inference::DetectionHeads> DecodeHeads(const NetworkDetections& raw, double sx, double sy) {
  // Network pixels -> original pixels (inverse of ScalePixel).
  auto back = [&](double u, double v) { return Eigen::Vector2d((u + 0.5) / sx - 0.5, (v + 0.5) / sy - 0.5); };
  auto cpu = [](const torch::Tensor& t) { return t.to(torch::kCPU, torch::kDouble).contiguous(); };
  const torch::Tensor boxes = cpu(raw.boxes), scores = cpu(raw.scores), keypoints = cpu(raw.keypoints);
  const torch::Tensor visibility = cpu(raw.visibility), sigma = cpu(raw.keypoint_sigma);
  const torch::Tensor orientation = cpu(raw.orientation), class_probs = cpu(raw.class_probs);
  const torch::Tensor dims = cpu(raw.dims), dims_per_class = cpu(raw.dims_per_class);
  const int64_t n = boxes.size(0);
  const int64_t classes = class_probs.size(1);
  const double scale = 0.5 * (1.0 / sx + 1.0 / sy);
  std::vector<inference::DetectionHeads> heads(n);
  for (int64_t i = 0; i < n; ++i) {
    inference::DetectionHeads& d = heads[i];
    d.class_score = scores.data_ptr<double>()[i];
    const double* b = boxes.data_ptr<double>() + 4 * i;
    const Eigen::Vector2d a = back(b[0], b[1]), c = back(b[2], b[3]);
    d.box2d << a.x(), a.y(), c.x(), c.y();
    for (int j = 0; j < kNumKeypoints; ++j) {
      const double* k = keypoints.data_ptr<double>() + (i * kNumKeypoints + j) * 2;
      d.keypoints[j] = back(k[0], k[1]);
      d.visibility[j] = visibility.data_ptr<double>()[i * kNumKeypoints + j];
      d.keypoint_sigma_px[j] = std::max(0.05, sigma.data_ptr<double>()[i * kNumKeypoints + j] * scale);
    }
    d.orientation_bins.assign(orientation.data_ptr<double>() + i * kNumOrientationBins,
                              orientation.data_ptr<double>() + (i + 1) * kNumOrientationBins);
    d.class_probs.assign(class_probs.data_ptr<double>() + i * classes,
                         class_probs.data_ptr<double>() + (i + 1) * classes);
    for (int64_t c = 0; c < classes; ++c) {
      const double* dm = dims_per_class.data_ptr<double>() + 3 * (i * classes + c);
      d.dims_per_class.push_back(Dimensions{dm[0], dm[1], dm[2]});
    }
    const double* dm = dims.data_ptr<double>() + 3 * i;
    d.dims = Dimensions{dm[0], dm[1], dm[2]};
  }
  return heads;
}

// A Detection (the detector's public result) of one object's stage results.
Detection ToDetection(const inference::DetectedObject& o, const inference::InferenceOptions& options) {
  Detection d;
  const inference::DetectionHeads& heads = o.heads;
  d.box2d = heads.box2d;
  d.score = o.score;
  d.class_score = heads.class_score;
  d.geometric_confidence = o.geometric_confidence;
  d.keypoints = heads.keypoints;
  d.visibility = heads.visibility;
  d.keypoint_sigma_px = heads.keypoint_sigma_px;
  d.orientation_bins = heads.orientation_bins;
  d.orientation = *o.selected.observation.orientation;
  d.template_probs = heads.class_probs;
  d.template_id = o.selected.template_id;
  d.dims = o.selected.observation.dims;
  d.cut_side_keypoints = o.selected.cut_side_keypoints;
  const inference::LiftedObject& lifted = o.lifted;
  d.lift = lifted.lift;
  d.lift_from_hidden_pair = lifted.from_hidden_pair;
  d.keypoint_used = lifted.used;
  d.lift_chi2 = lifted.chi2;
  d.lift_dof = lifted.dof;
  d.lift_residual_scale = lifted.residual_scale;
  d.has_box3d = lifted.has_box3d;
  if (d.has_box3d) d.lift_depth_sigma_m = lifted.depth_sigma_m;
  if (!options.refine) d.lift_covariance = lifted.covariance;
  if (o.refined) {
    d.refinement = o.refined->refinement;
    d.refined = o.refined->refined;
    if (d.refined) {
      // The reported covariance is the widened one (RefinedObject::covariance).
      d.refinement.covariance = o.refined->covariance;
      d.refine_chi2 = o.refined->chi2;
      d.refine_dof = o.refined->dof;
      d.refine_residual_scale = o.refined->residual_scale;
    }
  }
  if (o.ground) {
    d.ground_corrected = true;
    d.ground_scale = o.ground->scale;
    if (d.refined) {
      d.refinement.box = o.ground->box;
      d.refinement.covariance = o.ground->covariance;
    } else {
      d.ground_covariance = o.ground->covariance;
    }
  }
  if (d.has_box3d) d.box = o.box();
  return d;
}

}  // namespace

struct Detector::Impl {
  DetectorOptions options;
  LoadedModel model;
  torch::Device device{torch::kCPU};
  Eigen::Vector3d dims_sigmas = Eigen::Vector3d::Zero();   // resolved nuisances
  Eigen::Vector2d shift_sigmas = Eigen::Vector2d::Zero();
  double orientation_sigma_scale = 1.0;
  bool flip_average = false;  // resolved
  inference::InferenceOptions inference;  // of the options, with the resolved nuisances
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
  impl_->inference = ToInferenceOptions(options, impl_->dims_sigmas, impl_->shift_sigmas,
                                        impl_->orientation_sigma_scale);
  impl_->inference.Check();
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
  // The box fit drops the sides that this image's border cuts.
  const Camera image_camera = camera.WithImageSize(bgr.cols, bgr.rows);
  inference::InferenceTimings stage_timings;
  const std::vector<inference::DetectedObject> objects =
      inference::FromHeads(DecodeHeads(raw, sx, sy), impl_->model.templates, image_camera, impl_->inference,
                           &stage_timings);
  if (timings != nullptr) {
    timings->preprocess_ms = std::chrono::duration<double, std::milli>(network_start - start).count();
    timings->backbone_ms = stage_ms[0];
    timings->rpn_ms = stage_ms[1];
    timings->heads_ms = stage_ms[2];
    timings->lift_ms = stage_timings.lift_ms;
    timings->refine_ms = stage_timings.refine_ms;
  }
  std::vector<Detection> detections;
  for (const inference::DetectedObject& o : objects) detections.push_back(ToDetection(o, impl_->inference));
  return detections;
}

double GeometricConfidence(const Eigen::Matrix2d& cov_xz, const Box3d& box, const std::string& mode) {
  return inference::GeometricConfidence(cov_xz, box, GeometricMode(mode));
}

double GeometricConfidence(const Eigen::Matrix4d& cov_xyz_yaw, const Box3d& box, const std::string& mode) {
  return inference::GeometricConfidence(cov_xyz_yaw, box, GeometricMode(mode));
}

std::string DefaultModelPath() {
  if (const char* env = std::getenv("KEYLIFT_MODEL")) return env;
  const std::string in_source = std::string(KEYLIFT_SOURCE_DIR) + "/models/keylift_small.pt";
  if (std::filesystem::exists(in_source)) return in_source;
  return KEYLIFT_INSTALLED_MODEL;
}

}  // namespace keylift::network
