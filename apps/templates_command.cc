// keylift templates: (re)generates the five CAD templates and recomputes the
// class mean dimensions and histogram over a KITTI split.
//
//   keylift templates --generate cad_models          # meshes + templates.json
//   keylift templates --kitti-root K --split K/ImageSets/train.txt
//       --write cad_models/templates.json
#include <CLI/CLI.hpp>
#include <array>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <stdexcept>
#include <optional>
#include <string>
#include <vector>

#include "apps/cli.h"
#include "apps/commands.h"
#include "cad_models/car_generator.h"
#include "cad_models/mesh_io.h"
#include "cad_models/template_library.h"
#include "kitti/dataset.h"
#include "kitti/image_sets.h"
#include "kitti/label.h"

namespace keylift {
namespace {

std::vector<cad::TemplateEntry> Generate(const std::string& dir) {
  std::filesystem::create_directories(dir + "/templates");
  std::vector<cad::TemplateEntry> entries;
  for (const cad::CarProfile& profile : cad::DefaultCarProfiles()) {
    cad::GeneratedCar car = cad::GenerateCar(profile);
    cad::TemplateEntry e;
    e.cad = car.cad;
    e.mesh_file = "templates/" + profile.name + ".obj";
    e.h_over_l = profile.reference_dims.h / profile.reference_dims.l;
    e.w_over_l = profile.reference_dims.w / profile.reference_dims.l;
    e.class_centre = profile.class_centre;
    std::vector<int> groups(car.face_parts.size());
    for (size_t f = 0; f < groups.size(); ++f)
      groups[f] = static_cast<int>(car.face_parts[f]);
    std::vector<std::string> names;
    for (int part = 0; part < cad::kNumCarParts; ++part) {
      names.push_back(cad::CarPartName(static_cast<cad::CarPart>(part)));
    }
    cad::WriteObj(dir + "/" + e.mesh_file, car.mesh, names, groups);
    std::cerr << "templates: wrote " << dir << "/" << e.mesh_file << " ("
              << car.mesh.vertices.size() << " vertices, "
              << car.mesh.faces.size() << " triangles)\n";
    std::vector<std::string> face_groups;
    for (int g : groups) face_groups.push_back(names[g]);
    e.mesh = std::move(car.mesh);
    cad::SplitWindowGroups(face_groups, &e);
    entries.push_back(std::move(e));
  }
  return entries;
}

// Assigns every Car box of the split and sets each template's mean dims.
void Recompute(const std::string& kitti_root,
               const std::string& split,
               std::vector<cad::TemplateEntry>* entries) {
  const kitti::Dataset dataset(kitti_root);
  const std::vector<std::string> ids = kitti::ReadImageSet(split);
  const size_t n = entries->size();
  std::vector<Eigen::Vector3d> sum(n, Eigen::Vector3d::Zero());
  std::vector<int> count(n, 0);
  int frames = 0;
  for (const std::string& id : ids) {
    for (const kitti::Object& o : kitti::ReadLabelFile(dataset.LabelPath(id))) {
      if (o.type != "Car") continue;
      const int t = cad::AssignTemplate(o.box.dims, *entries);
      sum[t] += o.box.dims.AsHwl();
      ++count[t];
    }
    ++frames;
  }
  int total = 0;
  for (int c : count) total += c;
  std::printf("class histogram over %s: %d frames, %d Car boxes\n",
              split.c_str(), frames, total);
  std::printf("%-3s %-10s %7s %7s %8s %8s %8s %8s %8s\n", "id", "template",
              "cars", "share", "h/l", "w/l", "mean_h", "mean_w", "mean_l");
  for (size_t t = 0; t < n; ++t) {
    cad::TemplateEntry& e = (*entries)[t];
    e.num_train_cars = count[t];
    if (count[t] > 0) e.cad.mean_dims = Dimensions::FromHwl(sum[t] / count[t]);
    std::printf("%-3zu %-10s %7d %6.1f%% %8.3f %8.3f %8.3f %8.3f %8.3f\n", t,
                e.cad.name.c_str(), count[t],
                total > 0 ? 100.0 * count[t] / total : 0.0, e.h_over_l,
                e.w_over_l, e.cad.mean_dims.h, e.cad.mean_dims.w,
                e.cad.mean_dims.l);
  }
}

}  // namespace

int RunTemplates(int argc, char** argv) {
  CLI::App app{
      "CAD templates: generate the meshes and templates.json, recompute the "
      "class "
      "mean dimensions and histogram over a KITTI split",
      "keylift templates"};
  std::string templates_path = cad::DefaultTemplatesPath();
  std::string generate_dir, kitti_root, split, write_path;
  app.add_option("--templates", templates_path, "templates.json to read")
      ->capture_default_str();
  app.add_option(
      "--generate", generate_dir,
      "write DIR/templates/<name>.obj and DIR/templates.json from the built-in "
      "profiles (instead of reading --templates)");
  app.add_option("--kitti-root", kitti_root,
                 "KITTI object root (training/label_2)");
  app.add_option("--split", split,
                 "ImageSets file whose Car boxes set the mean dims");
  app.add_option(
      "--write", write_path,
      "write the updated templates.json here (mesh paths are kept as written, "
      "relative to the JSON)");
  if (const std::optional<int> code = ParseCommandLine(&app, argc, argv)) return *code;
  if (kitti_root.empty() != split.empty()) {
    throw UsageError("--kitti-root and --split go together");
  }
  std::vector<cad::TemplateEntry> entries;
  if (!generate_dir.empty()) {
    entries = Generate(generate_dir);
    if (write_path.empty()) write_path = generate_dir + "/templates.json";
  } else {
    entries = cad::LoadTemplates(templates_path);
  }
  if (!kitti_root.empty()) Recompute(kitti_root, split, &entries);
  if (kitti_root.empty() && generate_dir.empty()) {
    for (size_t t = 0; t < entries.size(); ++t) {
      const cad::TemplateEntry& e = entries[t];
      std::printf(
          "%zu %-10s %s  h/l %.3f w/l %.3f  mean dims (h, w, l) %.3f %.3f %.3f "
          " "
          "(%d train cars)  %zu triangles\n",
          t, e.cad.name.c_str(), e.mesh_file.c_str(), e.h_over_l, e.w_over_l,
          e.cad.mean_dims.h, e.cad.mean_dims.w, e.cad.mean_dims.l,
          e.num_train_cars, e.mesh.faces.size());
    }
  }
  if (!write_path.empty()) {
    cad::WriteTemplates(write_path, entries);
    std::cerr << "templates: wrote " << write_path << "\n";
  }
  return 0;
}

}  // namespace keylift
