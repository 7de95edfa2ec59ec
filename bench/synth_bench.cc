// synth_bench: throughput of the synthetic dataset generator (keylift synth).
//
// Writes --frames frames (PNG + label_2 + calib + keypoints_2, the whole
// pipeline of `keylift synth`) with 1 and with 2 worker threads, --repeats
// times each, and reports the median wall-clock frames/s and the CPU seconds
// per frame (getrusage: on a shared machine wall time depends on the other
// jobs, CPU time much less). A second table splits one thread's time per
// frame into its stages (median over the frames).
//
//   ./build/bench/synth_bench --frames 60 --repeats 3 --json synth_bench.json
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <string>
#include <thread>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "cad_models/template_library.h"
#include "synth/dataset_generator.h"
#include "synth/random.h"

namespace {

using Clock = std::chrono::steady_clock;

double CpuSeconds() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_utime.tv_sec + usage.ru_stime.tv_sec +
         1e-6 * (usage.ru_utime.tv_usec + usage.ru_stime.tv_usec);
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n == 0 ? 0.0 : (n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]));
}

double Ms(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Throughput of the synthetic KITTI-scene generator", "synth_bench"};
  int frames = 60;
  int repeats = 3;
  uint64_t seed = 1;
  std::string templates_path = keylift::cad::DefaultTemplatesPath();
  std::string json_path;
  std::string out_dir = (std::filesystem::temp_directory_path() / "keylift_synth_bench").string();
  keylift::synth::GeneratorOptions options;
  app.add_option("--frames", frames, "frames per run")->check(CLI::Range(1, 100000));
  app.add_option("--repeats", repeats, "runs per thread count")->check(CLI::Range(1, 100));
  app.add_option("--seed", seed, "dataset seed");
  app.add_option("--templates", templates_path, "templates.json")->capture_default_str();
  app.add_option("--width", options.scene.width, "image width")->capture_default_str();
  app.add_option("--height", options.scene.height, "image height")->capture_default_str();
  app.add_option("--png-compression", options.png_compression,
                 "zlib level 0..9, -1 = OpenCV's speed preset")
      ->capture_default_str();
  app.add_option("--out", out_dir, "scratch folder (removed at the end)")->capture_default_str();
  app.add_option("--json", json_path, "write the results as JSON here");
  CLI11_PARSE(app, argc, argv);

  const auto templates = keylift::cad::LoadTemplates(templates_path);
  const keylift::synth::DatasetGenerator generator(
      templates, keylift::synth::CarDistribution::Default(), keylift::synth::DefaultSynthCalib(),
      {}, options);

  nlohmann::json json;
  json["frames"] = frames;
  json["repeats"] = repeats;
  json["width"] = options.scene.width;
  json["height"] = options.scene.height;
  json["hardware_concurrency"] = std::thread::hardware_concurrency();

  std::printf("synth_bench: %d frames of %dx%d per run, %d runs per thread count\n\n", frames,
              options.scene.width, options.scene.height, repeats);
  std::printf("| threads | frames/s (median wall) | min..max frames/s | CPU ms/frame |\n");
  std::printf("|--------:|-----------------------:|------------------:|-------------:|\n");
  for (int threads : {1, 2}) {
    std::vector<double> fps;
    std::vector<double> cpu_ms;
    for (int r = 0; r < repeats; ++r) {
      std::filesystem::remove_all(out_dir);
      const double cpu0 = CpuSeconds();
      const auto t0 = Clock::now();
      generator.WriteDataset(out_dir, frames, seed + r, threads);
      const auto t1 = Clock::now();
      const double cpu1 = CpuSeconds();
      fps.push_back(frames / (Ms(t0, t1) / 1000.0));
      cpu_ms.push_back((cpu1 - cpu0) * 1000.0 / frames);
    }
    const double median_fps = Median(fps);
    std::printf("| %7d | %22.1f | %7.1f..%-7.1f | %12.1f |\n", threads, median_fps,
                *std::min_element(fps.begin(), fps.end()),
                *std::max_element(fps.begin(), fps.end()), Median(cpu_ms));
    nlohmann::json entry;
    entry["threads"] = threads;
    entry["fps_median"] = median_fps;
    entry["fps_runs"] = fps;
    entry["cpu_ms_per_frame_median"] = Median(cpu_ms);
    json["runs"].push_back(entry);
  }
  std::filesystem::remove_all(out_dir);

  // Stages of one frame, one thread.
  std::vector<double> sample, render, labels, keypoints, encode;
  keylift::synth::SynthFrame frame;
  keylift::synth::RenderedScene render_out;
  std::vector<uchar> png;
  const std::vector<int> png_params = keylift::synth::PngParams(options.png_compression);
  const keylift::Camera& camera = generator.camera();
  for (int i = 0; i < frames; ++i) {
    const auto t0 = Clock::now();
    const keylift::synth::Scene scene = keylift::synth::SampleScene(
        options.scene, keylift::synth::CarDistribution::Default(), templates, camera,
        keylift::synth::FrameSeed(seed, i));
    const auto t1 = Clock::now();
    generator.renderer().Render(scene, &render_out);
    const auto t2 = Clock::now();
    const auto cars = keylift::synth::ComputeCarLabels(scene, generator.renderer(),
                                                       render_out.buffers, options.labels);
    const auto t3 = Clock::now();
    keylift::kitti::KeypointLabelOptions keypoint_options;
    keypoint_options.rasteriser.num_threads = 1;
    const auto kps = keylift::synth::ComputeCarKeypoints(scene, cars, templates,
                                                         render_out.buffers, keypoint_options);
    const auto t4 = Clock::now();
    cv::imencode(".png", render_out.image, png, png_params);
    const auto t5 = Clock::now();
    sample.push_back(Ms(t0, t1));
    render.push_back(Ms(t1, t2));
    labels.push_back(Ms(t2, t3));
    keypoints.push_back(Ms(t3, t4));
    encode.push_back(Ms(t4, t5));
  }
  std::printf("\n| stage (1 thread)          | median ms/frame |\n");
  std::printf("|---------------------------|----------------:|\n");
  const std::vector<std::pair<const char*, std::vector<double>*>> stages = {
      {"sample scene", &sample},
      {"render (raster + shade)", &render},
      {"2D labels (+ alone renders)", &labels},
      {"keypoints (kitti label code)", &keypoints},
      {"PNG encode", &encode}};
  for (const auto& [name, values] : stages) {
    std::printf("| %-25s | %15.2f |\n", name, Median(*values));
    json["stages_ms_median"][name] = Median(*values);
  }
  if (!json_path.empty()) {
    std::ofstream(json_path) << json.dump(2) << "\n";
    std::printf("\nwrote %s\n", json_path.c_str());
  }
  std::cout << json.dump() << "\n";
  return 0;
}
