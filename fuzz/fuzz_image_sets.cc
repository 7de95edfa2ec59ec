// ImageSets files.
#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string_view>

#include "kitti/image_sets.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  try {
    const auto ids = keylift::kitti::ParseImageSetText(
        std::string_view(reinterpret_cast<const char*>(data), size), "fuzz");
    for (const auto& id : ids) {
      if (id.empty()) __builtin_trap();
    }
  } catch (const std::runtime_error&) {
  }
  return 0;
}
