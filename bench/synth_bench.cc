// synth_bench: throughput of the synthetic dataset generator (keylift synth).
//
// Writes --frames frames (PNG + label_2 + calib + keypoints_2, the whole
// pipeline of `keylift synth`) with 1 and with 2 worker threads, --repeats
// times each, and reports the median wall-clock frames/s and the CPU seconds
// per frame (getrusage: on a shared machine wall time depends on the other
// jobs, CPU time much less). A second table splits one thread's time per
// frame into its stages (median over the frames). "frames per CPU-s" is
// frames / CPU seconds used: what one free core sustains.
//
//   ./build/bench/synth_bench --frames 60 --repeats 3 --json synth_bench.json
//   ./build/bench/synth_bench --seed 7 --example-frame 11 --example out.png  # labels drawn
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
#include <opencv2/imgproc.hpp>

#include "cad_models/template_library.h"
#include "synth/dataset_generator.h"
#include "synth/random.h"
#include "util/statistics.h"

namespace {

using keylift::util::Median;

using Clock = std::chrono::steady_clock;

double CpuSeconds() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_utime.tv_sec + usage.ru_stime.tv_sec +
         1e-6 * (usage.ru_utime.tv_usec + usage.ru_stime.tv_usec);
}

double Ms(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

// Draws a frame's labels: 2D boxes coloured by occlusion level (green 0,
// yellow 1, orange 2, red 3), the 3D box edges, and the keypoints (filled:
// visible, ring: hidden).
cv::Mat DrawLabels(const keylift::synth::SynthFrame& frame, const keylift::Camera& camera) {
  cv::Mat out = frame.render.image.clone();
  const cv::Scalar occlusion_colour[4] = {{0, 220, 0}, {0, 230, 255}, {0, 140, 255}, {0, 0, 255}};
  for (size_t c = 0; c < frame.labels.size(); ++c) {
    const keylift::kitti::Object& o = frame.labels[c];
    const auto corners = o.box.CornersInCamera();
    std::array<cv::Point2d, 8> uv;
    for (int i = 0; i < 8; ++i) {
      const Eigen::Vector2d p = camera.Project(corners[i]);
      uv[i] = cv::Point2d(p.x(), p.y());
    }
    const int edges[12][2] = {{0, 1}, {1, 2}, {2, 3}, {3, 0}, {4, 5}, {5, 6},
                              {6, 7}, {7, 4}, {0, 4}, {1, 5}, {2, 6}, {3, 7}};
    for (const auto& e : edges) {
      cv::line(out, uv[e[0]], uv[e[1]], cv::Scalar(255, 200, 0), 1, cv::LINE_AA);
    }
    const cv::Scalar colour = occlusion_colour[std::clamp(o.occlusion, 0, 3)];
    cv::rectangle(out, cv::Point2d(o.box2d[0], o.box2d[1]), cv::Point2d(o.box2d[2], o.box2d[3]),
                  colour, 2);
    char text[64];
    std::snprintf(text, sizeof(text), "o%d t%.2f", o.occlusion, o.truncation);
    cv::putText(out, text, cv::Point2d(o.box2d[0] + 2, std::max(12.0, o.box2d[1] - 4)),
                cv::FONT_HERSHEY_SIMPLEX, 0.4, colour, 1, cv::LINE_AA);
    const keylift::kitti::KeypointLabel& k = frame.keypoints[c];
    for (int i = 0; i < keylift::kNumKeypoints; ++i) {
      if (k.uv_in_image[i].x() == -1.0 && k.uv_in_image[i].y() == -1.0) continue;
      const cv::Point2d p(k.uv_in_image[i].x(), k.uv_in_image[i].y());
      if (k.visible[i]) {
        cv::circle(out, p, 3, cv::Scalar(255, 0, 255), -1, cv::LINE_AA);
      } else {
        cv::circle(out, p, 3, cv::Scalar(255, 0, 255), 1, cv::LINE_AA);
      }
    }
  }
  return out;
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
  app.add_option("--realism", options.scene.realism, "SceneOptions::realism in [0, 1]")
      ->capture_default_str();
  app.add_option("--parked-rows", options.scene.parked_row_probability,
                 "SceneOptions::parked_row_probability in [0, 1]")
      ->capture_default_str();
  app.add_option("--screens", options.scene.roadside_screen_probability,
                 "SceneOptions::roadside_screen_probability in [0, 1]")
      ->capture_default_str();
  app.add_option("--angled-parking", options.scene.angled_parking_probability,
                 "SceneOptions::angled_parking_probability in [0, 1]")
      ->capture_default_str();
  app.add_option("--out", out_dir, "scratch folder (removed at the end)")->capture_default_str();
  app.add_option("--json", json_path, "write the results as JSON here");
  std::string example_path;
  int example_frame = 0;
  app.add_option("--example", example_path,
                 "only draw frame --example-frame of --seed with its labels into this PNG");
  app.add_option("--example-frame", example_frame, "frame index for --example");
  CLI11_PARSE(app, argc, argv);

  const auto templates = keylift::cad::LoadTemplates(templates_path);
  const keylift::synth::DatasetGenerator generator(
      templates, keylift::synth::CarDistribution::Default(), keylift::synth::DefaultSynthCalib(),
      {}, options);

  if (!example_path.empty()) {
    keylift::synth::SynthFrame frame;
    generator.Generate(seed, example_frame, &frame);
    if (!cv::imwrite(example_path, DrawLabels(frame, generator.camera()))) {
      std::cerr << "synth_bench: cannot write " << example_path << "\n";
      return 1;
    }
    std::printf("wrote %s: frame %d of seed %llu, %zu labelled cars\n", example_path.c_str(),
                example_frame, static_cast<unsigned long long>(seed), frame.labels.size());
    return 0;
  }

  nlohmann::json json;
  json["frames"] = frames;
  json["repeats"] = repeats;
  json["width"] = options.scene.width;
  json["height"] = options.scene.height;
  json["realism"] = options.scene.realism;
  json["hardware_concurrency"] = std::thread::hardware_concurrency();

  std::printf("synth_bench: %d frames of %dx%d per run, %d runs per thread count\n\n", frames,
              options.scene.width, options.scene.height, repeats);
  std::printf(
      "| threads | frames/s (median wall) | min..max frames/s | CPU ms/frame | frames per CPU-s |\n");
  std::printf(
      "|--------:|-----------------------:|------------------:|-------------:|-----------------:|\n");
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
    std::printf("| %7d | %22.1f | %7.1f..%-7.1f | %12.1f | %16.1f |\n", threads, median_fps,
                *std::min_element(fps.begin(), fps.end()),
                *std::max_element(fps.begin(), fps.end()), Median(cpu_ms),
                1000.0 / Median(cpu_ms));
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
    keylift::labelling::KeypointLabelOptions keypoint_options;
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
      {"keypoints (labelling code)", &keypoints},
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
