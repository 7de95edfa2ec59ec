// Image sizes from file headers, read before anything is decoded or
// allocated: a 33-byte PNG that claims 16384 x 16384 pixels is refused in
// microseconds instead of costing gigabytes (solver/plausibility.h limits).
//
// Example:
//   keylift::ImageSize size = keylift::ReadPngSize("image_2/000000.png");
#pragma once

#include <string>
#include <string_view>

namespace keylift {

struct ImageSize {
  int width = 0;
  int height = 0;
};

// Width and height of a PNG's IHDR chunk. Throws std::runtime_error naming
// the file: "path: not a PNG (...)", "path: PNG header says WxH: image size
// ... is not within ..." (limits::ImageSizeProblem).
ImageSize ReadPngSize(const std::string& path);
// The same on the file's first bytes (at least 24 are needed).
ImageSize ParsePngSize(std::string_view head, const std::string& path);

}  // namespace keylift
