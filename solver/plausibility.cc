#include "solver/plausibility.h"

#include <cmath>
#include <sstream>

#include <Eigen/LU>

namespace keylift::limits {
namespace {

std::string Format(double value) {
  std::ostringstream out;
  out.precision(6);
  out << value;
  return out.str();
}

}  // namespace

std::string MagnitudeProblem(double value, double limit, const char* what, const char* unit) {
  if (std::isfinite(value) && std::abs(value) <= limit) return "";
  return std::string(what) + " = " + Format(value) + " " + unit + " is beyond +-" +
         Format(limit) + " " + unit;
}

std::string ProjectionProblem(const Eigen::Matrix<double, 3, 4>& projection,
                              bool allow_flipped_axes) {
  if (!projection.allFinite()) return "has a non-finite entry";
  const double k = projection(2, 2);
  if (projection(2, 0) != 0.0 || projection(2, 1) != 0.0 || !(k > 0.0)) {
    std::ostringstream msg;
    msg << "last row must be [0 0 k t] with k > 0, got [" << projection.row(2) << "]";
    return msg.str();
  }
  // P is projective: compare the intrinsics of P / k.
  const Eigen::Matrix3d intrinsics = projection.leftCols<3>() / k;
  const char* focal_names[2] = {"fx", "fy"};
  for (int i = 0; i < 2; ++i) {
    const double f = intrinsics(i, i);
    const double magnitude = allow_flipped_axes ? std::abs(f) : f;
    if (!(magnitude >= kMinFocalLengthPx && magnitude <= kMaxFocalLengthPx)) {
      return std::string("focal length ") + focal_names[i] + " = " + Format(f) + " px is not in " +
             (allow_flipped_axes ? "+-" : "") + "[" + Format(kMinFocalLengthPx) + ", " +
             Format(kMaxFocalLengthPx) + "]";
    }
  }
  if (intrinsics(1, 0) != 0.0) {
    return "P(1,0) must be 0 (K is upper triangular), got " + Format(projection(1, 0));
  }
  for (const std::string& problem :
       {MagnitudeProblem(intrinsics(0, 1), kMaxSkewPx, "skew", "px"),
        MagnitudeProblem(intrinsics(0, 2), kMaxPrincipalPointPx, "principal point cx", "px"),
        MagnitudeProblem(intrinsics(1, 2), kMaxPrincipalPointPx, "principal point cy", "px")}) {
    if (!problem.empty()) return problem;
  }
  const Eigen::Vector3d translation = intrinsics.inverse() * (projection.col(3) / k);
  const char* translation_names[3] = {"translation t_x", "translation t_y", "translation t_z"};
  for (int i = 0; i < 3; ++i) {
    const std::string problem =
        MagnitudeProblem(translation(i), kMaxCameraTranslationM, translation_names[i], "m");
    if (!problem.empty()) return problem;
  }
  return "";
}

std::string ImageSizeProblem(int64_t width, int64_t height) {
  if (width >= 1 && height >= 1 && width <= kMaxImageSide && height <= kMaxImageSide &&
      width * height <= kMaxImagePixels) {
    return "";
  }
  return "image size " + std::to_string(width) + "x" + std::to_string(height) +
         " is not within 1.." + std::to_string(kMaxImageSide) + " px a side and " +
         std::to_string(kMaxImagePixels) + " pixels";
}

}  // namespace keylift::limits
