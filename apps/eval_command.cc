// keylift eval: the official KITTI object evaluation (2D AP, AOS, BEV AP,
// 3D AP; R11 and R40; both IoU sets papers report) plus the pose errors of the
// paper's Table 2, on a folder of result files. See docs/EVALUATION.md.
#include <algorithm>
#include <array>
#include <cctype>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <stdexcept>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include <CLI/CLI.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "apps/cli.h"
#include "apps/commands.h"
#include "kitti/evaluation.h"
#include "kitti/evaluation_io.h"
#include "kitti/pose_errors.h"
#include "util/file_io.h"

namespace keylift {

namespace {

using kitti::Difficulty;
using kitti::EvalClass;
using kitti::EvalMetric;
using kitti::EvaluationResult;
using kitti::PrCurve;

struct IouSet {
  std::string name;  // "0.7" / "0.5": the Car threshold
  kitti::OverlapThresholds thresholds;
};

double Seconds(std::chrono::steady_clock::time_point a, std::chrono::steady_clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

// Precision (or AOS) against recall i/40 for easy / moderate / hard.
void WritePlot(const std::string& path,
               const std::string& title,
               const std::array<PrCurve, kitti::kNumDifficulties>& curves,
               bool aos) {
  constexpr int kWidth = 640, kHeight = 480;
  constexpr int kLeft = 70, kRight = 20, kTop = 40, kBottom = 60;
  const int plot_w = kWidth - kLeft - kRight;
  const int plot_h = kHeight - kTop - kBottom;
  cv::Mat image(kHeight, kWidth, CV_8UC3, cv::Scalar(255, 255, 255));
  auto to_pixel = [&](double recall, double value) {
    return cv::Point(kLeft + static_cast<int>(recall * plot_w + 0.5),
                     kTop + plot_h - static_cast<int>(value * plot_h + 0.5));
  };
  const cv::Scalar grid(225, 225, 225), axis(0, 0, 0);
  for (int k = 0; k <= 10; ++k) {
    const double v = k / 10.0;
    cv::line(image, to_pixel(v, 0), to_pixel(v, 1), grid, 1);
    cv::line(image, to_pixel(0, v), to_pixel(1, v), grid, 1);
    char label[16];
    std::snprintf(label, sizeof(label), "%.1f", v);
    cv::putText(image, label, to_pixel(v, 0) + cv::Point(-12, 20), cv::FONT_HERSHEY_SIMPLEX,
                0.4, axis, 1, cv::LINE_AA);
    cv::putText(image, label, to_pixel(0, v) + cv::Point(-32, 4), cv::FONT_HERSHEY_SIMPLEX,
                0.4, axis, 1, cv::LINE_AA);
  }
  cv::rectangle(image, to_pixel(0, 1), to_pixel(1, 0), axis, 1);
  cv::putText(image, "Recall", cv::Point(kLeft + plot_w / 2 - 25, kHeight - 15),
              cv::FONT_HERSHEY_SIMPLEX, 0.55, axis, 1, cv::LINE_AA);
  cv::putText(image, aos ? "Orientation similarity" : "Precision", cv::Point(5, kTop - 14),
              cv::FONT_HERSHEY_SIMPLEX, 0.5, axis, 1, cv::LINE_AA);
  cv::putText(image, title, cv::Point(kLeft + 190, kTop - 14), cv::FONT_HERSHEY_SIMPLEX, 0.5,
              axis, 1, cv::LINE_AA);
  const cv::Scalar colours[3] = {cv::Scalar(40, 160, 40), cv::Scalar(200, 90, 20),
                                 cv::Scalar(30, 30, 210)};  // BGR: green, blue, red
  const char* names[3] = {"Easy", "Moderate", "Hard"};
  for (int d = 0; d < kitti::kNumDifficulties; ++d) {
    const PrCurve& c = curves[d];
    const auto& values = aos ? c.aos : c.precision;
    std::vector<cv::Point> points;
    for (int i = 0; i < kitti::kNumRecallPoints; ++i) {
      points.push_back(to_pixel(i / (kitti::kNumRecallPoints - 1.0), values[i]));
    }
    cv::polylines(image, points, false, colours[d], 2, cv::LINE_AA);
    char legend[96];
    std::snprintf(legend, sizeof(legend), "%-8s R11 %6.2f  R40 %6.2f", names[d],
                  aos ? c.AosR11() : c.ApR11(), aos ? c.AosR40() : c.ApR40());
    const cv::Point at(kLeft + 12, kTop + plot_h - 62 + 22 * d);
    cv::line(image, at + cv::Point(0, -4), at + cv::Point(20, -4), colours[d], 2, cv::LINE_AA);
    cv::putText(image, legend, at + cv::Point(26, 0), cv::FONT_HERSHEY_SIMPLEX, 0.45, axis, 1,
                cv::LINE_AA);
  }
  std::vector<uchar> png;
  if (!cv::imencode(".png", image, png)) throw std::runtime_error(path + ": PNG encoding failed");
  util::WriteFileAtomically(path, std::string(png.begin(), png.end()));
}

// One table per class, laid out like the paper's Table 1: columns are the two
// IoU sets × easy / moderate / hard.
void PrintClassTable(EvalClass cls,
                     const std::vector<IouSet>& sets,
                     const std::vector<EvaluationResult>& results) {
  const char* name = kitti::EvalClassName(cls);
  std::printf("\n%s (AP in %%, 41-point curves; R11 = points 0,4,..,40, R40 = points 1..40)\n", name);
  std::printf("%-12s", "");
  for (size_t s = 0; s < sets.size(); ++s) {
    char header[64];
    std::snprintf(header, sizeof(header), "IoU = %.2g", results[s].thresholds.Get(EvalMetric::k3d, cls));
    std::printf(" | %-26s", header);
  }
  std::printf("\n%-12s", "");
  for (size_t s = 0; s < sets.size(); ++s) std::printf(" | %8s %8s %8s", "Easy", "Moderate", "Hard");
  std::printf("\n");
  struct Row {
    EvalMetric metric;
    bool aos;
    const char* label;
  };
  const Row rows[] = {{EvalMetric::k3d, false, "AP_3D"},
                      {EvalMetric::kBev, false, "AP_BEV"},
                      {EvalMetric::kImage, false, "AP_2D"},
                      {EvalMetric::kImage, true, "AOS"}};
  for (const Row& row : rows) {
    for (int r40 = 0; r40 < 2; ++r40) {
      char label[32];
      std::snprintf(label, sizeof(label), "%s %s", row.label, r40 ? "R40" : "R11");
      std::printf("%-12s", label);
      for (size_t s = 0; s < sets.size(); ++s) {
        const kitti::MetricResult& m = results[s].Get(cls, row.metric);
        std::printf(" |");
        for (int d = 0; d < kitti::kNumDifficulties; ++d) {
          const PrCurve& c = m.curves[d];
          if (!m.evaluated || (row.aos && !c.has_aos)) {
            std::printf(" %8s", "-");
          } else {
            const double v = row.aos ? (r40 ? c.AosR40() : c.AosR11())
                                     : (r40 ? c.ApR40() : c.ApR11());
            std::printf(" %8.2f", v);
          }
        }
      }
      std::printf("\n");
    }
  }
  const kitti::MetricResult& any = results[0].Get(cls, EvalMetric::kImage);
  std::printf("%-12s", "valid gt");
  for (size_t s = 0; s < sets.size(); ++s) {
    std::printf(" |");
    for (int d = 0; d < kitti::kNumDifficulties; ++d) std::printf(" %8d", any.curves[d].num_ground_truth);
  }
  std::printf("\n");
}

// Calls visit(set, class, metric, result) for every evaluated
// (IoU set, class, metric) of the results, in table order.
template <typename Visit>
void ForEachEvaluated(const std::vector<EvaluationResult>& results, Visit visit) {
  for (size_t s = 0; s < results.size(); ++s) {
    for (int c = 0; c < kitti::kNumEvalClasses; ++c) {
      for (int m = 0; m < kitti::kNumEvalMetrics; ++m) {
        const EvalClass cls = static_cast<EvalClass>(c);
        const EvalMetric metric = static_cast<EvalMetric>(m);
        const kitti::MetricResult& r = results[s].Get(cls, metric);
        if (r.evaluated) visit(s, cls, metric, r);
      }
    }
  }
}

}  // namespace

int RunEval(int argc, char** argv) {
  CLI::App app{
      "Official KITTI object evaluation (devkit semantics): 2D AP, AOS, BEV AP, 3D AP for Car, "
      "Pedestrian, Cyclist at easy/moderate/hard, R11 and R40, and the pose errors of the "
      "paper's Table 2. Only frames that have a result file are evaluated.",
      "keylift eval"};
  std::string gt, results_dir, split, json_path, plots_dir, iou = "both";
  int threads = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  double pose_iou = 0.5;
  app.add_option("--gt", gt, "label_2 folder, or a KITTI root (uses training/label_2)")->required();
  app.add_option("--results", results_dir, "folder of <id>.txt result files (16 columns)")
      ->required();
  app.add_option("--split", split, "ImageSets file (e.g. ImageSets/val.txt); result files "
                                   "outside it are skipped with a warning");
  app.add_option("--iou", iou, "IoU set: 0.7 (Car 0.7, Ped/Cyc 0.5), 0.5 (Car 0.5, Ped/Cyc "
                               "0.25) or both")
      ->check(CLI::IsMember({"0.7", "0.5", "both"}));
  app.add_option("--json", json_path, "write every metric and curve as JSON (atomic)");
  app.add_option("--plots", plots_dir, "write precision-recall PNGs into this folder");
  app.add_option("--threads", threads, "worker threads")->check(CLI::Range(1, 256));
  app.add_option("--pose-iou", pose_iou, "2D IoU for matching detections in the pose errors")
      ->check(FiniteRange(0.01, 1.0));
  if (const std::optional<int> code = ParseCommandLine(&app, argc, argv)) return *code;

  const auto t0 = std::chrono::steady_clock::now();
  kitti::EvalInputOptions in;
  in.ground_truth = gt;
  in.results = results_dir;
  in.split_file = split;
  in.num_threads = threads;
  const kitti::EvalInput input = kitti::LoadEvalInput(in);
  const auto t1 = std::chrono::steady_clock::now();

  std::vector<IouSet> sets;
  if (iou == "0.5" || iou == "both") sets.push_back({"0.5", kitti::OverlapThresholds::Loose()});
  if (iou == "0.7" || iou == "both") sets.push_back({"0.7", kitti::OverlapThresholds::Strict()});
  std::vector<kitti::OverlapThresholds> thresholds;
  for (const IouSet& s : sets) thresholds.push_back(s.thresholds);
  const std::vector<EvaluationResult> results =
      kitti::EvaluateSets(input.frames, thresholds, threads);
  kitti::PoseErrorOptions pose_options;
  pose_options.min_iou = pose_iou;
  const kitti::PoseErrors pose = kitti::ComputePoseErrors(input.frames, pose_options);
  const auto t2 = std::chrono::steady_clock::now();

  if (!input.skipped_outside_split.empty()) {
    std::cerr << "keylift eval: warning: " << input.skipped_outside_split.size()
              << " result files are not in the split and were skipped (first: "
              << input.results_dir << "/" << input.skipped_outside_split.front() << ".txt)\n";
  }
  std::printf("keylift eval: %zu frames with results of %d in the %s\n", input.frames.size(),
              input.num_split_frames,
              split.empty() ? ("ground truth (" + input.ground_truth_dir + ")").c_str()
                            : ("split (" + split + ")").c_str());
  std::printf("ground truth: %s\nresults:      %s (%d result files)\n",
              input.ground_truth_dir.c_str(), input.results_dir.c_str(), input.num_result_files);
  if (!results[0].aos_computed) {
    std::printf("AOS not computed: a detection has alpha = -10 (as the devkit)\n");
  }
  bool any_class = false;
  for (int c = 0; c < kitti::kNumEvalClasses; ++c) {
    const EvalClass cls = static_cast<EvalClass>(c);
    bool evaluated = false;
    for (int m = 0; m < kitti::kNumEvalMetrics; ++m) {
      evaluated |= results[0].Get(cls, static_cast<EvalMetric>(m)).evaluated;
    }
    if (!evaluated) {
      std::printf("\n%s: not evaluated (no detections of this class, as the devkit)\n",
                  kitti::EvalClassName(cls));
      continue;
    }
    any_class = true;
    PrintClassTable(cls, sets, results);
  }
  std::printf(
      "\nPose errors (Car; detections matched greedily by score to ground truth with 2D IoU >= "
      "%.2f): %d matched of %d detections (%d of them 2D-only, not matched), %d ground truth\n",
      pose_iou, pose.num_matched, pose.num_detections, pose.num_without_3d, pose.num_ground_truth);
  std::printf("  height %.3f m   width %.3f m   length %.3f m   orientation %.3f rad"
              "   (orientation modulo pi %.3f rad)\n",
              pose.mean_abs_h, pose.mean_abs_w, pose.mean_abs_l, pose.mean_abs_orientation,
              pose.mean_abs_orientation_mod_pi);

  if (!plots_dir.empty()) {
    std::filesystem::create_directories(plots_dir);
    ForEachEvaluated(results, [&](size_t s, EvalClass cls, EvalMetric metric,
                                  const kitti::MetricResult& r) {
          char title[96];
          std::snprintf(title, sizeof(title), "%s %s IoU %.2g", kitti::EvalClassName(cls),
                        kitti::EvalMetricName(metric), results[s].thresholds.Get(metric, cls));
          const std::string stem = plots_dir + "/" + Lower(kitti::EvalClassName(cls)) + "_" +
                                   Lower(kitti::EvalMetricName(metric));
          WritePlot(stem + "_iou" + sets[s].name + ".png", title, r.curves, false);
          if (metric == EvalMetric::kImage && r.curves[0].has_aos) {
            WritePlot(stem + "_aos_iou" + sets[s].name + ".png",
                      std::string(title) + " AOS", r.curves, true);
          }
        });
  }
  const auto t3 = std::chrono::steady_clock::now();

  if (!json_path.empty()) {
    kitti::EvaluationReport report;
    report.split = split;
    for (const auto& set : sets) report.set_names.push_back(set.name);
    report.results = results;
    report.pose = pose;
    report.pose_min_iou = pose_iou;
    report.load_s = Seconds(t0, t1);
    report.evaluate_s = Seconds(t1, t2);
    report.total_s = Seconds(t0, t3);
    report.threads = threads;
    const std::filesystem::path parent = std::filesystem::path(json_path).parent_path();
    if (!parent.empty()) std::filesystem::create_directories(parent);
    // A path that is not valid UTF-8 is written with U+FFFD for its bad
    // bytes instead of failing after the tables were printed.
    util::WriteFileAtomically(json_path, kitti::EvaluationJson(input, report));
  }
  std::printf("\ntime: load %.3f s, evaluate %.3f s, total %.3f s (%d threads)\n",
              Seconds(t0, t1), Seconds(t1, t2), Seconds(t0, t3), threads);
  if (!any_class) {
    std::cerr << "keylift eval: error: " << input.results_dir
              << ": no Car/Pedestrian/Cyclist detections\n";
    return kExitBadInput;
  }
  return 0;
}

}  // namespace keylift
