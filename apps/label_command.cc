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

#include "apps/cli.h"
#include "apps/commands.h"
#include "apps/image_header.h"
#include "cad_models/template_library.h"
#include "kitti/calib.h"
#include "kitti/dataset.h"
#include "kitti/image_sets.h"
#include "kitti/keypoint_label.h"
#include "kitti/label.h"
#include "labelling/keypoint_labels.h"
#include "solver/plausibility.h"
#include "util/file_io.h"

namespace keylift {
namespace {

void ParseImageSize(const std::string& text, int* width, int* height) {
  int w = 0, h = 0;
  char x = 0, extra = 0;
  std::istringstream in(text);
  if (!(in >> w >> x >> h) || x != 'x' || (in >> extra) || w <= 0 || h <= 0) {
    throw UsageError(
        "--image-size must be WxH with positive integers, got '" + text + "'");
  }
  const std::string problem = limits::ImageSizeProblem(w, h);
  if (!problem.empty()) throw UsageError("--image-size: " + problem);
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
  if (const std::optional<int> code = ParseCommandLine(&app, argc, argv)) return *code;
  if (threads < 1) throw UsageError("--threads must be >= 1");
  int default_width = 0, default_height = 0;
  ParseImageSize(image_size, &default_width, &default_height);

  const kitti::Dataset dataset(kitti_root);
  const std::vector<std::string> ids =
      split.empty() ? dataset.IdsIn("label_2") : kitti::ReadImageSet(split);
  if (ids.empty())
    throw std::runtime_error(kitti_root + ": no frames to label");
  if (out_dir.empty()) out_dir = dataset.split_dir() + "/keypoints_2";
  std::filesystem::create_directories(out_dir);
  // Temporaries of a run that was killed before its renames.
  const int stale = util::RemoveStaleTemporaries(out_dir);
  if (stale > 0) std::cerr << "label: removed " << stale << " stale temporary files in " << out_dir << "\n";
  const std::vector<cad::TemplateEntry> templates =
      cad::LoadTemplates(templates_path);
  std::optional<Camera> fallback_camera;
  if (!calib_fallback.empty())
    fallback_camera = kitti::ReadCalibFile(calib_fallback).camera2();
  labelling::KeypointLabelOptions options;
  options.with_van = with_van;
  options.rasteriser.num_threads = 1;  // parallel over frames instead

  const auto start = std::chrono::steady_clock::now();
  // Frames with this many objects report their steps (10,000 cars: ~20 s).
  constexpr size_t kObjectsWorthReporting = 1000;
  std::mutex detail_mutex;
  std::string detail = " frames";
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
        if (dataset.HasImage(id)) {
          // The header only: a corrupt one is refused before any allocation.
          const ImageSize size = ReadPngSize(dataset.ImagePath(id));
          width = size.width;
          height = size.height;
        }
        labelling::KeypointLabelOptions frame_options = options;
        if (objects.size() >= kObjectsWorthReporting) {
          frame_options.progress = [&, id, n = objects.size()](int step, int steps) {
            std::lock_guard<std::mutex> lock(detail_mutex);
            detail = " frames; " + id + " (" + std::to_string(n) + " objects): step " +
                     std::to_string(step) + " of " + std::to_string(steps);
          };
        }
        const std::vector<kitti::KeypointLabel> labels =
            labelling::ComputeKeypointLabels(objects, camera->WithImageSize(width, height),
                                             templates, frame_options);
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
  {
    Progress progress("label", static_cast<int64_t>(ids.size()));
    while (done < ids.size()) {
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
      std::lock_guard<std::mutex> lock(detail_mutex);
      progress.Update(static_cast<int64_t>(done), detail);
    }
    for (std::thread& t : pool) t.join();
  }
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
          .count();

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
  if (failed == 0) return kExitOk;
  return static_cast<size_t>(failed) == ids.size() ? kExitBadInput : kExitPartial;
}

}  // namespace keylift
