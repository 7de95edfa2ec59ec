#include "apps/image_header.h"

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <stdexcept>

#include "solver/plausibility.h"

namespace keylift {

ImageSize ParsePngSize(std::string_view head, const std::string& path) {
  static constexpr std::string_view kSignature("\x89PNG\r\n\x1a\n", 8);
  if (head.size() < 24 || head.substr(0, 8) != kSignature) {
    throw std::runtime_error(path + ": not a PNG (no PNG signature)");
  }
  if (head.substr(12, 4) != "IHDR") {
    throw std::runtime_error(path + ": not a PNG (first chunk is not IHDR)");
  }
  auto be32 = [&](size_t o) {
    return (uint32_t{static_cast<unsigned char>(head[o])} << 24) |
           (uint32_t{static_cast<unsigned char>(head[o + 1])} << 16) |
           (uint32_t{static_cast<unsigned char>(head[o + 2])} << 8) |
           uint32_t{static_cast<unsigned char>(head[o + 3])};
  };
  const uint32_t width = be32(16), height = be32(20);
  const std::string problem = limits::ImageSizeProblem(width, height);
  if (!problem.empty()) {
    throw std::runtime_error(path + ": PNG header says " + std::to_string(width) + "x" +
                             std::to_string(height) + ": " + problem);
  }
  return ImageSize{static_cast<int>(width), static_cast<int>(height)};
}

ImageSize ReadPngSize(const std::string& path) {
  std::error_code error;
  if (std::filesystem::is_directory(path, error)) {
    throw std::runtime_error(path + ": is a directory, not a file");
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(path + ": cannot open image");
  char head[24];
  in.read(head, sizeof(head));
  return ParsePngSize(std::string_view(head, static_cast<size_t>(in.gcount())), path);
}

}  // namespace keylift
