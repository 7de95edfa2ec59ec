// keylift label: keypoint labels (keypoints_2/<id>.txt, DESIGN §6) for every
// frame of a KITTI root, from its 3D ground truth (kitti/keypoint_label.h).
#include <CLI/CLI.hpp>

#include <cstdint>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <mutex>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "apps/commands.h"
#include "cad_models/template_library.h"
#include "kitti/calib.h"
#include "kitti/dataset.h"
#include "kitti/image_sets.h"
#include "kitti/keypoint_label.h"
#include "kitti/label.h"

namespace keylift {
namespace {

// Larger images are refused: a corrupt header would otherwise ask for three
// renders of up to 2^31 pixels each.
constexpr uint32_t kMaxImageSide = 16384;

// Width and height from a PNG's IHDR chunk, without decoding the image.
// Throws std::runtime_error for a header beyond kMaxImageSide.
bool PngSize(const std::string& path, int* width, int* height) {
  std::ifstream in(path, std::ios::binary);
  unsigned char header[24];
  if (!in.read(reinterpret_cast<char*>(header), sizeof(header))) return false;
  static const unsigned char kSignature[8] = {0x89, 'P',  'N',  'G',
                                              '\r', '\n', 0x1a, '\n'};
  if (!std::equal(kSignature, kSignature + 8, header) ||
      std::string(reinterpret_cast<char*>(header + 12), 4) != "IHDR") {
    return false;
  }
  auto be32 = [&](int o) {
    return (uint32_t{header[o]} << 24) | (uint32_t{header[o + 1]} << 16) |
           (uint32_t{header[o + 2]} << 8) | uint32_t{header[o + 3]};
  };
  const uint32_t w = be32(16), h = be32(20);
  if (w == 0 || h == 0) return false;
  if (w > kMaxImageSide || h > kMaxImageSide) {
    throw std::runtime_error(path + ": PNG header says " + std::to_string(w) + "x" +
                             std::to_string(h) + ", beyond the " +
                             std::to_string(kMaxImageSide) + " px limit (corrupt file?)");
  }
  *width = static_cast<int>(w);
  *height = static_cast<int>(h);
  return true;
}

void ParseImageSize(const std::string& text, int* width, int* height) {
  int w = 0, h = 0;
  char x = 0, extra = 0;
  std::istringstream in(text);
  if (!(in >> w >> x >> h) || x != 'x' || (in >> extra) || w <= 0 || h <= 0) {
    throw std::invalid_argument(
        "--image-size must be WxH with positive integers, got '" + text + "'");
  }
  *width = w;
  *height = h;
}

struct FrameResult {
  bool ok = false;
  std::string error;
  int labelled = 0;
  int visible = 0;
  std::vector<int> per_template;
};

}  // namespace

int RunLabel(int argc, char** argv) {
  CLI::App app{
      "Keypoint labels from KITTI 3D ground truth: writes keypoints_2/<id>.txt "
      "(one line per label_2 line: type template_id u v vis x14)",
      "keylift label"};
  std::string kitti_root, split, out_dir, calib_fallback,
      image_size = "1242x375";
  std::string templates_path = cad::DefaultTemplatesPath();
  bool with_van = false;
  int threads = 2;
  app.add_option("--kitti-root", kitti_root,
                 "KITTI object root (training/label_2)")
      ->required();
  app.add_option(
      "--split", split,
      "ImageSets file of the frames to label (default: all label_2)");
  app.add_option("--out", out_dir,
                 "output folder (default: <root>/training/keypoints_2)");
  app.add_option("--calib", calib_fallback,
                 "calib file for frames without their own");
  app.add_option("--image-size", image_size, "WxH for frames without an image")
      ->capture_default_str();
  app.add_flag("--with-van", with_van, "label Van boxes too");
  app.add_option("--threads", threads, "frames labelled in parallel")
      ->check(CLI::Range(1, 256))
      ->capture_default_str();
  app.add_option("--templates", templates_path, "templates.json")
      ->capture_default_str();
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  if (threads < 1) throw std::invalid_argument("--threads must be >= 1");
  int default_width = 0, default_height = 0;
  ParseImageSize(image_size, &default_width, &default_height);

  const kitti::Dataset dataset(kitti_root);
  const std::vector<std::string> ids =
      split.empty() ? dataset.IdsIn("label_2") : kitti::ReadImageSet(split);
  if (ids.empty())
    throw std::runtime_error(kitti_root + ": no frames to label");
  if (out_dir.empty()) out_dir = dataset.split_dir() + "/keypoints_2";
  std::filesystem::create_directories(out_dir);
  const std::vector<cad::TemplateEntry> templates =
      cad::LoadTemplates(templates_path);
  std::optional<Camera> fallback_camera;
  if (!calib_fallback.empty())
    fallback_camera = kitti::ReadCalibFile(calib_fallback).camera2();
  kitti::KeypointLabelOptions options;
  options.with_van = with_van;
  options.rasteriser.num_threads = 1;  // parallel over frames instead

  const auto start = std::chrono::steady_clock::now();
  std::vector<FrameResult> results(ids.size());
  std::atomic<size_t> next{0};
  std::atomic<size_t> done{0};
  auto worker = [&]() {
    for (size_t f = next++; f < ids.size(); f = next++) {
      const std::string& id = ids[f];
      FrameResult& r = results[f];
      r.per_template.assign(templates.size(), 0);
      try {
        const std::vector<kitti::Object> objects =
            kitti::ReadLabelFile(dataset.LabelPath(id));
        std::optional<Camera> camera;
        if (dataset.HasCalib(id)) {
          camera = kitti::ReadCalibFile(dataset.CalibPath(id)).camera2();
        } else if (fallback_camera) {
          camera = fallback_camera;
        } else {
          throw std::runtime_error(dataset.CalibPath(id) +
                                   ": no calib file (pass --calib FILE)");
        }
        int width = default_width, height = default_height;
        if (dataset.HasImage(id) &&
            !PngSize(dataset.ImagePath(id), &width, &height)) {
          throw std::runtime_error(dataset.ImagePath(id) +
                                   ": not a PNG (cannot read its size)");
        }
        const std::vector<kitti::KeypointLabel> labels =
            kitti::ComputeKeypointLabels(objects, *camera, width, height,
                                         templates, options);
        kitti::WriteKeypointFile(out_dir + "/" + id + ".txt", labels);
        for (const kitti::KeypointLabel& label : labels) {
          if (!label.labelled()) continue;
          ++r.labelled;
          r.visible += label.num_visible();
          ++r.per_template[label.template_id];
        }
        r.ok = true;
      } catch (const std::exception& e) {
        r.error = e.what();
      }
      ++done;
    }
  };
  std::vector<std::thread> pool;
  try {
    for (int t = 0; t < threads; ++t) pool.emplace_back(worker);
  } catch (...) {  // a thread did not start: stop and join the started ones
    next = ids.size();
    for (std::thread& t : pool) t.join();
    throw;
  }
  while (done < ids.size()) {
    std::this_thread::sleep_for(std::chrono::milliseconds(250));
    std::cerr << "\rlabel: " << done << "/" << ids.size() << " frames"
              << std::flush;
  }
  for (std::thread& t : pool) t.join();
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
          .count();
  std::cerr << "\n";

  int failed = 0, labelled = 0, visible = 0;
  std::vector<int> per_template(templates.size(), 0);
  for (size_t f = 0; f < ids.size(); ++f) {
    const FrameResult& r = results[f];
    if (!r.ok) {
      ++failed;
      std::cerr << "label: frame " << ids[f] << ": " << r.error << "\n";
      continue;
    }
    labelled += r.labelled;
    visible += r.visible;
    for (size_t t = 0; t < templates.size(); ++t)
      per_template[t] += r.per_template[t];
  }
  std::printf(
      "labelled %zu frames (%d failed) in %.1f s with %d threads: %d objects, "
      "%.1f%% of their keypoints visible -> %s\n",
      ids.size() - failed, failed, seconds, threads, labelled,
      labelled > 0 ? 100.0 * visible / (labelled * kNumKeypoints) : 0.0,
      out_dir.c_str());
  std::printf("%-3s %-10s %7s %7s\n", "id", "template", "objects", "share");
  for (size_t t = 0; t < templates.size(); ++t) {
    std::printf("%-3zu %-10s %7d %6.1f%%\n", t, templates[t].cad.name.c_str(),
                per_template[t],
                labelled > 0 ? 100.0 * per_template[t] / labelled : 0.0);
  }
  return failed == 0 ? 0 : 1;
}

}  // namespace keylift
