// Mesh loading through keylift's guards (assimp behind them): the first byte
// picks the file name's extension, the rest is the file.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <string>

#include "cad_models/mesh_io.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  static const char* kExtensions[] = {".obj", ".ply", ".PLY", ".off", ".stl", ".dat", ""};
  const std::string path =
      (std::filesystem::temp_directory_path() /
       ("keylift_fuzz_mesh_" + std::to_string(::getpid()) +
        kExtensions[data[0] % (sizeof(kExtensions) / sizeof(kExtensions[0]))]))
          .string();
  std::ofstream(path, std::ios::binary).write(reinterpret_cast<const char*>(data + 1),
                                             static_cast<std::streamsize>(size - 1));
  try {
    keylift::cad::TriangleMesh mesh = keylift::cad::LoadMesh(path);
    keylift::cad::NormaliseToUnitBox(&mesh);
  } catch (const std::exception&) {  // runtime_error, invalid_argument (flat meshes)
  }
  std::filesystem::remove(path);
  return 0;
}
