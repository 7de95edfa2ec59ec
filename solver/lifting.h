// Lift(): the paper's closed-form geometric reasoning (§3, DESIGN §4 steps
// 1-5), from 2D keypoints, dimensions, a CAD template and the local
// orientation to a 3D box.
//
//   1. alpha_hat: the orientation prior's alpha (see OrientationPrior::FromBins).
//   2. The visible vertical pair with the largest image height
//      h_p = |v_top - v_bottom| (the closest one) gives the depth of that
//      vertical line: Z = f_y * (dk_y * h) / h_p - t_z, dk_y its normalised
//      height difference and t_z P2's translation along z (exact for P2 =
//      K [I | t] and a line parallel to camera y).
//   3. The pair's image midpoint is back-projected at depth Z through P2.
//   4. yaw = alpha_hat + atan2(X, Z), iterated with the ray of the box centre
//      from step 5 until it moves less than 1e-10 rad (a contraction by
//      ~offset / depth per iteration: 4-8 iterations).
//   5. location = midpoint_in_cam - R_y(yaw) * diag(l, h, w) * k_mid.
//
// Example:
//   keylift::LiftResult lifted;
//   if (keylift::Lift(observation, cad_template, camera, &lifted) ==
//       keylift::LiftStatus::kOk) { use(lifted.box); }
#pragma once

#include <string>

#include "solver/box3d.h"
#include "solver/cad_template.h"
#include "solver/camera.h"
#include "solver/object_observation.h"

namespace keylift {

enum class LiftStatus {
  kOk = 0,
  kInvalidInput,     // non-finite keypoint/prior, confidence outside [0, 1],
                     // dims <= 0 or not finite, template failing Check()
  kNoVisiblePair,    // needs >= 1 vertical pair with both keypoints visible
  kDegeneratePair,   // every visible pair has h_p below LiftOptions::min_pair_height_px
  kBehindCamera,     // the lifted point or box centre is not in front of the camera
};

const char* LiftStatusName(LiftStatus status);

struct LiftOptions {
  // Pairs shorter than this in the image are too noisy to give a depth.
  double min_pair_height_px = 1.0;
  // Camera-0 depth below which a lifted point counts as behind the camera.
  double min_depth_m = 0.1;
  void Check() const;  // throws std::invalid_argument
};

struct LiftResult {
  LiftStatus status = LiftStatus::kInvalidInput;
  std::string message;     // why, when status != kOk
  Box3d box;               // valid only when status == kOk
  int vertical_pair = -1;  // index into CadTemplate::vertical_pairs
  double pair_height_px = 0.0;
  double pair_depth_m = 0.0;
  // True when the observation had no orientation prior and alpha = 0 was used.
  bool alpha_guessed = false;
};

// Preconditions: observation has >= 1 visible vertical pair, dims > 0,
// confidences in [0, 1], cad_template passes Check(); a violated one gives a
// status and result->message, never a crash. Never returns a non-finite box
// with kOk.
LiftStatus Lift(const ObjectObservation& observation,
                const CadTemplate& cad_template,
                const Camera& camera,
                LiftResult* result,
                const LiftOptions& options = LiftOptions());

namespace internal {

// Steps 2-5 of Lift() with alpha given, for callers that have validated the
// observation and the template as Lift() does (LiftAndRefine, once for all
// its yaw starts). Not public API.
LiftStatus LiftValidated(const ObjectObservation& observation,
                         const CadTemplate& cad_template,
                         const Camera& camera,
                         double alpha,
                         bool alpha_guessed,
                         LiftResult* result,
                         const LiftOptions& options = LiftOptions());

}  // namespace internal
}  // namespace keylift
