// solver_bench: keylift's solver against cv::solvePnP on KITTI-like cars
// (issue 2, docs/PERFORMANCE.md "Solver").
//
// A seeded set of cars: (location, yaw) pairs resampled from the real KITTI
// Car labels, a CAD template per car, dims = the template's class mean with a
// little noise, KITTI P2. Visible keypoints are those on the camera-facing
// sides of the car (or the 8 nearest, --visibility nearest). For each
// condition (Gaussian pixel noise sigma in {0.5, 1, 2, 4} px, with and without
// 2 gross outliers) the same noisy observations go to six methods on one
// thread: Lift only, the lift fit (LiftOptions::fit_keypoints with the box
// sides), Lift + Refine, and cv::solvePnP EPNP / SQPNP / ITERATIVE
// on the same 2D-3D correspondences with known dims. Each car is timed on its
// own with std::chrono::steady_clock (data generation excluded; the methods
// take turns car by car); the bench
// prints a table, PASS/FAIL lines for the targets and writes JSON.
//
//   ./build/bench/solver_bench --cars 10000 --json solver_bench.json
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <map>
#include <optional>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include <CLI/CLI.hpp>
#include <Eigen/Core>
#include <Eigen/LU>
#include <ceres/version.h>
#include <nlohmann/json.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>

#include "cad_models/template_library.h"
#include "kitti/calib.h"
#include "kitti/dataset.h"
#include "kitti/image_sets.h"
#include "kitti/label.h"
#include "solver/box3d.h"
#include "solver/cad_template.h"
#include "solver/camera.h"
#include "solver/geometry.h"
#include "solver/lifting.h"
#include "solver/object_observation.h"
#include "solver/pose_refiner.h"

namespace keylift {
namespace {

constexpr int kImageWidth = 1242;
constexpr int kImageHeight = 375;
constexpr double kMinDepthM = 5.0;
constexpr double kMaxDepthM = 60.0;
constexpr double kPriorSigmaRad = 10.0 * kPi / 180.0;
constexpr double kDimsNoiseFraction = 0.03;  // 1-sigma, relative
constexpr double kFlipDeg = 30.0;
constexpr int kNumOutliers = 2;
constexpr double kOutlierMinPx = 20.0;
constexpr double kOutlierMaxPx = 60.0;
constexpr int kNearestVisible = 8;

double Deg(double rad) { return rad * 180.0 / kPi; }

// ---------------------------------------------------------------------------
// Inputs: KITTI Car poses and CAD templates.

struct LabelPose {
  Eigen::Vector3d location_in_cam;
  double yaw = 0.0;
  Dimensions dims;  // the label's own dims, used for template assignment
};

struct PosePool {
  std::vector<LabelPose> poses;
  int num_frames = 0;
};

// Every Car label of the frames of `split` ("all" = train + val) of the
// KITTI object root.
PosePool ReadCarPoses(const kitti::Dataset& dataset, const std::string& split) {
  std::vector<std::string> ids;
  for (const char* name : {"train", "val"}) {
    if (split != "all" && split != name) continue;
    const std::vector<std::string> set =
        kitti::ReadImageSet(dataset.ImageSetPath(name));
    ids.insert(ids.end(), set.begin(), set.end());
  }
  PosePool pool;
  for (const std::string& id : ids) {
    for (const kitti::Object& object : kitti::ReadLabelFile(dataset.LabelPath(id))) {
      if (object.type != "Car") continue;
      pool.poses.push_back(LabelPose{object.box.location_in_cam, object.box.yaw,
                                     object.box.dims});
    }
    ++pool.num_frames;
  }
  if (pool.poses.empty()) {
    throw std::runtime_error(dataset.split_dir() + "/label_2: no Car labels in split " +
                             split);
  }
  return pool;
}

struct TemplateSet {
  std::vector<cad::TemplateEntry> entries;
  std::string source;
  const CadTemplate& at(int index) const { return entries.at(index).cad; }
  int size() const { return static_cast<int>(entries.size()); }
};

// The car's template: keylift::cad's geometric-class assignment of the
// label's own dims.
int AssignTemplate(const TemplateSet& set, const LabelPose& pose) {
  return cad::AssignTemplate(pose.dims, set.entries);
}

// ---------------------------------------------------------------------------
// The car set and its noisy observations.

struct Car {
  Box3d truth;
  int template_index = 0;
  // Visibility of each keypoint (camera-facing sides or the nearest 8).
  std::array<bool, kNumKeypoints> visible{};
  bool has_visible_pair = false;
};

enum class Visibility { kSides, kNearest };

// Outward normals (object frame) of the sides a keypoint lies on: front +x,
// rear -x, left +z, right -z. Wheels sit on their lateral side; windshield and
// rear-window corners and headlights on the edge between the front (rear) and
// their lateral side, so they are seen from either.
std::vector<Eigen::Vector3d> KeypointSideNormals(int keypoint) {
  const Eigen::Vector3d front(1, 0, 0), rear(-1, 0, 0), left(0, 0, 1),
      right(0, 0, -1);
  switch (keypoint) {
    case kWheelFl:
    case kWheelRl:
      return {left};
    case kWheelFr:
    case kWheelRr:
      return {right};
    case kWindshieldTopL:
    case kWindshieldBottomL:
    case kHeadlightL:
      return {front, left};
    case kWindshieldTopR:
    case kWindshieldBottomR:
    case kHeadlightR:
      return {front, right};
    case kRearwindowTopL:
    case kRearwindowBottomL:
      return {rear, left};
    case kRearwindowTopR:
    case kRearwindowBottomR:
      return {rear, right};
  }
  return {};
}

// Camera centre of P2 = K [I | t] in camera 0: -t.
Eigen::Vector3d CameraCentre(const Camera& camera) {
  return -camera.translation();
}

std::array<bool, kNumKeypoints> VisibleKeypoints(const Box3d& box,
                                                 const CadTemplate& tmpl,
                                                 const Camera& camera,
                                                 Visibility mode) {
  std::array<bool, kNumKeypoints> visible{};
  const Eigen::Vector3d centre = CameraCentre(camera);
  const Eigen::Matrix3d rotation = RotationY(box.yaw);
  std::array<double, kNumKeypoints> distance{};
  for (int i = 0; i < kNumKeypoints; ++i) {
    const Eigen::Vector3d keypoint_in_cam = box.PointInCamera(tmpl.keypoints[i]);
    distance[i] = (keypoint_in_cam - centre).norm();
    if (mode == Visibility::kSides) {
      for (const Eigen::Vector3d& normal_in_obj : KeypointSideNormals(i)) {
        if ((rotation * normal_in_obj).dot(centre - keypoint_in_cam) > 0.0) {
          visible[i] = true;
        }
      }
    }
  }
  if (mode == Visibility::kNearest) {
    std::array<int, kNumKeypoints> order;
    for (int i = 0; i < kNumKeypoints; ++i) order[i] = i;
    std::sort(order.begin(), order.end(),
              [&](int a, int b) { return distance[a] < distance[b]; });
    for (int k = 0; k < kNearestVisible; ++k) visible[order[k]] = true;
  }
  return visible;
}

struct CarSet {
  std::vector<Car> cars;
  int rejected_draws = 0;  // label draws outside [5, 60] m or behind the camera
  int num_no_pair = 0;
  double mean_visible = 0.0;
  std::vector<int> cars_per_template;
};

CarSet MakeCars(const PosePool& pool,
                const TemplateSet& templates,
                const Camera& camera,
                Visibility visibility,
                int num_cars,
                uint64_t seed) {
  std::seed_seq seq{seed, uint64_t{1}};
  std::mt19937_64 rng(seq);
  std::uniform_int_distribution<size_t> pick(0, pool.poses.size() - 1);
  std::normal_distribution<double> unit(0.0, 1.0);
  CarSet set;
  set.cars_per_template.assign(templates.size(), 0);
  int total_visible = 0;
  const int max_draws = 100 * num_cars + 1000;
  int draws = 0;
  while (static_cast<int>(set.cars.size()) < num_cars) {
    if (++draws > max_draws) {
      throw std::runtime_error("too few KITTI Car labels with depth in [5, 60] m");
    }
    const LabelPose& pose = pool.poses[pick(rng)];
    Car car;
    car.template_index = AssignTemplate(templates, pose);
    const CadTemplate& tmpl = templates.at(car.template_index);
    const Dimensions& mean = tmpl.mean_dims;
    car.truth.location_in_cam = pose.location_in_cam;
    car.truth.yaw = WrapAngle(pose.yaw);
    car.truth.dims = Dimensions{mean.h * (1.0 + kDimsNoiseFraction * unit(rng)),
                                mean.w * (1.0 + kDimsNoiseFraction * unit(rng)),
                                mean.l * (1.0 + kDimsNoiseFraction * unit(rng))};
    const double z = car.truth.location_in_cam.z();
    bool keep = z >= kMinDepthM && z <= kMaxDepthM;
    for (int i = 0; keep && i < kNumKeypoints; ++i) {
      keep = camera.ProjectiveDepth(car.truth.PointInCamera(tmpl.keypoints[i])) > 0.5;
    }
    for (const Eigen::Vector3d& corner : car.truth.CornersInCamera()) {
      keep = keep && camera.ProjectiveDepth(corner) > 0.5;
    }
    if (!keep) {
      ++set.rejected_draws;
      continue;
    }
    car.visible = VisibleKeypoints(car.truth, tmpl, camera, visibility);
    for (const VerticalPair& pair : tmpl.vertical_pairs) {
      if (car.visible[pair.top] && car.visible[pair.bottom]) {
        car.has_visible_pair = true;
      }
    }
    for (bool v : car.visible) total_visible += v ? 1 : 0;
    if (!car.has_visible_pair) ++set.num_no_pair;
    ++set.cars_per_template[car.template_index];
    set.cars.push_back(car);
  }
  set.mean_visible = static_cast<double>(total_visible) / num_cars;
  return set;
}

struct Condition {
  double sigma_px = 1.0;
  int num_outliers = 0;
  std::string Name() const {
    std::ostringstream name;
    name << "sigma=" << sigma_px;
    if (num_outliers > 0) name << "+" << num_outliers << "out";
    return name.str();
  }
};

// The noisy observation of one car under one condition: keypoints with pixel
// noise (and outliers), the clipped projected-corner rectangle with noise, the
// orientation prior true alpha + N(0, 10 deg), the true dims.
ObjectObservation Observe(const Car& car,
                          const CadTemplate& tmpl,
                          const Camera& camera,
                          const Condition& condition,
                          std::mt19937_64* rng) {
  std::normal_distribution<double> noise(0.0, condition.sigma_px);
  std::normal_distribution<double> prior_noise(0.0, kPriorSigmaRad);
  ObjectObservation observation;
  std::vector<int> visible;
  for (int i = 0; i < kNumKeypoints; ++i) {
    const Eigen::Vector2d uv =
        camera.Project(car.truth.PointInCamera(tmpl.keypoints[i]));
    observation.uv_in_image[i] = uv + Eigen::Vector2d(noise(*rng), noise(*rng));
    if (car.visible[i]) {
      observation.sigma_px[i] = condition.sigma_px;
      visible.push_back(i);
    }
  }
  if (condition.num_outliers > 0) {
    std::shuffle(visible.begin(), visible.end(), *rng);
    std::uniform_real_distribution<double> magnitude(kOutlierMinPx, kOutlierMaxPx);
    std::uniform_real_distribution<double> direction(-kPi, kPi);
    const int n = std::min<int>(condition.num_outliers, visible.size());
    for (int k = 0; k < n; ++k) {
      const double r = magnitude(*rng);
      const double phi = direction(*rng);
      observation.uv_in_image[visible[k]] +=
          Eigen::Vector2d(r * std::cos(phi), r * std::sin(phi));
    }
  }
  // Kept cars have every corner in front of the camera (MakeCarSet).
  Eigen::Vector4d box = ProjectedRectangle(car.truth, camera).value();
  for (int k = 0; k < 4; ++k) box(k) += noise(*rng);
  // A detector's box stops at the image border; Refine drops such sides.
  box(0) = std::clamp(box(0), 0.0, kImageWidth - 1.0);
  box(2) = std::clamp(box(2), 0.0, kImageWidth - 1.0);
  box(1) = std::clamp(box(1), 0.0, kImageHeight - 1.0);
  box(3) = std::clamp(box(3), 0.0, kImageHeight - 1.0);
  if (box(2) > box(0) + 1.0 && box(3) > box(1) + 1.0) observation.box2d = box;
  observation.dims = car.truth.dims;
  OrientationPrior prior;
  prior.alpha = WrapAngle(car.truth.Alpha() + prior_noise(*rng));
  prior.sigma = kPriorSigmaRad;
  observation.orientation = prior;
  return observation;
}

// ---------------------------------------------------------------------------
// Methods.

enum class Method { kLift, kLiftFit, kLiftRefine, kEpnp, kSqpnp, kIterative };
constexpr std::array<Method, 6> kMethods = {Method::kLift, Method::kLiftFit, Method::kLiftRefine,
                                            Method::kEpnp,  Method::kSqpnp,   Method::kIterative};

const char* MethodName(Method method) {
  switch (method) {
    case Method::kLift: return "lift";
    case Method::kLiftFit: return "lift_fit";
    case Method::kLiftRefine: return "lift+refine";
    case Method::kEpnp: return "pnp_epnp";
    case Method::kSqpnp: return "pnp_sqpnp";
    case Method::kIterative: return "pnp_iterative";
  }
  return "?";
}

bool IsPnp(Method method) {
  return method == Method::kEpnp || method == Method::kSqpnp ||
         method == Method::kIterative;
}

struct Estimate {
  bool ok = false;
  bool no_pair = false;
  Eigen::Vector3d location_in_cam = Eigen::Vector3d::Zero();
  double yaw = 0.0;
  double tilt = 0.0;  // PnP: angle between R and the nearest pure y rotation
  int iterations = 0;  // Lift + Refine: solver iterations of the kept start
  std::string failure;  // why, when !ok
};

struct Solvers {
  const Camera* camera = nullptr;
  cv::Matx33d intrinsics;
  Eigen::Vector3d translation;  // t of P2 = K [I | t]
  RefineOptions refine_options;
  double keypoint_sigma_px = 1.0;  // px, every visible keypoint's (the condition's noise)
};

// cv::solvePnP on the visible keypoints (3D = template keypoint * known dims).
// P2 = K [I | t]: solvePnP with K returns R X + tvec = X_in_cam0 + t.
Estimate SolvePnpCar(const ObjectObservation& observation,
                     const CadTemplate& tmpl,
                     const Solvers& solvers,
                     int flag) {
  Estimate estimate;
  std::vector<cv::Point3d> object_points;
  std::vector<cv::Point2d> image_points;
  object_points.reserve(kNumKeypoints);
  image_points.reserve(kNumKeypoints);
  for (int i = 0; i < kNumKeypoints; ++i) {
    if (!observation.IsVisible(i)) continue;
    const Eigen::Vector3d keypoint_in_obj = tmpl.KeypointInObject(i, observation.dims);
    object_points.emplace_back(keypoint_in_obj.x(), keypoint_in_obj.y(),
                               keypoint_in_obj.z());
    image_points.emplace_back(observation.uv_in_image[i].x(),
                              observation.uv_in_image[i].y());
  }
  cv::Mat rvec, tvec;
  try {
    if (!cv::solvePnP(object_points, image_points, solvers.intrinsics,
                      cv::noArray(), rvec, tvec, false, flag)) {
      estimate.failure = "solvePnP returned false";
      return estimate;
    }
  } catch (const cv::Exception&) {
    // e.g. ITERATIVE's DLT start with < 6 non-planar points.
    estimate.failure = "cv::Exception";
    return estimate;
  }
  cv::Matx33d r;
  cv::Rodrigues(rvec, r);
  const Eigen::Vector3d t_cv(tvec.at<double>(0), tvec.at<double>(1),
                             tvec.at<double>(2));
  estimate.location_in_cam = t_cv - solvers.translation;
  estimate.yaw = std::atan2(r(0, 2), r(0, 0));
  Eigen::Matrix3d rotation;
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) rotation(a, b) = r(a, b);
  const Eigen::Matrix3d residual = rotation * RotationY(estimate.yaw).transpose();
  estimate.tilt =
      std::acos(std::clamp((residual.trace() - 1.0) / 2.0, -1.0, 1.0));
  estimate.ok = estimate.location_in_cam.allFinite() && std::isfinite(estimate.yaw) &&
                solvers.camera->ProjectiveDepth(estimate.location_in_cam) > 0.0;
  if (!estimate.ok) estimate.failure = "non-finite or behind the camera";
  return estimate;
}

Estimate RunMethod(Method method,
                   const ObjectObservation& observation,
                   const CadTemplate& tmpl,
                   const Solvers& solvers) {
  Estimate estimate;
  switch (method) {
    case Method::kLift:
    case Method::kLiftFit: {
      // lift_fit: the location fitted to every visible keypoint and the
      // box's sides (their noise is the keypoints'), Huber at 2 sigmas.
      LiftOptions options;
      if (method == Method::kLiftFit) {
        options.fit_keypoints = true;
        options.fit_box_sigma = options.fit_box_sigma_v = solvers.keypoint_sigma_px;
        options.fit_huber = 2.0;
      }
      LiftResult lifted;
      Lift(observation, tmpl, *solvers.camera, options, &lifted);
      const LiftStatus status = lifted.status;
      estimate.no_pair = status == LiftStatus::kNoVisiblePair;
      if (status == LiftStatus::kOk) {
        estimate.ok = true;
        estimate.location_in_cam = lifted.box.location_in_cam;
        estimate.yaw = lifted.box.yaw;
      } else {
        estimate.failure = std::string("lift ") + LiftStatusName(status);
      }
      return estimate;
    }
    case Method::kLiftRefine: {
      RefineResult result;
      if (LiftAndRefine(observation, tmpl, *solvers.camera, solvers.refine_options,
                        &result)) {
        estimate.ok = true;
        estimate.location_in_cam = result.box.location_in_cam;
        estimate.yaw = result.box.yaw;
        estimate.iterations = result.summary.iterations;
      } else {
        estimate.no_pair = result.status == RefineStatus::kLiftFailed &&
                           result.lift.status == LiftStatus::kNoVisiblePair;
        estimate.failure = result.status == RefineStatus::kLiftFailed
                               ? std::string("lift ") + LiftStatusName(result.lift.status)
                               : std::string("refine ") + RefineStatusName(result.status);
      }
      return estimate;
    }
    case Method::kEpnp:
      return SolvePnpCar(observation, tmpl, solvers, cv::SOLVEPNP_EPNP);
    case Method::kSqpnp:
      return SolvePnpCar(observation, tmpl, solvers, cv::SOLVEPNP_SQPNP);
    case Method::kIterative:
      return SolvePnpCar(observation, tmpl, solvers, cv::SOLVEPNP_ITERATIVE);
  }
  return estimate;
}

// ---------------------------------------------------------------------------
// Statistics.

double Quantile(std::vector<double> values, double q) {
  if (values.empty()) return std::numeric_limits<double>::quiet_NaN();
  const size_t k = std::min(values.size() - 1,
                            static_cast<size_t>(q * (values.size() - 1) + 0.5));
  std::nth_element(values.begin(), values.begin() + k, values.end());
  return values[k];
}

struct Row {
  std::string condition;
  double sigma_px = 0.0;
  int num_outliers = 0;
  Method method = Method::kLift;
  int num_cars = 0;
  int num_ok = 0;
  int num_failed = 0;  // includes no_pair
  int num_no_pair = 0;
  double us_median = 0.0;
  double us_p90 = 0.0;
  double depth_rel_median = 0.0;
  double depth_rel_p90 = 0.0;
  double yaw_err_median_deg = 0.0;
  double yaw_flip_rate = 0.0;  // over successes
  double tilt_median_deg = 0.0;
  double iterations_median = 0.0;  // lift+refine only
  std::map<std::string, int> failures;  // reason -> count
};

Row Evaluate(const Condition& condition,
             Method method,
             const std::vector<Car>& cars,
             const std::vector<Estimate>& estimates,
             const std::vector<double>& times_us) {
  Row row;
  row.condition = condition.Name();
  row.sigma_px = condition.sigma_px;
  row.num_outliers = condition.num_outliers;
  row.method = method;
  row.num_cars = static_cast<int>(cars.size());
  std::vector<double> depth, yaw, tilt, iterations;
  int flips = 0;
  for (size_t i = 0; i < cars.size(); ++i) {
    const Estimate& e = estimates[i];
    if (!e.ok) {
      ++row.num_failed;
      if (e.no_pair) ++row.num_no_pair;
      ++row.failures[e.failure];
      continue;
    }
    ++row.num_ok;
    const double z_gt = cars[i].truth.location_in_cam.z();
    depth.push_back(std::abs(e.location_in_cam.z() - z_gt) / z_gt);
    const double yaw_err = std::abs(Deg(WrapAngle(e.yaw - cars[i].truth.yaw)));
    yaw.push_back(yaw_err);
    if (yaw_err > kFlipDeg) ++flips;
    tilt.push_back(Deg(e.tilt));
    iterations.push_back(e.iterations);
  }
  row.us_median = Quantile(times_us, 0.5);
  row.us_p90 = Quantile(times_us, 0.9);
  row.depth_rel_median = Quantile(depth, 0.5);
  row.depth_rel_p90 = Quantile(depth, 0.9);
  row.yaw_err_median_deg = Quantile(yaw, 0.5);
  row.yaw_flip_rate = row.num_ok > 0 ? static_cast<double>(flips) / row.num_ok : 0.0;
  row.tilt_median_deg = IsPnp(method) ? Quantile(tilt, 0.5) : 0.0;
  row.iterations_median =
      method == Method::kLiftRefine ? Quantile(iterations, 0.5) : 0.0;
  return row;
}

std::string CpuModel() {
  std::ifstream in("/proc/cpuinfo");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("model name", 0) == 0) {
      const size_t colon = line.find(':');
      if (colon != std::string::npos) return line.substr(colon + 2);
    }
  }
  return "unknown";
}

nlohmann::json ToJson(const Row& row) {
  auto finite = [](double v) -> nlohmann::json {
    return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr);
  };
  return {{"condition", row.condition},
          {"sigma_px", row.sigma_px},
          {"num_outliers", row.num_outliers},
          {"method", MethodName(row.method)},
          {"cars", row.num_cars},
          {"ok", row.num_ok},
          {"failures", row.num_failed},
          {"failure_rate", static_cast<double>(row.num_failed) / row.num_cars},
          {"failure_reasons", row.failures},
          {"no_pair", row.num_no_pair},
          {"us_per_car_median", finite(row.us_median)},
          {"us_per_car_p90", finite(row.us_p90)},
          {"depth_rel_err_median", finite(row.depth_rel_median)},
          {"depth_rel_err_p90", finite(row.depth_rel_p90)},
          {"yaw_err_median_deg", finite(row.yaw_err_median_deg)},
          {"yaw_err_gt30_rate", row.yaw_flip_rate},
          {"rotation_off_y_median_deg",
           IsPnp(row.method) ? finite(row.tilt_median_deg) : nlohmann::json(nullptr)},
          {"refine_iterations_median", row.method == Method::kLiftRefine
                                           ? finite(row.iterations_median)
                                           : nlohmann::json(nullptr)}};
}

void WriteJsonAtomically(const std::string& path, const nlohmann::json& json) {
  const std::string temp = path + ".tmp";
  {
    std::ofstream out(temp);
    if (!out) throw std::runtime_error(temp + ": cannot open for writing");
    out << json.dump(2) << "\n";
    out.flush();
    if (!out) throw std::runtime_error(temp + ": write failed");
  }
  std::error_code error;
  std::filesystem::rename(temp, path, error);
  if (error) {
    throw std::runtime_error(path + ": cannot rename from " + temp + ": " +
                             error.message());
  }
}

int Main(int argc, char** argv) {
  CLI::App app{
      "solver_bench: Lift / Lift + Refine against cv::solvePnP (EPNP, SQPNP, "
      "ITERATIVE) on KITTI-like cars, one thread"};
  uint64_t seed = 1;
  int num_cars = 10000;
  std::string json_path;
  std::string kitti_dir;
  std::string visibility_name = "sides";
  std::string split = "all";
  std::string calib_path;
  std::string templates_path = cad::DefaultTemplatesPath();
  std::vector<std::string> method_names;
  bool check_targets = false;
  app.add_option("--seed", seed, "Seed of the car set and the noise")->capture_default_str();
  app.add_option("--cars", num_cars, "Number of cars")
      ->capture_default_str()
      ->check(CLI::Range(1, 10000000));
  app.add_option("--json", json_path, "Write the results as JSON to this file");
  app.add_option("--kitti", kitti_dir,
                 "KITTI root holding training/label_2 (default $KEYLIFT_DATA/kitti)");
  app.add_option("--split", split,
                 "Frames whose Car labels are resampled: ImageSets train, val or all")
      ->capture_default_str()
      ->check(CLI::IsMember({"all", "train", "val"}));
  app.add_option("--calib", calib_path,
                 "KITTI calib file whose P2 is the camera (default "
                 "<kitti>/training/calib/000000.txt)");
  app.add_option("--templates", templates_path, "CAD templates (templates.json)")
      ->capture_default_str();
  app.add_option("--visibility", visibility_name,
                 "Visible keypoints: 'sides' (camera-facing sides) or 'nearest' (8 nearest)")
      ->capture_default_str()
      ->check(CLI::IsMember({"sides", "nearest"}));
  std::vector<std::string> all_method_names;
  for (Method method : kMethods) all_method_names.push_back(MethodName(method));
  app.add_option("--methods", method_names,
                 "Comma-separated subset of the methods (default all; targets need "
                 "lift+refine and pnp_sqpnp)")
      ->delimiter(',')
      ->check(CLI::IsMember(all_method_names));
  app.add_flag("--check-targets", check_targets,
               "Exit with status 2 when a target line says FAIL");
  CLI11_PARSE(app, argc, argv);

  if (kitti_dir.empty()) {
    const char* data = std::getenv("KEYLIFT_DATA");
    if (data == nullptr || *data == '\0') {
      std::cerr << "solver_bench: set KEYLIFT_DATA or pass --kitti (needs "
                   "training/label_2 of KITTI)\n";
      return 1;
    }
    kitti_dir = std::string(data) + "/kitti";
  }
  std::vector<Method> methods;
  for (Method method : kMethods) {
    if (method_names.empty() ||
        std::find(method_names.begin(), method_names.end(), MethodName(method)) !=
            method_names.end()) {
      methods.push_back(method);
    }
  }
  const Visibility visibility =
      visibility_name == "nearest" ? Visibility::kNearest : Visibility::kSides;

  const kitti::Dataset dataset(kitti_dir);
  if (calib_path.empty()) calib_path = dataset.CalibPath("000000");
  // The calib file gives P2; the images are KITTI's 1242 x 375.
  const Camera camera =
      kitti::ReadCalibFile(calib_path).camera2().WithImageSize(kImageWidth, kImageHeight);
  const PosePool pool = ReadCarPoses(dataset, split);
  const TemplateSet templates{cad::LoadTemplates(templates_path), templates_path};
  const CarSet car_set =
      MakeCars(pool, templates, camera, visibility, num_cars, seed);
  std::cerr << "solver_bench: " << car_set.cars.size() << " cars from "
            << pool.poses.size() << " KITTI Car labels in " << pool.num_frames
            << " frames, " << templates.size() << " templates, "
            << car_set.mean_visible << " visible keypoints per car\n";

  Solvers solvers;
  solvers.camera = &camera;
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) solvers.intrinsics(a, b) = camera.intrinsics()(a, b);
  solvers.translation = camera.translation();

  std::vector<Condition> conditions;
  for (int outliers : {0, kNumOutliers}) {
    for (double sigma : {0.5, 1.0, 2.0, 4.0}) {
      conditions.push_back(Condition{sigma, outliers});
    }
  }

  std::vector<Row> rows;
  for (size_t c = 0; c < conditions.size(); ++c) {
    const Condition& condition = conditions[c];
    std::cerr << "solver_bench: condition " << c + 1 << "/" << conditions.size()
              << " " << condition.Name() << "\n";
    std::seed_seq seq{seed, uint64_t{2}, static_cast<uint64_t>(c)};
    std::mt19937_64 rng(seq);
    std::vector<ObjectObservation> observations;
    observations.reserve(car_set.cars.size());
    for (const Car& car : car_set.cars) {
      observations.push_back(Observe(car, templates.at(car.template_index),
                                     camera, condition, &rng));
    }
    solvers.refine_options = RefineOptions();
    solvers.keypoint_sigma_px = condition.sigma_px;
    solvers.refine_options.Check();
    // Methods take turns car by car, so that load from other processes on a
    // shared machine falls on all of them alike and their ratio holds.
    const size_t num_methods = methods.size();
    std::vector<std::vector<Estimate>> estimates(
        num_methods, std::vector<Estimate>(car_set.cars.size()));
    std::vector<std::vector<double>> times_us(
        num_methods, std::vector<double>(car_set.cars.size()));
    for (size_t i = 0; i < car_set.cars.size(); ++i) {
      const CadTemplate& tmpl = templates.at(car_set.cars[i].template_index);
      for (size_t m = 0; m < num_methods; ++m) {
        const auto start = std::chrono::steady_clock::now();
        estimates[m][i] = RunMethod(methods[m], observations[i], tmpl, solvers);
        const auto stop = std::chrono::steady_clock::now();
        times_us[m][i] = std::chrono::duration<double, std::micro>(stop - start).count();
      }
    }
    for (size_t m = 0; m < num_methods; ++m) {
      rows.push_back(
          Evaluate(condition, methods[m], car_set.cars, estimates[m], times_us[m]));
    }
  }

  std::printf("\nsolver_bench: %zu cars, seed %llu, visibility %s, one thread, %s\n",
              car_set.cars.size(), static_cast<unsigned long long>(seed),
              visibility_name.c_str(), CpuModel().c_str());
  std::printf("%-14s %-14s %7s %7s %8s %8s %9s %9s %8s %8s %6s %5s\n", "condition",
              "method", "fail%", "nopair", "us_med", "us_p90", "dz/z_med",
              "dz/z_p90", "yaw_med", "yaw>30", "off_y", "iters");
  for (const Row& row : rows) {
    char off_y[32] = "-";
    char iters[32] = "-";
    if (IsPnp(row.method)) std::snprintf(off_y, sizeof(off_y), "%.2f", row.tilt_median_deg);
    if (row.method == Method::kLiftRefine) {
      std::snprintf(iters, sizeof(iters), "%.0f", row.iterations_median);
    }
    std::printf("%-14s %-14s %6.2f%% %7d %8.2f %8.2f %9.4f %9.4f %8.2f %7.2f%% %6s %5s\n",
                row.condition.c_str(), MethodName(row.method),
                100.0 * row.num_failed / row.num_cars, row.num_no_pair,
                row.us_median, row.us_p90, row.depth_rel_median,
                row.depth_rel_p90, row.yaw_err_median_deg,
                100.0 * row.yaw_flip_rate, off_y, iters);
  }

  // Targets of issue 2.
  auto find = [&](const Condition& condition, Method method) -> const Row* {
    for (const Row& row : rows) {
      if (row.sigma_px == condition.sigma_px &&
          row.num_outliers == condition.num_outliers && row.method == method) {
        return &row;
      }
    }
    return nullptr;  // method not selected with --methods
  };
  nlohmann::json targets = nlohmann::json::array();
  bool all_pass = true;
  auto report = [&](const std::string& name, bool pass, const std::string& detail) {
    std::printf("%s %s: %s\n", pass ? "PASS" : "FAIL", name.c_str(), detail.c_str());
    targets.push_back({{"target", name}, {"pass", pass}, {"detail", detail}});
    all_pass = all_pass && pass;
  };
  std::printf("\n");
  char detail[256];
  for (const Condition& condition : conditions) {
    const Row* ours_row = find(condition, Method::kLiftRefine);
    const Row* sqpnp_row = find(condition, Method::kSqpnp);
    if (ours_row == nullptr || sqpnp_row == nullptr) continue;
    const Row& ours = *ours_row;
    const Row& sqpnp = *sqpnp_row;
    if (condition.num_outliers == 0) {
      const double speedup = sqpnp.us_median / ours.us_median;
      std::snprintf(detail, sizeof(detail),
                    "lift+refine %.2f us vs sqpnp %.2f us per car = %.2fx (need >= 3x)",
                    ours.us_median, sqpnp.us_median, speedup);
      report("speed " + condition.Name(), speedup >= 3.0, detail);
      std::snprintf(detail, sizeof(detail),
                    "median |dz|/z lift+refine %.4f vs sqpnp %.4f",
                    ours.depth_rel_median, sqpnp.depth_rel_median);
      report("depth " + condition.Name(),
             ours.depth_rel_median < sqpnp.depth_rel_median, detail);
    } else {
      std::snprintf(detail, sizeof(detail),
                    "lift+refine yaw errors > 30 deg %.2f%% (need <= 1%%; sqpnp %.2f%%)",
                    100.0 * ours.yaw_flip_rate, 100.0 * sqpnp.yaw_flip_rate);
      report("flips " + condition.Name(), ours.yaw_flip_rate <= 0.01, detail);
    }
  }

  if (!json_path.empty()) {
    nlohmann::json json;
    std::vector<std::string> template_names;
    for (int t = 0; t < templates.size(); ++t) template_names.push_back(templates.at(t).name);
    json["bench"] = "solver_bench";
    json["seed"] = seed;
    json["cars"] = car_set.cars.size();
    json["visibility"] = visibility_name;
    json["threads"] = 1;
    json["machine"] = {{"cpu", CpuModel()},
                       {"hardware_threads", std::thread::hardware_concurrency()},
                       {"compiler", __VERSION__},
                       {"opencv", CV_VERSION},
                       {"ceres", CERES_VERSION_STRING}};
    json["data"] = {{"kitti_labels", dataset.split_dir() + "/label_2"},
                    {"split", split},
                    {"label_frames", pool.num_frames},
                    {"car_labels", pool.poses.size()},
                    {"rejected_draws", car_set.rejected_draws},
                    {"cars_without_visible_pair", car_set.num_no_pair},
                    {"mean_visible_keypoints", car_set.mean_visible},
                    {"templates", templates.source},
                    {"template_names", template_names},
                    {"cars_per_template", car_set.cars_per_template}};
    std::vector<double> p2_row_major;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c) p2_row_major.push_back(camera.projection()(r, c));
    json["setup"] = {{"depth_range_m", {kMinDepthM, kMaxDepthM}},
                     {"dims_noise_fraction", kDimsNoiseFraction},
                     {"orientation_prior_sigma_deg", Deg(kPriorSigmaRad)},
                     {"outlier_px", {kOutlierMinPx, kOutlierMaxPx}},
                     {"image_size", {kImageWidth, kImageHeight}},
                     {"calib", calib_path},
                     {"P2_row_major", p2_row_major}};
    json["results"] = nlohmann::json::array();
    for (const Row& row : rows) json["results"].push_back(ToJson(row));
    json["targets"] = targets;
    json["all_targets_pass"] = all_pass;
    WriteJsonAtomically(json_path, json);
    std::cerr << "solver_bench: wrote " << json_path << "\n";
  }
  return check_targets && !all_pass ? 2 : 0;
}

}  // namespace
}  // namespace keylift

int main(int argc, char** argv) {
  try {
    return keylift::Main(argc, argv);
  } catch (const std::exception& error) {
    std::cerr << "solver_bench: " << error.what() << "\n";
    return 1;
  }
}
