#include "solver/cad_template.h"

#include <cmath>
#include <sstream>
#include <stdexcept>

#include "solver/geometry.h"

namespace keylift {

const std::array<const char*, kNumKeypoints> kKeypointNames = {
    "wheel_fl",           "wheel_fr",           "wheel_rl",
    "wheel_rr",           "windshield_top_l",   "windshield_top_r",
    "windshield_bottom_l", "windshield_bottom_r", "rearwindow_top_l",
    "rearwindow_top_r",   "rearwindow_bottom_l", "rearwindow_bottom_r",
    "headlight_l",        "headlight_r"};

const std::array<VerticalPair, kNumVerticalPairs> kVerticalPairs = {
    VerticalPair{kWindshieldTopL, kWindshieldBottomL},
    VerticalPair{kWindshieldTopR, kWindshieldBottomR},
    VerticalPair{kRearwindowTopL, kRearwindowBottomL},
    VerticalPair{kRearwindowTopR, kRearwindowBottomR}};

int KeypointIndexFromName(const std::string& name) {
  for (int i = 0; i < kNumKeypoints; ++i) {
    if (name == kKeypointNames[i]) return i;
  }
  return -1;
}

void CadTemplate::Check() const {
  constexpr double kTol = 1e-9;
  for (int i = 0; i < kNumKeypoints; ++i) {
    const Eigen::Vector3d& k = keypoints[i];
    const bool inside = k.allFinite() && std::abs(k.x()) <= 0.5 + kTol &&
                        k.y() <= kTol && k.y() >= -1.0 - kTol &&
                        std::abs(k.z()) <= 0.5 + kTol;
    if (!inside) {
      std::ostringstream msg;
      msg << "template '" << name << "': keypoint " << kKeypointNames[i] << " ("
          << k.transpose()
          << ") is not finite or outside the normalised box [-0.5,0.5]x[-1,0]x[-0.5,0.5]";
      throw std::invalid_argument(msg.str());
    }
  }
  for (const VerticalPair& pair : vertical_pairs) {
    if (pair.top < 0 || pair.top >= kNumKeypoints || pair.bottom < 0 ||
        pair.bottom >= kNumKeypoints ||
        !(keypoints[pair.bottom].y() - keypoints[pair.top].y() > 1e-6)) {
      std::ostringstream msg;
      msg << "template '" << name << "': vertical pair (" << pair.top << ", "
          << pair.bottom << ") needs a top keypoint above its bottom keypoint";
      throw std::invalid_argument(msg.str());
    }
  }
}

Eigen::Vector3d CadTemplate::KeypointInObject(int index,
                                              const Dimensions& dims) const {
  return ScaledPointInObject<double>(dims.AsHwl(), keypoints.at(index));
}

}  // namespace keylift
