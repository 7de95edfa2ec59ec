// PNG header reading (keylift label / show read it before decoding).
#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string_view>

#include "apps/image_header.h"
#include "solver/plausibility.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  try {
    const keylift::ImageSize s = keylift::ParsePngSize(
        std::string_view(reinterpret_cast<const char*>(data), size), "fuzz");
    if (!keylift::limits::ImageSizeProblem(s.width, s.height).empty()) __builtin_trap();
  } catch (const std::runtime_error&) {
  }
  return 0;
}
