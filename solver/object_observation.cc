#include "solver/object_observation.h"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>

#include "solver/geometry.h"

namespace keylift {

OrientationPrior OrientationPrior::FromBins(
    const std::vector<double>& probabilities) {
  if (probabilities.empty()) {
    throw std::invalid_argument("orientation bins: empty distribution");
  }
  const int n = static_cast<int>(probabilities.size());
  // Weights are divided by the largest one so that huge (unnormalised) values
  // cannot overflow the sums below into inf/NaN.
  double max_weight = 0.0;
  for (int i = 0; i < n; ++i) {
    const double p = probabilities[i];
    if (!std::isfinite(p) || p < 0.0) {
      std::ostringstream msg;
      msg << "orientation bins: bin " << i << " has probability " << p
          << " (must be finite and >= 0)";
      throw std::invalid_argument(msg.str());
    }
    max_weight = std::max(max_weight, p);
  }
  if (!(max_weight > 0.0)) {
    throw std::invalid_argument("orientation bins: all probabilities are zero");
  }
  double sum = 0.0;
  double sum_sin = 0.0;
  double sum_cos = 0.0;
  for (int i = 0; i < n; ++i) {
    const double p = probabilities[i] / max_weight;
    const double centre = (i + 0.5) * 2.0 * kPi / n;
    sum += p;
    sum_sin += p * std::sin(centre);
    sum_cos += p * std::cos(centre);
  }
  OrientationPrior prior;
  const double resultant = std::hypot(sum_sin, sum_cos) / sum;
  if (resultant < 1e-9) {
    // Perfectly balanced (e.g. uniform): no direction at all.
    prior.alpha = 0.0;
    prior.sigma = kPi;
    return prior;
  }
  prior.alpha = std::atan2(sum_sin, sum_cos);
  const double half_bin = kPi / n;
  prior.sigma = std::max(half_bin, std::sqrt(-2.0 * std::log(std::min(1.0, resultant))));
  return prior;
}

std::string ValidateObservation(const ObjectObservation& observation,
                                const CadTemplate& cad_template) {
  std::ostringstream msg;
  const Dimensions& dims = observation.dims;
  if (!dims.IsValid()) {
    msg << "dimensions (h, w, l) = (" << dims.h << ", " << dims.w << ", " << dims.l
        << ") must be finite and > 0";
    return msg.str();
  }
  if (observation.orientation && !(std::isfinite(observation.orientation->alpha) &&
                                   observation.orientation->sigma > 0.0 &&
                                   std::isfinite(observation.orientation->sigma))) {
    msg << "orientation prior (alpha " << observation.orientation->alpha << ", sigma "
        << observation.orientation->sigma << ") must be finite with sigma > 0";
    return msg.str();
  }
  if (observation.box2d) {
    const Eigen::Vector4d& box = *observation.box2d;
    if (!(box.allFinite() && box(2) > box(0) && box(3) > box(1))) {
      msg << "2D box (" << box.transpose() << ") must be finite with x2 > x1 and y2 > y1";
      return msg.str();
    }
  }
  for (int i = 0; i < kNumKeypoints; ++i) {
    const double sigma = observation.sigma_px[i];
    if (!(sigma == 0.0 || (sigma >= kMinKeypointSigmaPx && sigma <= kMaxKeypointSigmaPx))) {
      msg << "keypoint " << kKeypointNames[i] << " has sigma_px " << sigma << " (must be 0, not visible, or in ["
          << kMinKeypointSigmaPx << ", " << kMaxKeypointSigmaPx << "] px)";
      return msg.str();
    }
    if (observation.IsVisible(i) && !observation.uv_in_image[i].allFinite()) {
      msg << "keypoint " << kKeypointNames[i] << " is visible but not finite";
      return msg.str();
    }
  }
  // CadTemplate is plain data: its vertical-pair indices index the
  // observation's arrays, so they are checked before any use.
  try {
    cad_template.Check();
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

int ObjectObservation::NumVisible() const {
  return static_cast<int>(std::count_if(sigma_px.begin(), sigma_px.end(),
                                        [](double sigma) { return sigma > 0.0; }));
}

}  // namespace keylift
