// keylift synth: writes a synthetic KITTI-layout dataset (synth/).
//
//   keylift synth --out /tmp/synth --frames 1000 --seed 7 --threads 2
//   keylift synth --print-distribution --kitti-root /data/kitti
#include <CLI/CLI.hpp>

#include <charconv>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <stdexcept>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "apps/cli.h"
#include "apps/commands.h"
#include "cad_models/mesh_io.h"
#include "cad_models/template_library.h"
#include "kitti/calib.h"
#include "synth/car_distribution.h"
#include "synth/dataset_generator.h"
#include "solver/plausibility.h"

namespace keylift {
namespace {

// Replaces every template's mesh with <dir>/<stem of its mesh file>.<ext>,
// any format assimp reads, split by its own window groups; the keypoints stay
// those of templates.json.
void ReplaceMeshes(const std::string& dir, std::vector<cad::TemplateEntry>* templates) {
  namespace fs = std::filesystem;
  if (!fs::is_directory(dir)) throw std::runtime_error(dir + ": --meshes folder does not exist");
  for (cad::TemplateEntry& entry : *templates) {
    const std::string stem = fs::path(entry.mesh_file).stem().string();
    std::string found;
    for (const fs::directory_entry& file : fs::directory_iterator(dir)) {
      if (file.is_regular_file() && file.path().stem().string() == stem) {
        if (found.empty() || file.path().string() < found) found = file.path().string();
      }
    }
    if (found.empty()) {
      throw std::runtime_error(dir + ": no mesh named " + stem + ".* for template '" +
                               entry.cad.name + "'");
    }
    std::vector<std::string> face_groups;
    entry.mesh = cad::LoadMesh(found, &face_groups);
    try {
      cad::NormaliseToUnitBox(&entry.mesh);
    } catch (const std::invalid_argument& e) {
      throw std::runtime_error(found + ": " + e.what());  // it does not know the file
    }
    // The glass passes of the keypoint labels must see this mesh too, split
    // by its own "windshield" / "rear_window" groups (whole when it has none).
    cad::SplitWindowGroups(face_groups, &entry);
    entry.mesh_file = found;
  }
}

}  // namespace

int RunSynth(int argc, char** argv) {
  CLI::App app{
      "Renders synthetic road scenes with cars and writes them as a KITTI object dataset:\n"
      "training/{image_2,label_2,calib,keypoints_2}, ImageSets/{train,val}.txt.\n"
      "The same --seed gives the same bytes whatever --threads is.",
      "keylift synth"};
  std::string out_dir;
  int frames = 10;
  uint64_t seed = 0;
  std::string templates_path = cad::DefaultTemplatesPath();
  std::string meshes_dir;
  std::string backgrounds_dir;
  std::string calib_path;
  std::string kitti_root;
  int threads = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  bool print_distribution = false;
  synth::GeneratorOptions options;
  app.add_option("--out", out_dir, "output folder (a KITTI root)");
  app.add_option("--frames", frames, "number of frames")->check(CLI::Range(0, 10000000));
  // CLI11 reads "-1" into a uint64_t as 2^64 - 1 and saturates 20-digit
  // values: check the text first.
  app.add_option("--seed", seed, "dataset seed (frame i uses FrameSeed(seed, i)), 0..2^64-1")
      ->check(CLI::Validator(
          [](std::string& text) -> std::string {
            uint64_t value = 0;
            const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
            if (text.empty() || ec != std::errc() || end != text.data() + text.size()) {
              return "must be an integer in 0..18446744073709551615, got '" + text + "'";
            }
            return std::string();
          },
          "UINT64"));
  app.add_option("--templates", templates_path, "templates.json of the CAD templates")
      ->capture_default_str();
  app.add_option("--meshes", meshes_dir,
                 "folder of replacement meshes, one per template, named like the template's "
                 "mesh file (any format assimp reads); keypoints stay those of --templates");
  app.add_option("--backgrounds", backgrounds_dir,
                 "folder of photos used as background above the horizon in half the frames");
  app.add_option("--calib", calib_path,
                 "KITTI calib file whose P2 is the camera, copied to every frame (default: "
                 "KITTI's P2 of frame 000000 with synthetic P0/P1/P3, see DefaultSynthCalib)");
  app.add_option("--kitti-root", kitti_root,
                 "fit the car distribution from this KITTI root's train split (default: "
                 "$KEYLIFT_DATA/kitti when it exists, else the built-in table fitted from it)");
  app.add_option("--threads", threads, "worker threads (frames in parallel)")
      ->check(CLI::Range(1, 256))
      ->capture_default_str();
  app.add_option("--width", options.scene.width, "image width")->capture_default_str();
  app.add_option("--height", options.scene.height, "image height")->capture_default_str();
  app.add_option("--max-cars", options.scene.max_cars, "cap on cars per frame")
      ->capture_default_str();
  app.add_option("--blur-probability", options.scene.blur_probability,
                 "chance of a Gaussian blur per frame")
      ->capture_default_str();
  app.add_option("--parked-rows", options.scene.parked_row_probability,
                 "chance per frame of a row of 2-6 cars parked nose to tail along a kerb, taken out "
                 "of the frame's car count (0 = the scenes the shipped model was trained on)")
      ->capture_default_str()
      ->check(FiniteRange(0.0, 1.0));
  app.add_option("--screens", options.scene.roadside_screen_probability,
                 "chance per car standing off the road of a hedge or low wall between it and the "
                 "road (side cars partly hidden, as on KITTI; with --parked-rows 0.5, 0.5 brings "
                 "occlusion 2 to KITTI's 21 % and occlusion 3 from 1.2-1.4 % to 1.8-2.6 %, KITTI "
                 "3.2 %; 0 = the scenes the shipped model was trained on)")
      ->capture_default_str()
      ->check(FiniteRange(0.0, 1.0));
  app.add_option("--angled-parking", options.scene.angled_parking_probability,
                 "chance per frame of a parking strip beyond the kerb, bays at right angles or "
                 "45-60 deg to the road, mostly on the left, made of the frame's own cars that do "
                 "not move along the road (with --parked-rows 0.5 --screens 0.5, 0.35 brings occlusion "
                 "3 to KITTI's 3.2 % over seeds 1 and 2; 0 = the scenes the shipped model was "
                 "trained on)")
      ->capture_default_str()
      ->check(FiniteRange(0.0, 1.0));
  app.add_option("--realism", options.scene.realism,
                 "realism / domain randomisation strength in [0, 1]: texture, darker facades and "
                 "foliage, exposure with clipping, contrast (0 = the style the shipped model was "
                 "trained on)")
      ->capture_default_str()
      ->check(FiniteRange(0.0, 1.0));
  app.add_option("--noise", options.scene.max_noise_sigma,
                 "max sensor noise sigma (8-bit levels), uniform per frame")
      ->capture_default_str();
  std::string box2d = synth::Box2dConventionName(options.labels.box2d);
  app.add_option("--box2d", box2d,
                 "2D box of a label: 'projected' (KITTI's: the projected 3D box, clipped to the "
                 "image, also for occluded cars) or 'visible' (tight box of the visible pixels, "
                 "the convention of data sets written before 2026-12-15)")
      ->capture_default_str()
      ->check([](const std::string& name) {
        try {
          synth::ParseBox2dConvention(name);
          return std::string();
        } catch (const std::invalid_argument& e) {
          return std::string(e.what());
        }
      });
  app.add_option("--unknown-truncation", options.labels.unknown_min_truncation,
                 "a largely occluded car truncated by this or more gets occlusion 3 (unknown), "
                 "as on KITTI; 1 = level 2, as keylift wrote before")
      ->capture_default_str()
      ->check(FiniteRange(0.01, 1.0));
  app.add_option("--fully-visible-fraction", options.labels.fully_visible_fraction,
                 "occlusion 0 (fully visible) from this share of a car's pixels visible")
      ->capture_default_str()
      ->check(FiniteRange(0.0, 1.0));
  app.add_option("--partly-visible-fraction", options.labels.partly_visible_fraction,
                 "occlusion 1 (partly occluded) from this share visible, below it 2 (largely occluded)")
      ->capture_default_str()
      ->check(FiniteRange(0.0, 1.0));
  app.add_option("--val-fraction", options.val_fraction, "share of frames in ImageSets/val.txt")
      ->capture_default_str();
  app.add_option("--png-compression", options.png_compression,
                 "zlib level of the PNGs, 0..9; -1: OpenCV's speed preset (SUB filter, level 1)")
      ->capture_default_str();
  app.add_flag("--print-distribution", print_distribution,
               "print the car distribution (C++ initialisers of CarDistribution::Default) and "
               "exit");
  if (const std::optional<int> code = ParseCommandLine(&app, argc, argv)) return *code;
  options.labels.box2d = synth::ParseBox2dConvention(box2d);

  if (kitti_root.empty()) {
    const char* data = std::getenv("KEYLIFT_DATA");
    if (data != nullptr && std::filesystem::is_directory(std::string(data) + "/kitti/ImageSets")) {
      kitti_root = std::string(data) + "/kitti";
    }
  }
  const synth::CarDistribution distribution =
      kitti_root.empty() ? synth::CarDistribution::Default()
                         : synth::CarDistribution::FitFromKitti(kitti_root);
  if (print_distribution) {
    std::cout << distribution.ToCpp();
    return 0;
  }
  const std::string size_problem =
      limits::ImageSizeProblem(options.scene.width, options.scene.height);
  if (!size_problem.empty()) throw UsageError("--width/--height: " + size_problem);
  if (out_dir.empty()) {
    throw UsageError("--out is required (see --help)");
  }
  std::cerr << "synth: car distribution "
            << (kitti_root.empty() ? "built-in (fitted from KITTI train)"
                                   : "fitted from " + kitti_root)
            << "\n";

  std::vector<cad::TemplateEntry> templates = cad::LoadTemplates(templates_path);
  if (!meshes_dir.empty()) ReplaceMeshes(meshes_dir, &templates);
  // A real calib file is written out as read; its P2 is the camera.
  const kitti::Calib calib =
      calib_path.empty() ? synth::DefaultSynthCalib() : kitti::ReadCalibFile(calib_path);
  std::vector<cv::Mat> backgrounds;
  if (!backgrounds_dir.empty()) backgrounds = synth::LoadBackgrounds(backgrounds_dir);

  const synth::DatasetGenerator generator(templates, distribution, calib, std::move(backgrounds),
                                          options);
  const auto start = std::chrono::steady_clock::now();
  auto seconds = [&]() {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  };
  generator.WriteDataset(out_dir, frames, seed, threads, [&](int done, int total) {
    if (done == total || done % 10 == 0) {
      std::fprintf(stderr, "\rsynth: %d/%d frames, %.1f frames/s", done, total,
                   done / std::max(seconds(), 1e-9));
      std::fflush(stderr);
    }
  });
  std::fprintf(stderr, "%ssynth: wrote %d frames to %s in %.2f s\n", frames > 0 ? "\n" : "",
               frames, out_dir.c_str(), seconds());
  return 0;
}

}  // namespace keylift
