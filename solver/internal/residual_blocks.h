// Internal to the solver: the one list of residual blocks that Refine()'s two
// back ends minimise. BuildResidualBlocks() turns an observation and the
// options into functors of solver/residuals.h, each with its robust loss;
// AddToProblem() hands them to a ceres::Problem (ceres::HuberLoss) and
// TinyCost evaluates them for ceres::TinySolver (ApplyHuberInPlace and each
// functor's EvaluateWithJacobian), so both minimise
//   1/2 sum_blocks rho(|r_b|^2).
// A prior on the pose alone touches one file, the caller's: a templated
// functor wrapped by MakePosePrior (solver/pose_prior.h) and put in
// RefineOptions::Priors::custom; it reaches both back ends and the covariance
// through AddCustom() below. A built-in residual type touches, besides its tests:
//   solver/residuals.h          the functor (maths, EvaluateWithJacobian, Create);
//   here                        its entry in ResidualBlocks::Lists (forgetting
//                               it does not compile: Add() finds no list) and,
//                               if it reads the pose, kMaxResiduals;
//   residual_blocks.cc          the lines in BuildResidualBlocks that add it;
//   solver/pose_refiner.h/.cc   its switch and sigma in RefineOptions::Priors and
//                               their RefineOptions::Check();
// and, when its measurement comes with each object (as the orientation's
// does), a field of ObjectObservation. A prior on the pose then reaches both
// back ends and the covariance unchanged; one that reads the dims is
// Ceres-only, like priors.refine_dimensions (TinySolver varies the pose alone).
//
// pose = [x, y, z, yaw], location_in_cam is the box's bottom centre in camera 0
// (metres), yaw KITTI rotation_y (rad); dims = [h, w, l] (metres).
#pragma once

#include <memory>
#include <tuple>
#include <type_traits>
#include <utility>
#include <vector>

#include <ceres/ceres.h>
#include <Eigen/Core>

#include "solver/cad_template.h"
#include "solver/camera.h"
#include "solver/object_observation.h"
#include "solver/pose_prior.h"
#include "solver/residuals.h"

namespace keylift {

struct RefineOptions;

namespace internal {

// The most residuals TinySolver's fixed-size problem holds: 14 keypoints x 2 +
// box 4 + orientation 1 + ground 1 + the custom priors (the dimension prior
// is Ceres-only).
constexpr int kMaxResiduals = 2 * kNumKeypoints + 4 + 1 + 1 + kMaxCustomPriorResiduals;

// A functor of solver/residuals.h and its robust loss.
template <typename Functor>
struct ResidualBlock {
  Functor functor;
  double huber = 0.0;  // Huber threshold in whitened units (sigmas); 0: plain squares
};

class ResidualBlocks {
 public:
  template <typename Functor>
  void Add(const Functor& functor, double huber = 0.0) {
    std::get<std::vector<ResidualBlock<Functor>>>(lists_).push_back({functor, huber});
    num_residuals_ += Functor::kNumResiduals;
  }

  // visitor(const ResidualBlock<F>&) for every block, in a fixed order: by
  // functor type as in Lists, then in the order added.
  template <typename Visitor>
  void ForEach(Visitor&& visitor) const {
    std::apply(
        [&](const auto&... lists) {
          (..., [&](const auto& list) {
            for (const auto& block : list) visitor(block);
          }(lists));
        },
        lists_);
  }

  // A custom prior (RefineOptions::Priors::custom): after every functor
  // block, in the order added; ForEach does not visit them (custom()).
  void AddCustom(std::shared_ptr<const PosePrior> prior) {
    num_residuals_ += prior->num_residuals();
    custom_.push_back(std::move(prior));
  }
  const std::vector<std::shared_ptr<const PosePrior>>& custom() const { return custom_; }

  template <typename Functor>
  void Reserve(int n) {
    std::get<std::vector<ResidualBlock<Functor>>>(lists_).reserve(n);
  }

  template <typename Functor>
  const std::vector<ResidualBlock<Functor>>& blocks() const {
    return std::get<std::vector<ResidualBlock<Functor>>>(lists_);
  }
  int num_residuals() const { return num_residuals_; }

 private:
  using Lists = std::tuple<std::vector<ResidualBlock<KeypointReprojectionError>>,
                           std::vector<ResidualBlock<BoxFitError>>,
                           std::vector<ResidualBlock<OrientationPriorError>>,
                           std::vector<ResidualBlock<GroundPlaneError>>,
                           std::vector<ResidualBlock<DimensionPriorError>>>;
  Lists lists_;
  std::vector<std::shared_ptr<const PosePrior>> custom_;
  int num_residuals_ = 0;
};

// Keypoints (one block each at the observation's sigma_px,
// Huber), the box fit (sides cut by the border of the camera's image dropped,
// Huber; CHECKs that the camera has an image size), the orientation,
// ground-plane and (priors.refine_dimensions) dimension priors.
ResidualBlocks BuildResidualBlocks(const ObjectObservation& observation,
                                   const CadTemplate& cad_template,
                                   const Camera& camera,
                                   const RefineOptions& options);

// Adds every block to `problem` with ceres::HuberLoss where the block has one.
void AddToProblem(const ResidualBlocks& blocks, double* pose, double* dims, ceres::Problem* problem);

// The ceres::TinySolver Function interface over the pose: residuals and, when
// jacobian is not null, the column-major kMaxResiduals x 4 Jacobian; dims held
// at dims_hwl. Needs blocks.num_residuals() <= kMaxResiduals (CHECKed). False
// (residuals +inf, Jacobian 0) when a custom prior cannot be evaluated.
struct TinyCost {
  using Scalar = double;
  enum { NUM_RESIDUALS = kMaxResiduals, NUM_PARAMETERS = 4 };

  TinyCost(const ResidualBlocks* blocks, const Eigen::Vector3d& dims_hwl);
  bool operator()(const double* pose, double* residuals, double* jacobian) const;

  const ResidualBlocks* blocks;
  Eigen::Vector3d dims_hwl;
};

// The robust residual vector of the blocks evaluated on T = double or
// ceres::Jet through each functor's templated operator(): the autodiff
// reference TinyCost is tested against (tests/solver/residual_blocks_test.cc).
template <typename T>
void EvaluateBlocks(const ResidualBlocks& blocks,
                    const T* pose,
                    const Eigen::Vector3d& dims_hwl,
                    T* residuals) {
  const T dims[3] = {T(dims_hwl(0)), T(dims_hwl(1)), T(dims_hwl(2))};
  int k = 0;
  blocks.ForEach([&](const auto& block) {
    using Functor = std::decay_t<decltype(block.functor)>;
    if constexpr (Functor::kParameters == ResidualParameters::kPoseAndDims) {
      block.functor(pose, dims, residuals + k);
    } else if constexpr (Functor::kParameters == ResidualParameters::kPose) {
      block.functor(pose, residuals + k);
    } else {
      block.functor(dims, residuals + k);
    }
    if (block.huber > 0.0) ApplyHuberInPlace(block.huber, Functor::kNumResiduals, residuals + k);
    k += Functor::kNumResiduals;
  });
  // Custom priors are virtual: their value and Jacobian at the scalar pose,
  // chained into T (a ceres::Jet) by hand.
  for (const auto& prior : blocks.custom()) {
    double at[4], values[kMaxCustomPriorResiduals], jacobian[4 * kMaxCustomPriorResiduals];
    for (int j = 0; j < 4; ++j) at[j] = ScalarPart(pose[j]);
    const int n = prior->num_residuals();
    if constexpr (std::is_same_v<T, double>) {
      prior->Evaluate(at, residuals + k, nullptr);
    } else {
      prior->Evaluate(at, values, jacobian);
      for (int i = 0; i < n; ++i) {
        T r = T(values[i]);
        for (int j = 0; j < 4; ++j) r.v += jacobian[4 * i + j] * pose[j].v;
        residuals[k + i] = r;
      }
    }
    k += n;
  }
}

}  // namespace internal
}  // namespace keylift
