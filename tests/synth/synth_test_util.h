// Shared helpers of the synth tests: the committed CAD templates, a temporary
// folder, and hand-built scenes.
#pragma once

#include <unistd.h>

#include <filesystem>
#include <string>
#include <vector>

#include "cad_models/template_library.h"
#include "solver/geometry.h"
#include "synth/scene.h"

namespace keylift::synth::testing {

// The five templates of cad_models/templates.json (loaded once).
inline const std::vector<cad::TemplateEntry>& Templates() {
  static const std::vector<cad::TemplateEntry> templates =
      cad::LoadTemplates(cad::DefaultTemplatesPath());
  return templates;
}

class TempDir {
 public:
  explicit TempDir(const std::string& name)
      : path_((std::filesystem::temp_directory_path() /
               ("keylift_synth_" + name + "_" + std::to_string(::getpid())))
                  .string()) {
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ignored;
    std::filesystem::remove_all(path_, ignored);
  }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

// An empty scene (flat ground, no distractors, no noise) with the KITTI
// default camera.
inline Scene EmptyScene(int width = 1242, int height = 375) {
  Scene scene;
  scene.seed = 1;
  scene.projection = Camera::KittiDefault().projection();
  scene.width = width;
  scene.height = height;
  return scene;
}

// A car of template 0 with its mean dims standing on the flat ground.
inline SceneCar CarAt(double x, double z, double yaw) {
  SceneCar car;
  car.template_id = 0;
  car.box.dims = Templates()[0].cad.mean_dims;
  car.box.location_in_cam = Eigen::Vector3d(x, 1.65, z);
  car.box.yaw = yaw;
  return car;
}

}  // namespace keylift::synth::testing
