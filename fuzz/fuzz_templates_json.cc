// templates.json: the input is written beside a link to the repository's
// meshes (cad_models/templates/), then loaded.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <string>

#include "cad_models/template_library.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  namespace fs = std::filesystem;
  static const fs::path dir = [] {
    const fs::path d = fs::temp_directory_path() / ("keylift_fuzz_templates_" +
                                                    std::to_string(::getpid()));
    fs::create_directories(d);
    std::error_code ignored;
    fs::create_directory_symlink(fs::path(KEYLIFT_FUZZ_SOURCE_DIR) / "cad_models/templates",
                                 d / "templates", ignored);
    return d;
  }();
  const std::string path = (dir / "templates.json").string();
  std::ofstream(path, std::ios::binary).write(reinterpret_cast<const char*>(data),
                                             static_cast<std::streamsize>(size));
  try {
    keylift::cad::LoadTemplates(path);
  } catch (const std::runtime_error&) {
  }
  return 0;
}
