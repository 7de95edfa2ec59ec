// keypoints_2 files: parse, write, parse again.
#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string_view>

#include "kitti/keypoint_label.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  try {
    const auto labels = keylift::kitti::ParseKeypointText(
        std::string_view(reinterpret_cast<const char*>(data), size), "fuzz");
    const auto back =
        keylift::kitti::ParseKeypointText(keylift::kitti::FormatKeypointText(labels), "fuzz");
    if (back.size() != labels.size()) __builtin_trap();
  } catch (const std::runtime_error&) {
  }
  return 0;
}
