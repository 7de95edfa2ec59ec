// The model file (network/model_file.h): the input is written to a file and
// loaded as a keylift model; anything but a clear std::runtime_error (a
// crash, a hang, an exception of another type) is a finding. Seeds are small
// real model files (fuzz/run.sh writes them with fuzz_model_file -write_seeds
// DIR: a tiny network, and archives with a missing or wrong entry).
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <stdexcept>
#include <string>

#include <torch/torch.h>

#include "network/config.h"
#include "network/keylift_net.h"
#include "network/model_file.h"

namespace {

keylift::network::NetworkConfig Tiny() {
  keylift::network::NetworkConfig config;
  config.input_width = 64;
  config.input_height = 64;
  config.backbone.width = 0.125;
  config.backbone.fpn_channels = 8;
  config.roi.keypoint_channels = 8;
  config.roi.keypoint_convs = 1;
  config.roi.keypoint_fc = 8;
  config.roi.dims_channels = 8;
  config.roi.dims_convs = 1;
  config.roi.dims_fc = 8;
  config.roi.box_fc = 8;
  return config;
}

std::vector<keylift::CadTemplate> Templates() {
  std::vector<keylift::CadTemplate> templates(5);
  for (int c = 0; c < 5; ++c) {
    templates[c].name = "class" + std::to_string(c);
    templates[c].mean_dims = {1.5 + 0.1 * c, 1.6, 3.9};
    for (int k = 0; k < keylift::kNumKeypoints; ++k) {
      templates[c].keypoints[k] = Eigen::Vector3d(0.4 - 0.05 * k, -0.5 + 0.07 * k, (k % 2) ? 0.4 : -0.4);
    }
  }
  return templates;
}

// Seed files: a whole tiny model, one without weights, one of another format.
void WriteSeeds(const std::string& dir) {
  namespace fs = std::filesystem;
  fs::create_directories(dir);
  torch::manual_seed(1);
  keylift::network::KeyliftNet net(Tiny(), Templates());
  keylift::network::SaveModelFile((fs::path(dir) / "tiny_model.pt").string(), net, 7);
  torch::serialize::OutputArchive partial;
  partial.write("format", c10::IValue(std::string(keylift::network::kModelFormat)));
  partial.write("config", c10::IValue(keylift::network::ConfigToJson(Tiny())));
  partial.write("templates", c10::IValue(keylift::network::TemplatesToJson(Templates())));
  partial.save_to((fs::path(dir) / "no_weights.pt").string());
  torch::serialize::OutputArchive other;
  other.write("format", c10::IValue(std::string("keylift-model-0")));
  other.save_to((fs::path(dir) / "other_format.pt").string());
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int* argc, char*** argv) {
  for (int i = 1; i < *argc; ++i) {
    if (std::strncmp((*argv)[i], "-write_seeds=", 13) == 0) {
      WriteSeeds((*argv)[i] + 13);
      std::exit(0);
    }
  }
  torch::set_num_threads(1);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string path =
      (std::filesystem::temp_directory_path() / ("keylift_fuzz_model_" + std::to_string(::getpid()) + ".pt"))
          .string();
  std::ofstream(path, std::ios::binary | std::ios::trunc)
      .write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  try {
    keylift::network::LoadModelFile(path);
  } catch (const std::runtime_error&) {
  }
  return 0;
}
