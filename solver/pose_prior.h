// A prior of your own on the pose, added to Refine() without touching the
// solver: RefineOptions::Priors::custom.
//
// Write a functor with its residual count and one templated operator() over
// pose = [x, y, z, yaw] (camera-0 bottom centre in metres, KITTI rotation_y in
// rad), its residuals already whitened (divided by their sigma):
//
//   struct RangeDepthPrior {            // a range sensor says z = 14.2 +- 0.1 m
//     static constexpr int kNumResiduals = 1;
//     template <typename T>
//     bool operator()(const T* pose, T* residuals) const {
//       residuals[0] = (pose[2] - T(14.2)) / T(0.1);
//       return true;
//     }
//   };
//   options.priors.custom.push_back(MakePosePrior(RangeDepthPrior{}));
//
// That one definition serves both back ends and the covariance: ceres::Problem
// through ceres::AutoDiffCostFunction, TinySolver through the same operator()
// on ceres::Jet (value and Jacobian in one pass). A prior is a plain squared
// term (no robust loss); the priors of one Refine() hold at most
// kMaxCustomPriorResiduals residuals in all (RefineOptions::Check()).
// Two things to know when writing one:
//   - pose[3] is not wrapped during the solve (it may leave (-pi, pi]); the
//     covariance is evaluated at the wrapped yaw. Write yaw terms that are
//     periodic (compare sin/cos, or wrap the difference).
//   - LiftAndRefineBatch evaluates one prior object from several threads at
//     once: operator() must be const and keep no mutable state.
#pragma once

#include <memory>
#include <utility>

#include <ceres/autodiff_cost_function.h>
#include <ceres/jet.h>

namespace keylift {

// Residuals of all custom priors of one Refine() together.
constexpr int kMaxCustomPriorResiduals = 4;

class PosePrior {
 public:
  virtual ~PosePrior() = default;
  virtual int num_residuals() const = 0;  // 1..kMaxCustomPriorResiduals
  // residuals[num_residuals()] at pose[4] and, when jacobian is not null, the
  // row-major num_residuals() x 4 Jacobian d residuals / d pose. False: the
  // prior cannot be evaluated there; both back ends reject such a step, a
  // start that fails at its first pose fails, and a covariance that cannot be
  // evaluated is kQualityCovarianceFailed.
  virtual bool Evaluate(const double* pose, double* residuals, double* jacobian) const = 0;
  // A new cost function over the one 4-parameter pose block; the caller (a
  // ceres::Problem) owns it.
  virtual ceres::CostFunction* NewCostFunction() const = 0;
};

// PosePrior of a functor as in the file comment, by automatic differentiation.
template <typename Functor>
class AutoDiffPosePrior final : public PosePrior {
 public:
  static constexpr int kNumResiduals = Functor::kNumResiduals;
  static_assert(kNumResiduals >= 1 && kNumResiduals <= kMaxCustomPriorResiduals,
                "a custom pose prior has 1..kMaxCustomPriorResiduals residuals");

  explicit AutoDiffPosePrior(Functor functor) : functor_(std::move(functor)) {}

  int num_residuals() const override { return kNumResiduals; }

  bool Evaluate(const double* pose, double* residuals, double* jacobian) const override {
    if (jacobian == nullptr) return functor_(pose, residuals);
    using Jet = ceres::Jet<double, 4>;
    Jet x[4], r[kNumResiduals];
    for (int j = 0; j < 4; ++j) x[j] = Jet(pose[j], j);
    if (!functor_(x, r)) return false;
    for (int i = 0; i < kNumResiduals; ++i) {
      residuals[i] = r[i].a;
      for (int j = 0; j < 4; ++j) jacobian[4 * i + j] = r[i].v[j];
    }
    return true;
  }

  ceres::CostFunction* NewCostFunction() const override {
    return new ceres::AutoDiffCostFunction<Functor, kNumResiduals, 4>(new Functor(functor_));
  }

 private:
  Functor functor_;
};

template <typename Functor>
std::shared_ptr<const PosePrior> MakePosePrior(Functor functor) {
  return std::make_shared<AutoDiffPosePrior<Functor>>(std::move(functor));
}

}  // namespace keylift
