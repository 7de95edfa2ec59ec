// eval_bench: wall time of the KITTI evaluation (load + evaluate both IoU sets
// + pose errors) against the number of frames and threads, on the real val
// split and a published result set. Prints a table and writes JSON.
//
//   KEYLIFT_DATA=/work/shared/data ./build/bench/eval_bench --json eval_bench.json
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>
#include <unistd.h>

#include "kitti/evaluation.h"
#include "kitti/evaluation_io.h"
#include "kitti/image_sets.h"
#include "kitti/pose_errors.h"
#include "util/statistics.h"

namespace {

using keylift::util::Median;

using Clock = std::chrono::steady_clock;

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Timing of keylift's KITTI evaluation against frames and threads"};
  const char* env = std::getenv("KEYLIFT_DATA");
  std::string data = env ? env : "";
  std::string results_dir, json_path;
  std::vector<int> frame_counts = {500, 1000, 2000, 3769};
  std::vector<int> thread_counts = {1, 2};
  int repeats = 7;
  app.add_option("--data", data, "data root with kitti/ and predictions/ (default $KEYLIFT_DATA)");
  app.add_option("--results", results_dir, "result folder (default <data>/predictions/pointgnn_val)");
  app.add_option("--frames", frame_counts, "frame counts (first N ids of val.txt)");
  app.add_option("--threads", thread_counts, "thread counts");
  app.add_option("--repeats", repeats, "repetitions per cell (median reported)")
      ->check(CLI::Range(1, 1000));
  app.add_option("--json", json_path, "write the table as JSON");
  CLI11_PARSE(app, argc, argv);
  if (data.empty()) {
    std::cerr << "eval_bench: set KEYLIFT_DATA or --data (e.g. /work/shared/data)\n";
    return 1;
  }
  if (results_dir.empty()) results_dir = data + "/predictions/pointgnn_val";
  try {
    const std::vector<std::string> val = keylift::kitti::ReadImageSet(data + "/kitti/ImageSets/val.txt");
    const std::string tmp_dir = std::filesystem::temp_directory_path() /
                                ("keylift_eval_bench_" + std::to_string(::getpid()));
    std::filesystem::create_directories(tmp_dir);
    nlohmann::json rows = nlohmann::json::array();
    std::printf("%8s %8s %10s %10s %10s %12s\n", "frames", "threads", "load ms", "eval ms",
                "total ms", "us/frame");
    for (int n : frame_counts) {
      n = std::min<int>(n, static_cast<int>(val.size()));
      const std::string split = tmp_dir + "/split_" + std::to_string(n) + ".txt";
      keylift::kitti::WriteImageSet(split, std::vector<std::string>(val.begin(), val.begin() + n));
      for (int threads : thread_counts) {
        std::vector<double> load_ms, eval_ms, total_ms;
        double check = 0.0;
        for (int r = 0; r < repeats; ++r) {
          const auto t0 = Clock::now();
          keylift::kitti::EvalInputOptions in;
          in.ground_truth = data + "/kitti/training/label_2";
          in.results = results_dir;
          in.split_file = split;
          in.num_threads = threads;
          const keylift::kitti::EvalInput input = keylift::kitti::LoadEvalInput(in);
          const auto t1 = Clock::now();
          const auto results = keylift::kitti::EvaluateSets(
              input.frames,
              {keylift::kitti::OverlapThresholds::Loose(), keylift::kitti::OverlapThresholds::Strict()},
              threads);
          const auto pose = keylift::kitti::ComputePoseErrors(input.frames, {});
          const auto t2 = Clock::now();
          check = results[1].Get(keylift::kitti::EvalClass::kCar, keylift::kitti::EvalMetric::k3d)
                      .curves[1].ApR11() + pose.mean_abs_h;
          load_ms.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
          eval_ms.push_back(std::chrono::duration<double, std::milli>(t2 - t1).count());
          total_ms.push_back(std::chrono::duration<double, std::milli>(t2 - t0).count());
        }
        const double total = Median(total_ms);
        std::printf("%8d %8d %10.1f %10.1f %10.1f %12.1f\n", n, threads, Median(load_ms),
                    Median(eval_ms), total, 1000.0 * total / n);
        rows.push_back({{"frames", n},
                        {"threads", threads},
                        {"repeats", repeats},
                        {"load_ms_median", Median(load_ms)},
                        {"eval_ms_median", Median(eval_ms)},
                        {"total_ms_median", total},
                        {"total_ms_min", *std::min_element(total_ms.begin(), total_ms.end())},
                        {"car_3d_moderate_r11_plus_mean_dh", check}});
      }
    }
    std::filesystem::remove_all(tmp_dir);
    if (!json_path.empty()) {
      const std::string tmp = json_path + ".tmp";
      std::ofstream(tmp) << nlohmann::json{{"bench", "eval_bench"}, {"results", results_dir}, {"rows", rows}}.dump(2)
                         << "\n";
      std::filesystem::rename(tmp, json_path);
    }
  } catch (const std::exception& e) {
    std::cerr << "eval_bench: error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
