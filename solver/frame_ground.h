// keylift::FitFrameGround / ApplyFrameGround: one ground plane per frame from
// all its cars, and each car's scale corrected towards it.
//
// One image fixes a car's shape but not its scale: (dims, location) and
// (s dims, s location) project alike, so a car whose dims are 6 % too large
// comes out 6 % too far. The ground fixes the scale (the car stands on it,
// camera_height_m below the camera), but a single car cannot use it: the road
// tilts by a degree or so (pitch, roll, slope), which at 20 m moves the ground
// by 0.35 m. Several cars of one frame share the plane, so their bottom
// centres fit its tilt while their independent scale errors average out:
//
//   plane  y = h + a x + b z   (camera 0, y down; h = camera_height_m)
//
// with a, b fitted by least squares over the cars' bottom centres, each
// residual r = y - h - a x - b z with variance j' C j + height_sigma_m^2,
// j = (-a, 1, -b) and C the covariance of the car's location (a scale error s
// moves the bottom centre along its ray, which changes r by (s - 1) h: with a
// calibrated model C holds its dims' error), a zero-mean prior of
// tilt_sigma_rad on
// a and b, and Cauchy reweighting against false positives. Each car then
// takes the plane fitted to the others (leave one out, so it does not confirm
// itself) as a measurement of its distance along its own ray, fused with its
// covariance by a Kalman update: the location moves along the ray (with
// whatever the covariance correlates with it), the dims scale with it, and
// the covariance shrinks by what the ground adds (less, or not at all, when
// covariance_height_sigma_m says the plane is worse than the update weighs it).
//
//   std::vector<FrameGroundObject> cars = ...;    // refined boxes + covariances
//   const FrameGroundResult r = ApplyFrameGround(cars, FrameGroundOptions());
//   for (size_t i = 0; i < cars.size(); ++i) if (r.applied[i]) use(r.boxes[i], r.covariances[i]);
#pragma once

#include <optional>
#include <vector>

#include <Eigen/Core>

#include "solver/box3d.h"

namespace keylift {

struct FrameGroundOptions {
  double camera_height_m = 1.65;      // KITTI
  double tilt_sigma_rad = 0.0175;     // prior on a and b (about 1 degree)
  double height_sigma_m = 0.05;       // ground roughness, suspension, camera height
  // The plane's height sigma that the reported covariance assumes; 0: height_sigma_m.
  // The update (the box) weighs the plane by height_sigma_m; the covariance is
  // that of this update when the plane's height error at this car has this
  // sigma (Joseph form, (I - K H) C (I - K H)' + K R K'), so a sigma measured
  // on labelled frames makes it more honest without moving the boxes. It is
  // an absolute value, not a factor: one below height_sigma_m reports a
  // covariance narrower than the update's own. The plane's tilt covariance
  // still comes from the fit, which weighs the other cars by height_sigma_m.
  double covariance_height_sigma_m = 0.0;
  int min_others = 2;                 // cars besides this one that the plane needs
  double max_distance_m = 60.0;       // cars farther than this neither fit nor take the plane
  void Check() const;                 // throws std::invalid_argument naming the field
};

struct FrameGroundObject {
  Box3d box;                          // location = bottom centre, camera 0
  Eigen::Matrix4d covariance;         // of [x, y, z, yaw]
  bool fit = true;                    // may help fit the plane (e.g. confident detections only)
  // The covariance the result reports, when the one above only weighs the
  // update (the plane fit and the gain): the result's is then this one
  // through the same update (Joseph form, as covariance_height_sigma_m). For
  // a car whose measured residuals widen its covariance but whose update is
  // better at the narrower weights (network/detector.h residual_scale). The
  // plane's tilt covariance still comes from the others' `covariance`, so
  // the reported one is as sure of the plane as the fit was.
  std::optional<Eigen::Matrix4d> reported_covariance;
};

struct FrameGroundResult {
  std::vector<Box3d> boxes;                 // corrected (or as given)
  std::vector<Eigen::Matrix4d> covariances; // updated (or reported_covariance if set, else covariance)
  std::vector<bool> applied;                // the plane corrected this object
  std::vector<double> scale;                // the factor applied to location and dims (1 if not)
};

// The plane (a, b) fitted to objects[k] for k != exclude with fit = true,
// and its 2x2 covariance; false when fewer than options.min_others take part.
bool FitFrameGround(const std::vector<FrameGroundObject>& objects,
                    const FrameGroundOptions& options,
                    int exclude,
                    Eigen::Vector2d* tilt,
                    Eigen::Matrix2d* tilt_covariance);

// Every object with a finite, positive-definite covariance and enough other
// objects gets its leave-one-out plane (see the file comment).
FrameGroundResult ApplyFrameGround(const std::vector<FrameGroundObject>& objects,
                                   const FrameGroundOptions& options);

}  // namespace keylift
