#include "kitti/evaluation_io.h"

#include <algorithm>
#include <filesystem>
#include <stdexcept>
#include <system_error>
#include <unordered_set>

#include <nlohmann/json.hpp>

#include "kitti/dataset.h"
#include "kitti/image_sets.h"
#include "util/file_io.h"
#include "util/parallel.h"

namespace keylift::kitti {

namespace fs = std::filesystem;

namespace {

bool IsDir(const std::string& path) {
  std::error_code ec;
  return fs::is_directory(path, ec);
}

bool IsFile(const std::string& path) {
  std::error_code ec;
  return fs::is_regular_file(path, ec);
}

std::string ResolveGroundTruthDir(const std::string& path) {
  if (!IsDir(path)) throw std::runtime_error(path + ": ground-truth folder not found");
  if (IsDir(path + "/training/label_2")) return path + "/training/label_2";
  if (IsDir(path + "/label_2")) return path + "/label_2";
  return path;
}

std::string ResolveResultsDir(const std::string& path) {
  if (!IsDir(path)) throw std::runtime_error(path + ": results folder not found");
  if (ListIds(path, ".txt").empty() && IsDir(path + "/data")) return path + "/data";
  return path;
}

}  // namespace

EvalInput LoadEvalInput(const EvalInputOptions& options) {
  if (options.num_threads < 1) {
    throw std::invalid_argument("num_threads must be >= 1");
  }
  EvalInput input;
  input.ground_truth_dir = ResolveGroundTruthDir(options.ground_truth);
  input.results_dir = ResolveResultsDir(options.results);
  const std::vector<std::string> result_ids = ListIds(input.results_dir, ".txt");
  input.num_result_files = static_cast<int>(result_ids.size());
  if (result_ids.empty()) {
    throw std::runtime_error(input.results_dir + ": no result files (<id>.txt)");
  }
  std::vector<std::string> ids;
  if (!options.split_file.empty()) {
    const std::vector<std::string> split = ReadImageSet(options.split_file);
    input.num_split_frames = static_cast<int>(split.size());
    const std::unordered_set<std::string> in_split(split.begin(), split.end());
    for (const std::string& id : result_ids) {
      if (in_split.count(id)) {
        ids.push_back(id);
      } else {
        input.skipped_outside_split.push_back(id);
      }
    }
    if (ids.empty()) {
      throw std::runtime_error(input.results_dir + ": none of the " +
                               std::to_string(result_ids.size()) +
                               " result files is in the split " + options.split_file);
    }
  } else {
    input.num_split_frames = static_cast<int>(ListIds(input.ground_truth_dir, ".txt").size());
    ids = result_ids;
  }

  input.frames.resize(ids.size());
  std::vector<std::string> errors(ids.size());
  keylift::util::ParallelFor(static_cast<int>(ids.size()), options.num_threads, [&](int i) {
    EvalFrame& frame = input.frames[i];
    frame.id = ids[i];
    const std::string result_path = input.results_dir + "/" + ids[i] + ".txt";
    const std::string gt_path = input.ground_truth_dir + "/" + ids[i] + ".txt";
    try {
      if (!IsFile(gt_path)) {
        throw std::runtime_error(result_path + ": unknown frame id '" + ids[i] +
                                 "': no ground truth " + gt_path);
      }
      frame.ground_truth = ParseLabelText(util::ReadWholeFile(gt_path), gt_path);
      frame.detections = ReadResultFile(result_path);
    } catch (const std::exception& e) {
      errors[i] = e.what();
    }
  });
  for (const std::string& e : errors) {
    if (!e.empty()) throw std::runtime_error(e);
  }
  return input;
}

namespace {

nlohmann::json CurveJson(const PrCurve& c) {
  nlohmann::json j;
  j["ap_r11"] = c.ApR11();
  j["ap_r40"] = c.ApR40();
  j["num_ground_truth"] = c.num_ground_truth;
  j["num_thresholds"] = c.num_thresholds;
  j["precision"] = c.precision;
  j["recall_at_threshold"] = c.recall;
  if (c.has_aos) {
    j["aos_r11"] = c.AosR11();
    j["aos_r40"] = c.AosR40();
    j["aos"] = c.aos;
  }
  return j;
}

}  // namespace

std::string EvaluationJson(const EvalInput& input, const EvaluationReport& report) {
  nlohmann::json j;
  j["ground_truth"] = input.ground_truth_dir;
  j["results"] = input.results_dir;
  j["split"] = report.split;
  j["frames_evaluated"] = input.frames.size();
  j["frames_in_split"] = input.num_split_frames;
  j["result_files"] = input.num_result_files;
  j["skipped_outside_split"] = input.skipped_outside_split.size();
  j["aos_computed"] = !report.results.empty() && report.results[0].aos_computed;
  for (size_t s = 0; s < report.results.size(); ++s) {
    nlohmann::json& set = j["iou_" + report.set_names.at(s)];  // null when nothing was evaluated
    for (int c = 0; c < kNumEvalClasses; ++c) {
      for (int m = 0; m < kNumEvalMetrics; ++m) {
        const EvalClass cls = static_cast<EvalClass>(c);
        const EvalMetric metric = static_cast<EvalMetric>(m);
        const MetricResult& r = report.results[s].Get(cls, metric);
        if (!r.evaluated) continue;
        nlohmann::json& jm = set[EvalClassName(cls)][EvalMetricName(metric)];
        jm["min_overlap"] = report.results[s].thresholds.Get(metric, cls);
        for (int d = 0; d < kNumDifficulties; ++d) {
          jm[DifficultyName(static_cast<Difficulty>(d))] = CurveJson(r.curves[d]);
        }
      }
    }
  }
  const PoseErrors& pose = report.pose;
  j["pose_errors"] = {{"class", "Car"},
                      {"match", "greedy by score, 2D IoU >= min_iou"},
                      {"min_iou", report.pose_min_iou},
                      {"num_matched", pose.num_matched},
                      {"num_detections", pose.num_detections},
                      {"num_without_3d", pose.num_without_3d},
                      {"num_ground_truth", pose.num_ground_truth},
                      {"mean_abs_h_m", pose.mean_abs_h},
                      {"mean_abs_w_m", pose.mean_abs_w},
                      {"mean_abs_l_m", pose.mean_abs_l},
                      {"mean_abs_orientation_rad", pose.mean_abs_orientation},
                      {"mean_abs_orientation_mod_pi_rad", pose.mean_abs_orientation_mod_pi}};
  j["seconds"] = {{"load", report.load_s}, {"evaluate", report.evaluate_s}, {"total", report.total_s}};
  j["threads"] = report.threads;
  return j.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) + "\n";
}

}  // namespace keylift::kitti
