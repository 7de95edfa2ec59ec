// Plausibility limits on every number that enters keylift's geometry, in one
// place. A file whose numbers are finite but absurd (a focal length of -700 or
// 1e300 px, a P2 translation of 1e300 m, a car 1e308 m long, a PNG header
// claiming 16384 x 16384 pixels) is refused where it is read, naming the file,
// the line or field and the value, instead of producing 300-digit poses or
// exhausting memory. The readers (kitti/calib, kitti/label, the refine JSON,
// templates.json, `keylift label/show/synth` image sizes) all use these
// constants; README.md ("Plausibility limits") lists them for users.
//
//   quantity                              limit                      why
//   focal length fx, fy (P2, over P2(2,2)) [1, 1e5] px               KITTI 707-721; phones at 8K ~ 6e3
//                                          (Camera also takes [-1e5, -1] for image axes pointing
//                                          left/up; KITTI calib files must have x right, y down)
//   principal point |cx|, |cy|             <= 1e5 px                 crops may move it off the image
//   P2 translation |t_x|, |t_y|, |t_z|     <= 100 m                  P = K [I | t]; KITTI 0.06 m
//   P2 skew |s| (P2(0,1) over P2(2,2))     <= 1e5 px                 KITTI 0
//   dims |h|, |w|, |l|                     <= 100 m                  labels keep KITTI's -1 (DontCare);
//                                                                    refine/templates need (0, 100]
//   location / depth |x|, |y|, |z|         <= 1e4 m                  KITTI's DontCare -1000 fits
//   keypoint / 2D box |u|, |v| (refine)    <= 1e7 px                 squares stay far from overflow
//   image width, height                    1..16384 px, <= 2^24 px   label renders 3 buffers of
//                                                                    12 B/px: 2^24 px ~ 0.6 GB
//
// Example:
//   if (std::string why = keylift::limits::ProjectionProblem(P2); !why.empty())
//     throw std::runtime_error(path + ":3: P2: " + why);
#pragma once

#include <cstdint>
#include <string>

#include <Eigen/Core>

namespace keylift::limits {

inline constexpr double kMinFocalLengthPx = 1.0;
inline constexpr double kMaxFocalLengthPx = 1e5;
inline constexpr double kMaxPrincipalPointPx = 1e5;
inline constexpr double kMaxSkewPx = 1e5;
inline constexpr double kMaxCameraTranslationM = 100.0;
inline constexpr double kMaxDimensionM = 100.0;
inline constexpr double kMaxDistanceM = 1e4;
inline constexpr double kMaxPixelCoordinate = 1e7;
inline constexpr int kMaxImageSide = 16384;
inline constexpr int64_t kMaxImagePixels = int64_t{1} << 24;

// "" when `projection` is a plausible P = K [I | t] (finite, last row
// [0 0 k t_z] with k > 0, focal lengths, principal point, skew and t within
// the limits above), otherwise one line saying what is wrong and its value,
// e.g. "focal length fx = -707.05 px is not in [1, 1e+05]". With
// allow_flipped_axes, negative focal lengths (an image axis pointing left or
// up; the solver is exact with them) count by their magnitude.
std::string ProjectionProblem(const Eigen::Matrix<double, 3, 4>& projection,
                              bool allow_flipped_axes = false);

// "" when width x height is a plausible image size, else e.g.
// "image size 16384x16384 is beyond 16384 px a side and 16777216 pixels".
std::string ImageSizeProblem(int64_t width, int64_t height);

// "" when |value| <= limit (and value is finite), else
// "<what> = <value> <unit> is beyond +-<limit> <unit>".
std::string MagnitudeProblem(double value, double limit, const char* what, const char* unit);

}  // namespace keylift::limits
