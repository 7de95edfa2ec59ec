#include "network/consistency_loss.h"

#include <ceres/cost_function.h>
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <memory>
#include <random>
#include <vector>

#include "cad_models/template_library.h"
#include "network/lift.h"
#include "solver/box3d.h"
#include "solver/camera.h"
#include "solver/geometry.h"
#include "solver/residuals.h"

namespace keylift::network {
namespace {

const std::vector<cad::TemplateEntry>& Templates() {
  static const std::vector<cad::TemplateEntry> templates =
      cad::LoadTemplates(cad::DefaultTemplatesPath());
  return templates;
}

// A ground-truth car and its consistency target (noisy keypoints and box,
// random visibility and sides), plus a pose and dims near, not at, the truth.
struct Case {
  Box3d truth;
  int template_id = 0;
  ConsistencyTarget target;
  std::array<double, 4> pose{};  // [x, y, z, yaw]
  std::array<double, 3> dims{};  // [h, w, l]
};

Case RandomCase(std::mt19937* rng,
                double visible_probability,
                double side_probability) {
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  std::normal_distribution<double> normal(0.0, 1.0);
  const Camera camera = Camera::KittiDefault();
  Case c;
  c.template_id = static_cast<int>((*rng)() % Templates().size());
  const CadTemplate& t = Templates()[c.template_id].cad;
  const double z = 6.0 + 24.0 * uniform(*rng);
  c.truth.location_in_cam =
      Eigen::Vector3d(0.6 * z * (uniform(*rng) - 0.5), 1.65, z);
  c.truth.dims = Dimensions{t.mean_dims.h * (0.9 + 0.2 * uniform(*rng)),
                            t.mean_dims.w * (0.9 + 0.2 * uniform(*rng)),
                            t.mean_dims.l * (0.9 + 0.2 * uniform(*rng))};
  c.truth.yaw = kPi * (2.0 * uniform(*rng) - 1.0);
  ConsistencyTarget& target = c.target;
  target.projection = camera.projection();
  for (int k = 0; k < kNumKeypoints; ++k) {
    target.template_keypoints[k] = t.keypoints[k];
    target.uv_in_image[k] =
        camera.Project(c.truth.PointInCamera(t.keypoints[k])) +
        Eigen::Vector2d(normal(*rng), normal(*rng));
    target.visible[k] = uniform(*rng) < visible_probability;
  }
  target.box2d =
      *ProjectedRectangle(c.truth, camera) +
      Eigen::Vector4d(normal(*rng), normal(*rng), normal(*rng), normal(*rng));
  for (int s = 0; s < 4; ++s)
    target.use_side[s] = uniform(*rng) < side_probability;
  const Eigen::Vector3d& l = c.truth.location_in_cam;
  c.pose = {l.x() + 0.3 * normal(*rng), l.y() + 0.05 * normal(*rng),
            l.z() + 0.5 * normal(*rng), c.truth.yaw + 0.1 * normal(*rng)};
  c.dims = {c.truth.dims.h * (0.95 + 0.1 * uniform(*rng)),
            c.truth.dims.w * (0.95 + 0.1 * uniform(*rng)),
            c.truth.dims.l * (0.95 + 0.1 * uniform(*rng))};
  return c;
}

// The residuals of the target at (pose, dims) and their 7 Jacobian columns,
// from the solver's own Create() cost functions (Ceres autodiff).
struct Residuals {
  std::vector<double> r;
  std::vector<std::array<double, 7>> jacobian;
};

Residuals SolverResiduals(const ConsistencyTarget& target,
                          const ConsistencyOptions& options,
                          const double* pose,
                          const double* dims) {
  Residuals out;
  const double* parameters[2] = {pose, dims};
  auto add = [&](ceres::CostFunction* raw, int count,
                 const std::array<bool, 4>* use) {
    std::unique_ptr<ceres::CostFunction> cost(raw);
    std::vector<double> r(count), j_pose(count * 4), j_dims(count * 3);
    double* jacobians[2] = {j_pose.data(), j_dims.data()};
    ASSERT_TRUE(cost->Evaluate(parameters, r.data(), jacobians));
    for (int i = 0; i < count; ++i) {
      if (use != nullptr && !(*use)[i]) continue;
      out.r.push_back(r[i]);
      std::array<double, 7> row;
      for (int k = 0; k < 4; ++k) row[k] = j_pose[i * 4 + k];  // row-major
      for (int k = 0; k < 3; ++k) row[4 + k] = j_dims[i * 3 + k];
      out.jacobian.push_back(row);
    }
  };
  for (int k = 0; k < kNumKeypoints; ++k) {
    if (!target.visible[k]) continue;
    add(KeypointReprojectionError::Create(
            target.projection, target.template_keypoints[k],
            target.uv_in_image[k], options.keypoint_sigma_px),
        2, nullptr);
  }
  add(BoxFitError::Create(target.projection, target.box2d, target.use_side,
                          options.box_sigma_px),
      4, &target.use_side);
  return out;
}

// loss = sum SmoothL1_beta(r) / max(1, #r), with its gradient.
double ExpectedLoss(const Residuals& residuals,
                    double beta,
                    std::array<double, 7>* gradient) {
  const double scale = 1.0 / std::max<size_t>(1, residuals.r.size());
  double loss = 0.0;
  gradient->fill(0.0);
  for (size_t i = 0; i < residuals.r.size(); ++i) {
    const double r = residuals.r[i];
    const double a = std::abs(r);
    loss += a < beta ? 0.5 * r * r / beta : a - 0.5 * beta;
    const double d = a < beta ? r / beta : (r < 0 ? -1.0 : 1.0);
    for (int k = 0; k < 7; ++k) (*gradient)[k] += d * residuals.jacobian[i][k];
  }
  for (double& g : *gradient) g *= scale;
  return loss * scale;
}

TEST(ConsistencyLossAndGradient, QuadraticRegimeEqualsTheSolverResiduals) {
  // beta huge: SmoothL1 is 0.5 r^2 / beta for every residual. The loss and
  // gradient are compared multiplied by beta.
  std::mt19937 rng(1);
  int residuals_seen = 0;
  for (int trial = 0; trial < 30; ++trial) {
    SCOPED_TRACE(::testing::Message() << "trial " << trial);
    const Case c = RandomCase(&rng, 0.6, 0.75);
    ConsistencyOptions options;
    options.beta = 1e6;
    options.keypoint_sigma_px = trial % 3 == 0 ? 2.0 : 1.0;
    options.box_sigma_px = trial % 2 == 0 ? 3.0 : 1.0;
    std::array<double, 7> gradient;
    const double loss = ConsistencyLossAndGradient(
        c.target, options, c.pose.data(), c.dims.data(), gradient.data());
    const Residuals residuals =
        SolverResiduals(c.target, options, c.pose.data(), c.dims.data());
    residuals_seen += residuals.r.size();
    double expected = 0.0;
    std::array<double, 7> expected_gradient{};
    for (size_t i = 0; i < residuals.r.size(); ++i) {
      expected += 0.5 * residuals.r[i] * residuals.r[i];
      for (int k = 0; k < 7; ++k)
        expected_gradient[k] += residuals.r[i] * residuals.jacobian[i][k];
    }
    const double count = std::max<size_t>(1, residuals.r.size());
    expected /= count;
    ASSERT_GT(expected, 0.0);
    EXPECT_NEAR(loss * options.beta, expected, 1e-9 * std::max(1.0, expected));
    for (int k = 0; k < 7; ++k) {
      const double g = expected_gradient[k] / count;
      EXPECT_NEAR(gradient[k] * options.beta, g,
                  1e-9 * std::max(1.0, std::abs(g)))
          << "slot " << k;
    }
  }
  EXPECT_GT(residuals_seen, 300);
}

TEST(ConsistencyLossAndGradient, SmoothL1EqualsTheSolverResiduals) {
  // beta = 1 px with residuals of a few px: both branches of SmoothL1.
  std::mt19937 rng(2);
  int linear = 0, quadratic = 0;
  for (int trial = 0; trial < 30; ++trial) {
    SCOPED_TRACE(::testing::Message() << "trial " << trial);
    const Case c = RandomCase(&rng, 0.7, 0.75);
    ConsistencyOptions options;
    options.beta = trial % 2 == 0 ? 1.0 : 4.0;
    std::array<double, 7> gradient;
    const double loss = ConsistencyLossAndGradient(
        c.target, options, c.pose.data(), c.dims.data(), gradient.data());
    const Residuals residuals =
        SolverResiduals(c.target, options, c.pose.data(), c.dims.data());
    for (double r : residuals.r)
      (std::abs(r) < options.beta ? quadratic : linear)++;
    std::array<double, 7> expected_gradient;
    const double expected =
        ExpectedLoss(residuals, options.beta, &expected_gradient);
    EXPECT_NEAR(loss, expected, 1e-9 * std::max(1.0, expected));
    for (int k = 0; k < 7; ++k) {
      EXPECT_NEAR(gradient[k], expected_gradient[k],
                  1e-9 * std::max(1.0, std::abs(expected_gradient[k])))
          << "slot " << k;
    }
  }
  EXPECT_GT(linear, 20);
  EXPECT_GT(quadratic, 20);
}

TEST(ConsistencyLoss, NothingToCompareGivesZeroNotNan) {
  std::mt19937 rng(3);
  Case c =
      RandomCase(&rng, 0.0, 0.0);  // no visible keypoint, every side dropped
  ConsistencyOptions options;
  std::array<double, 7> gradient;
  gradient.fill(123.0);
  EXPECT_EQ(ConsistencyLossAndGradient(c.target, options, c.pose.data(),
                                       c.dims.data(), gradient.data()),
            0.0);
  for (double g : gradient) EXPECT_EQ(g, 0.0);
  // The torch path, next to a normal instance.
  const Case normal = RandomCase(&rng, 0.7, 1.0);
  const std::vector<ConsistencyTarget> targets = {c.target, normal.target};
  torch::Tensor pose =
      torch::tensor(
          std::vector<double>{c.pose[0], c.pose[1], c.pose[2], c.pose[3],
                              normal.pose[0], normal.pose[1], normal.pose[2],
                              normal.pose[3]},
          torch::kDouble)
          .view({2, 4})
          .requires_grad_(true);
  torch::Tensor dims =
      torch::tensor(
          std::vector<double>{c.dims[0], c.dims[1], c.dims[2], normal.dims[0],
                              normal.dims[1], normal.dims[2]},
          torch::kDouble)
          .view({2, 3})
          .requires_grad_(true);
  const torch::Tensor loss = ConsistencyLoss(pose, dims, targets, options);
  loss.sum().backward();
  EXPECT_EQ(loss[0].item<double>(), 0.0);
  EXPECT_GT(loss[1].item<double>(), 0.0);
  EXPECT_TRUE(torch::isfinite(pose.grad()).all().item<bool>());
  EXPECT_TRUE(torch::isfinite(dims.grad()).all().item<bool>());
  EXPECT_EQ(pose.grad()[0].abs().max().item<double>(), 0.0);
  EXPECT_EQ(dims.grad()[0].abs().max().item<double>(), 0.0);
  EXPECT_GT(pose.grad()[1].abs().max().item<double>(), 0.0);
}

TEST(ConsistencyLoss, TorchBackwardEqualsTheJetGradient) {
  std::mt19937 rng(4);
  const int n = 6;
  std::vector<Case> cases;
  std::vector<ConsistencyTarget> targets;
  torch::Tensor pose_values = torch::zeros({n, 4}, torch::kDouble);
  torch::Tensor dims_values = torch::zeros({n, 3}, torch::kDouble);
  for (int i = 0; i < n; ++i) {
    cases.push_back(RandomCase(&rng, 0.6, 0.75));
    targets.push_back(cases.back().target);
    for (int k = 0; k < 4; ++k) pose_values[i][k] = cases.back().pose[k];
    for (int k = 0; k < 3; ++k) dims_values[i][k] = cases.back().dims[k];
  }
  ConsistencyOptions options;
  options.beta = 2.0;
  options.keypoint_sigma_px = 1.5;
  const torch::Tensor weights = torch::tensor(
      std::vector<double>{1.0, -2.0, 0.5, 3.0, 0.0, 1.25}, torch::kDouble);
  for (auto dtype : {torch::kDouble, torch::kFloat}) {
    SCOPED_TRACE(dtype == torch::kDouble ? "double" : "float");
    const torch::Tensor pose =
        pose_values.to(dtype).clone().requires_grad_(true);
    const torch::Tensor dims =
        dims_values.to(dtype).clone().requires_grad_(true);
    const torch::Tensor loss = ConsistencyLoss(pose, dims, targets, options);
    ASSERT_EQ(loss.sizes(), torch::IntArrayRef({n}));
    ASSERT_EQ(loss.scalar_type(), dtype);
    (loss * weights.to(dtype)).sum().backward();
    ASSERT_EQ(pose.grad().scalar_type(), dtype);
    const double tolerance = dtype == torch::kDouble ? 1e-12 : 1e-4;
    for (int i = 0; i < n; ++i) {
      // The reference at the same (dtype-rounded) point.
      const torch::Tensor p = pose[i].detach().to(torch::kDouble).contiguous();
      const torch::Tensor d = dims[i].detach().to(torch::kDouble).contiguous();
      std::array<double, 7> gradient;
      const double expected =
          ConsistencyLossAndGradient(targets[i], options, p.data_ptr<double>(),
                                     d.data_ptr<double>(), gradient.data());
      EXPECT_NEAR(loss[i].item<double>(), expected,
                  tolerance * std::max(1.0, expected));
      const double w = weights[i].item<double>();
      for (int k = 0; k < 4; ++k) {
        EXPECT_NEAR(pose.grad()[i][k].item<double>(), w * gradient[k],
                    tolerance * std::max(1.0, std::abs(w * gradient[k])));
      }
      for (int k = 0; k < 3; ++k) {
        EXPECT_NEAR(dims.grad()[i][k].item<double>(), w * gradient[4 + k],
                    tolerance * std::max(1.0, std::abs(w * gradient[4 + k])));
      }
    }
  }
}

// True when no box side is near a switch of its extreme corner and no
// residual sits near the SmoothL1 transition (the loss is smooth there).
// Corners i and i + 4 (above it) share x and z, hence u, and swap harmlessly.
bool AwayFromKinks(const ConsistencyTarget& target,
                   const ConsistencyOptions& options,
                   const double* pose,
                   const double* dims) {
  Box3d box;
  box.location_in_cam = Eigen::Vector3d(pose[0], pose[1], pose[2]);
  box.yaw = pose[3];
  box.dims = Dimensions{dims[0], dims[1], dims[2]};
  const std::array<Eigen::Vector3d, 8> corners = box.CornersInCamera();
  std::array<Eigen::Vector2d, 8> uv;
  for (int i = 0; i < 8; ++i)
    uv[i] = ProjectPoint(target.projection, corners[i]);
  for (int side = 0; side < 4; ++side) {
    const int axis = side % 2;
    const bool minimum = side < 2;
    int best = 0;
    for (int i = 1; i < 8; ++i) {
      if (minimum ? uv[i](axis) < uv[best](axis) : uv[i](axis) > uv[best](axis))
        best = i;
    }
    for (int i = 0; i < 8; ++i) {
      if (i == best || (axis == 0 && i % 4 == best % 4)) continue;
      if (std::abs(uv[i](axis) - uv[best](axis)) < 1e-2) return false;
    }
  }
  for (double r : SolverResiduals(target, options, pose, dims).r) {
    if (std::abs(std::abs(r) - options.beta) < 1e-2) return false;
  }
  return true;
}

// The whole training path: DifferentiableLift from predicted keypoints,
// dims and alpha, then the consistency loss against the ground truth; its
// autograd gradient against central finite differences, in double.
TEST(ConsistencyLoss, LiftThenLossMatchesFiniteDifferences) {
  std::mt19937 rng(5);
  std::normal_distribution<double> normal(0.0, 1.0);
  const Camera camera = Camera::KittiDefault();
  ConsistencyOptions options;
  options.beta = 1.0;
  const int n = 6;
  std::vector<ConsistencyTarget> targets;
  torch::Tensor keypoints = torch::zeros({n, kNumKeypoints, 2}, torch::kDouble);
  torch::Tensor visible = torch::zeros({n, kNumKeypoints}, torch::kBool);
  torch::Tensor dims = torch::zeros({n, 3}, torch::kDouble);
  torch::Tensor alpha = torch::zeros({n}, torch::kDouble);
  torch::Tensor template_keypoints =
      torch::zeros({n, kNumKeypoints, 3}, torch::kDouble);
  torch::Tensor projection = torch::zeros({n, 3, 4}, torch::kDouble);
  int tries = 0;
  while (static_cast<int>(targets.size()) < n) {
    ASSERT_LT(++tries, 200) << "could not draw cases away from the kinks";
    const Case c = RandomCase(&rng, 0.7, 1.0);
    const CadTemplate& t = Templates()[c.template_id].cad;
    // Predictions: ground-truth keypoints + 2 px noise, every pair visible
    // with a clear winner, dims 5% off, alpha 0.1 rad off.
    const int64_t i = targets.size();
    std::vector<double> heights;
    for (int k = 0; k < kNumKeypoints; ++k) {
      const Eigen::Vector2d uv =
          camera.Project(c.truth.PointInCamera(t.keypoints[k])) +
          2.0 * Eigen::Vector2d(normal(rng), normal(rng));
      keypoints[i][k][0] = uv.x();
      keypoints[i][k][1] = uv.y();
      visible[i][k] = true;
      for (int a = 0; a < 3; ++a)
        template_keypoints[i][k][a] = t.keypoints[k](a);
    }
    for (const VerticalPair& pair : kVerticalPairs) {
      heights.push_back(std::abs(keypoints[i][pair.top][1].item<double>() -
                                 keypoints[i][pair.bottom][1].item<double>()));
    }
    std::sort(heights.rbegin(), heights.rend());
    if (heights[0] - heights[1] < 1e-2) continue;
    dims[i][0] = c.truth.dims.h * 1.05;
    dims[i][1] = c.truth.dims.w * 0.97;
    dims[i][2] = c.truth.dims.l * 1.03;
    alpha[i] = c.truth.Alpha() + 0.1 * normal(rng);
    for (int r = 0; r < 3; ++r) {
      for (int col = 0; col < 4; ++col)
        projection[i][r][col] = camera.projection()(r, col);
    }
    // The lifted pose of this instance must be away from the kinks.
    const LiftedPose lifted = DifferentiableLift(
        keypoints.narrow(0, i, 1), visible.narrow(0, i, 1),
        dims.narrow(0, i, 1), alpha.narrow(0, i, 1),
        template_keypoints.narrow(0, i, 1), projection.narrow(0, i, 1));
    if (!lifted.valid.item<bool>()) continue;
    const double pose[4] = {lifted.location[0][0].item<double>(),
                            lifted.location[0][1].item<double>(),
                            lifted.location[0][2].item<double>(),
                            lifted.yaw[0].item<double>()};
    const double d[3] = {dims[i][0].item<double>(), dims[i][1].item<double>(),
                         dims[i][2].item<double>()};
    if (!AwayFromKinks(c.target, options, pose, d)) continue;
    targets.push_back(c.target);
  }

  auto losses = [&](const torch::Tensor& k, const torch::Tensor& d,
                    const torch::Tensor& a) {
    const LiftedPose lifted =
        DifferentiableLift(k, visible, d, a, template_keypoints, projection);
    const torch::Tensor pose =
        torch::cat({lifted.location, lifted.yaw.unsqueeze(1)}, 1);
    return ConsistencyLoss(pose, d, targets, options);
  };
  const torch::Tensor k_var = keypoints.clone().requires_grad_(true);
  const torch::Tensor d_var = dims.clone().requires_grad_(true);
  const torch::Tensor a_var = alpha.clone().requires_grad_(true);
  const torch::Tensor loss = losses(k_var, d_var, a_var);
  ASSERT_TRUE((loss > 0).all().item<bool>());
  const std::vector<torch::Tensor> grads =
      torch::autograd::grad({loss.sum()}, {k_var, d_var, a_var});
  torch::NoGradGuard no_grad;
  auto check = [&](const torch::Tensor& numeric, const torch::Tensor& analytic,
                   const std::string& what) {
    const torch::Tensor tolerance =
        1e-6 * torch::clamp_min(analytic.abs(), 1.0);
    const torch::Tensor error = (numeric - analytic).abs();
    EXPECT_TRUE((error <= tolerance).all().item<bool>())
        << what << "\nnumeric " << numeric << "\nanalytic " << analytic;
  };
  for (int k = 0; k < kNumKeypoints; ++k) {
    for (int axis = 0; axis < 2; ++axis) {
      const double h = 1e-5;
      torch::Tensor plus = keypoints.clone(), minus = keypoints.clone();
      plus.select(1, k).select(1, axis) += h;
      minus.select(1, k).select(1, axis) -= h;
      check((losses(plus, dims, alpha) - losses(minus, dims, alpha)) / (2 * h),
            grads[0].select(1, k).select(1, axis),
            "keypoint " + std::to_string(k) + " axis " + std::to_string(axis));
    }
  }
  for (int j = 0; j < 3; ++j) {
    const double h = 1e-6;
    torch::Tensor plus = dims.clone(), minus = dims.clone();
    plus.select(1, j) += h;
    minus.select(1, j) -= h;
    check((losses(keypoints, plus, alpha) - losses(keypoints, minus, alpha)) /
              (2 * h),
          grads[1].select(1, j), "dims " + std::to_string(j));
  }
  const double h = 1e-7;
  check((losses(keypoints, dims, alpha + h) -
         losses(keypoints, dims, alpha - h)) /
            (2 * h),
        grads[2], "alpha");
  // The gradient is not trivially zero in any input group.
  EXPECT_GT(grads[0].abs().max().item<double>(), 1e-3);
  EXPECT_GT(grads[1].abs().max().item<double>(), 1e-3);
  EXPECT_GT(grads[2].abs().min().item<double>(), 1e-6);
}

}  // namespace
}  // namespace keylift::network
