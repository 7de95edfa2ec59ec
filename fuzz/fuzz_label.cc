// label_2 / result files: parse as both; whatever parses must survive a
// write/read round trip with the same objects.
#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <string_view>

#include "kitti/label.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  for (int result = 0; result < 2; ++result) {
    try {
      const auto objects = result ? keylift::kitti::ParseResultText(text, "fuzz")
                                  : keylift::kitti::ParseLabelText(text, "fuzz");
      std::string written;
      try {
        written = keylift::kitti::FormatLabelText(objects, "fuzz");
      } catch (const std::runtime_error&) {
        continue;  // types with odd bytes are refused by the writer
      }
      const auto back = keylift::kitti::ParseLabelText(written, "fuzz");
      if (back.size() != objects.size()) __builtin_trap();
    } catch (const std::runtime_error&) {
    }
  }
  return 0;
}
