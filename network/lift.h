// The solver's closed-form Lift (solver/lifting.h, DESIGN §4 steps 1-5) on
// tensors, differentiable w.r.t. the keypoints, the dimensions and alpha, so
// that the consistency loss trains the keypoint, dims and orientation heads
// through the lifted pose. The choice of vertical pair (the tallest visible
// one) is discrete and carries no gradient, as in the solver.
//
// Shapes (N instances, any floating dtype, one device):
//   keypoints           [N, 14, 2] image pixels (u, v), DESIGN §3 order
//   visible             [N, 14]    bool
//   dims_hwl            [N, 3]     metres (h, w, l), KITTI order
//   alpha               [N]        rad, local orientation
//   template_keypoints  [N, 14, 3] normalised CAD keypoints k_hat (DESIGN §2)
//   projection          [N, 3, 4]  P2 of each instance's image (double or the dtype)
// Tests (tests/network/lift_test.cc) check equality with keylift::Lift, and
// DifferentiableLiftFit's with its fit_keypoints.
#pragma once

#include <torch/torch.h>

namespace keylift::network {

struct LiftedPose {
  torch::Tensor location;  // [N, 3] location_in_cam, the box's bottom centre, metres
  torch::Tensor yaw;       // [N] rad, wrapped to (-pi, pi]
  torch::Tensor pair;      // [N] int64, the vertical pair used (index into kVerticalPairs)
  torch::Tensor valid;     // [N] bool: a visible pair >= min_pair_height_px, in front of the camera
  // DifferentiableLiftFit only: [N] bool, the fit replaced the start's
  // location (false: it kept it). Undefined from DifferentiableLift.
  torch::Tensor fitted;
};

LiftedPose DifferentiableLift(const torch::Tensor& keypoints,
                              const torch::Tensor& visible,
                              const torch::Tensor& dims_hwl,
                              const torch::Tensor& alpha,
                              const torch::Tensor& template_keypoints,
                              const torch::Tensor& projection,
                              double min_pair_height_px = 1.0,
                              double min_depth_m = 0.1);

// The solver's lift fit (LiftOptions::fit_keypoints without box sides,
// solver/lifting.h) on tensors: from `start` (DifferentiableLift's pose),
// `iterations` rounds of weighted linear least squares of the location over
// the visible keypoints at yaw = alpha + the location's ray angle. Each
// keypoint's two projection equations are weighed by weights [N, 14]
// (1 / sigma^2 in px^-2), by its projective depth at the previous round
// and, with huber > 0, by Huber's weight at `huber` whitened units from the
// second round on; those weights carry no gradient (iteratively reweighted
// least squares), the equations do: the location's gradient flows into the
// keypoints, the dims and alpha. An instance with fewer than two visible
// keypoints, a singular system, a location at or below min_depth_m or a
// keypoint behind the camera at any round keeps the start's pose (fitted
// false). Shapes as DifferentiableLift's; weights any float dtype.
LiftedPose DifferentiableLiftFit(const LiftedPose& start,
                                 const torch::Tensor& keypoints,
                                 const torch::Tensor& visible,
                                 const torch::Tensor& weights,
                                 const torch::Tensor& dims_hwl,
                                 const torch::Tensor& alpha,
                                 const torch::Tensor& template_keypoints,
                                 const torch::Tensor& projection,
                                 int iterations = 5,
                                 double huber = 0.0,
                                 double min_depth_m = 0.1);

// alpha_hat of OrientationPrior::FromBins on tensors: the probability-weighted
// circular mean of the bin centres (i + 1/2) 2 pi / n. probabilities [N, n].
torch::Tensor CircularMeanAlpha(const torch::Tensor& probabilities);

// Bin of an angle (rad) in the same convention: floor(wrap_2pi(alpha) / (2 pi / n)).
torch::Tensor AlphaToBin(const torch::Tensor& alpha, int64_t num_bins);

}  // namespace keylift::network
