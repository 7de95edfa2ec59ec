// calib files (all spellings): a parsed calib has a valid camera and
// survives a write/read round trip.
#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string_view>

#include "kitti/calib.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  try {
    const keylift::kitti::Calib calib = keylift::kitti::ParseCalibText(text, "fuzz");
    const keylift::Camera camera = calib.camera2();  // P2 was checked: must not throw
    if (!camera.intrinsics().allFinite()) __builtin_trap();
    try {
      keylift::kitti::ParseCalibText(keylift::kitti::FormatCalibText(calib, "fuzz"), "fuzz");
    } catch (const std::runtime_error& e) {
      // %.12e rounding can move a value just past a limit: only that may fail.
      if (std::string_view(e.what()).find("P2:") == std::string_view::npos) __builtin_trap();
    }
  } catch (const std::runtime_error&) {
  }
  return 0;
}
