#include "network/lift.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include "cad_models/template_library.h"
#include "solver/box3d.h"
#include "solver/cad_template.h"
#include "solver/camera.h"
#include "solver/geometry.h"
#include "solver/lifting.h"
#include "solver/object_observation.h"

namespace keylift::network {
namespace {

const std::vector<cad::TemplateEntry>& Templates() {
  static const std::vector<cad::TemplateEntry> templates =
      cad::LoadTemplates(cad::DefaultTemplatesPath());
  return templates;
}

// One synthetic car: its template, the observation Lift() sees and the
// ground-truth box it was projected from.
struct Car {
  int template_id = 0;
  Box3d box;
  ObjectObservation observation;
  double alpha = 0.0;
};

// A car 5-40 m ahead with a random yaw, its template keypoints projected
// with the KITTI camera (plus noise_px of pixel noise), each keypoint visible
// with probability 0.6 and one random vertical pair forced visible.
// Invisible keypoints carry garbage pixels: nothing may read them.
Car RandomCar(std::mt19937* rng, double noise_px) {
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  std::normal_distribution<double> normal(0.0, 1.0);
  const Camera camera = Camera::KittiDefault();
  Car car;
  car.template_id = static_cast<int>((*rng)() % Templates().size());
  const CadTemplate& t = Templates()[car.template_id].cad;
  const double z = 5.0 + 35.0 * uniform(*rng);
  car.box.location_in_cam = Eigen::Vector3d(
      z * (uniform(*rng) - 0.5) * 0.8, 1.65 + 0.3 * (uniform(*rng) - 0.5), z);
  car.box.dims = Dimensions{t.mean_dims.h * (0.9 + 0.2 * uniform(*rng)),
                            t.mean_dims.w * (0.9 + 0.2 * uniform(*rng)),
                            t.mean_dims.l * (0.9 + 0.2 * uniform(*rng))};
  car.box.yaw = kPi * (2.0 * uniform(*rng) - 1.0);
  ObjectObservation& obs = car.observation;
  for (int k = 0; k < kNumKeypoints; ++k) {
    if (uniform(*rng) < 0.6) {
      const Eigen::Vector3d point_in_cam =
          car.box.PointInCamera(t.keypoints[k]);
      obs.uv_in_image[k] =
          ProjectPoint(camera.projection(), point_in_cam) +
          noise_px * Eigen::Vector2d(normal(*rng), normal(*rng));
      obs.sigma_px[k] = 1.0;
    } else {
      obs.uv_in_image[k] =
          Eigen::Vector2d(1000.0 * uniform(*rng), 400.0 * uniform(*rng));
    }
  }
  const VerticalPair& forced = kVerticalPairs[(*rng)() % kNumVerticalPairs];
  for (int k : {forced.top, forced.bottom}) {
    if (obs.IsVisible(k)) continue;
    obs.uv_in_image[k] = ProjectPoint(camera.projection(),
                                      car.box.PointInCamera(t.keypoints[k])) +
                         noise_px * Eigen::Vector2d(normal(*rng), normal(*rng));
    obs.sigma_px[k] = 1.0;
  }
  obs.dims = car.box.dims;
  const Eigen::Vector3d& location = car.box.location_in_cam;
  car.alpha = AlphaFromYaw(car.box.yaw, location.x(), location.z()) +
              0.05 * normal(*rng);
  obs.orientation = OrientationPrior{car.alpha, 0.1};
  return car;
}

// The inputs of DifferentiableLift for a batch of cars, double precision.
struct LiftInputs {
  torch::Tensor keypoints, visible, dims, alpha, template_keypoints, projection;

  explicit LiftInputs(const std::vector<Car>& cars) {
    const int64_t n = cars.size();
    keypoints = torch::zeros({n, kNumKeypoints, 2}, torch::kDouble);
    visible = torch::zeros({n, kNumKeypoints}, torch::kBool);
    dims = torch::zeros({n, 3}, torch::kDouble);
    alpha = torch::zeros({n}, torch::kDouble);
    template_keypoints = torch::zeros({n, kNumKeypoints, 3}, torch::kDouble);
    projection = torch::zeros({n, 3, 4}, torch::kDouble);
    const Eigen::Matrix<double, 3, 4> p2 = Camera::KittiDefault().projection();
    for (int64_t i = 0; i < n; ++i) {
      const Car& car = cars[i];
      const CadTemplate& t = Templates()[car.template_id].cad;
      for (int k = 0; k < kNumKeypoints; ++k) {
        keypoints[i][k][0] = car.observation.uv_in_image[k].x();
        keypoints[i][k][1] = car.observation.uv_in_image[k].y();
        visible[i][k] = car.observation.IsVisible(k);
        for (int c = 0; c < 3; ++c)
          template_keypoints[i][k][c] = t.keypoints[k](c);
      }
      dims[i][0] = car.observation.dims.h;
      dims[i][1] = car.observation.dims.w;
      dims[i][2] = car.observation.dims.l;
      alpha[i] = car.alpha;
      for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 4; ++c) projection[i][r][c] = p2(r, c);
      }
    }
  }

  LiftedPose Lift() const {
    return DifferentiableLift(keypoints, visible, dims, alpha,
                              template_keypoints, projection);
  }
};

std::vector<Car> RandomCars(int n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::vector<Car> cars;
  for (int i = 0; i < n; ++i)
    cars.push_back(RandomCar(&rng, i % 2 == 0 ? 0.0 : 1.0));
  return cars;
}

TEST(DifferentiableLift, EqualsTheSolversLift) {
  const std::vector<Car> cars = RandomCars(50, 42);
  const LiftInputs inputs(cars);
  const LiftedPose lifted = inputs.Lift();
  ASSERT_EQ(lifted.location.sizes(), torch::IntArrayRef({50, 3}));
  ASSERT_EQ(lifted.yaw.sizes(), torch::IntArrayRef({50}));
  const Camera camera = Camera::KittiDefault();
  int pairs_seen[kNumVerticalPairs] = {0, 0, 0, 0};
  for (size_t i = 0; i < cars.size(); ++i) {
    SCOPED_TRACE(::testing::Message() << "car " << i);
    LiftResult result;
    ASSERT_TRUE(Lift(cars[i].observation, Templates()[cars[i].template_id].cad, camera,
                     LiftOptions(), &result))
        << result.message;
    EXPECT_TRUE(lifted.valid[i].item<bool>());
    EXPECT_EQ(lifted.pair[i].item<int64_t>(), result.vertical_pair);
    ++pairs_seen[result.vertical_pair];
    for (int c = 0; c < 3; ++c) {
      EXPECT_NEAR(lifted.location[i][c].item<double>(),
                  result.box.location_in_cam(c), 1e-9);
    }
    EXPECT_NEAR(WrapAngle(lifted.yaw[i].item<double>() - result.box.yaw), 0.0,
                1e-9);
    EXPECT_LE(std::abs(lifted.yaw[i].item<double>()), kPi + 1e-12);
  }
  // The seeded set exercises every pair, so the pair order is checked too.
  for (int p = 0; p < kNumVerticalPairs; ++p)
    EXPECT_GT(pairs_seen[p], 0) << "pair " << p;
}

TEST(DifferentiableLift, InvalidWithoutAUsableVerticalPair) {
  std::vector<Car> cars = RandomCars(12, 7);
  // Cars 0-3: one keypoint of every pair hidden (kNoVisiblePair).
  // Cars 4-5: every visible pair shorter than 1 px (kDegeneratePair).
  // The rest stay valid and must still equal the solver in the same batch.
  for (int i = 0; i < 4; ++i) {
    for (const VerticalPair& pair : kVerticalPairs) {
      cars[i].observation.sigma_px[(i % 2 == 0) ? pair.top : pair.bottom] =
          0.0;
    }
  }
  for (int i = 4; i < 6; ++i) {
    for (const VerticalPair& pair : kVerticalPairs) {
      ObjectObservation& obs = cars[i].observation;
      obs.uv_in_image[pair.top].y() = obs.uv_in_image[pair.bottom].y() - 0.5;
    }
  }
  const LiftedPose lifted = LiftInputs(cars).Lift();
  const Camera camera = Camera::KittiDefault();
  for (size_t i = 0; i < cars.size(); ++i) {
    SCOPED_TRACE(::testing::Message() << "car " << i);
    LiftResult result;
    Lift(cars[i].observation, Templates()[cars[i].template_id].cad, camera, LiftOptions(),
         &result);
    const LiftStatus status = result.status;
    if (i < 4) {
      EXPECT_EQ(status, LiftStatus::kNoVisiblePair);
      EXPECT_FALSE(lifted.valid[i].item<bool>());
    } else if (i < 6) {
      EXPECT_EQ(status, LiftStatus::kDegeneratePair);
      EXPECT_FALSE(lifted.valid[i].item<bool>());
    } else {
      ASSERT_EQ(status, LiftStatus::kOk);
      EXPECT_TRUE(lifted.valid[i].item<bool>());
      for (int c = 0; c < 3; ++c) {
        EXPECT_NEAR(lifted.location[i][c].item<double>(),
                    result.box.location_in_cam(c), 1e-9);
      }
    }
  }
}

TEST(CircularMeanAlpha, EqualsOrientationPriorFromBins) {
  torch::manual_seed(4);
  for (int64_t bins : {72, 36, 8}) {
    for (double sharpness : {0.5, 3.0, 10.0}) {
      const torch::Tensor p = torch::softmax(
          torch::randn({20, bins}, torch::kDouble) * sharpness, 1);
      const torch::Tensor alpha = CircularMeanAlpha(p);
      ASSERT_EQ(alpha.sizes(), torch::IntArrayRef({20}));
      for (int64_t i = 0; i < 20; ++i) {
        const torch::Tensor row = p[i].contiguous();
        const std::vector<double> probabilities(row.data_ptr<double>(),
                                                row.data_ptr<double>() + bins);
        const double expected = OrientationPrior::FromBins(probabilities).alpha;
        EXPECT_NEAR(WrapAngle(alpha[i].item<double>() - expected), 0.0, 1e-9)
            << bins << " bins, sharpness " << sharpness << ", row " << i;
      }
    }
  }
  // Mass either side of the seam at pi (bins 35 and 36 of 72): pi, not 0.
  torch::Tensor seam = torch::zeros({1, 72}, torch::kDouble);
  seam[0][35] = 0.5;
  seam[0][36] = 0.5;
  EXPECT_NEAR(std::abs(CircularMeanAlpha(seam).item<double>()), kPi, 1e-12);
  // One-hot at bin 9: its centre 47.5 deg (FromBins: (i + 1/2) 2 pi / n).
  torch::Tensor one_hot = torch::zeros({1, 72}, torch::kDouble);
  one_hot[0][9] = 1.0;
  EXPECT_NEAR(CircularMeanAlpha(one_hot).item<double>(), 47.5 * kPi / 180.0,
              1e-12);
}

TEST(AlphaToBin, ConsistentWithTheBinCentres) {
  const int64_t n = 72;
  const double width = 2.0 * kPi / n;
  auto bin = [&](double a) {
    return AlphaToBin(torch::tensor(std::vector<double>{a}, torch::kDouble), n)
        .item<int64_t>();
  };
  EXPECT_EQ(bin(0.0), 0);
  EXPECT_EQ(bin(1e-9), 0);
  EXPECT_EQ(bin(-1e-9), n - 1);
  EXPECT_EQ(bin(kPi - 1e-9), n / 2 - 1);
  EXPECT_EQ(bin(-kPi + 1e-9), n / 2);
  EXPECT_EQ(bin(9.5 * width), 9);
  EXPECT_EQ(bin(9.5 * width - 2.0 * kPi), 9);
  EXPECT_EQ(bin(9.5 * width + 4.0 * kPi), 9);
  // Random angles (several turns): the bin's centre is within half a bin, and
  // a one-hot distribution on that bin has the centre as its circular mean.
  torch::manual_seed(8);
  const torch::Tensor alpha =
      (torch::rand({500}, torch::kDouble) - 0.5) * 6.0 * kPi;
  const torch::Tensor bins = AlphaToBin(alpha, n);
  ASSERT_EQ(bins.scalar_type(), torch::kLong);
  EXPECT_GE(bins.min().item<int64_t>(), 0);
  EXPECT_LT(bins.max().item<int64_t>(), n);
  const torch::Tensor one_hot = torch::one_hot(bins, n).to(torch::kDouble);
  const torch::Tensor centre = CircularMeanAlpha(one_hot);
  for (int64_t i = 0; i < 500; ++i) {
    const double a = alpha[i].item<double>();
    const double expected_centre = (bins[i].item<int64_t>() + 0.5) * width;
    EXPECT_LE(std::abs(WrapAngle(a - expected_centre)), 0.5 * width + 1e-12)
        << a;
    EXPECT_NEAR(WrapAngle(centre[i].item<double>() - expected_centre), 0.0,
                1e-12);
  }
}

// d [location, yaw] / d (keypoints, dims, alpha) by autograd against central
// finite differences of the same function, all in double. The instances are
// independent, so one perturbed input slot is moved in every instance at once.
// A lift's pose outputs [N, 4] (location, yaw) of (keypoints, dims, alpha).
using PoseOf = std::function<torch::Tensor(const torch::Tensor&, const torch::Tensor&, const torch::Tensor&)>;

struct GradientCheck {
  double largest_keypoint = 0.0;    // max |d pose / d keypoint|
  double smallest_yaw_alpha = 0.0;  // min |d yaw / d alpha|
};

// The autograd gradient of pose_of at base's inputs against central
// differences (keypoints 1e-5 px, dims 1e-6 m, alpha 1e-7 rad; yaw
// differences wrapped), each within `tolerance` relative (absolute below 1).
void ExpectGradientMatchesCentralDifferences(const PoseOf& pose_of, const LiftInputs& base, double tolerance,
                                             GradientCheck* check) {
  const torch::Tensor keypoints = base.keypoints.clone().requires_grad_(true);
  const torch::Tensor dims = base.dims.clone().requires_grad_(true);
  const torch::Tensor alpha = base.alpha.clone().requires_grad_(true);
  const torch::Tensor out = pose_of(keypoints, dims, alpha);
  // analytic[c] = {d out_c / d keypoints [N, 14, 2], / d dims [N, 3], / d alpha [N]}.
  std::vector<std::vector<torch::Tensor>> analytic;
  for (int c = 0; c < 4; ++c) {
    analytic.push_back(torch::autograd::grad({out.select(1, c).sum()}, {keypoints, dims, alpha}, {},
                                             /*retain_graph=*/true, /*create_graph=*/false,
                                             /*allow_unused=*/true));
    for (auto& g : analytic.back()) {
      ASSERT_TRUE(g.defined());
      ASSERT_TRUE(torch::isfinite(g).all().item<bool>());
    }
  }
  torch::NoGradGuard no_grad;
  // numeric [N, 4] from the outputs at +h and -h against the analytic slot [N, 4].
  auto expect_close = [&](const torch::Tensor& plus, const torch::Tensor& minus, double h,
                          const std::vector<torch::Tensor>& slot, const std::string& what) {
    torch::Tensor numeric = plus - minus;
    numeric.select(1, 3).copy_(torch::atan2(torch::sin(numeric.select(1, 3)), torch::cos(numeric.select(1, 3))));
    numeric /= 2.0 * h;
    const torch::Tensor a = torch::stack(slot, 1);
    const torch::Tensor error = (numeric - a).abs() - tolerance * torch::clamp_min(a.abs(), 1.0);
    EXPECT_TRUE((error <= 0).all().item<bool>())
        << what << ": max error " << error.max().item<double>() << "\nnumeric\n" << numeric << "\nanalytic\n" << a;
    return a;
  };
  for (int k = 0; k < kNumKeypoints; ++k) {
    for (int axis = 0; axis < 2; ++axis) {
      const double h = 1e-5;  // px
      torch::Tensor plus = base.keypoints.clone(), minus = base.keypoints.clone();
      plus.select(1, k).select(1, axis) += h;
      minus.select(1, k).select(1, axis) -= h;
      std::vector<torch::Tensor> slot;
      for (int c = 0; c < 4; ++c) slot.push_back(analytic[c][0].select(1, k).select(1, axis));
      const torch::Tensor a = expect_close(pose_of(plus, base.dims, base.alpha), pose_of(minus, base.dims, base.alpha),
                                           h, slot, "keypoint " + std::to_string(k) + " axis " + std::to_string(axis));
      check->largest_keypoint = std::max(check->largest_keypoint, a.abs().max().item<double>());
    }
  }
  for (int d = 0; d < 3; ++d) {
    const double h = 1e-6;  // m
    torch::Tensor plus = base.dims.clone(), minus = base.dims.clone();
    plus.select(1, d) += h;
    minus.select(1, d) -= h;
    std::vector<torch::Tensor> slot;
    for (int c = 0; c < 4; ++c) slot.push_back(analytic[c][1].select(1, d));
    expect_close(pose_of(base.keypoints, plus, base.alpha), pose_of(base.keypoints, minus, base.alpha), h, slot,
                 "dims " + std::to_string(d));
  }
  const double h = 1e-7;  // rad
  std::vector<torch::Tensor> slot;
  for (int c = 0; c < 4; ++c) slot.push_back(analytic[c][2]);
  const torch::Tensor a = expect_close(pose_of(base.keypoints, base.dims, base.alpha + h),
                                       pose_of(base.keypoints, base.dims, base.alpha - h), h, slot, "alpha");
  check->smallest_yaw_alpha = a.select(1, 3).abs().min().item<double>();
}

TEST(DifferentiableLift, GradientMatchesFiniteDifferences) {
  const std::vector<Car> cars = RandomCars(8, 99);
  const LiftInputs base(cars);
  const int64_t n = cars.size();
  // The tallest pair must win by a margin so that the steps cannot switch it.
  {
    const LiftedPose lifted = base.Lift();
    ASSERT_TRUE(lifted.valid.all().item<bool>());
    for (int64_t i = 0; i < n; ++i) {
      std::vector<double> heights;
      for (const VerticalPair& pair : kVerticalPairs) {
        if (!cars[i].observation.IsVisible(pair.top) ||
            !cars[i].observation.IsVisible(pair.bottom)) {
          continue;
        }
        heights.push_back(
            std::abs(cars[i].observation.uv_in_image[pair.top].y() -
                     cars[i].observation.uv_in_image[pair.bottom].y()));
      }
      std::sort(heights.rbegin(), heights.rend());
      if (heights.size() > 1) {
        ASSERT_GT(heights[0] - heights[1], 1e-3) << "car " << i;
      }
    }
  }
  // Outputs [N, 4] = location (3) and yaw.
  auto outputs = [&](const torch::Tensor& keypoints, const torch::Tensor& dims,
                     const torch::Tensor& alpha) {
    const LiftedPose lifted =
        DifferentiableLift(keypoints, base.visible, dims, alpha,
                           base.template_keypoints, base.projection);
    return torch::cat({lifted.location, lifted.yaw.unsqueeze(1)}, 1);
  };
  GradientCheck check;
  ExpectGradientMatchesCentralDifferences(outputs, base, 1e-6, &check);
  EXPECT_GT(check.largest_keypoint, 1e-2);    // the keypoints do move the pose
  EXPECT_GT(check.smallest_yaw_alpha, 0.5);   // d yaw / d alpha ~ 1
}

// DifferentiableLiftFit against the solver's lift fit (fit_keypoints, no box
// sides), with random per-keypoint weights w (the solver's sigma_px
// 1 / sqrt(w)), without and with Huber.
TEST(DifferentiableLiftFit, EqualsTheSolversFit) {
  std::vector<Car> cars = RandomCars(60, 17);
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> weight(0.2, 1.0);
  std::vector<std::array<double, kNumKeypoints>> weight_of(cars.size());
  for (size_t i = 0; i < cars.size(); ++i) {
    for (int k = 0; k < kNumKeypoints; ++k) {
      if (!cars[i].observation.IsVisible(k)) continue;
      weight_of[i][k] = weight(rng);
      cars[i].observation.sigma_px[k] = 1.0 / std::sqrt(weight_of[i][k]);
    }
  }
  const LiftInputs inputs(cars);
  torch::Tensor weights = torch::zeros({static_cast<int64_t>(cars.size()), kNumKeypoints}, torch::kDouble);
  for (size_t i = 0; i < cars.size(); ++i) {
    for (int k = 0; k < kNumKeypoints; ++k) {
      if (cars[i].observation.IsVisible(k)) weights[i][k] = weight_of[i][k];
    }
  }
  const Camera camera = Camera::KittiDefault();
  for (const double huber : {0.0, 1.0}) {
    SCOPED_TRACE(::testing::Message() << "huber " << huber);
    const LiftedPose start = inputs.Lift();
    const LiftedPose fit = DifferentiableLiftFit(start, inputs.keypoints, inputs.visible, weights, inputs.dims,
                                                 inputs.alpha, inputs.template_keypoints, inputs.projection,
                                                 /*iterations=*/20, huber);
    ASSERT_TRUE(fit.fitted.defined());
    int fitted = 0;
    for (size_t i = 0; i < cars.size(); ++i) {
      SCOPED_TRACE(::testing::Message() << "car " << i);
      LiftOptions options;
      options.fit_keypoints = true;
      options.fit_huber = huber;
      LiftResult result;
      ASSERT_TRUE(Lift(cars[i].observation, Templates()[cars[i].template_id].cad, camera, options, &result));
      ASSERT_EQ(fit.fitted[i].item<bool>(), result.keypoints_fitted > 0);
      fitted += result.keypoints_fitted > 0;
      for (int c = 0; c < 3; ++c) {
        EXPECT_NEAR(fit.location[i][c].item<double>(), result.box.location_in_cam(c), 1e-6);
      }
      EXPECT_NEAR(WrapAngle(fit.yaw[i].item<double>() - result.box.yaw), 0.0, 1e-8);
    }
    EXPECT_GT(fitted, 50);
    // The fit moved the pose: with noise it is not the pair lift's.
    EXPECT_GT((fit.location - start.location).abs().max().item<double>(), 1e-3);
  }
  // One visible keypoint short of two, or a degenerate system: the start's pose.
  torch::Tensor one = inputs.visible.clone();
  one.select(0, 0).fill_(false);
  one[0][kVerticalPairs[0].top] = true;
  const LiftedPose start = inputs.Lift();
  const LiftedPose kept = DifferentiableLiftFit(start, inputs.keypoints, one, weights, inputs.dims, inputs.alpha,
                                                inputs.template_keypoints, inputs.projection);
  EXPECT_FALSE(kept.fitted[0].item<bool>());
  EXPECT_TRUE(torch::equal(kept.location[0], start.location[0]));
  // A NaN keypoint (a diverged network) keeps its instance's start, and only its.
  torch::Tensor broken = inputs.keypoints.clone();
  int64_t visible_k = 0;
  while (!inputs.visible[1][visible_k].item<bool>()) ++visible_k;
  broken[1][visible_k][0] = std::nan("");
  const LiftedPose nan_fit = DifferentiableLiftFit(start, broken, inputs.visible, weights, inputs.dims, inputs.alpha,
                                                   inputs.template_keypoints, inputs.projection);
  EXPECT_FALSE(nan_fit.fitted[1].item<bool>());
  EXPECT_TRUE(torch::equal(nan_fit.location[1], start.location[1]));
  EXPECT_TRUE(nan_fit.fitted[2].item<bool>());
  EXPECT_TRUE(torch::isfinite(nan_fit.location.narrow(0, 2, 10)).all().item<bool>());
  EXPECT_THROW(DifferentiableLiftFit(start, inputs.keypoints, inputs.visible, weights.narrow(1, 0, 13), inputs.dims,
                                     inputs.alpha, inputs.template_keypoints, inputs.projection),
               c10::Error);
}

// Its gradient, that of the weighted least squares at fixed weights, is
// the fit's own where the residuals vanish (noise-free cars): central
// differences of the fitted location and yaw in the keypoints, dims and alpha.
TEST(DifferentiableLiftFit, GradientMatchesFiniteDifferencesWithoutNoise) {
  std::mt19937 rng(3);
  std::vector<Car> cars;
  for (int i = 0; i < 6; ++i) {
    cars.push_back(RandomCar(&rng, 0.0));
    // The true alpha (RandomCar's has noise): zero residuals at the fit.
    const Eigen::Vector3d& t = cars.back().box.location_in_cam;
    cars.back().alpha = AlphaFromYaw(cars.back().box.yaw, t.x(), t.z());
  }
  const LiftInputs base(cars);
  const torch::Tensor weights = base.visible.to(torch::kDouble) * 0.5;
  auto outputs = [&](const torch::Tensor& keypoints, const torch::Tensor& dims, const torch::Tensor& alpha) {
    const LiftedPose start =
        DifferentiableLift(keypoints, base.visible, dims, alpha, base.template_keypoints, base.projection);
    const LiftedPose fit = DifferentiableLiftFit(start, keypoints, base.visible, weights, dims, alpha,
                                                 base.template_keypoints, base.projection, 20);
    EXPECT_TRUE(fit.fitted.all().item<bool>());
    return torch::cat({fit.location, fit.yaw.unsqueeze(1)}, 1);
  };
  GradientCheck check;
  ExpectGradientMatchesCentralDifferences(outputs, base, 1e-5, &check);
  EXPECT_GT(check.largest_keypoint, 1e-2);
}

}  // namespace
}  // namespace keylift::network
